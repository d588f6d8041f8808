//! `svm-lifter`: the lifter stage — each 2D target to a 3D point in the camera and odom
//! frames, with depth from its frame (or, behind the gripper, a prior frame's).

use anyhow::{bail, Context, Result};
use clap::Parser;
use svm_kinematics::StretchKinematics;
use svm_lifter::node::{LifterNode, LifterStage};
use svm_lifter::LifterParams;
use svm_stage::{Stage, StageArgs};

#[derive(Parser)]
#[command(name = "svm-lifter", about = "SVM lifter stage")]
struct Args {
    /// Backend: `default`.
    #[arg(long, default_value = "default")]
    backend: String,
    #[command(flatten)]
    stage: StageArgs,
}

fn main() {
    svm_stage::main(run)
}

fn run(args: Args) -> Result<()> {
    if args.backend != "default" {
        bail!(
            "unknown lifter backend `{}`; available: default",
            args.backend
        );
    }
    let node = LifterNode::new(StretchKinematics::load_default()?, LifterParams::default());
    let mut stage =
        Stage::start(args.stage.config("lifter", &args.backend)).context("lifter stage")?;
    let (mut lifter, wakes) = LifterStage::open(&stage, node)?;
    stage.run_node(&mut lifter, &wakes)?;
    Ok(())
}
