//! `svm-camera`: the camera stage. Backends: `sim` (the simulated D405 wrist camera) and
//! `replay` (a recorded episode, see `svm record`).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::Parser;
use svm_camera::node::{ReplayStage, SimCameraStage};
use svm_camera::SimCamera;
use svm_sim::SceneSpec;
use svm_stage::{Stage, StageArgs};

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
    /// Scene-distribution spec (TOML); default: the shipped one.
    #[arg(long)]
    scenes: Option<PathBuf>,
    /// `sim`: threads that render a frame (0: one per core). On a machine the stages share,
    /// one thread leaves the other cores to the pipeline; more render a frame sooner.
    #[arg(long, default_value_t = 0)]
    render_threads: usize,
}

fn main() {
    svm_stage::main(run)
}

fn run(args: Args) -> Result<()> {
    let config = args.stage.config("camera", &args.backend);
    match args.backend.as_str() {
        "sim" => {
            let spec = SceneSpec::load_or_default(args.scenes.as_deref())?;
            let fps = args.fps.unwrap_or(spec.camera.fps);
            if !(fps > 0.0 && fps <= 60.0) {
                bail!("--fps {fps} must lie in (0, 60]");
            }
            rayon::ThreadPoolBuilder::new()
                .num_threads(args.render_threads)
                .build_global()
                .context("--render-threads: the render thread pool")?;
            let (kinematics, gripper) = svm_sim::shipped_robot()?;
            let camera = SimCamera::new(spec, kinematics, gripper);
            let mut stage = Stage::start(config).context("camera stage")?;
            let period = Duration::from_secs_f64(1.0 / fps);
            let (mut node, wakes) = SimCameraStage::open(&stage, camera, period)?;
            stage.run_node(&mut node, &wakes)?;
        }
        "replay" => {
            let Some(dir) = args.recording.as_deref() else {
                bail!("the replay backend needs --recording DIR");
            };
            let replay = svm_recording::Replay::load(dir)?;
            tracing::info!(
                frames = replay.recording.frames.len(),
                recording = %dir.display(),
                period_ms = ReplayStage::period(&replay).as_secs_f64() * 1e3,
                "camera replay running"
            );
            let mut stage = Stage::start(config).context("camera stage")?;
            let (mut node, wakes) = ReplayStage::open(&stage, replay, args.repeat)?;
            stage.run_node(&mut node, &wakes)?;
        }
        other => bail!("unknown camera backend `{other}`; available: sim, replay"),
    }
    Ok(())
}
