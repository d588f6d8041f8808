//! `svm-camera`: the camera stage. Backend `sim`: the simulated D405 wrist camera.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::Parser;
use shm_types::{RgbdFrame, SimWorld};
use svm_camera::SimCamera;
use svm_kinematics::StretchKinematics;
use svm_sim::{GripperModel, SceneSpec};
use svm_stage::{Flow, Stage, StageConfig, Wake};

#[derive(Parser)]
#[command(name = "svm-camera", about = "SVM camera stage")]
struct Args {
    /// Backend: `sim`.
    #[arg(long, default_value = "sim")]
    backend: String,
    #[arg(long, default_value = "svm")]
    prefix: String,
    /// iceoryx2 domain (shared-memory file prefix); empty for the default.
    #[arg(long, default_value = "")]
    domain: String,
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
    if args.backend != "sim" {
        bail!("unknown camera backend `{}`; available: sim", args.backend);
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

    let mut config = StageConfig::new("camera", &args.backend);
    config.prefix = args.prefix;
    config.domain = args.domain;
    let mut stage = Stage::start(config).context("camera stage")?;
    let names = stage.names().clone();
    let truth = stage.input::<SimWorld>(&names.sim_world())?;
    let mut frames = stage.output::<RgbdFrame>(&names.camera_rgbd())?;
    tracing::info!(fps, pid = std::process::id(), "camera sim running");

    let mut latest: Option<SimWorld> = None;
    let mut failure = None;
    let period = Duration::from_secs_f64(1.0 / fps);
    stage.run(&[truth.listener()], &[period], |wake, stats| {
        let result = (|| -> Result<()> {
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
        })();
        match result {
            Ok(()) => Flow::Continue,
            Err(e) => {
                failure = Some(e);
                Flow::Stop
            }
        }
    })?;
    match failure {
        Some(e) => Err(e),
        None => Ok(()),
    }
}
