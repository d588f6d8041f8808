//! `svm bench models`: the inpainting backends side by side on the same views, then the
//! trackers (KLT and a learned one) on the same approaches (see [`crate::trackers`]).
//!
//! Views follow the detector bench's scripted approach (start pose → 3 cm in front of the
//! target, the gripper covering more of the scene as it closes in). Each view is rendered with
//! the robot (what the camera sees) and without it from the same true camera (what the
//! inpainter should produce). Every backend gets the same raw frames with the reported robot
//! state and the hand-drawn gripper mask, as the stage does:
//! - `none`: the raw frame (the gripper left in);
//! - `reproject`: earlier frames warped in, then the push-pull fill;
//! - `onnx`: the inpainting model over the whole mask;
//! - `reproject+onnx`: earlier frames, then the model over what none saw.
//!
//! Per backend: PSNR against the gripper-free render over the mask's pixels, and over the
//! mask's pixels that no earlier frame saw (where `reproject` and `reproject+onnx` differ);
//! the detector's hit rate on its output (the families with a detector label; the chosen box
//! must hold the true target pixel, as in `svm bench detector`); and its time per frame.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use serde::Serialize;
use svm_inpainter::learned::OnnxInpainter;
use svm_perception::detector::Detector;
use svm_sim::TaskFamily;

use crate::approach::Approaches;
use crate::detector::{choose, contains, sheet};

/// What to measure.
pub struct ModelsBenchOptions<'a> {
    /// The inpainter file of the `onnx` backends.
    pub inpainter: &'a Path,
    /// The detector file whose hit rate is measured on each backend's output.
    pub detector: &'a Path,
    /// The task families whose approaches are scripted.
    pub tasks: Vec<TaskFamily>,
    /// Scene seeds, one approach each.
    pub seeds: std::ops::Range<u64>,
    /// Views per approach.
    pub views: usize,
    /// The scene-distribution spec (`None`: the shipped one).
    pub scenes: Option<&'a Path>,
    /// Write `inpaint_<task>.png` (the first scene: per view raw, each backend, the
    /// gripper-free render) here.
    pub pictures: Option<&'a Path>,
    /// The tracker file of `tracker:onnx` measured beside KLT (`None`: KLT only).
    pub tracker: Option<&'a Path>,
    /// Views per approach for the trackers (0: no tracker table). Trackers need the small
    /// frame-to-frame motion of a servo's frames, so more views than the inpainters.
    pub track_views: usize,
    /// KLT's most frames from one keyframe (1: frame to frame).
    pub keyframe_frames: usize,
}

/// The backends, in table order.
pub const BACKENDS: [&str; 4] = ["none", "reproject", "onnx", "reproject+onnx"];

#[derive(Clone, Debug, Default)]
struct Accumulator {
    views: usize,
    mask_sq_err: f64,
    mask_values: u64,
    unseen_sq_err: f64,
    unseen_values: u64,
    detector_views: usize,
    detector_hits: usize,
    ms: Vec<f64>,
}

impl Accumulator {
    fn add_error(&mut self, out: &[u8], clean: &[u8], mask: &[u8], unseen: &[u8]) {
        for (i, (&m, &u)) in mask.iter().zip(unseen).enumerate() {
            if m == 0 {
                continue;
            }
            let e: f64 = (0..3)
                .map(|c| {
                    let d = out[3 * i + c] as f64 - clean[3 * i + c] as f64;
                    d * d
                })
                .sum();
            self.mask_sq_err += e;
            self.mask_values += 3;
            if u != 0 {
                self.unseen_sq_err += e;
                self.unseen_values += 3;
            }
        }
    }
}

fn psnr(sq_err: f64, values: u64) -> Option<f64> {
    (values > 0).then(|| 10.0 * (255.0f64.powi(2) / (sq_err / values as f64).max(1e-9)).log10())
}

/// One backend's numbers.
#[derive(Clone, Debug, Serialize)]
pub struct BackendRow {
    /// The backend.
    pub backend: String,
    /// Views.
    pub views: usize,
    /// PSNR over the mask's pixels against the gripper-free render (dB).
    pub psnr_mask_db: Option<f64>,
    /// PSNR over the mask's pixels no earlier frame saw (dB).
    pub psnr_unseen_db: Option<f64>,
    /// Views of families the detector has a label for.
    pub detector_views: usize,
    /// Of those, views whose chosen box holds the true target pixel.
    pub detector_hits: usize,
    /// Median time per frame (ms), this machine, one thread.
    pub ms_p50: f64,
    /// 99th percentile (ms).
    pub ms_p99: f64,
}

/// One task's PSNRs per backend.
#[derive(Clone, Debug, Serialize)]
pub struct TaskPsnr {
    /// The family.
    pub task: TaskFamily,
    /// PSNR over the mask per backend (dB), in [`BACKENDS`] order.
    pub psnr_mask_db: Vec<Option<f64>>,
    /// PSNR over the unseen pixels per backend (dB).
    pub psnr_unseen_db: Vec<Option<f64>>,
}

/// The whole result.
#[derive(Clone, Debug, Serialize)]
pub struct ModelsBench {
    /// The inpainter file.
    pub inpainter: String,
    /// The detector file.
    pub detector: String,
    /// One row per backend, over all tasks.
    pub backends: Vec<BackendRow>,
    /// The detector on the gripper-free renders: hits and views (the ceiling).
    pub detector_gripper_free: (usize, usize),
    /// Per task.
    pub tasks: Vec<TaskPsnr>,
    /// Fraction of masked pixels no earlier frame saw, over all views.
    pub unseen_fraction: f64,
    /// The learned tracker's file, if one was measured.
    pub tracker: Option<String>,
    /// The trackers, KLT first.
    pub trackers: Vec<crate::trackers::TrackerRow>,
}

/// Runs the benchmark.
pub fn run(opts: &ModelsBenchOptions<'_>) -> Result<ModelsBench> {
    let mut model = OnnxInpainter::load(opts.inpainter)?;
    let mut detector = Detector::load(opts.detector)?;
    let approaches = Approaches::new(opts.scenes)?;
    let (w, h) = approaches.size();
    let mut total: Vec<Accumulator> = vec![Accumulator::default(); BACKENDS.len()];
    let mut gripper_free = (0, 0);
    let mut tasks = Vec::new();
    let (mut unseen_px, mut masked_px) = (0u64, 0u64);
    for &task in &opts.tasks {
        let wanted = detector
            .file
            .labels
            .contains_key(task.label())
            .then(|| detector.file.wanted(&detector.path, task.label()))
            .transpose()?;
        let mut per_task: Vec<Accumulator> = vec![Accumulator::default(); BACKENDS.len()];
        for seed in opts.seeds.clone() {
            let mut tiles: Vec<image::RgbImage> = Vec::new();
            approaches.run(task, seed, opts.views, |v| {
                let mut times = [0.0; BACKENDS.len()];
                times[1] = v.reproject_ms;
                // onnx: the model over the whole mask.
                let mut alone = v.raw.rgb.clone();
                let started = Instant::now();
                model.inpaint(&mut alone, v.mask, w, h)?;
                times[2] = started.elapsed().as_secs_f64() * 1e3;
                // reproject+onnx: `reproject`'s frame, the model over what no earlier view saw
                // (the stage's hybrid keeps the same raw frames, so its reprojection is this).
                let mut hybrid = v.reprojected.to_vec();
                let started = Instant::now();
                if v.unseen.iter().any(|&u| u != 0) {
                    model.inpaint(&mut hybrid, v.unseen, w, h)?;
                }
                times[3] = v.reproject_ms + started.elapsed().as_secs_f64() * 1e3;
                let outputs: [&[u8]; BACKENDS.len()] = [&v.raw.rgb, v.reprojected, &alone, &hybrid];

                masked_px += v.mask.iter().filter(|&&m| m != 0).count() as u64;
                unseen_px += v.unseen.iter().filter(|&&u| u != 0).count() as u64;
                for (k, out) in outputs.iter().enumerate() {
                    for acc in [&mut per_task[k], &mut total[k]] {
                        acc.views += 1;
                        acc.add_error(out, &v.clean.rgb, v.mask, v.unseen);
                        if k > 0 {
                            acc.ms.push(times[k]);
                        }
                    }
                }
                if let (Some(wanted), Some(truth)) = (&wanted, v.truth) {
                    let mut judge = |rgb: &[u8]| -> Result<bool> {
                        let detections = detector.detect_wanted(rgb, w, h, wanted)?;
                        let chosen = choose(&detector, &detections, v.mask, w, h);
                        Ok(chosen.is_some_and(|d| contains(d.bbox, truth)))
                    };
                    for (k, out) in outputs.iter().enumerate() {
                        let hit = judge(out)?;
                        total[k].detector_views += 1;
                        total[k].detector_hits += usize::from(hit);
                    }
                    let hit = judge(&v.clean.rgb)?;
                    gripper_free.1 += 1;
                    gripper_free.0 += usize::from(hit);
                }
                let picture_view =
                    v.view == 0 || v.view == opts.views / 2 || v.view + 1 == opts.views;
                if opts.pictures.is_some() && seed == opts.seeds.start && picture_view {
                    for out in outputs.iter().copied().chain([&v.clean.rgb[..]]) {
                        tiles.push(half_tile(out, w, h));
                    }
                }
                Ok(())
            })?;
            if let (Some(dir), false) = (opts.pictures, tiles.is_empty()) {
                std::fs::create_dir_all(dir)?;
                let path = dir.join(format!("inpaint_{task}.png"));
                sheet(&tiles, BACKENDS.len() + 1)
                    .save(&path)
                    .with_context(|| format!("write {}", path.display()))?;
            }
        }
        tasks.push(TaskPsnr {
            task,
            psnr_mask_db: per_task
                .iter()
                .map(|a| psnr(a.mask_sq_err, a.mask_values))
                .collect(),
            psnr_unseen_db: per_task
                .iter()
                .map(|a| psnr(a.unseen_sq_err, a.unseen_values))
                .collect(),
        });
    }
    let backends = BACKENDS
        .iter()
        .zip(&mut total)
        .map(|(name, a)| {
            a.ms.sort_by(f64::total_cmp);
            BackendRow {
                backend: name.to_string(),
                views: a.views,
                psnr_mask_db: psnr(a.mask_sq_err, a.mask_values),
                psnr_unseen_db: psnr(a.unseen_sq_err, a.unseen_values),
                detector_views: a.detector_views,
                detector_hits: a.detector_hits,
                ms_p50: svm_eval::stats::percentile(&a.ms, 0.5),
                ms_p99: svm_eval::stats::percentile(&a.ms, 0.99),
            }
        })
        .collect();
    let trackers = if opts.track_views > 1 {
        crate::trackers::run(
            &approaches,
            opts.tracker,
            &opts.tasks,
            opts.seeds.clone(),
            opts.track_views,
            opts.keyframe_frames,
        )?
    } else {
        Vec::new()
    };
    Ok(ModelsBench {
        tracker: opts.tracker.map(|p| p.display().to_string()),
        trackers,
        inpainter: opts.inpainter.display().to_string(),
        detector: opts.detector.display().to_string(),
        backends,
        detector_gripper_free: gripper_free,
        tasks,
        unseen_fraction: unseen_px as f64 / masked_px.max(1) as f64,
    })
}

fn half_tile(rgb: &[u8], w: usize, h: usize) -> image::RgbImage {
    image::RgbImage::from_fn((w / 2) as u32, (h / 2) as u32, |x, y| {
        let i = 3 * ((2 * y as usize) * w + 2 * x as usize);
        image::Rgb([rgb[i], rgb[i + 1], rgb[i + 2]])
    })
}

/// The Markdown tables of a result.
pub fn markdown(b: &ModelsBench) -> String {
    let db = |v: Option<f64>| v.map_or("–".into(), |v| format!("{v:.1}"));
    let mut s = String::from(
        "| inpainter | views | PSNR over the mask (dB) | PSNR where no earlier frame saw (dB) | detector hits | ms per frame p50 / p99 |\n|---|---|---|---|---|---|\n",
    );
    for r in &b.backends {
        let hits = if r.detector_views > 0 {
            format!(
                "{}/{} ({:.0} %)",
                r.detector_hits,
                r.detector_views,
                100.0 * r.detector_hits as f64 / r.detector_views as f64
            )
        } else {
            "–".into()
        };
        let ms = if r.backend == "none" {
            "–".into()
        } else {
            format!("{:.1} / {:.1}", r.ms_p50, r.ms_p99)
        };
        s.push_str(&format!(
            "| {} | {} | {} | {} | {hits} | {ms} |\n",
            r.backend,
            r.views,
            db(r.psnr_mask_db),
            db(r.psnr_unseen_db),
        ));
    }
    let (hits, views) = b.detector_gripper_free;
    s.push_str(&format!(
        "| gripper-free render | | | | {hits}/{views} ({:.0} %) | |\n",
        100.0 * hits as f64 / views.max(1) as f64
    ));
    s.push_str(
        "\nPSNR over the mask per task (dB; where no earlier frame saw in brackets):\n\n| task |",
    );
    for name in BACKENDS {
        s.push_str(&format!(" {name} |"));
    }
    s.push_str("\n|---|");
    s.push_str(&"---|".repeat(BACKENDS.len()));
    s.push('\n');
    for t in &b.tasks {
        s.push_str(&format!("| {} |", t.task));
        for (m, u) in t.psnr_mask_db.iter().zip(&t.psnr_unseen_db) {
            s.push_str(&format!(" {} ({}) |", db(*m), db(*u)));
        }
        s.push('\n');
    }
    s.push_str(&format!(
        "\n{:.0} % of the masked pixels were seen by no earlier frame. Inpainter `{}`, detector `{}`; times on this machine, one ONNX Runtime thread.\n",
        100.0 * b.unseen_fraction,
        b.inpainter,
        b.detector
    ));
    if !b.trackers.is_empty() {
        s.push_str("\nTrackers on the same approaches, started at the true target pixel:\n\n");
        s.push_str(&crate::trackers::markdown(
            &b.trackers,
            b.tracker.as_deref(),
        ));
    }
    s
}
