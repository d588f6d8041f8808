//! The tracker part of `svm bench models`: KLT and the learned tracker of `--tracker` on the
//! same scripted approaches, started at the true target pixel on the first view and fed the
//! frames the stage would get (painted by `reproject`, with the hand-drawn gripper mask and
//! the reprojected depth).
//!
//! Per backend: the pixel error against the true target pixel (where the true camera sees
//! it), and the loss rate — views where the tracker says it lost the target or its pixel is
//! more than [`OFF_TARGET_PX`] from the truth — over all views and over those in which the
//! gripper mask covers the true pixel (the tool in front of the target); and time per frame.

use std::path::Path;
use std::time::Instant;

use anyhow::Result;
use serde::Serialize;
use svm_perception::klt::Gray;
use svm_perception::onnx_tracker::OnnxPointTracker;
use svm_perception::tracker::{pixel_in_mask, Depth, PointTracker, TrackUpdate, TrackerParams};
use svm_sim::TaskFamily;

use crate::approach::{ApproachView, Approaches};

/// A tracked pixel this far (px) from the truth has left the target.
pub const OFF_TARGET_PX: f64 = 25.0;

#[derive(Clone, Debug, Default)]
struct Accumulator {
    errors: Vec<f64>,
    covered_errors: Vec<f64>,
    lost: usize,
    covered_lost: usize,
    ms: Vec<f64>,
}

/// One tracker's numbers.
#[derive(Clone, Debug, Serialize)]
pub struct TrackerRow {
    /// `klt` or `onnx`.
    pub backend: String,
    /// Views after the first with the true pixel in the image.
    pub views: usize,
    /// Of those, views where the gripper mask covers the true pixel.
    pub covered_views: usize,
    /// Median pixel error (px).
    pub error_p50_px: f64,
    /// 90th percentile (px).
    pub error_p90_px: f64,
    /// Median error while covered (px).
    pub covered_error_p50_px: f64,
    /// Fraction of views lost or off target.
    pub loss_rate: f64,
    /// The same while covered.
    pub covered_loss_rate: f64,
    /// Median time per frame (ms).
    pub ms_p50: f64,
    /// 99th percentile (ms).
    pub ms_p99: f64,
}

fn depth_of<'a>(v: &'a ApproachView<'_>) -> Depth<'a> {
    Depth {
        depth: v.reprojected_depth,
        scale_m: v.raw.depth_scale_m,
        camera: v.camera,
    }
}

/// The trackers over `seeds` approaches of each of `tasks`, `views` views each.
pub(crate) fn run(
    approaches: &Approaches,
    tracker_file: Option<&Path>,
    tasks: &[TaskFamily],
    seeds: std::ops::Range<u64>,
    views: usize,
    keyframe_frames: usize,
) -> Result<Vec<TrackerRow>> {
    let mut params = TrackerParams::default();
    params.keyframe.frames = keyframe_frames;
    let mut learned = tracker_file
        .map(|p| OnnxPointTracker::load(p, params))
        .transpose()?;
    let (w, h) = approaches.size();
    let mut acc = [Accumulator::default(), Accumulator::default()];
    for &task in tasks {
        for seed in seeds.clone() {
            let mut klt: Option<PointTracker> = None;
            let mut started = false;
            approaches.run(task, seed, views, |v| {
                let Some(truth) = v.truth else {
                    return Ok(());
                };
                let gray = || Gray::from_rgb(v.reprojected, w, h);
                if !started {
                    if v.view > 0 {
                        return Ok(());
                    }
                    started = true;
                    let click = [truth[0] as f32, truth[1] as f32];
                    klt = Some(PointTracker::new(
                        gray(),
                        click,
                        params,
                        seed,
                        Some(v.mask),
                        Some(depth_of(v)),
                    ));
                    if let Some(l) = learned.as_mut() {
                        l.start(v.reprojected, w, h, click, Some(v.mask), Some(depth_of(v)))?;
                    }
                    return Ok(());
                }
                let is_covered = pixel_in_mask(v.mask, w, h, [truth[0] as f32, truth[1] as f32]);
                let score = |a: &mut Accumulator, u: TrackUpdate, ms: f64| {
                    let e = ((u.target[0] as f64 - truth[0]).powi(2)
                        + (u.target[1] as f64 - truth[1]).powi(2))
                    .sqrt();
                    let lost = u.lost || e > OFF_TARGET_PX;
                    a.errors.push(e);
                    a.lost += usize::from(lost);
                    if is_covered {
                        a.covered_errors.push(e);
                        a.covered_lost += usize::from(lost);
                    }
                    a.ms.push(ms);
                };
                if let Some(t) = klt.as_mut() {
                    let begun = Instant::now();
                    let u = t.update(gray(), Some(v.mask), Some(depth_of(v)));
                    score(&mut acc[0], u, begun.elapsed().as_secs_f64() * 1e3);
                }
                if let Some(l) = learned.as_mut() {
                    let begun = Instant::now();
                    if let Some(u) = l.update(v.reprojected, w, h, Some(v.mask))? {
                        score(&mut acc[1], u, begun.elapsed().as_secs_f64() * 1e3);
                    }
                }
                Ok(())
            })?;
        }
    }
    let names = ["klt", "onnx"];
    let rows = acc
        .iter_mut()
        .zip(names)
        .take(if learned.is_some() { 2 } else { 1 })
        .map(|(a, name)| {
            for v in [&mut a.errors, &mut a.covered_errors, &mut a.ms] {
                v.sort_by(f64::total_cmp);
            }
            let p = |v: &[f64], q: f64| {
                if v.is_empty() {
                    f64::NAN
                } else {
                    svm_eval::stats::percentile(v, q)
                }
            };
            TrackerRow {
                backend: name.into(),
                views: a.errors.len(),
                covered_views: a.covered_errors.len(),
                error_p50_px: p(&a.errors, 0.5),
                error_p90_px: p(&a.errors, 0.9),
                covered_error_p50_px: p(&a.covered_errors, 0.5),
                loss_rate: a.lost as f64 / a.errors.len().max(1) as f64,
                covered_loss_rate: a.covered_lost as f64 / a.covered_errors.len().max(1) as f64,
                ms_p50: p(&a.ms, 0.5),
                ms_p99: p(&a.ms, 0.99),
            }
        })
        .collect();
    Ok(rows)
}

/// The Markdown table of the trackers.
pub fn markdown(rows: &[TrackerRow], tracker_file: Option<&str>) -> String {
    let mut s = String::from(
        "| tracker | views | error p50 / p90 (px) | loss rate | views with the tool over the target | error there p50 (px) | loss rate there | ms per frame p50 / p99 |\n|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {:.1} / {:.1} | {:.0} % | {} | {:.1} | {:.0} % | {:.1} / {:.1} |\n",
            r.backend,
            r.views,
            r.error_p50_px,
            r.error_p90_px,
            100.0 * r.loss_rate,
            r.covered_views,
            r.covered_error_p50_px,
            100.0 * r.covered_loss_rate,
            r.ms_p50,
            r.ms_p99
        ));
    }
    s.push_str(&format!(
        "\nLost: the tracker says so, or its pixel is over {OFF_TARGET_PX} px from the true one. Learned tracker: {}.\n",
        tracker_file.map_or("none given (--tracker FILE)".to_string(), |f| format!("`{f}`"))
    ));
    s
}
