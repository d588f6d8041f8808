//! `tracker:onnx`: a learned point tracker run as a recurrent ONNX model.
//!
//! The usable per-frame exports of learned point trackers are recurrent: each call takes the
//! new frame and the state the previous call returned. [`RecurrentRunner`] runs any such
//! export from a tracker file (`config/trackers/`, [`TrackerFile`]): a step session, an
//! optional encoder session, and maps that say which output feeds which input. State inputs
//! start at zero (their shapes read from the model) and are carried from one call to the next.
//!
//! Two layouts:
//! - [`TrackerLayout::Tapir`] — the online TAPIR / BootsTAPIR export
//!   (`Tapir-Pytorch-Inference`'s `onnx_export.py`): on the query frame the step model runs
//!   once for its `feature_grid` and `hires_feats_grid`, the encoder turns them and the query
//!   points (normalised (y, x)) into `query_feats` and `hires_query_feats`, which every later
//!   step takes with `input_frame` ([1, 3, R, R] in [-1, 1]) and `causal_state`; the step
//!   returns `tracks` ([1, N, 2], (x, y) input pixels), `visibles` ([1, N]) and
//!   `new_causal_state`.
//! - [`TrackerLayout::Window`] — windowed online trackers (the community CoTracker3-online
//!   export): `video` [1, T, 3, H, W] (the newest T frames, oldest first, in 0–255) and
//!   `queries` [1, N, 3] as (t, x, y) with t = 0 the query frame, carried state
//!   (`ind`, `track_feat`, …); `pred_tracks` [1, T, N, 2] and `pred_visibility` [1, T, N], of
//!   which the newest frame's row is read.
//!
//! [`OnnxPointTracker`] tracks a click with it the way the KLT tracker does (see
//! [`crate::tracker`]): the click and the points around it on the clicked surface, the target
//! moved by the median motion of the points the model sees and the gripper does not cover.

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::path::{Path, PathBuf};

use serde::Deserialize;
use svm_onnx::ort::session::{Session, SessionInputValue};
use svm_onnx::ort::value::{DynValue, Tensor};
use svm_onnx::{
    InferenceError, ModelTensor, RuntimeConfig, RuntimeSection, Side, SignatureError,
    TensorElementType,
};

use crate::tracker::{median_flow, near_mask, pixel_in_mask, Depth, TrackUpdate, TrackerParams};

/// How the export is called.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TrackerLayout {
    /// One frame per step, the query features from an encoder run on the query frame.
    Tapir,
    /// The newest T frames per step, the queries given with them.
    Window,
}

/// The order of a query's coordinates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum QueryOrder {
    /// (y, x).
    Yx,
    /// (x, y).
    Xy,
    /// (t, y, x), t the query's frame in the video.
    Tyx,
    /// (t, x, y).
    Txy,
}

impl QueryOrder {
    fn len(self) -> usize {
        match self {
            QueryOrder::Yx | QueryOrder::Xy => 2,
            QueryOrder::Tyx | QueryOrder::Txy => 3,
        }
    }
}

/// The order of a track's coordinates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PointOrder {
    /// (x, y).
    Xy,
    /// (y, x).
    Yx,
}

/// What a coordinate counts in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Scale {
    /// Pixels of the model's input frame.
    Pixels,
    /// Fractions of the input frame's width or height, in [0, 1].
    Unit,
}

/// Tensor names (default: the layout's, see [`TrackerFile::conventions`]).
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerTensors {
    /// The frame (`tapir`) or window of frames (`window`) input of the step model.
    pub frame: Option<String>,
    /// The query points: an encoder input (`tapir`) or a step input (`window`).
    pub queries: Option<String>,
    /// The tracks output of the step model.
    pub tracks: Option<String>,
    /// The visibility output of the step model (bool, or a float compared with
    /// `visible_threshold`).
    pub visibles: Option<String>,
}

/// `[encoder]`: the session that turns the query points into the features every step takes.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EncoderSection {
    /// The encoder's ONNX model, relative to the file.
    pub model: PathBuf,
    /// Encoder input = step output on the query frame (`feature_grid = "feature_grid"`).
    #[serde(default)]
    pub from_step: BTreeMap<String, String>,
    /// Encoder output → the step input it feeds on every later frame.
    #[serde(default)]
    pub to_step: BTreeMap<String, String>,
}

/// A tracker file (`config/trackers/*.toml`).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackerFile {
    /// The export's layout.
    pub layout: TrackerLayout,
    /// The step model, relative to the file.
    pub model: PathBuf,
    /// `tapir`: the encoder.
    #[serde(default)]
    pub encoder: Option<EncoderSection>,
    /// `[height, width]` the frame is resized to when the model's input size is dynamic (a
    /// fixed size is read from the model).
    #[serde(default = "default_input_size")]
    pub input_size: [usize; 2],
    /// The values 0 and 255 of a pixel map to these (default: `tapir` [-1, 1], `window`
    /// [0, 255]).
    #[serde(default)]
    pub value_range: Option<[f32; 2]>,
    /// Query coordinates' order (default: `tapir` yx, `window` txy).
    #[serde(default)]
    pub query_order: Option<QueryOrder>,
    /// Query coordinates' scale (default: `tapir` unit, `window` pixels).
    #[serde(default)]
    pub query_scale: Option<Scale>,
    /// Track coordinates' order (default: xy).
    #[serde(default)]
    pub track_order: Option<PointOrder>,
    /// Track coordinates' scale (default: pixels).
    #[serde(default)]
    pub track_scale: Option<Scale>,
    /// A float visibility above this is visible.
    #[serde(default = "default_visible_threshold")]
    pub visible_threshold: f32,
    /// Points given to a model whose point count is dynamic (a fixed count is read from it).
    #[serde(default = "default_points")]
    pub points: usize,
    /// `window`: frames per call, for a model whose frame count is dynamic.
    #[serde(default = "default_window")]
    pub window: usize,
    /// `window`: the model runs on every `stride`-th frame (frames between get no new
    /// estimate).
    #[serde(default = "default_stride")]
    pub stride: usize,
    /// Tensor names.
    #[serde(default)]
    pub tensors: TrackerTensors,
    /// Step output → the step input it is carried into (zeros at a new track).
    #[serde(default)]
    pub state: BTreeMap<String, String>,
    /// Shapes for state inputs the model leaves dynamic (otherwise a dynamic dimension is the
    /// point count).
    #[serde(default)]
    pub shapes: BTreeMap<String, Vec<i64>>,
    /// `[runtime]`: library, provider, threads.
    #[serde(default)]
    pub runtime: RuntimeSection,
}

fn default_input_size() -> [usize; 2] {
    [256, 256]
}
fn default_visible_threshold() -> f32 {
    0.5
}
fn default_points() -> usize {
    64
}
fn default_window() -> usize {
    16
}
fn default_stride() -> usize {
    1
}

/// Why a tracker could not be loaded (its errors name the `tracker file`).
pub type LoadTrackerError = svm_onnx::LoadModelFileError;

const FILE_KIND: &str = "tracker file";

/// Why one tracking step failed.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the `#[error]` messages say what each variant means
pub enum TrackError {
    #[error(transparent)]
    Inference(#[from] InferenceError),
    #[error("tracker: {0}")]
    Input(String),
}

/// The file's tensor names and conventions with the layout's defaults filled in.
#[derive(Clone, Debug, PartialEq)]
pub struct Conventions {
    /// Frame input.
    pub frame: String,
    /// Query input.
    pub queries: String,
    /// Tracks output.
    pub tracks: String,
    /// Visibility output.
    pub visibles: String,
    /// What 0 and 255 map to.
    pub value_range: [f32; 2],
    /// Query order.
    pub query_order: QueryOrder,
    /// Query scale.
    pub query_scale: Scale,
    /// Track order.
    pub track_order: PointOrder,
    /// Track scale.
    pub track_scale: Scale,
}

impl TrackerFile {
    /// Reads and checks `path`.
    pub fn load(path: &Path) -> Result<Self, LoadTrackerError> {
        let file: TrackerFile = svm_onnx::read_model_file(FILE_KIND, path)?;
        let invalid =
            |key: &str, message: &str| LoadTrackerError::invalid(FILE_KIND, path, key, message);
        match (file.layout, &file.encoder) {
            (TrackerLayout::Tapir, None) => {
                return Err(invalid(
                    "encoder",
                    "layout `tapir` needs an [encoder] (the query-point encoder)",
                ))
            }
            (TrackerLayout::Window, Some(_)) => {
                return Err(invalid("encoder", "layout `window` takes no [encoder]"))
            }
            _ => {}
        }
        if file.input_size.iter().any(|&s| !(8..=2048).contains(&s)) {
            return Err(invalid("input_size", "each side must lie in [8, 2048]"));
        }
        if let Some([lo, hi]) = file.value_range {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(invalid(
                    "value_range",
                    "must be [low, high] with low < high",
                ));
            }
        }
        if !(1..=4096).contains(&file.points) {
            return Err(invalid("points", "must lie in [1, 4096]"));
        }
        if !(2..=64).contains(&file.window) {
            return Err(invalid("window", "must lie in [2, 64]"));
        }
        if !(1..=64).contains(&file.stride) {
            return Err(invalid("stride", "must lie in [1, 64]"));
        }
        if file
            .query_order
            .is_some_and(|o| (file.layout == TrackerLayout::Window) != (o.len() == 3))
        {
            return Err(invalid(
                "query_order",
                "layout `tapir` takes (y, x) or (x, y), `window` (t, y, x) or (t, x, y)",
            ));
        }
        file.runtime
            .config(path)
            .map_err(|e| invalid("runtime.provider", &e))?;
        Ok(file)
    }

    /// The runtime this file asks for (the provider was checked by [`TrackerFile::load`]).
    pub fn runtime_config(&self, path: &Path) -> RuntimeConfig {
        self.runtime.config(path).unwrap_or_default()
    }

    /// Names and conventions, the layout's defaults where the file says nothing.
    pub fn conventions(&self) -> Conventions {
        let t = &self.tensors;
        let name = |given: &Option<String>, tapir: &str, window: &str| {
            given.clone().unwrap_or_else(|| {
                match self.layout {
                    TrackerLayout::Tapir => tapir,
                    TrackerLayout::Window => window,
                }
                .to_string()
            })
        };
        let tapir = self.layout == TrackerLayout::Tapir;
        Conventions {
            frame: name(&t.frame, "input_frame", "video"),
            queries: name(&t.queries, "query_points", "queries"),
            tracks: name(&t.tracks, "tracks", "pred_tracks"),
            visibles: name(&t.visibles, "visibles", "pred_visibility"),
            value_range: self
                .value_range
                .unwrap_or(if tapir { [-1.0, 1.0] } else { [0.0, 255.0] }),
            query_order: self.query_order.unwrap_or(if tapir {
                QueryOrder::Yx
            } else {
                QueryOrder::Txy
            }),
            query_scale: self.query_scale.unwrap_or(if tapir {
                Scale::Unit
            } else {
                Scale::Pixels
            }),
            track_order: self.track_order.unwrap_or(PointOrder::Xy),
            track_scale: self.track_scale.unwrap_or(Scale::Pixels),
        }
    }
}

/// A zero tensor of `t`'s element type and shape (`shape` overrides the model's; a dynamic
/// dimension is `points`).
fn zeros(t: &ModelTensor, shape: Option<&Vec<i64>>, points: usize) -> Result<DynValue, String> {
    let dims: Vec<i64> = shape.cloned().unwrap_or_else(|| {
        t.shape
            .iter()
            .map(|&d| if d < 0 { points as i64 } else { d })
            .collect()
    });
    if dims.iter().any(|&d| d < 0) {
        return Err(format!("shape {dims:?} has a negative dimension"));
    }
    let n: usize = dims.iter().map(|&d| d as usize).product();
    let made = match t.element {
        Some(TensorElementType::Float32) => {
            Tensor::from_array((dims, vec![0.0f32; n])).map(|v| v.into_dyn())
        }
        Some(TensorElementType::Float64) => {
            Tensor::from_array((dims, vec![0.0f64; n])).map(|v| v.into_dyn())
        }
        Some(TensorElementType::Int64) => {
            Tensor::from_array((dims, vec![0i64; n])).map(|v| v.into_dyn())
        }
        Some(TensorElementType::Int32) => {
            Tensor::from_array((dims, vec![0i32; n])).map(|v| v.into_dyn())
        }
        Some(TensorElementType::Uint8) => {
            Tensor::from_array((dims, vec![0u8; n])).map(|v| v.into_dyn())
        }
        Some(TensorElementType::Bool) => {
            Tensor::from_array((dims, vec![false; n])).map(|v| v.into_dyn())
        }
        other => return Err(format!("element type {other:?} cannot be started at zero")),
    };
    made.map_err(|e| e.to_string())
}

/// The tensor named `name` among `tensors`, or the error that names it.
fn find<'t>(
    model: &Path,
    side: Side,
    tensors: &'t [ModelTensor],
    name: &str,
) -> Result<&'t ModelTensor, SignatureError> {
    tensors.iter().find(|t| t.name == name).ok_or_else(|| {
        let found: Vec<String> = tensors.iter().map(|t| format!("`{}`", t.name)).collect();
        SignatureError::Missing {
            model: model.display().to_string(),
            side,
            name: name.to_string(),
            found: found.join(", "),
        }
    })
}

fn shape_error(model: &Path, side: Side, t: &ModelTensor, expected: &str) -> SignatureError {
    SignatureError::Shape {
        model: model.display().to_string(),
        side,
        name: t.name.clone(),
        expected: expected.to_string(),
        found: format!("{:?}", t.shape),
    }
}

fn element_error(model: &Path, side: Side, t: &ModelTensor, expected: &str) -> SignatureError {
    SignatureError::ElementType {
        model: model.display().to_string(),
        side,
        name: t.name.clone(),
        expected: expected.to_string(),
        found: t.element.map_or("not a tensor".into(), |e| format!("{e}")),
    }
}

/// One loaded session and its tensors.
struct Model {
    path: PathBuf,
    session: Session,
    inputs: Vec<ModelTensor>,
    outputs: Vec<ModelTensor>,
}

impl Model {
    fn open(path: PathBuf, runtime: &RuntimeConfig) -> Result<Self, LoadTrackerError> {
        let session = svm_onnx::open_session(&path, runtime)?;
        let (inputs, outputs) = svm_onnx::session_tensors(&session);
        Ok(Self {
            path,
            session,
            inputs,
            outputs,
        })
    }

    /// Runs with `inputs`; the outputs named in `keep`, owned.
    fn run(
        &mut self,
        inputs: Vec<(String, SessionInputValue<'_>)>,
        keep: &[&str],
    ) -> Result<HashMap<String, DynValue>, TrackError> {
        let path = self.path.as_path();
        let mut outputs = self
            .session
            .run(inputs)
            .map_err(|e| InferenceError::run(path, e))?;
        let mut kept = HashMap::new();
        for &name in keep {
            let value = outputs
                .remove(name)
                .ok_or_else(|| InferenceError::output(path, name, "missing from the outputs"))?;
            kept.insert(name.to_string(), value);
        }
        Ok(kept)
    }
}

/// The model's answer for the newest frame: each point's (x, y) in frame pixels and whether
/// the model sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct Tracks {
    /// Per point, frame pixels.
    pub points: Vec<[f32; 2]>,
    /// Per point, visible.
    pub visible: Vec<bool>,
}

/// Runs a recurrent point-tracking export: [`RecurrentRunner::start`] on the query frame,
/// then [`RecurrentRunner::step`] on every later one.
pub struct RecurrentRunner {
    file: TrackerFile,
    names: Conventions,
    step: Model,
    encoder: Option<Model>,
    /// Points per call (the model's N).
    points: usize,
    /// Model input `[h, w]`.
    input_hw: [usize; 2],
    /// Frames per call (1 for `tapir`).
    window: usize,
    /// Step input ← step output, carried.
    state_map: Vec<(String, String)>,
    /// Encoder inputs fed by the query frame's step outputs: (encoder input, step output).
    from_step: Vec<(String, String)>,
    /// Step inputs fed by the encoder's outputs: (encoder output, step input).
    to_step: Vec<(String, String)>,
    /// The carried state, by step input.
    state: HashMap<String, DynValue>,
    /// Inputs fixed for the whole track (the encoder's outputs, the window's queries).
    fixed: HashMap<String, DynValue>,
    /// `window`: the newest frames at input size, planar.
    frames: VecDeque<Vec<f32>>,
    /// Frames since the last run (`window`).
    since_run: usize,
    /// The frame size of the running track.
    frame_wh: [usize; 2],
}

impl RecurrentRunner {
    /// Loads the file at `path` and its models, checking every tensor the file names (a
    /// mismatch names the tensor) and that every step input is fed.
    pub fn load(path: &Path) -> Result<Self, LoadTrackerError> {
        let file = TrackerFile::load(path)?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let runtime = file.runtime_config(path);
        let step = Model::open(dir.join(&file.model), &runtime)?;
        let encoder = match &file.encoder {
            Some(e) => Some(Model::open(dir.join(&e.model), &runtime)?),
            None => None,
        };
        let names = file.conventions();
        let invalid =
            |key: &str, message: String| LoadTrackerError::invalid(FILE_KIND, path, key, message);
        let sp = step.path.clone();

        // The frame: [1, 3, H, W] or [1, T, 3, H, W], float.
        let frame = find(&sp, Side::Input, &step.inputs, &names.frame)?;
        if frame.element != Some(TensorElementType::Float32) {
            return Err(element_error(&sp, Side::Input, frame, "f32").into());
        }
        let (window, hw) = match (file.layout, frame.shape.as_slice()) {
            (TrackerLayout::Tapir, &[b, 3, h, w]) if b <= 1 => (1, [h, w]),
            (TrackerLayout::Window, &[b, t, 3, h, w]) if b <= 1 => {
                (if t > 0 { t as usize } else { file.window }, [h, w])
            }
            (TrackerLayout::Tapir, _) => {
                return Err(shape_error(&sp, Side::Input, frame, "[1, 3, H, W]").into())
            }
            (TrackerLayout::Window, _) => {
                return Err(shape_error(&sp, Side::Input, frame, "[1, T, 3, H, W]").into())
            }
        };
        if file.layout == TrackerLayout::Window && window < 2 {
            return Err(shape_error(&sp, Side::Input, frame, "[1, T, 3, H, W] with T ≥ 2").into());
        }
        let input_hw = [
            if hw[0] > 0 {
                hw[0] as usize
            } else {
                file.input_size[0]
            },
            if hw[1] > 0 {
                hw[1] as usize
            } else {
                file.input_size[1]
            },
        ];

        // The queries: [1, N, 2] on the encoder (tapir) or [1, N, 3] on the step (window).
        let (query_model, query_side) = match &encoder {
            Some(e) => (e, Side::Input),
            None => (&step, Side::Input),
        };
        let queries = find(
            &query_model.path,
            query_side,
            &query_model.inputs,
            &names.queries,
        )?;
        if queries.element != Some(TensorElementType::Float32) {
            return Err(element_error(&query_model.path, query_side, queries, "f32").into());
        }
        let coords = names.query_order.len() as i64;
        let points = match queries.shape.as_slice() {
            &[b, n, c] if b <= 1 && c == coords => {
                if n > 0 {
                    n as usize
                } else {
                    file.points
                }
            }
            _ => {
                let expected = format!("[1, N, {coords}]");
                return Err(shape_error(&query_model.path, query_side, queries, &expected).into());
            }
        };

        // Tracks [.., N, 2] and visibility [.., N] out of the step.
        let tracks = find(&sp, Side::Output, &step.outputs, &names.tracks)?;
        if tracks.element != Some(TensorElementType::Float32) {
            return Err(element_error(&sp, Side::Output, tracks, "f32").into());
        }
        let n_fits = |d: i64| d < 0 || d == points as i64;
        let tracks_fit = match (file.layout, tracks.shape.as_slice()) {
            (TrackerLayout::Tapir, &[_, n, 2]) => n_fits(n),
            (TrackerLayout::Window, &[_, _, n, 2]) => n_fits(n),
            _ => false,
        };
        if !tracks_fit {
            let expected = match file.layout {
                TrackerLayout::Tapir => format!("[1, {points}, 2]"),
                TrackerLayout::Window => format!("[1, T, {points}, 2]"),
            };
            return Err(shape_error(&sp, Side::Output, tracks, &expected).into());
        }
        let visibles = find(&sp, Side::Output, &step.outputs, &names.visibles)?;
        if !matches!(
            visibles.element,
            Some(TensorElementType::Bool | TensorElementType::Float32)
        ) {
            return Err(element_error(&sp, Side::Output, visibles, "bool or f32").into());
        }
        if !visibles.shape.last().is_some_and(|&n| n_fits(n)) {
            let expected = format!("[.., {points}]");
            return Err(shape_error(&sp, Side::Output, visibles, &expected).into());
        }

        // State: each named output feeds an input of the same element type.
        let mut state_map = Vec::new();
        for (output, input) in &file.state {
            let out = find(&sp, Side::Output, &step.outputs, output)
                .map_err(|e| invalid(&format!("state.{output}"), e.to_string()))?;
            let inp = find(&sp, Side::Input, &step.inputs, input)
                .map_err(|e| invalid(&format!("state.{output}"), e.to_string()))?;
            if out.element != inp.element {
                return Err(invalid(
                    &format!("state.{output}"),
                    format!(
                        "output `{output}` is {:?} but input `{input}` is {:?}",
                        out.element, inp.element
                    ),
                ));
            }
            state_map.push((input.clone(), output.clone()));
        }

        // The encoder: fed by the queries and the query frame's step outputs; feeding steps.
        let (mut from_step, mut to_step) = (Vec::new(), Vec::new());
        if let (Some(enc), Some(section)) = (&encoder, &file.encoder) {
            for (input, output) in &section.from_step {
                find(&enc.path, Side::Input, &enc.inputs, input)
                    .map_err(|e| invalid(&format!("encoder.from_step.{input}"), e.to_string()))?;
                find(&sp, Side::Output, &step.outputs, output)
                    .map_err(|e| invalid(&format!("encoder.from_step.{input}"), e.to_string()))?;
                from_step.push((input.clone(), output.clone()));
            }
            for t in &enc.inputs {
                if t.name != names.queries && !section.from_step.contains_key(&t.name) {
                    return Err(invalid(
                        "encoder.from_step",
                        format!(
                            "encoder input `{}` is fed by nothing: name the step output that feeds it",
                            t.name
                        ),
                    ));
                }
            }
            for (output, input) in &section.to_step {
                find(&enc.path, Side::Output, &enc.outputs, output)
                    .map_err(|e| invalid(&format!("encoder.to_step.{output}"), e.to_string()))?;
                find(&sp, Side::Input, &step.inputs, input)
                    .map_err(|e| invalid(&format!("encoder.to_step.{output}"), e.to_string()))?;
                to_step.push((output.clone(), input.clone()));
            }
        }

        // Every step input fed, exactly once.
        for t in &step.inputs {
            let fed = [
                t.name == names.frame,
                file.layout == TrackerLayout::Window && t.name == names.queries,
                state_map.iter().any(|(i, _)| *i == t.name),
                to_step.iter().any(|(_, i)| *i == t.name),
            ];
            match fed.iter().filter(|&&f| f).count() {
                1 => {}
                0 => {
                    return Err(invalid(
                        "state",
                        format!(
                            "step input `{}` is fed by nothing: name the output carried into it in [state] or [encoder.to_step]",
                            t.name
                        ),
                    ))
                }
                _ => {
                    return Err(invalid(
                        "state",
                        format!("step input `{}` is fed twice", t.name),
                    ))
                }
            }
            // A state input must be startable at zero.
            if !fed[0] && !fed[1] {
                zeros(t, file.shapes.get(&t.name), points)
                    .map_err(|e| invalid("shapes", format!("input `{}`: {e}", t.name)))?;
            }
        }
        tracing::info!(
            model = %step.path.display(),
            layout = ?file.layout,
            points,
            input = ?input_hw,
            window,
            state = state_map.len(),
            "point-tracking model loaded"
        );
        Ok(Self {
            file,
            names,
            step,
            encoder,
            from_step,
            points,
            input_hw,
            window,
            state_map,
            to_step,
            state: HashMap::new(),
            fixed: HashMap::new(),
            frames: VecDeque::new(),
            since_run: 0,
            frame_wh: [0, 0],
        })
    }

    /// Points per call.
    pub fn points(&self) -> usize {
        self.points
    }

    /// The model's input `[h, w]`.
    pub fn input_hw(&self) -> [usize; 2] {
        self.input_hw
    }

    /// Frames per call.
    pub fn window(&self) -> usize {
        self.window
    }

    fn input_tensor(&self, name: &str) -> Option<&ModelTensor> {
        self.step.inputs.iter().find(|t| t.name == name)
    }

    /// Zeros for every state input (and, before the encoder ran, the inputs it feeds).
    fn zero_state(&self) -> Result<HashMap<String, DynValue>, TrackError> {
        let mut state = HashMap::new();
        let inputs = self
            .state_map
            .iter()
            .map(|(i, _)| i)
            .chain(self.to_step.iter().map(|(_, i)| i));
        for input in inputs {
            let t = self
                .input_tensor(input)
                .ok_or_else(|| TrackError::Input(format!("no step input `{input}`")))?;
            let z =
                zeros(t, self.file.shapes.get(input), self.points).map_err(TrackError::Input)?;
            state.insert(input.clone(), z);
        }
        Ok(state)
    }

    /// Interleaved RGB8 (`w`×`h`) resized bilinearly to the model's input, planar `[3, h, w]`,
    /// in the file's value range.
    fn planar(&self, rgb: &[u8], w: usize, h: usize) -> Vec<f32> {
        svm_onnx::resize_planar(rgb, w, h, self.input_hw, self.names.value_range)
    }

    /// The query tensor for `points` (frame pixels of a `w`×`h` frame), padded to N with the
    /// first point.
    fn query_tensor(
        &self,
        points: &[[f32; 2]],
        w: usize,
        h: usize,
    ) -> Result<DynValue, TrackError> {
        let [mh, mw] = self.input_hw;
        let order = self.names.query_order;
        let mut data = Vec::with_capacity(self.points * order.len());
        for i in 0..self.points {
            let p = points
                .get(i)
                .or(points.first())
                .copied()
                .unwrap_or([0.0, 0.0]);
            let (mut x, mut y) = (p[0] * mw as f32 / w as f32, p[1] * mh as f32 / h as f32);
            if self.names.query_scale == Scale::Unit {
                (x, y) = (x / mw as f32, y / mh as f32);
            }
            match order {
                QueryOrder::Yx => data.extend([y, x]),
                QueryOrder::Xy => data.extend([x, y]),
                QueryOrder::Tyx => data.extend([0.0, y, x]),
                QueryOrder::Txy => data.extend([0.0, x, y]),
            }
        }
        let shape = vec![1i64, self.points as i64, order.len() as i64];
        Tensor::from_array((shape, data))
            .map(|t| t.into_dyn())
            .map_err(|e| TrackError::Input(e.to_string()))
    }

    fn frame_value(&self, frames: &[&Vec<f32>]) -> Result<DynValue, TrackError> {
        let [mh, mw] = self.input_hw;
        let shape: Vec<i64> = match self.file.layout {
            TrackerLayout::Tapir => vec![1, 3, mh as i64, mw as i64],
            TrackerLayout::Window => vec![1, frames.len() as i64, 3, mh as i64, mw as i64],
        };
        let data: Vec<f32> = frames.iter().flat_map(|f| f.iter().copied()).collect();
        Tensor::from_array((shape, data))
            .map(|t| t.into_dyn())
            .map_err(|e| TrackError::Input(e.to_string()))
    }

    /// Starts a track of `points` (frame pixels) on interleaved RGB8 `rgb` (`w`×`h`): the
    /// state back to zero; `tapir` runs the step and the encoder on this frame for the query
    /// features.
    pub fn start(
        &mut self,
        rgb: &[u8],
        w: usize,
        h: usize,
        points: &[[f32; 2]],
    ) -> Result<(), TrackError> {
        self.frame_wh = [w, h];
        self.state = self.zero_state()?;
        self.fixed.clear();
        self.frames.clear();
        self.since_run = 0;
        let planar = self.planar(rgb, w, h);
        let queries = self.query_tensor(points, w, h)?;
        match self.file.layout {
            TrackerLayout::Tapir => {
                let frame = self.frame_value(&[&planar])?;
                let keep: Vec<&str> = self.from_step.iter().map(|(_, o)| o.as_str()).collect();
                let mut inputs: Vec<(String, SessionInputValue<'_>)> =
                    vec![(self.names.frame.clone(), frame.into())];
                for (name, value) in &self.state {
                    inputs.push((name.clone(), value.into()));
                }
                let grids = self.step.run(inputs, &keep)?;
                let mut inputs: Vec<(String, SessionInputValue<'_>)> =
                    vec![(self.names.queries.clone(), queries.into())];
                for (input, output) in &self.from_step {
                    let value = grids.get(output).ok_or_else(|| {
                        TrackError::Input(format!("step output `{output}` missing"))
                    })?;
                    inputs.push((input.clone(), value.into()));
                }
                let keep: Vec<&str> = self.to_step.iter().map(|(o, _)| o.as_str()).collect();
                let encoder = self
                    .encoder
                    .as_mut()
                    .ok_or_else(|| TrackError::Input("layout `tapir` without an encoder".into()))?;
                let mut encoded = encoder.run(inputs, &keep)?;
                for (output, input) in &self.to_step {
                    if let Some(value) = encoded.remove(output) {
                        self.state.remove(input);
                        self.fixed.insert(input.clone(), value);
                    }
                }
            }
            TrackerLayout::Window => {
                self.fixed.insert(self.names.queries.clone(), queries);
                self.frames.push_back(planar);
            }
        }
        Ok(())
    }

    /// Tracks on the next frame: the points' positions in frame pixels and their visibility,
    /// or `None` on a `window` frame between runs.
    pub fn step(&mut self, rgb: &[u8], w: usize, h: usize) -> Result<Option<Tracks>, TrackError> {
        if [w, h] != self.frame_wh {
            return Err(TrackError::Input(format!(
                "frame is {w}×{h}, the track started on {}×{}",
                self.frame_wh[0], self.frame_wh[1]
            )));
        }
        let planar = self.planar(rgb, w, h);
        let frame = match self.file.layout {
            TrackerLayout::Tapir => self.frame_value(&[&planar])?,
            TrackerLayout::Window => {
                if self.frames.len() == self.window {
                    self.frames.pop_front();
                }
                self.frames.push_back(planar);
                self.since_run += 1;
                if self.since_run < self.file.stride {
                    return Ok(None);
                }
                self.since_run = 0;
                // Too short a history repeats its oldest frame (the query frame) in front.
                let mut window: Vec<&Vec<f32>> = self.frames.iter().collect();
                while window.len() < self.window {
                    window.insert(0, window[0]);
                }
                self.frame_value(&window)?
            }
        };
        let mut keep: Vec<&str> = vec![&self.names.tracks, &self.names.visibles];
        keep.extend(self.state_map.iter().map(|(_, o)| o.as_str()));
        let mut inputs: Vec<(String, SessionInputValue<'_>)> =
            vec![(self.names.frame.clone(), frame.into())];
        for (name, value) in self.state.iter().chain(self.fixed.iter()) {
            inputs.push((name.clone(), value.into()));
        }
        let mut out = self.step.run(inputs, &keep)?;
        let tracks = self.decode(&out)?;
        for (input, output) in &self.state_map {
            if let Some(value) = out.remove(output) {
                self.state.insert(input.clone(), value);
            }
        }
        Ok(Some(tracks))
    }

    /// The newest frame's tracks and visibility out of the step's outputs.
    fn decode(&self, out: &HashMap<String, DynValue>) -> Result<Tracks, TrackError> {
        let n = self.points;
        let output_error = |tensor: &str, message: String| {
            TrackError::from(InferenceError::output(&self.step.path, tensor, message))
        };
        let tracks_name = &self.names.tracks;
        let (_, data) = out
            .get(tracks_name)
            .ok_or_else(|| output_error(tracks_name, "missing".into()))?
            .try_extract_tensor::<f32>()
            .map_err(|e| output_error(tracks_name, e.to_string()))?;
        if data.len() < 2 * n {
            return Err(output_error(
                tracks_name,
                format!("{} values, expected at least {}", data.len(), 2 * n),
            ));
        }
        // The newest frame is the last row (`window`), the only one (`tapir`).
        let newest = &data[data.len() - 2 * n..];
        let [mh, mw] = self.input_hw;
        let [w, h] = self.frame_wh;
        let points = newest
            .chunks_exact(2)
            .map(|c| {
                let (mut x, mut y) = match self.names.track_order {
                    PointOrder::Xy => (c[0], c[1]),
                    PointOrder::Yx => (c[1], c[0]),
                };
                if self.names.track_scale == Scale::Unit {
                    (x, y) = (x * mw as f32, y * mh as f32);
                }
                [x * w as f32 / mw as f32, y * h as f32 / mh as f32]
            })
            .collect();
        let vis_name = &self.names.visibles;
        let value = out
            .get(vis_name)
            .ok_or_else(|| output_error(vis_name, "missing".into()))?;
        let visible: Vec<bool> = match value.try_extract_tensor::<bool>() {
            Ok((_, v)) if v.len() >= n => v[v.len() - n..].to_vec(),
            Ok((_, v)) => {
                return Err(output_error(
                    vis_name,
                    format!("{} values, expected {n}", v.len()),
                ))
            }
            Err(_) => {
                let (_, v) = value
                    .try_extract_tensor::<f32>()
                    .map_err(|e| output_error(vis_name, e.to_string()))?;
                if v.len() < n {
                    return Err(output_error(
                        vis_name,
                        format!("{} values, expected {n}", v.len()),
                    ));
                }
                v[v.len() - n..]
                    .iter()
                    .map(|&p| p > self.file.visible_threshold)
                    .collect()
            }
        };
        Ok(Tracks { points, visible })
    }
}

/// Tracks one clicked target with a [`RecurrentRunner`], as [`crate::tracker::PointTracker`]
/// does with LK.
pub struct OnnxPointTracker {
    runner: RecurrentRunner,
    params: TrackerParams,
    /// The tracked points (frame pixels): the click first.
    points: Vec<[f32; 2]>,
    /// Each point seen on the last frame.
    seen: Vec<bool>,
    target: [f32; 2],
}

impl OnnxPointTracker {
    /// Loads the tracker file at `path` (see [`RecurrentRunner::load`]).
    pub fn load(path: &Path, params: TrackerParams) -> Result<Self, LoadTrackerError> {
        Ok(Self {
            runner: RecurrentRunner::load(path)?,
            params,
            points: Vec::new(),
            seen: Vec::new(),
            target: [0.0, 0.0],
        })
    }

    /// The runner.
    pub fn runner(&self) -> &RecurrentRunner {
        &self.runner
    }

    /// The tracked points (frame pixels), the click first.
    pub fn points(&self) -> &[[f32; 2]] {
        &self.points
    }

    /// The target pixel.
    pub fn target(&self) -> [f32; 2] {
        self.target
    }

    /// Moves the target (a refined click); the points stay.
    pub fn move_target(&mut self, to: [f32; 2]) {
        self.target = to;
    }

    /// The target lies on the gripper mask.
    pub fn target_in_mask(&self, mask: &[u8]) -> bool {
        let [w, h] = self.runner.frame_wh;
        pixel_in_mask(mask, w, h, self.target)
    }

    /// Starts at `click` on interleaved RGB8 `rgb` (`w`×`h`): the click and up to
    /// `params.points` points around it (a sunflower pattern in the disc of
    /// `params.radius_px`), off the gripper `mask` and, given depth, on the clicked surface.
    pub fn start(
        &mut self,
        rgb: &[u8],
        w: usize,
        h: usize,
        click: [f32; 2],
        mask: Option<&[u8]>,
        depth: Option<Depth<'_>>,
    ) -> Result<(), TrackError> {
        let budget = self
            .params
            .points
            .min(self.runner.points().saturating_sub(1));
        self.points = vec![click];
        let click_z = depth.and_then(|d| d.median_at(click));
        let candidates = 4 * budget.max(1);
        for k in 1..=candidates {
            if self.points.len() > budget {
                break;
            }
            let r = self.params.radius_px * (k as f32 / candidates as f32).sqrt();
            let angle = k as f32 * 2.399_963; // the golden angle: an even spread
            let p = [click[0] + r * angle.cos(), click[1] + r * angle.sin()];
            if p[0] < 0.0 || p[1] < 0.0 || p[0] > (w - 1) as f32 || p[1] > (h - 1) as f32 {
                continue;
            }
            if mask.is_some_and(|m| pixel_in_mask(m, w, h, p)) {
                continue;
            }
            let i = p[1].round() as usize * w + p[0].round() as usize;
            let off_surface = match (click_z, depth.and_then(|d| d.at_index(i))) {
                (Some(zc), Some(z)) => (z - zc).abs() > self.params.same_surface_m,
                (Some(_), None) => true,
                _ => false,
            };
            if !off_surface {
                self.points.push(p);
            }
        }
        self.seen = vec![true; self.points.len()];
        self.target = click;
        self.runner.start(rgb, w, h, &self.points)
    }

    /// Moves the target on to the next frame by the median motion of the points the model
    /// sees off the gripper mask; `None` on a frame the model does not run on.
    pub fn update(
        &mut self,
        rgb: &[u8],
        w: usize,
        h: usize,
        mask: Option<&[u8]>,
    ) -> Result<Option<TrackUpdate>, TrackError> {
        let Some(tracks) = self.runner.step(rgb, w, h)? else {
            return Ok(None);
        };
        let real = self.points.len();
        let masked = |p: [f32; 2]| mask.is_some_and(|m| pixel_in_mask(m, w, h, p));
        // (previous, current) of each point seen on both frames, off the mask.
        let mut moved = Vec::with_capacity(real);
        let mut seen = Vec::with_capacity(real);
        for i in 0..real {
            let p = tracks.points[i];
            let inside = p[0] >= 0.0 && p[1] >= 0.0 && p[0] < w as f32 && p[1] < h as f32;
            let visible = tracks.visible[i] && inside && !masked(p);
            if visible && self.seen[i] {
                moved.push((self.points[i], p));
            }
            seen.push(visible);
        }
        // The KLT tracker's Median Flow and its inlier rule.
        let flow = median_flow(&moved, self.target, &self.params);
        let inliers = flow.inliers.len();
        let enough = inliers >= self.params.needed_inliers(real);
        if enough {
            self.target = flow.target;
        }
        self.points = tracks.points[..real].to_vec();
        self.seen = seen;
        let occluded = masked(self.target)
            || (!enough && mask.is_some_and(|m| near_mask(m, w, h, self.target)));
        Ok(Some(TrackUpdate {
            target: self.target,
            inliers,
            lost: !enough && !occluded,
            occluded,
            scene_inliers: 0,
            from_scene_motion: false,
        }))
    }
}
