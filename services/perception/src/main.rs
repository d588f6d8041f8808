//! `svm-perception`: the perception stage. Backend `tracker:klt`: tracks a clicked target.

use anyhow::{bail, Context, Result};
use clap::Parser;
use shm_types::{monotonic_ns, InpaintedFrame, PixelSource, PixelTarget, TargetStatus, TaskGoal};
use svm_perception::ego::Pinhole;
use svm_perception::klt::Gray;
use svm_perception::tracker::{PointTracker, TrackerParams};
use svm_stage::{Flow, Stage, StageArgs, Wake};

#[derive(Parser)]
#[command(name = "svm-perception", about = "SVM perception stage")]
struct Args {
    /// Backend: `tracker:klt`.
    #[arg(long, default_value = "tracker:klt")]
    backend: String,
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

fn main() {
    svm_stage::init_tracing();
    if let Err(e) = run(Args::parse()) {
        tracing::error!("{e:#}");
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn run(args: Args) -> Result<()> {
    if args.backend != "tracker:klt" {
        bail!(
            "unknown perception backend `{}`; available: tracker:klt",
            args.backend
        );
    }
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

    let mut goal: Option<TaskGoal> = None;
    let mut tracker: Option<PointTracker> = None;
    let mut failure = None;
    stage.run(
        &[frames.listener(), goals.listener()],
        &[],
        |wake, stats| {
            let result = (|| -> Result<()> {
                match wake {
                    Wake::Input(1) => {
                        if let Some(g) = goals.latest()? {
                            if goal.is_none_or(|old| old.goal_id != g.goal_id) {
                                tracing::info!(
                                    goal = g.goal_id,
                                    u = g.click_u,
                                    v = g.click_v,
                                    "new goal"
                                );
                                goal =
                                    (g.goal_id != 0 && g.label.as_str().is_empty()).then_some(*g);
                                tracker = None;
                            }
                        }
                    }
                    Wake::Tick(_) => {}
                    Wake::Input(_) => {
                        let Some(frame) = frames.latest()? else {
                            return Ok(());
                        };
                        let Some(g) = goal else { return Ok(()) };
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
                                let click = [g.click_u as f32, g.click_v as f32];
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
            })();
            match result {
                Ok(()) => Flow::Continue,
                Err(e) => {
                    failure = Some(e);
                    Flow::Stop
                }
            }
        },
    )?;
    match failure {
        Some(e) => Err(e),
        None => Ok(()),
    }
}
