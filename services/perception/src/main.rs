//! `svm-perception`: the perception stage. Clicked targets are tracked, by KLT (`tracker:klt`)
//! or by the point-tracking model of `--tracker FILE` (`tracker:onnx`); with backend
//! `detector:onnx` semantic targets (a goal with a label) are detected on every frame by the
//! ONNX detector of `--detector FILE`, and clicks are tracked by KLT
//! (`detector:onnx+tracker:onnx`: by the model).

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Parser;
use svm_kinematics::StretchKinematics;
use svm_perception::detector::Detector;
use svm_perception::node::{PerceptionNode, PerceptionStage};
use svm_perception::onnx_tracker::OnnxPointTracker;
use svm_perception::tracker::{KeyframeParams, TrackerParams};
use svm_stage::{Stage, StageArgs};

#[derive(Parser)]
#[command(name = "svm-perception", about = "SVM perception stage")]
struct Args {
    /// Backend: `tracker:klt` or `tracker:onnx` (clicked targets), `detector:onnx` (semantic
    /// targets by `--detector`, clicked ones by KLT) or `detector:onnx+tracker:onnx`.
    #[arg(long, default_value = "tracker:klt")]
    backend: String,
    /// Detector file (TOML: model, layout, labels → classes, threshold, input frame); needed by
    /// `detector:onnx`.
    #[arg(long)]
    detector: Option<PathBuf>,
    /// Tracker file (TOML: models, layout, tensors, state map; `config/trackers/`); needed by
    /// `tracker:onnx`.
    #[arg(long)]
    tracker: Option<PathBuf>,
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
    /// KLT tracks from a keyframe, replaced once the target has moved this far from it
    /// (pixels)…
    #[arg(long, default_value_t = KeyframeParams::default().moved_px)]
    keyframe_moved_px: f32,
    /// …or the view has scaled by this fraction…
    #[arg(long, default_value_t = KeyframeParams::default().scaled)]
    keyframe_scaled: f32,
    /// …or after this many frames (1: every frame is the next one's keyframe, frame to frame).
    #[arg(long, default_value_t = KeyframeParams::default().frames)]
    keyframe_frames: usize,
}

fn main() {
    svm_stage::main(run)
}

fn run(args: Args) -> Result<()> {
    let (detect, learned) = match args.backend.as_str() {
        "tracker:klt" => (false, false),
        "tracker:onnx" => (false, true),
        "detector:onnx" => (true, false),
        "detector:onnx+tracker:onnx" => (true, true),
        other => bail!(
            "unknown perception backend `{other}`; available: tracker:klt, tracker:onnx, detector:onnx, detector:onnx+tracker:onnx"
        ),
    };
    if args.points == 0 || args.radius_px <= 0.0 {
        bail!("--points and --radius-px must be positive");
    }
    if args.keyframe_frames == 0 || !(args.keyframe_moved_px >= 0.0 && args.keyframe_scaled >= 0.0)
    {
        bail!("--keyframe-frames must be positive, --keyframe-moved-px and --keyframe-scaled at least 0");
    }
    let params = TrackerParams {
        points: args.points,
        radius_px: args.radius_px,
        scene_points: args.scene_points,
        keyframe: KeyframeParams {
            moved_px: args.keyframe_moved_px,
            scaled: args.keyframe_scaled,
            frames: args.keyframe_frames,
        },
        ..TrackerParams::default()
    };
    let detector = match (detect, &args.detector) {
        (false, _) => None,
        (true, Some(path)) => Some(Detector::load(path)?),
        (true, None) => bail!("backend {} needs --detector FILE", args.backend),
    };
    let mut node = PerceptionNode::new(detector, params, StretchKinematics::load_default()?);
    match (learned, &args.tracker) {
        (false, _) => {}
        (true, Some(path)) => {
            node = node.with_learned_tracker(OnnxPointTracker::load(path, params)?);
        }
        (true, None) => bail!("backend {} needs --tracker FILE", args.backend),
    }
    let mut stage =
        Stage::start(args.stage.config("perception", &args.backend)).context("perception stage")?;
    let (mut perception, wakes) = PerceptionStage::open(&stage, node)?;
    stage.run_node(&mut perception, &wakes)?;
    Ok(())
}
