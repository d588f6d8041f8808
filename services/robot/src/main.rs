//! `svm-robot`: the robot stage. Backend `sim`: the simulated Stretch at 100 Hz.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::Parser;
use shm_types::{monotonic_ns, RobotCommand, RobotState, SimReset, SimWorld};
use svm_kinematics::StretchKinematics;
use svm_robot::SimDriver;
use svm_sim::{GripperModel, SceneSpec, TaskFamily, World};
use svm_stage::{Stage, StageArgs, Wake};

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
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long)]
    scenes: Option<PathBuf>,
    /// Control rate (Hz).
    #[arg(long, default_value_t = 100.0)]
    rate_hz: f64,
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
        bail!("unknown robot backend `{}`; available: sim", args.backend);
    }
    if !(args.rate_hz >= 100.0 && args.rate_hz <= 1000.0) {
        bail!("--rate-hz {} must lie in [100, 1000]", args.rate_hz);
    }
    let family: TaskFamily = args.task.parse()?;
    let spec = match &args.scenes {
        Some(p) => SceneSpec::load(p)?,
        None => SceneSpec::default_spec()?,
    };
    let kinematics = Arc::new(StretchKinematics::load_default()?);
    let gripper = Arc::new(GripperModel::load(&kinematics)?);
    let world = World::new(
        &spec,
        family,
        args.seed,
        kinematics.clone(),
        gripper.clone(),
    )?;
    // Episode 0: the scene this process started in; `sim/reset`s number theirs from 1.
    let mut driver = SimDriver::new(world, 0);

    let config = args.stage.config("robot", &args.backend);
    let mut stage = Stage::start(config).context("robot stage")?;
    let names = stage.names().clone();
    let commands = stage.input::<RobotCommand>(&names.robot_command())?;
    let resets = stage.input::<SimReset>(&names.sim_reset())?;
    let mut states = stage.output::<RobotState>(&names.robot_state())?;
    let mut truth = stage.output::<SimWorld>(&names.sim_world())?;
    tracing::info!(scene = %driver.world().scene.id, pid = std::process::id(), "robot sim running");

    let period = Duration::from_secs_f64(1.0 / args.rate_hz);
    let dt = period.as_secs_f64();
    stage.run_fallible(
        &[commands.listener(), resets.listener()],
        &[period],
        |wake: Wake, stats| -> Result<()> {
            match wake {
                Wake::Input(0) => {
                    commands.drain(|c| driver.on_command(c))?;
                }
                Wake::Input(_) => {
                    let Some(reset) = resets.latest()?.map(|r| *r) else {
                        return Ok(());
                    };
                    if reset.episode == driver.episode() {
                        return Ok(());
                    }
                    // A bad reset is refused and logged; the current episode goes on (the
                    // evaluator waits for the new episode's truth and reports the timeout).
                    let Some(family) = TaskFamily::from_index(reset.family) else {
                        tracing::error!(
                            family = reset.family,
                            "sim/reset: no such task family; ignored"
                        );
                        return Ok(());
                    };
                    match World::new(
                        &spec,
                        family,
                        reset.scene_seed,
                        kinematics.clone(),
                        gripper.clone(),
                    ) {
                        Ok(world) => {
                            driver.reset(world, reset.episode);
                            tracing::info!(
                                episode = reset.episode,
                                scene = %driver.world().scene.id,
                                "sim reset: new episode"
                            );
                        }
                        Err(e) => tracing::error!(
                            "sim/reset to {family} seed {}: {e}; ignored",
                            reset.scene_seed
                        ),
                    }
                }
                Wake::Tick(_) => {
                    let started = std::time::Instant::now();
                    let now = monotonic_ns();
                    let report = driver.tick(now, dt);
                    if report.deadline_passed {
                        tracing::warn!("command deadline passed: stopping");
                    }
                    let state = driver.state(now);
                    states.publish(|s| *s = state)?;
                    let world = driver.sim_world(now);
                    truth.publish(|w| *w = world)?;
                    stats.record(state.sequence, started.elapsed());
                }
            }
            Ok(())
        },
    )??;
    Ok(())
}
