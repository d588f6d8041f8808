//! `svm-perception`: the perception stage. Clicked targets are tracked (`tracker:klt`); with
//! backend `detector:onnx` semantic targets (a goal with a label) are detected on every frame
//! by the ONNX detector of `--detector FILE`, and clicks are still tracked.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Parser;
use svm_kinematics::StretchKinematics;
use svm_perception::detector::Detector;
use svm_perception::node::{PerceptionNode, PerceptionStage};
use svm_perception::tracker::TrackerParams;
use svm_stage::{Stage, StageArgs};

#[derive(Parser)]
#[command(name = "svm-perception", about = "SVM perception stage")]
struct Args {
    /// Backend: `tracker:klt` (clicked targets) or `detector:onnx` (semantic targets by
    /// `--detector`, clicked ones tracked).
    #[arg(long, default_value = "tracker:klt")]
    backend: String,
    /// Detector file (TOML: model, layout, labels → classes, threshold, input frame); needed by
    /// `detector:onnx`.
    #[arg(long)]
    detector: Option<PathBuf>,
    #[command(flatten)]
    stage: StageArgs,
    /// Points sampled around the click.
    #[arg(long, default_value_t = 40)]
    points: usize,
    /// Radius of the sampling disc (pixels).
    #[arg(long, default_value_t = 20.0)]
    radius_px: f32,
    /// Scene points over the whole image whose motion carries the target where the points
    /// around it fail (0: the points around the click only, as in the paper).
    #[arg(long, default_value_t = 60)]
    scene_points: usize,
}

fn main() {
    svm_stage::main(run)
}

fn run(args: Args) -> Result<()> {
    let detector = match (args.backend.as_str(), &args.detector) {
        ("tracker:klt", _) => None,
        ("detector:onnx", Some(path)) => Some(Detector::load(path)?),
        ("detector:onnx", None) => bail!("backend detector:onnx needs --detector FILE"),
        (other, _) => {
            bail!("unknown perception backend `{other}`; available: tracker:klt, detector:onnx")
        }
    };
    if args.points == 0 || args.radius_px <= 0.0 {
        bail!("--points and --radius-px must be positive");
    }
    let params = TrackerParams {
        points: args.points,
        radius_px: args.radius_px,
        scene_points: args.scene_points,
        ..TrackerParams::default()
    };
    let node = PerceptionNode::new(detector, params, StretchKinematics::load_default()?);
    let mut stage =
        Stage::start(args.stage.config("perception", &args.backend)).context("perception stage")?;
    let (mut perception, wakes) = PerceptionStage::open(&stage, node)?;
    stage.run_node(&mut perception, &wakes)?;
    Ok(())
}
