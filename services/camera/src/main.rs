//! `svm-camera`: the camera stage. Backends: `sim` (the simulated D405 wrist camera) and
//! `replay` (a recorded episode, see `svm record`).

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::Parser;
use shm_types::{RgbdFrame, SimWorld};
use svm_camera::SimCamera;
use svm_kinematics::StretchKinematics;
use svm_sim::{GripperModel, SceneSpec};
use svm_stage::{Stage, StageArgs, Wake};

#[derive(Parser)]
#[command(name = "svm-camera", about = "SVM camera stage")]
struct Args {
    /// Backend: `sim` or `replay`.
    #[arg(long, default_value = "sim")]
    backend: String,
    /// `replay`: the recording folder (with episode.json).
    #[arg(long)]
    recording: Option<PathBuf>,
    /// `replay`: start again after the last frame.
    #[arg(long = "loop")]
    repeat: bool,
    #[command(flatten)]
    stage: StageArgs,
    /// Frame rate; default: the scene spec's `camera.fps`.
    #[arg(long)]
    fps: Option<f64>,
    #[arg(long)]
    scenes: Option<PathBuf>,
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
    match args.backend.as_str() {
        "sim" => {}
        "replay" => return replay(args),
        other => bail!("unknown camera backend `{other}`; available: sim, replay"),
    }
    let spec = match &args.scenes {
        Some(p) => SceneSpec::load(p)?,
        None => SceneSpec::default_spec()?,
    };
    let fps = args.fps.unwrap_or(spec.camera.fps);
    if !(fps > 0.0 && fps <= 60.0) {
        bail!("--fps {fps} must lie in (0, 60]");
    }
    let kinematics = Arc::new(StretchKinematics::load_default()?);
    let gripper = Arc::new(GripperModel::load(&kinematics)?);
    let mut camera = SimCamera::new(spec, kinematics, gripper);

    let config = args.stage.config("camera", &args.backend);
    let mut stage = Stage::start(config).context("camera stage")?;
    let names = stage.names().clone();
    let truth = stage.input::<SimWorld>(&names.sim_world())?;
    let mut frames = stage.output::<RgbdFrame>(&names.camera_rgbd())?;
    // Frame sequence numbers identify frames downstream (the lifter pairs a target with its
    // frame by number), so a restarted or swapped-in camera must never reuse one: numbering
    // starts at the monotonic clock in milliseconds, which runs ahead of any camera's count.
    camera.continue_after(shm_types::monotonic_ns() / 1_000_000);
    tracing::info!(
        fps,
        pid = std::process::id(),
        first = camera.sequence() + 1,
        "camera sim running"
    );

    let mut latest: Option<SimWorld> = None;
    let period = Duration::from_secs_f64(1.0 / fps);
    stage.run_fallible(
        &[truth.listener()],
        &[period],
        |wake: Wake, stats| -> Result<()> {
            match wake {
                Wake::Input(_) => {
                    if let Some(w) = truth.latest()? {
                        latest = Some(*w);
                    }
                }
                Wake::Tick(_) => {
                    // Render from the freshest truth (the robot publishes it at 100 Hz).
                    if let Some(w) = truth.latest()? {
                        latest = Some(*w);
                    }
                    let Some(world) = latest else {
                        return Ok(());
                    };
                    let started = std::time::Instant::now();
                    let mut render = Ok(());
                    frames.publish(|f| render = camera.capture(&world, f))?;
                    render?;
                    stats.record(camera.sequence(), started.elapsed());
                }
            }
            Ok(())
        },
    )??;
    Ok(())
}

/// Plays a recorded episode at its mean recorded frame rate, with fresh capture stamps.
fn replay(args: Args) -> Result<()> {
    let Some(dir) = args.recording.as_deref() else {
        bail!("the replay backend needs --recording DIR");
    };
    let replay = svm_camera::recording::Replay::load(dir)?;
    let frames = replay.recording.frames.len();
    let total: u64 = (1..frames).map(|i| replay.interval_ns(i)).sum();
    let mean_ns = if frames > 1 {
        total / (frames as u64 - 1)
    } else {
        66_666_667
    };
    let period = Duration::from_nanos(mean_ns.max(1_000_000));

    let config = args.stage.config("camera", &args.backend);
    let mut stage = Stage::start(config).context("camera stage")?;
    let names = stage.names().clone();
    let mut out = stage.output::<RgbdFrame>(&names.camera_rgbd())?;
    tracing::info!(frames, recording = %dir.display(), period_ms = period.as_secs_f64() * 1e3, "camera replay running");
    let mut index = 0usize;
    // As for the sim camera: never reuse a predecessor's sequence numbers.
    let mut sequence = shm_types::monotonic_ns() / 1_000_000;
    stage.run_fallible(&[], &[period], |_wake: Wake, stats| {
        if index >= frames {
            if !args.repeat {
                return Ok(());
            }
            index = 0;
        }
        sequence += 1;
        let started = std::time::Instant::now();
        let now = shm_types::monotonic_ns();
        out.publish(|f| replay.write(index, sequence, now, f))?;
        stats.record(sequence, started.elapsed());
        index += 1;
        Ok::<(), svm_stage::StageError>(())
    })??;
    Ok(())
}
