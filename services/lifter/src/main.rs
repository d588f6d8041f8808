//! `svm-lifter`: the lifter stage.

use std::collections::VecDeque;

use anyhow::{Context, Result};
use clap::Parser;
use shm_types::{
    monotonic_ns, FrameHeader, InpaintedFrame, PixelTarget, PointTarget, RobotState, TaskGoal,
};
use svm_kinematics::StretchKinematics;
use svm_lifter::{DepthView, Lifter, LifterParams};
use svm_stage::{Stage, StageArgs, Wake};
use svm_state::StateHistory;

#[derive(Parser)]
#[command(name = "svm-lifter", about = "SVM lifter stage")]
struct Args {
    #[arg(long, default_value = "default")]
    backend: String,
    #[command(flatten)]
    stage: StageArgs,
}

/// A frame's depth and mask kept until its 2D target arrives.
struct KeptFrame {
    header: FrameHeader,
    inpainted: bool,
    depth: Vec<u16>,
    mask: Vec<u8>,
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
    if args.backend != "default" {
        anyhow::bail!(
            "unknown lifter backend `{}`; available: default",
            args.backend
        );
    }
    let kinematics = StretchKinematics::load_default()?;
    let config = args.stage.config("lifter", &args.backend);
    let mut stage = Stage::start(config).context("lifter stage")?;
    let names = stage.names().clone();
    let pixels = stage.input::<PixelTarget>(&names.perception_pixel())?;
    let frames = stage.input::<InpaintedFrame>(&names.inpainter_frame())?;
    let states = stage.input::<RobotState>(&names.robot_state())?;
    let goals = stage.input::<TaskGoal>(&names.task_goal())?;
    let mut points = stage.output::<PointTarget>(&names.lifter_point())?;

    let mut lifter = Lifter::new(LifterParams::default());
    let mut history = StateHistory::new(300);
    let mut kept: VecDeque<KeptFrame> = VecDeque::new();
    let mut goal_id = 0;
    let inputs = [
        pixels.listener(),
        frames.listener(),
        states.listener(),
        goals.listener(),
    ];
    stage.run_fallible(&inputs, &[], |wake: Wake, stats| -> Result<()> {
        match wake {
            Wake::Input(1) => {
                if let Some(f) = frames.latest()? {
                    let n = f.header.pixels();
                    if kept.len() == 6 {
                        kept.pop_front();
                    }
                    kept.push_back(KeptFrame {
                        header: f.header,
                        inpainted: f.inpainted != 0,
                        depth: f.depth[..n].to_vec(),
                        mask: f.mask[..n].to_vec(),
                    });
                }
            }
            Wake::Input(2) => {
                states.drain(|s| history.push(s))?;
            }
            Wake::Input(3) => {
                if let Some(g) = goals.latest()? {
                    if g.goal_id != goal_id {
                        goal_id = g.goal_id;
                        lifter.reset();
                    }
                }
            }
            Wake::Input(_) => {
                let mut all = Vec::new();
                pixels.drain(|p| all.push(*p))?;
                for pixel in all {
                    let started = std::time::Instant::now();
                    let Some(frame) = kept
                        .iter()
                        .find(|f| f.header.sequence == pixel.frame_sequence)
                    else {
                        stats.dropped += 1;
                        continue;
                    };
                    let h = frame.header;
                    let view = DepthView {
                        depth: &frame.depth,
                        mask: &frame.mask,
                        width: h.width as usize,
                        height: h.height as usize,
                        depth_scale_m: h.depth_scale_m,
                        intrinsics: h.intrinsics,
                        inpainted: frame.inpainted,
                    };
                    let pose = history
                        .at(h.capture_ns)
                        .ok()
                        .map(|j| kinematics.odom_from_link(&j, kinematics.links.camera));
                    let mut point = lifter.lift(&pixel, &view, pose.as_ref());
                    point.trace.lifted_ns = monotonic_ns();
                    tracing::debug!(
                        seq = pixel.frame_sequence,
                        status = point.status,
                        reason = point.reason,
                        source = point.depth_source,
                        z = point.point_camera[2],
                        "lift"
                    );
                    points.publish(|p| *p = point)?;
                    stats.record(pixel.frame_sequence, started.elapsed());
                }
            }
            Wake::Tick(_) => {}
        }
        Ok(())
    })??;
    Ok(())
}
