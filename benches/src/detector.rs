//! `svm bench detector`: does the gripper in view make the detector miss, and does inpainting
//! fix it? The same views are given to the detector three ways — the raw wrist frame (gripper
//! in view), that frame after the `reproject` inpainter (fed the views before it, with the
//! reported robot state, the hand-drawn mask), and a render of the same true camera pose
//! without the robot — and each time the detection nearest the image centre must contain the
//! true target pixel. Views follow a scripted approach from the start pose to a pre-grasp
//! 3 cm in front of the target, so the gripper covers more of the target as it closes in.
//! Also the detector's inference time per frame.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use serde::Serialize;
use svm_perception::detector::{masked_fraction, select_target, Detection, Detector};
use svm_sim::TaskFamily;

use crate::approach::Approaches;

/// What to measure.
pub struct DetectorBenchOptions<'a> {
    /// The detector file.
    pub detector: &'a Path,
    /// The task families whose approaches are scripted.
    pub tasks: Vec<TaskFamily>,
    /// Scene seeds, one approach each.
    pub seeds: std::ops::Range<u64>,
    /// Views per approach.
    pub views: usize,
    /// The scene-distribution spec (`None`: the shipped one).
    pub scenes: Option<&'a Path>,
    /// Write `views_<task>.png` (the first scene's views: raw, inpainted, gripper-free, with
    /// the chosen box in yellow and the true target in green) here.
    pub pictures: Option<&'a Path>,
}

/// Hits of one frame kind.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Tally {
    /// Views judged.
    pub views: usize,
    /// A detection of the label anywhere.
    pub detected: usize,
    /// The chosen detection holds the true target pixel.
    pub hits: usize,
    /// Detections (after NMS) with most of their box on the gripper (true mask of the raw
    /// frame): the detector firing on the gripper, or on what the inpainter painted there.
    pub on_gripper: usize,
}

impl Tally {
    fn add(&mut self, detected: bool, hit: bool, on_gripper: usize) {
        self.views += 1;
        self.on_gripper += on_gripper;
        self.detected += usize::from(detected);
        self.hits += usize::from(hit);
    }
    /// Hits per view (0 without views).
    pub fn rate(&self) -> f64 {
        self.hits as f64 / self.views.max(1) as f64
    }
}

/// One task's row.
#[derive(Clone, Debug, Serialize)]
pub struct TaskRow {
    /// The task family.
    pub task: TaskFamily,
    /// The raw wrist frames, gripper in view.
    pub raw: Tally,
    /// The same frames after the `reproject` inpainter.
    pub inpainted: Tally,
    /// The same views rendered without the robot.
    pub gripper_free: Tally,
    /// Views where the gripper hides the true target pixel in the raw frame.
    pub target_behind_gripper: usize,
}

/// The whole result.
#[derive(Clone, Debug, Serialize)]
pub struct DetectorBench {
    /// The detector file's path.
    pub detector: String,
    /// One row per task family.
    pub rows: Vec<TaskRow>,
    /// Median inference time per frame (ms).
    pub inference_ms_p50: f64,
    /// 99th percentile of the inference time (ms).
    pub inference_ms_p99: f64,
    /// Inferences timed.
    pub inferences: usize,
}

/// A half-size tile with the chosen box (yellow) and the true target (green cross).
fn tile(
    rgb: &[u8],
    w: usize,
    h: usize,
    bbox: Option<[f32; 4]>,
    truth: [f64; 2],
) -> image::RgbImage {
    let (tw, th) = (w / 2, h / 2);
    let mut img = image::RgbImage::from_fn(tw as u32, th as u32, |x, y| {
        let i = 3 * ((2 * y as usize) * w + 2 * x as usize);
        image::Rgb([rgb[i], rgb[i + 1], rgb[i + 2]])
    });
    let mut put = |x: i64, y: i64, c: [u8; 3]| {
        if x >= 0 && y >= 0 && (x as usize) < tw && (y as usize) < th {
            img.put_pixel(x as u32, y as u32, image::Rgb(c));
        }
    };
    if let Some(b) = bbox {
        let [x0, y0, x1, y1] = b.map(|v| (v / 2.0) as i64);
        for x in x0..=x1 {
            for d in 0..2 {
                put(x, y0 + d, [255, 220, 0]);
                put(x, y1 - d, [255, 220, 0]);
            }
        }
        for y in y0..=y1 {
            for d in 0..2 {
                put(x0 + d, y, [255, 220, 0]);
                put(x1 - d, y, [255, 220, 0]);
            }
        }
    }
    let (tx, ty) = ((truth[0] / 2.0) as i64, (truth[1] / 2.0) as i64);
    for d in -6..=6 {
        put(tx + d, ty, [0, 255, 0]);
        put(tx, ty + d, [0, 255, 0]);
    }
    img
}

pub(crate) fn sheet(tiles: &[image::RgbImage], columns: usize) -> image::RgbImage {
    let (tw, th) = (tiles[0].width(), tiles[0].height());
    let rows = tiles.len().div_ceil(columns) as u32;
    let mut out = image::RgbImage::new(tw * columns as u32, th * rows);
    for (k, t) in tiles.iter().enumerate() {
        let (cx, cy) = ((k % columns) as u32 * tw, (k / columns) as u32 * th);
        image::imageops::replace(&mut out, t, cx as i64, cy as i64);
    }
    out
}

/// The pipeline's rule on a goal's first frame: boxes mostly on the (hand-drawn) mask dropped,
/// then the one nearest the centre (no prior sighting yet); the mask is what the stage gets
/// with every frame.
pub(crate) fn choose(
    detector: &Detector,
    detections: &[Detection],
    mask: &[u8],
    w: usize,
    h: usize,
) -> Option<Detection> {
    select_target(
        detections,
        Some(mask),
        w,
        h,
        detector.file.max_box_on_mask,
        None,
    )
}

pub(crate) fn contains(bbox: [f32; 4], [u, v]: [f64; 2]) -> bool {
    let b = bbox.map(f64::from);
    u >= b[0] && u <= b[2] && v >= b[1] && v <= b[3]
}

/// Runs the benchmark.
pub fn run(opts: &DetectorBenchOptions<'_>) -> Result<DetectorBench> {
    let mut detector = Detector::load(opts.detector)?;
    let approaches = Approaches::new(opts.scenes)?;
    let (w, h) = approaches.size();
    let mut inference_ms = Vec::new();
    let mut rows = Vec::new();
    for &task in &opts.tasks {
        let wanted = detector.file.wanted(&detector.path, task.label())?;
        let mut row = TaskRow {
            task,
            raw: Tally::default(),
            inpainted: Tally::default(),
            gripper_free: Tally::default(),
            target_behind_gripper: 0,
        };
        for seed in opts.seeds.clone() {
            let mut tiles: Vec<image::RgbImage> = Vec::new();
            approaches.run(task, seed, opts.views, |v| {
                let Some(truth) = v.truth else {
                    return Ok(());
                };
                let ti = truth[1] as usize * w + truth[0] as usize;
                if v.raw.gripper_mask[ti] > 0 {
                    row.target_behind_gripper += 1;
                }
                for (rgb, tally) in [
                    (&v.raw.rgb[..], &mut row.raw),
                    (v.reprojected, &mut row.inpainted),
                    (&v.clean.rgb[..], &mut row.gripper_free),
                ] {
                    let started = Instant::now();
                    let detections = detector.detect_wanted(rgb, w, h, &wanted)?;
                    inference_ms.push(started.elapsed().as_secs_f64() * 1e3);
                    let chosen = choose(&detector, &detections, v.mask, w, h);
                    if opts.pictures.is_some() && seed == opts.seeds.start {
                        tiles.push(tile(rgb, w, h, chosen.map(|d| d.bbox), truth));
                    }
                    let on_gripper = detections
                        .iter()
                        .filter(|d| masked_fraction(d.bbox, &v.raw.gripper_mask, w, h) > 0.5)
                        .count();
                    tally.add(
                        chosen.is_some(),
                        chosen.is_some_and(|d| contains(d.bbox, truth)),
                        on_gripper,
                    );
                }
                Ok(())
            })?;
            if let (Some(dir), false) = (opts.pictures, tiles.is_empty()) {
                std::fs::create_dir_all(dir)?;
                let path = dir.join(format!("views_{task}.png"));
                sheet(&tiles, 3)
                    .save(&path)
                    .with_context(|| format!("write {}", path.display()))?;
            }
        }
        rows.push(row);
    }
    inference_ms.sort_by(f64::total_cmp);
    Ok(DetectorBench {
        detector: opts.detector.display().to_string(),
        inference_ms_p50: svm_eval::stats::percentile(&inference_ms, 0.5),
        inference_ms_p99: svm_eval::stats::percentile(&inference_ms, 0.99),
        inferences: inference_ms.len(),
        rows,
    })
}

/// The Markdown table of a result.
pub fn markdown(b: &DetectorBench) -> String {
    let mut s = String::from(
        "| task | views | target behind gripper | raw (gripper in view) | inpainted | gripper-free render |\n|---|---|---|---|---|---|\n",
    );
    let cell = |t: &Tally| format!("{}/{} ({:.0} %)", t.hits, t.views, 100.0 * t.rate());
    let mut total = [Tally::default(); 3];
    let mut behind = 0;
    for r in &b.rows {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            r.task,
            r.raw.views,
            r.target_behind_gripper,
            cell(&r.raw),
            cell(&r.inpainted),
            cell(&r.gripper_free)
        ));
        for (t, x) in total
            .iter_mut()
            .zip([&r.raw, &r.inpainted, &r.gripper_free])
        {
            t.views += x.views;
            t.detected += x.detected;
            t.hits += x.hits;
            t.on_gripper += x.on_gripper;
        }
        behind += r.target_behind_gripper;
    }
    s.push_str(&format!(
        "| total | {} | {} | {} | {} | {} |\n",
        total[0].views,
        behind,
        cell(&total[0]),
        cell(&total[1]),
        cell(&total[2])
    ));
    s.push_str(&format!(
        "\nDetections on the gripper (box mostly on the true gripper mask), all views: raw {}, inpainted {}, gripper-free {}.\n",
        total[0].on_gripper, total[1].on_gripper, total[2].on_gripper
    ));
    s.push_str(&format!(
        "\nhit = the detection the pipeline chooses (boxes mostly on the hand-drawn gripper mask dropped, then the one nearest the image centre) holds the true target pixel. Inference per frame (`{}`, this machine): p50 {:.1} ms, p99 {:.1} ms over {} runs.\n",
        b.detector, b.inference_ms_p50, b.inference_ms_p99, b.inferences
    ));
    s
}
