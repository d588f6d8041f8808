//! `svm`: the SVM command-line interface, a thin layer over the supervisor
//! (`svm-supervisor`) and the evaluator (`svm-eval`).
//!
//! `svm up/down/status/swap` operate the multi-process pipeline; `svm frame/goal` look at it
//! and give it a goal by hand; `svm run/record/eval` run
//! episodes through it; `svm sim …` looks at the simulated world; `svm bench …` hands over to
//! the `svm-bench` binary beside this one.

mod cli;
mod episodes;
mod live;
mod operate;
mod sim;

use std::os::unix::process::CommandExt;

use anyhow::{Context, Result};
use clap::Parser;
use cli::{Cli, Command, SimCommand};

fn main() {
    if let Err(e) = dispatch(Cli::parse().command) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn dispatch(command: Command) -> Result<()> {
    match command {
        Command::Up {
            config,
            world,
            task,
            seed,
            rerun,
        } => operate::up(config, world, &task, seed, rerun),
        Command::Down { config } => operate::down(config),
        Command::Frame {
            config,
            out,
            inpainted,
        } => live::frame(&operate::pipeline_config(config)?.1, &out, inpainted),
        Command::Goal {
            config,
            click,
            label,
            interaction,
            method,
            timeout_s,
        } => {
            if !(timeout_s > 0.0 && timeout_s.is_finite()) {
                anyhow::bail!("--timeout-s {timeout_s} must be positive");
            }
            let request = live::GoalRequest {
                click,
                label,
                interaction: match interaction {
                    cli::GoalInteraction::Push => shm_types::Interaction::Push,
                    cli::GoalInteraction::Grasp => shm_types::Interaction::Grasp,
                },
                method,
                timeout: std::time::Duration::from_secs_f64(timeout_s),
            };
            live::goal(&operate::pipeline_config(config)?.1, &request)
        }
        Command::Status { config, json } => operate::status(config, json),
        Command::Swap {
            stage,
            backend,
            settings,
            config,
        } => operate::swap(config, &stage, &backend, &settings),
        Command::Run { episode, out } => episodes::run(episode, out, None),
        Command::Record { episode, out } => episodes::run(episode, out.clone(), Some(out)),
        Command::Eval(args) => episodes::eval(args),
        Command::Sim(SimCommand::Render {
            task,
            seed,
            world: svm_supervisor::World::Rust,
            joints,
            scenes,
            out,
        }) => sim::render(&task, seed, joints.as_deref(), scenes.as_deref(), &out),
        Command::Sim(SimCommand::Render {
            task,
            seed,
            world: svm_supervisor::World::Mujoco,
            joints,
            scenes,
            out,
        }) => sim::render_mujoco(&task, seed, joints.is_some(), scenes.as_deref(), &out),
        Command::Sim(SimCommand::Fk { joints, frame }) => sim::fk(&joints, &frame),
        Command::Sim(SimCommand::Scene { task, seed, scenes }) => {
            sim::scene(&task, seed, scenes.as_deref())
        }
        Command::Sim(SimCommand::Dataset {
            n,
            seed,
            world,
            classes,
            scenes,
            out,
        }) => sim::dataset(
            world,
            &sim::DatasetRequest {
                images: n,
                seed,
                classes: &classes,
                scenes: scenes.as_deref(),
                out: &out,
            },
        ),
        Command::Sim(SimCommand::InpaintDataset {
            n,
            seed,
            size,
            margin,
            scenes,
            out,
        }) => sim::inpaint_dataset(n, seed, size, margin, scenes.as_deref(), &out),
        Command::Sim(SimCommand::TrackDataset {
            n,
            views,
            points,
            size,
            seed,
            scenes,
            out,
        }) => sim::track_dataset(
            &sim::TrackDatasetOptions {
                sequences: n,
                views,
                points,
                size: &size,
                seed,
                scenes: scenes.as_deref(),
            },
            &out,
        ),
        Command::Bench { args } => bench(&args),
    }
}

/// `svm bench …` is the `svm-bench` binary: the benchmarks link ONNX Runtime, the
/// inpainter and the plotting stack, which the operator's CLI does not need.
fn bench(args: &[String]) -> Result<()> {
    let binary = svm_supervisor::resolve_binary("svm-bench");
    let error = std::process::Command::new(&binary).args(args).exec();
    Err(error).with_context(|| {
        format!(
            "cannot run {} (build it with `cargo build --release --bins`)",
            binary.display()
        )
    })
}
