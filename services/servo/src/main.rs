//! `svm-servo`: the servo stage, a 100 Hz control loop on a WaitSet interval.

use std::time::Duration;

use anyhow::{Context, Result};
use clap::Parser;
use shm_types::{
    monotonic_ns, PointTarget, RobotCommand, RobotState, TaskGoal, TaskPhase, TaskStatus, Text64,
    ROBOT_FLAG_CONTACT,
};
use svm_kinematics::StretchKinematics;
use svm_servo::pbvs::PbvsParams;
use svm_servo::task::{limit_command, Task, TaskParams};
use svm_stage::{Stage, StageArgs, Wake};

#[derive(Parser)]
#[command(name = "svm-servo", about = "SVM servo stage")]
struct Args {
    #[arg(long, default_value = "pbvs")]
    backend: String,
    #[command(flatten)]
    stage: StageArgs,
    #[arg(long, default_value_t = 100.0)]
    rate_hz: f64,
    /// Zero velocity while the target is older than this (s).
    #[arg(long, default_value_t = 0.5)]
    max_target_age_s: f64,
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
    if args.backend != "pbvs" {
        anyhow::bail!("unknown servo backend `{}`; available: pbvs", args.backend);
    }
    if !(args.rate_hz >= 10.0 && args.rate_hz <= 1000.0) {
        anyhow::bail!("--rate-hz {} must lie in [10, 1000]", args.rate_hz);
    }
    let kinematics = StretchKinematics::load_default()?;
    let params = TaskParams {
        max_target_age_s: args.max_target_age_s,
        ..TaskParams::default()
    };
    let mut task = Task::new(params, PbvsParams::default());

    let config = args.stage.config("servo", &args.backend);
    let mut stage = Stage::start(config).context("servo stage")?;
    let names = stage.names().clone();
    let points = stage.input::<PointTarget>(&names.lifter_point())?;
    let states = stage.input::<RobotState>(&names.robot_state())?;
    let goals = stage.input::<TaskGoal>(&names.task_goal())?;
    let mut commands = stage.output::<RobotCommand>(&names.robot_command())?;
    let mut status = stage.output::<TaskStatus>(&names.task_status())?;

    let period = Duration::from_secs_f64(1.0 / args.rate_hz);
    let dt = period.as_secs_f64();
    let mut latest_state: Option<RobotState> = None;
    let mut last_phase = TaskPhase::Idle;
    let mut holding = false;
    let mut ticks: u64 = 0;
    // The trace of the newest target: each command carries the stamps of the frame it acts on.
    let mut target_trace = shm_types::LatencyTrace::default();
    // A goal sent before this process started belongs to a servo that died mid-task: moving
    // the robot again on it, from a fresh look-around and without anyone asking, is not safe,
    // so it is reported failed and the robot stays still until a new goal comes.
    let started_ns = monotonic_ns();
    let mut abandoned_goal = 0;
    stage.run_fallible(&[], &[period], |_wake: Wake, stats| -> Result<()> {
        let started = std::time::Instant::now();
        let now = monotonic_ns();
        ticks += 1;
        if let Some(s) = states.latest()? {
            latest_state = Some(*s);
        }
        let Some(state) = latest_state else {
            return Ok(());
        };
        let joints = svm_state::joints(&state.position);
        if let Some(g) = goals.latest()? {
            if g.goal_id != 0
                && g.goal_id != task.goal_id()
                && g.goal_id != abandoned_goal
                && g.stamp_ns < started_ns
            {
                abandoned_goal = g.goal_id;
                tracing::warn!(
                    goal = g.goal_id,
                    "the goal predates this servo (restarted): abandoned, holding the robot still"
                );
                commands.publish(|c| {
                    c.stamp_ns = now;
                    c.valid_until_ns = now + (params.command_validity_s * 1e9) as u64;
                    c.goal_id = g.goal_id;
                })?;
                status.publish(|s| {
                    s.goal_id = g.goal_id;
                    s.stamp_ns = now;
                    s.phase = TaskPhase::Failed as u32;
                    s.remaining_error_m = f64::NAN;
                    s.reason = Text64::new("servo restarted: goal abandoned, send it again");
                })?;
                return Ok(());
            }
            if g.goal_id != task.goal_id() && g.goal_id != abandoned_goal {
                tracing::info!(goal = g.goal_id, "new goal");
                task.set_goal(&g, now, &kinematics, &joints);
                target_trace = shm_types::LatencyTrace::default();
            }
        }
        points.drain(|p| {
            if p.goal_id == task.goal_id() {
                target_trace = p.trace;
            }
            task.on_target(p)
        })?;
        if task.goal_id() == 0 {
            return Ok(());
        }
        let contact = state.flags & ROBOT_FLAG_CONTACT != 0;
        let mut out = task.step(now, &kinematics, &joints, contact, dt);
        limit_command(&kinematics, &joints, &mut out.velocity, dt);
        if out.holding != holding {
            holding = out.holding;
            if holding {
                tracing::warn!("target stale: holding the robot still");
            } else {
                tracing::info!("fresh target: resuming");
            }
        }
        let terminal = matches!(out.phase, TaskPhase::Done | TaskPhase::Failed);
        if !terminal || last_phase != out.phase {
            let validity = (params.command_validity_s * 1e9) as u64;
            commands.publish(|c| {
                c.stamp_ns = now;
                c.valid_until_ns = now + validity;
                c.velocity = out.velocity;
                c.goal_id = task.goal_id();
                c.trace = target_trace;
                c.trace.commanded_ns = now;
            })?;
        }
        if out.phase != last_phase || ticks.is_multiple_of(5) {
            if out.phase != last_phase {
                tracing::info!(phase = ?out.phase, reason = %out.reason, "phase");
            }
            last_phase = out.phase;
            status.publish(|s| {
                s.goal_id = task.goal_id();
                s.stamp_ns = now;
                s.phase = out.phase as u32;
                s.remaining_error_m = out.error_m;
                s.reason = Text64::new(&out.reason);
            })?;
        }
        stats.record(ticks, started.elapsed());
        Ok(())
    })??;
    Ok(())
}
