//! `svm-inpainter`: the inpainter stage. Backends: `passthrough` (the frame unchanged, with
//! the coarse gripper mask attached) and `reproject` (the mask painted from earlier frames).

use anyhow::{bail, Context, Result};
use clap::Parser;
use shm_types::{
    monotonic_ns, InpaintedFrame, RgbdFrame, RobotState, TaskGoal, MAX_INPAINT_SOURCES,
};
use svm_inpainter::mask::{GripperMask, MaskConfig};
use svm_inpainter::reproject::{KeptFrame, Reprojector};
use svm_inpainter::GoalWatch;
use svm_kinematics::StretchKinematics;
use svm_stage::{Stage, StageArgs, Wake};
use svm_state::StateHistory;

#[derive(Parser)]
#[command(name = "svm-inpainter", about = "SVM inpainter stage")]
struct Args {
    /// Backend: `passthrough` or `reproject`.
    #[arg(long, default_value = "reproject")]
    backend: String,
    /// Frames kept for `reproject` (the paper: 10).
    #[arg(long, default_value_t = 10)]
    history: usize,
    #[command(flatten)]
    stage: StageArgs,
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
    let reproject = match args.backend.as_str() {
        "passthrough" => false,
        "reproject" => true,
        other => bail!("unknown inpainter backend `{other}`; available: passthrough, reproject"),
    };
    if args.history == 0 || args.history > MAX_INPAINT_SOURCES {
        bail!(
            "--history {} must lie in [1, {MAX_INPAINT_SOURCES}]",
            args.history
        );
    }
    let kinematics = StretchKinematics::load_default()?;
    let mut reprojector = Reprojector::new(args.history);
    let mut history = StateHistory::new(300);

    let config = args.stage.config("inpainter", &args.backend);
    let mut stage = Stage::start(config).context("inpainter stage")?;
    let names = stage.names().clone();
    let frames = stage.input::<RgbdFrame>(&names.camera_rgbd())?;
    let states = stage.input::<RobotState>(&names.robot_state())?;
    let goals = stage.input::<TaskGoal>(&names.task_goal())?;
    let mut goal_watch = GoalWatch::default();
    let mut out = stage.output::<InpaintedFrame>(&names.inpainter_frame())?;
    let mut masks: Option<(u32, u32, GripperMask)> = None;
    let mask_config = MaskConfig::default();
    let mut gripper = 0.0;
    // Woken by frames only: the robot states (100 Hz, buffered 16 deep, more than arrive
    // between two frames) are taken when a frame needs its capture pose, the goal (which
    // resets the history and may ask for no inpainting) before each frame.
    stage.run_fallible(
        &[frames.listener()],
        &[],
        |wake: Wake, stats| -> Result<()> {
            match wake {
                Wake::Input(_) => {
                    states.drain(|s| {
                        gripper = s.position[8];
                        history.push(s);
                    })?;
                    if let Some(g) = goals.latest()? {
                        if goal_watch.on_goal(&g) {
                            reprojector.clear();
                            tracing::info!(
                                goal = g.goal_id,
                                inpaint = reproject && goal_watch.inpaint(),
                                "new goal: frame history dropped"
                            );
                        }
                    }
                    let Some(frame) = frames.latest()? else {
                        return Ok(());
                    };
                    let started = std::time::Instant::now();
                    let h = frame.header;
                    let (w, hh) = (h.width, h.height);
                    if masks
                        .as_ref()
                        .is_none_or(|(mw, mh, _)| (*mw, *mh) != (w, hh))
                    {
                        masks = Some((
                            w,
                            hh,
                            GripperMask::new(&mask_config, w as usize, hh as usize),
                        ));
                    }
                    let Some((_, _, m)) = masks.as_ref() else {
                        return Ok(());
                    };
                    let mask = m.for_gripper(gripper);
                    let n = h.pixels();
                    // The camera pose at capture time, from the robot-state history.
                    let pose = history
                        .at(h.capture_ns)
                        .ok()
                        .map(|j| kinematics.odom_from_link(&j, kinematics.links.camera));
                    let kept = match (reproject && goal_watch.inpaint(), pose) {
                        (true, Some(odom_from_camera)) => Some(KeptFrame {
                            sequence: h.sequence,
                            width: w as usize,
                            height: hh as usize,
                            rgb: frame.rgb[..3 * n].to_vec(),
                            depth: frame.depth[..n].to_vec(),
                            mask: mask[..n].to_vec(),
                            depth_scale_m: h.depth_scale_m,
                            intrinsics: h.intrinsics,
                            odom_from_camera,
                        }),
                        (true, None) => {
                            tracing::debug!(
                                seq = h.sequence,
                                "no robot state at the capture stamp: frame not inpainted"
                            );
                            None
                        }
                        (false, _) => None,
                    };
                    let sources = reprojector.sources();
                    out.publish(|o| {
                        o.header = h;
                        o.rgb[..3 * n].copy_from_slice(&frame.rgb[..3 * n]);
                        o.depth[..n].copy_from_slice(&frame.depth[..n]);
                        o.mask[..n].copy_from_slice(&mask[..n]);
                        if let Some(kept) = &kept {
                            let report =
                                reprojector.inpaint(kept, &mut o.rgb[..3 * n], &mut o.depth[..n]);
                            o.inpainted = 1;
                            o.filled_from_sources = report.from_sources;
                            o.filled_by_fallback = report.by_fallback;
                            o.source_count = sources.len().min(MAX_INPAINT_SOURCES) as u32;
                            for (slot, seq) in o.source_sequences.iter_mut().zip(&sources) {
                                *slot = *seq;
                            }
                        }
                        o.header.trace.inpainted_ns = monotonic_ns();
                    })?;
                    stats.dropped = frames.skipped();
                    stats.record(h.sequence, started.elapsed());
                }
                Wake::Tick(_) => {}
            }
            Ok(())
        },
    )??;
    Ok(())
}
