//! `svm-perception`: the perception stage. Clicked targets are tracked (`tracker:klt`); with
//! backend `detector:onnx` semantic targets (a goal with a label) are detected on every frame
//! by the ONNX detector of `--detector FILE`, and clicks are still tracked.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Parser;
use shm_types::{
    monotonic_ns, FrameHeader, InpaintedFrame, PixelSource, PixelTarget, PointTarget, RgbdFrame,
    RobotState, TargetStatus, TaskGoal,
};
use svm_kinematics::StretchKinematics;
use svm_perception::detector::{select_target, Detector, FrameSource, Wanted};
use svm_perception::ego::Pinhole;
use svm_perception::klt::Gray;
use svm_perception::reacquire;
use svm_perception::tracker::{PointTracker, TrackerParams};
use svm_stage::{Stage, StageArgs, Wake};

#[derive(Parser)]
#[command(name = "svm-perception", about = "SVM perception stage")]
struct Args {
    /// Backend: `tracker:klt` (clicked targets) or `detector:onnx` (semantic targets by
    /// `--detector`, clicked ones tracked).
    #[arg(long, default_value = "tracker:klt")]
    backend: String,
    /// Detector file (TOML: model, layout, labels → classes, threshold, input frame); needed by
    /// `detector:onnx`.
    #[arg(long)]
    detector: Option<PathBuf>,
    #[command(flatten)]
    stage: StageArgs,
    /// Points sampled around the click.
    #[arg(long, default_value_t = 40)]
    points: usize,
    /// Radius of the sampling disc (pixels).
    #[arg(long, default_value_t = 20.0)]
    radius_px: f32,
    /// Scene points over the whole image whose motion carries the target where the points
    /// around it fail (0: the points around the click only, as in the paper).
    #[arg(long, default_value_t = 60)]
    scene_points: usize,
}

/// The target among the detections of the wanted classes: boxes mostly on the gripper mask dropped, then
/// the one nearest the image centre (the paper's rule); with the number of detections.
fn detect(
    detector: &mut Detector,
    header: &FrameHeader,
    rgb: &[u8],
    mask: Option<&[u8]>,
    wanted: &Wanted,
) -> Result<(Option<svm_perception::detector::Detection>, usize)> {
    let (w, h) = (header.width as usize, header.height as usize);
    let detections = detector.detect_wanted(&rgb[..3 * w * h], w, h, wanted)?;
    let target = select_target(&detections, mask, w, h, detector.file.max_box_on_mask);
    tracing::debug!(
        seq = header.sequence,
        detections = detections.len(),
        chosen = target.is_some(),
        "detect"
    );
    Ok((target, detections.len()))
}

fn publish_detection(
    pixels: &mut svm_stage::Output<PixelTarget>,
    header: &FrameHeader,
    goal: &TaskGoal,
    (target, count): (Option<svm_perception::detector::Detection>, usize),
) -> Result<()> {
    let now = monotonic_ns();
    pixels.publish(|p| {
        p.frame_sequence = header.sequence;
        p.capture_ns = header.capture_ns;
        p.goal_id = goal.goal_id;
        p.source = PixelSource::Detector as u32;
        p.inliers = count as u32;
        match target {
            Some(d) => {
                p.u = d.point[0] as f64;
                p.v = d.point[1] as f64;
                p.score = d.score;
                p.bbox = d.bbox;
                p.status = TargetStatus::Valid as u32;
            }
            None => {
                p.u = f64::NAN;
                p.v = f64::NAN;
                p.score = 0.0;
                p.bbox = [0.0; 4];
                p.status = TargetStatus::Lost as u32;
            }
        }
        p.trace = header.trace;
        p.trace.localized_ns = now;
    })?;
    Ok(())
}

fn main() {
    svm_stage::init_tracing();
    if let Err(e) = run(Args::parse()) {
        tracing::error!("{e:#}");
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn run(args: Args) -> Result<()> {
    let mut detector = match (args.backend.as_str(), &args.detector) {
        ("tracker:klt", _) => None,
        ("detector:onnx", Some(path)) => Some(Detector::load(path)?),
        ("detector:onnx", None) => bail!("backend detector:onnx needs --detector FILE"),
        (other, _) => {
            bail!("unknown perception backend `{other}`; available: tracker:klt, detector:onnx")
        }
    };
    if args.points == 0 || args.radius_px <= 0.0 {
        bail!("--points and --radius-px must be positive");
    }
    let params = TrackerParams {
        points: args.points,
        radius_px: args.radius_px,
        scene_points: args.scene_points,
        ..TrackerParams::default()
    };
    let config = args.stage.config("perception", &args.backend);
    let mut stage = Stage::start(config).context("perception stage")?;
    let names = stage.names().clone();
    // The inpainter's frame: the gripper painted out (reproject) or not (passthrough), with
    // the gripper mask that keeps tracked points off the fingers.
    let frames = stage.input::<InpaintedFrame>(&names.inpainter_frame())?;
    let goals = stage.input::<TaskGoal>(&names.task_goal())?;
    let mut pixels = stage.output::<PixelTarget>(&names.perception_pixel())?;
    // A restarted or swapped-in tracker picks its target up from the lifter's last 3D point,
    // through the camera pose at the frame's capture time.
    let lifted = stage.input::<PointTarget>(&names.lifter_point())?;
    let states = stage.input::<RobotState>(&names.robot_state())?;
    let kinematics = StretchKinematics::load_default()?;
    let mut state_history = svm_state::StateHistory::new(100);
    let mut last_estimate: Option<PointTarget> = None;
    let mut waiting_logged = false;
    // The detector's input is the camera's frame where its file says `source = "raw"`.
    let raw_frames = match &detector {
        Some(d) if d.file.source == FrameSource::Raw => {
            Some(stage.input::<RgbdFrame>(&names.camera_rgbd())?)
        }
        _ => None,
    };
    let mut listeners = vec![frames.listener(), goals.listener()];
    if let Some(raw) = &raw_frames {
        listeners.push(raw.listener());
    }

    let mut goal: Option<TaskGoal> = None;
    let mut tracker: Option<PointTracker> = None;
    let mut wanted: Option<Wanted> = None;
    stage.run_fallible(&listeners, &[], |wake: Wake, stats| -> Result<()> {
        // Goals are read on every wake, not only on their own notification: a restarted or
        // swapped-in instance gets the current goal from the topic's history, which iceoryx2
        // delivers without a notification.
        if let Some(g) = goals.latest()? {
            if goal.is_none_or(|old| old.goal_id != g.goal_id) {
                tracing::info!(goal = g.goal_id, u = g.click_u, v = g.click_v, "new goal");
                goal = (g.goal_id != 0).then_some(*g);
                tracker = None;
                // A label goal: its classes once, here, not on every frame. A goal the
                // detector cannot serve is refused; the stage keeps running.
                wanted = None;
                let label = g.label.as_str();
                if goal.is_some() && !label.is_empty() {
                    match detector.as_ref().map(|d| d.file.wanted(&d.path, label)) {
                        Some(Ok(w)) => wanted = Some(w),
                        Some(Err(e)) => {
                            tracing::error!("{e}; goal {} ignored", g.goal_id);
                            goal = None;
                        }
                        None => {
                            tracing::error!(
                                label,
                                "a semantic goal needs backend detector:onnx; ignored"
                            );
                            goal = None;
                        }
                    }
                }
            }
        }
        match wake {
            Wake::Input(1) => {}
            Wake::Tick(_) => {}
            Wake::Input(source) => {
                let Some(g) = goal else { return Ok(()) };
                if let (Some(d), Some(wanted)) = (detector.as_mut(), wanted.as_ref()) {
                    // Semantic target: detect on the configured frame only.
                    let started = std::time::Instant::now();
                    let (header, target, skipped) = match (&raw_frames, source) {
                        (Some(raw), 2) => {
                            let Some(f) = raw.latest()? else {
                                return Ok(());
                            };
                            if !reacquire::frame_serves_goal(&g, &f.header) {
                                return Ok(());
                            }
                            let target = detect(d, &f.header, &f.rgb, None, wanted)?;
                            (f.header, target, raw.skipped())
                        }
                        (None, 0) => {
                            let Some(f) = frames.latest()? else {
                                return Ok(());
                            };
                            if !reacquire::frame_serves_goal(&g, &f.header) {
                                return Ok(());
                            }
                            let target = detect(
                                d,
                                &f.header,
                                &f.rgb,
                                Some(&f.mask[..f.header.pixels()]),
                                wanted,
                            )?;
                            (f.header, target, frames.skipped())
                        }
                        _ => return Ok(()),
                    };
                    publish_detection(&mut pixels, &header, &g, target)?;
                    stats.dropped = skipped;
                    stats.record(header.sequence, started.elapsed());
                    return Ok(());
                }
                if source != 0 {
                    return Ok(());
                }
                let Some(frame) = frames.latest()? else {
                    return Ok(());
                };
                states.drain(|s| state_history.push(s))?;
                if !reacquire::frame_serves_goal(&g, &frame.header) {
                    return Ok(());
                }
                lifted.drain(|p| {
                    if reacquire::odom_estimate(p, &g).is_some() {
                        last_estimate = Some(*p);
                    }
                })?;
                let started = std::time::Instant::now();
                let h = frame.header;
                let gray = Gray::from_rgb(&frame.rgb, h.width as usize, h.height as usize);
                let mask = &frame.mask[..h.pixels()];
                let depth = Some(svm_perception::tracker::Depth {
                    depth: &frame.depth[..h.pixels()],
                    scale_m: h.depth_scale_m,
                    camera: Pinhole {
                        fx: h.intrinsics.fx,
                        fy: h.intrinsics.fy,
                        cx: h.intrinsics.cx,
                        cy: h.intrinsics.cy,
                    },
                });
                let mut scene = (0, false);
                let (target, inliers, lost, occluded) = match tracker.as_mut() {
                    None => {
                        let start = if reacquire::click_is_fresh(&g, h.capture_ns) {
                            Some([g.click_u as f32, g.click_v as f32])
                        } else {
                            // This instance joined after the goal: the click is stale.
                            let estimate = last_estimate.and_then(|p| reacquire::odom_estimate(&p, &g));
                            let pose = state_history
                                .at(h.capture_ns)
                                .ok()
                                .map(|j| kinematics.odom_from_link(&j, kinematics.links.camera));
                            let camera = Pinhole {
                                fx: h.intrinsics.fx,
                                fy: h.intrinsics.fy,
                                cx: h.intrinsics.cx,
                                cy: h.intrinsics.cy,
                            };
                            let pixel = estimate.zip(pose).and_then(|(p, pose)| {
                                reacquire::project_into_frame(&p, &pose, &camera, h.width as usize, h.height as usize)
                            });
                            match pixel {
                                Some(px) => tracing::info!(
                                    goal = g.goal_id,
                                    u = px[0],
                                    v = px[1],
                                    "re-acquired the target from the lifter's last 3D point"
                                ),
                                None if !waiting_logged => {
                                    waiting_logged = true;
                                    tracing::warn!(
                                        goal = g.goal_id,
                                        "the goal is older than this instance: waiting for the lifter's last 3D point to re-acquire the target"
                                    );
                                }
                                None => {}
                            }
                            pixel
                        };
                        // Nothing to track from yet: publish nothing, the servo holds.
                        let Some(click) = start else {
                            return Ok(());
                        };
                        tracker = Some(PointTracker::new(
                            gray,
                            click,
                            params,
                            g.goal_id,
                            Some(mask),
                            depth,
                        ));
                        (click, params.points as u32 + 1, false, false)
                    }
                    Some(t) => {
                        let u = t.update(gray, Some(mask), depth);
                        scene = (u.scene_inliers, u.from_scene_motion);
                        (u.target, u.inliers as u32, u.lost, u.occluded)
                    }
                };
                tracing::debug!(
                    seq = h.sequence,
                    u = target[0],
                    v = target[1],
                    inliers,
                    lost,
                    occluded,
                    scene_inliers = scene.0,
                    from_scene_motion = scene.1,
                    "track"
                );
                let now = monotonic_ns();
                pixels.publish(|p| {
                    p.frame_sequence = h.sequence;
                    p.capture_ns = h.capture_ns;
                    p.goal_id = g.goal_id;
                    p.u = target[0] as f64;
                    p.v = target[1] as f64;
                    p.score = 1.0;
                    p.source = PixelSource::Tracker as u32;
                    p.status = if lost {
                        TargetStatus::Lost as u32
                    } else if occluded {
                        TargetStatus::Occluded as u32
                    } else {
                        TargetStatus::Valid as u32
                    };
                    p.inliers = inliers;
                    p.trace = h.trace;
                    p.trace.localized_ns = now;
                })?;
                stats.dropped = frames.skipped();
                stats.record(h.sequence, started.elapsed());
            }
        }
        Ok(())
    })??;
    Ok(())
}
