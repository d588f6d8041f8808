//! `svm-robot`: the robot stage. Backend `sim`: the simulated Stretch, stepped on its control
//! period; it stops by itself when a command's validity deadline passes.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::Parser;
use shm_types::TaskFamily;
use svm_robot::node::{SimRobotNode, SimRobotStage};
use svm_sim::SceneSpec;
use svm_stage::{Stage, StageArgs};

#[derive(Parser)]
#[command(name = "svm-robot", about = "SVM robot stage")]
struct Args {
    /// Backend: `sim`.
    #[arg(long, default_value = "sim")]
    backend: String,
    #[command(flatten)]
    stage: StageArgs,
    /// Scene of the simulated world.
    #[arg(long)]
    task: String,
    /// Seed of the scene.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Scene-distribution spec (TOML); default: the shipped one.
    #[arg(long)]
    scenes: Option<PathBuf>,
    /// Control rate (Hz).
    #[arg(long, default_value_t = 100.0)]
    rate_hz: f64,
}

fn main() {
    svm_stage::main(run)
}

fn run(args: Args) -> Result<()> {
    if args.backend != "sim" {
        bail!("unknown robot backend `{}`; available: sim", args.backend);
    }
    if !(100.0..=1000.0).contains(&args.rate_hz) {
        bail!("--rate-hz {} must lie in [100, 1000]", args.rate_hz);
    }
    let family: TaskFamily = args.task.parse()?;
    let spec = SceneSpec::load_or_default(args.scenes.as_deref())?;
    let node = SimRobotNode::new(spec, family, args.seed, args.rate_hz)?;
    let mut stage =
        Stage::start(args.stage.config("robot", &args.backend)).context("robot stage")?;
    let period = Duration::from_secs_f64(1.0 / args.rate_hz);
    let (mut robot, wakes) = SimRobotStage::open(&stage, node, period)?;
    stage.run_node(&mut robot, &wakes)?;
    Ok(())
}
