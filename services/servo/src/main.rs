//! `svm-servo`: the servo stage — the task state machine and whole-body PBVS on a fixed
//! control period, one command per period.

use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::Parser;
use shm_types::control::{MAX_TARGET_AGE_S, SERVO_RATE_HZ};
use svm_kinematics::StretchKinematics;
use svm_servo::node::{ServoNode, ServoStage};
use svm_servo::pbvs::PbvsParams;
use svm_servo::task::TaskParams;
use svm_stage::{Stage, StageArgs};

#[derive(Parser)]
#[command(name = "svm-servo", about = "SVM servo stage")]
struct Args {
    /// Backend: `pbvs`.
    #[arg(long, default_value = "pbvs")]
    backend: String,
    #[command(flatten)]
    stage: StageArgs,
    /// Control rate (Hz).
    #[arg(long, default_value_t = SERVO_RATE_HZ)]
    rate_hz: f64,
    /// Zero velocity while the target is older than this (s).
    #[arg(long, default_value_t = MAX_TARGET_AGE_S)]
    max_target_age_s: f64,
}

fn main() {
    svm_stage::main(run)
}

fn run(args: Args) -> Result<()> {
    if args.backend != "pbvs" {
        bail!("unknown servo backend `{}`; available: pbvs", args.backend);
    }
    if !(10.0..=1000.0).contains(&args.rate_hz) {
        bail!("--rate-hz {} must lie in [10, 1000]", args.rate_hz);
    }
    let params = TaskParams {
        max_target_age_s: args.max_target_age_s,
        ..TaskParams::default()
    };
    let kinematics = StretchKinematics::load_default()?;
    let started_ns = shm_types::monotonic_ns();
    let node = ServoNode::new(
        kinematics,
        params,
        PbvsParams::default(),
        args.rate_hz,
        started_ns,
    );
    let mut stage =
        Stage::start(args.stage.config("servo", &args.backend)).context("servo stage")?;
    let period = Duration::from_secs_f64(1.0 / args.rate_hz);
    let (mut servo, wakes) = ServoStage::open(&stage, node, period)?;
    stage.run_node(&mut servo, &wakes)?;
    Ok(())
}
