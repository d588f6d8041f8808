//! `svm-inpainter`: the inpainter stage. Backends: `passthrough` (the frame unchanged, with
//! the coarse gripper mask attached), `reproject` (the mask painted from earlier frames),
//! `onnx` (painted by the inpainting model of `--model FILE`) and `reproject+onnx` (earlier
//! frames first, the model where none saw).

use std::path::PathBuf;

use anyhow::{anyhow, bail, Context, Result};
use clap::Parser;
use shm_types::MAX_INPAINT_SOURCES;
use svm_inpainter::fingers::{
    FingerModel, FingerObserver, FitParams, PushToolModel, RodFitParams, RodShape,
};
use svm_inpainter::learned::OnnxInpainter;
use svm_inpainter::node::{InpainterBackend, InpainterNode, InpainterStage, Painter};
use svm_inpainter::reproject::{KeyframePolicy, Reprojector};
use svm_kinematics::StretchKinematics;
use svm_stage::{Stage, StageArgs};

#[derive(Parser)]
#[command(name = "svm-inpainter", about = "SVM inpainter stage")]
struct Args {
    /// Backend: `passthrough`, `reproject`, `onnx` or `reproject+onnx`.
    #[arg(long, default_value = "reproject")]
    backend: String,
    /// Inpainter file (TOML: model, layout, tensors, input size; `config/inpainters/`), needed
    /// by `onnx` and `reproject+onnx`; the other backends do not load it.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Frames kept for `reproject` (the paper: 10).
    #[arg(long, default_value_t = 10)]
    history: usize,
    /// `reproject` keeps a frame when the camera moved this far (m) since the newest kept one.
    #[arg(long, default_value_t = KeyframePolicy::default().min_translation_m)]
    keyframe_translation_m: f64,
    /// `reproject` keeps a frame when the camera turned this far (rad) since the newest kept
    /// one. Both keyframe thresholds at 0 keep every frame (the `--history` most recent).
    #[arg(long, default_value_t = KeyframePolicy::default().min_rotation_rad)]
    keyframe_rotation_rad: f64,
    #[command(flatten)]
    stage: StageArgs,
}

/// Spacing of the points sampled on the finger meshes for the `svm+tool` fit (m).
const FINGER_SPACING_M: f64 = 0.0015;
/// Spacing of the points sampled on the push tool's rod (m): it is small in the image.
const ROD_SPACING_M: f64 = 0.001;

fn main() {
    svm_stage::main(run)
}

fn run(args: Args) -> Result<()> {
    let backend: InpainterBackend = args.backend.parse().map_err(|e: String| anyhow!(e))?;
    if args.history == 0 || args.history > MAX_INPAINT_SOURCES {
        bail!(
            "--history {} must lie in [1, {MAX_INPAINT_SOURCES}]",
            args.history
        );
    }
    for (flag, value) in [
        ("--keyframe-translation-m", args.keyframe_translation_m),
        ("--keyframe-rotation-rad", args.keyframe_rotation_rad),
    ] {
        if !(value.is_finite() && value >= 0.0) {
            bail!("{flag} {value} must be finite and at least 0");
        }
    }
    let reprojector = Reprojector::new(args.history).with_keyframes(KeyframePolicy {
        min_translation_m: args.keyframe_translation_m,
        min_rotation_rad: args.keyframe_rotation_rad,
    });
    let painter = match (backend, &args.model) {
        (InpainterBackend::Passthrough, _) => Painter::Passthrough,
        (InpainterBackend::Reproject, _) => Painter::Reproject,
        (_, None) => bail!("backend {} needs --model FILE", args.backend),
        (InpainterBackend::Onnx, Some(path)) => {
            Painter::Model(Box::new(OnnxInpainter::load(path)?))
        }
        (InpainterBackend::ReprojectOnnx, Some(path)) => {
            Painter::ReprojectThenModel(Box::new(OnnxInpainter::load(path)?))
        }
    };
    let kinematics = StretchKinematics::load_default()?;
    let fingers = FingerObserver::new(
        FingerModel::load(&kinematics, FINGER_SPACING_M)?,
        FitParams::default(),
    )
    .with_push_tool(
        PushToolModel::rod(&kinematics, RodShape::SHIPPED, ROD_SPACING_M),
        RodFitParams::default(),
    );
    let node = InpainterNode::new(painter, reprojector, kinematics, fingers);
    let mut stage =
        Stage::start(args.stage.config("inpainter", &args.backend)).context("inpainter stage")?;
    let (mut inpainter, wakes) = InpainterStage::open(&stage, node)?;
    stage.run_node(&mut inpainter, &wakes)?;
    Ok(())
}
