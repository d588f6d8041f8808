//! ONNX Runtime for the SVM stages.
//!
//! - [`init`]: the one ort environment of a process, with ONNX Runtime's shared library loaded
//!   at run time (`ort`'s `load-dynamic`): from [`RuntimeConfig::library`], else
//!   `ORT_DYLIB_PATH`, else the copy `scripts/setup-ort.sh` extracts from the `onnxruntime`
//!   wheel into `.ort/lib/` of this workspace.
//! - [`open_session`]: a session on the configured execution provider (CPU, or CUDA /
//!   TensorRT behind the cargo features `cuda` / `tensorrt`, registered so that a missing GPU
//!   is an error rather than a silent fall back to the CPU).
//! - [`check_signature`]: the model's inputs and outputs against the names, element types and
//!   shapes a stage expects, so a wrong export is refused when the stage starts, naming the
//!   tensor.
//! - [`RuntimeSection`]: the `[runtime]` table every model file (detector, inpainter) shares,
//!   [`read_model_file`] and [`LoadModelFileError`]: reading such a file and why loading it
//!   failed, and [`output_tensor`]: one named output of a run, typed, or an [`InferenceError`]
//!   naming it.

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

pub use ort;
use ort::environment::Environment;
use ort::session::Session;
pub use ort::value::TensorElementType;
use ort::value::ValueType;

/// The ONNX Runtime release the project is built and tested against (`ort` 2.0.0-rc.15 needs
/// the 1.31 API).
pub const ONNXRUNTIME_VERSION: &str = "1.31.1";

/// Where `scripts/setup-ort.sh` puts the library, relative to the checkout.
pub const SETUP_LIBRARY: &str = ".ort/lib/libonnxruntime.so.1.31.1";

/// The checkout's own copy of the library (see [`SETUP_LIBRARY`]), found from the executable
/// or the working directory (`svm-paths`).
pub fn setup_library_path() -> PathBuf {
    svm_paths::shipped(SETUP_LIBRARY)
}

/// Which execution provider runs the sessions.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Provider {
    /// ONNX Runtime's CPU provider.
    #[default]
    Cpu,
    /// NVIDIA CUDA (cargo feature `cuda`).
    Cuda {
        /// The GPU.
        device_id: i32,
    },
    /// NVIDIA TensorRT (cargo feature `tensorrt`).
    TensorRt {
        /// The GPU.
        device_id: i32,
    },
}

impl std::str::FromStr for Provider {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "cpu" => Ok(Provider::Cpu),
            "cuda" => Ok(Provider::Cuda { device_id: 0 }),
            "tensorrt" => Ok(Provider::TensorRt { device_id: 0 }),
            other => Err(format!(
                "unknown execution provider `{other}`; providers: cpu, cuda, tensorrt"
            )),
        }
    }
}

impl fmt::Display for Provider {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Provider::Cpu => f.write_str("cpu"),
            Provider::Cuda { device_id } => write!(f, "cuda:{device_id}"),
            Provider::TensorRt { device_id } => write!(f, "tensorrt:{device_id}"),
        }
    }
}

/// How the process runs ONNX models.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RuntimeConfig {
    /// `libonnxruntime.so`; `None`: `ORT_DYLIB_PATH`, then [`setup_library_path`].
    pub library: Option<PathBuf>,
    /// Which execution provider runs the sessions.
    pub provider: Provider,
    /// Threads of one operator (ONNX Runtime's intra-op pool); 0 lets ONNX Runtime choose.
    pub intra_threads: usize,
}

/// Why the runtime could not start.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the `#[error]` messages say what each variant means
pub enum InitError {
    #[error("ONNX Runtime library not found at {path} ({origin}); run `scripts/setup-ort.sh` (it extracts libonnxruntime.so.{ONNXRUNTIME_VERSION} from the onnxruntime {ONNXRUNTIME_VERSION} wheel on PyPI into .ort/lib), or point ORT_DYLIB_PATH or the config key `runtime.library` at a libonnxruntime.so of version 1.31 or newer")]
    LibraryMissing { path: PathBuf, origin: &'static str },
    #[error("cannot load the ONNX Runtime library {path}: {message}")]
    Load { path: PathBuf, message: String },
    #[error("cannot create the ONNX Runtime environment: {0}")]
    Environment(String),
    #[error("the ONNX Runtime of this process was already started with {existing:?}; a process has one environment")]
    AlreadyStarted { existing: Box<RuntimeConfig> },
}

/// The library [`init`] would load, and where that choice came from.
pub fn resolve_library(config: &RuntimeConfig) -> (PathBuf, &'static str) {
    if let Some(p) = &config.library {
        return (p.clone(), "runtime.library");
    }
    match std::env::var_os("ORT_DYLIB_PATH") {
        Some(p) if !p.is_empty() => (PathBuf::from(p), "ORT_DYLIB_PATH"),
        _ => (setup_library_path(), "the checkout's .ort/lib"),
    }
}

struct Runtime {
    environment: Environment,
    config: RuntimeConfig,
}

static RUNTIME: OnceLock<Runtime> = OnceLock::new();

/// Starts the process's ONNX Runtime (once; later calls with the same config return it).
pub fn init(config: &RuntimeConfig) -> Result<&'static Environment, InitError> {
    if let Some(rt) = RUNTIME.get() {
        if rt.config != *config {
            return Err(InitError::AlreadyStarted {
                existing: Box::new(rt.config.clone()),
            });
        }
        return Ok(&rt.environment);
    }
    let (path, origin) = resolve_library(config);
    if !path.is_file() {
        return Err(InitError::LibraryMissing { path, origin });
    }
    let builder = ort::init_from(&path).map_err(|e| InitError::Load {
        path: path.clone(),
        message: e.to_string(),
    })?;
    let environment = builder
        .with_name("svm")
        .build()
        .map_err(|e| InitError::Environment(e.to_string()))?;
    tracing::info!(library = %path.display(), provider = %config.provider, "ONNX Runtime started");
    let rt = RUNTIME.get_or_init(|| Runtime {
        environment,
        config: config.clone(),
    });
    Ok(&rt.environment)
}

/// Why a model could not be opened.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the `#[error]` messages say what each variant means
pub enum OpenSessionError {
    #[error("model {path} not found")]
    Missing { path: PathBuf },
    #[error(transparent)]
    Runtime(#[from] InitError),
    #[error("{path}: execution provider {provider} could not be registered: {message}")]
    Provider {
        path: PathBuf,
        provider: Provider,
        message: String,
    },
    #[error("{path}: execution provider {provider} needs svm-onnx built with the cargo feature `{feature}`")]
    ProviderNotBuilt {
        path: PathBuf,
        provider: Provider,
        feature: &'static str,
    },
    #[error("{path}: ONNX Runtime refused the model: {message}")]
    Model { path: PathBuf, message: String },
}

/// Opens `path` on the process's runtime (started with `config` if it was not yet).
pub fn open_session(path: &Path, config: &RuntimeConfig) -> Result<Session, OpenSessionError> {
    if !path.is_file() {
        return Err(OpenSessionError::Missing {
            path: path.to_path_buf(),
        });
    }
    let environment = init(config)?;
    let model_error = |message: String| OpenSessionError::Model {
        path: path.to_path_buf(),
        message,
    };
    let mut builder = Session::builder(environment).map_err(|e| model_error(e.to_string()))?;
    if config.intra_threads > 0 {
        builder = builder
            .with_intra_threads(config.intra_threads)
            .map_err(|e| model_error(e.to_string()))?;
    }
    builder = register_provider(builder, path, config.provider)?;
    builder
        .commit_from_file(path)
        .map_err(|e| model_error(e.to_string()))
}

#[allow(unused_variables)]
fn register_provider(
    builder: ort::session::builder::SessionBuilder,
    path: &Path,
    provider: Provider,
) -> Result<ort::session::builder::SessionBuilder, OpenSessionError> {
    let registration_error =
        |e: ort::Error<ort::session::builder::SessionBuilder>| OpenSessionError::Provider {
            path: path.to_path_buf(),
            provider,
            message: e.to_string(),
        };
    match provider {
        Provider::Cpu => Ok(builder),
        #[cfg(feature = "cuda")]
        Provider::Cuda { device_id } => builder
            .with_execution_providers([ort::ep::CUDA::default()
                .with_device_id(device_id)
                .build()
                .error_on_failure()])
            .map_err(registration_error),
        #[cfg(not(feature = "cuda"))]
        Provider::Cuda { .. } => Err(OpenSessionError::ProviderNotBuilt {
            path: path.to_path_buf(),
            provider,
            feature: "cuda",
        }),
        #[cfg(feature = "tensorrt")]
        Provider::TensorRt { device_id } => builder
            .with_execution_providers([ort::ep::TensorRT::default()
                .with_device_id(device_id)
                .build()
                .error_on_failure()])
            .map_err(registration_error),
        #[cfg(not(feature = "tensorrt"))]
        Provider::TensorRt { .. } => Err(OpenSessionError::ProviderNotBuilt {
            path: path.to_path_buf(),
            provider,
            feature: "tensorrt",
        }),
    }
}

/// `[runtime]` of a model file (`config/detectors/*.toml`, `config/inpainters/*.toml`).
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RuntimeSection {
    /// libonnxruntime.so, relative to the model file; empty: `ORT_DYLIB_PATH`, then `.ort/lib`
    /// of the workspace.
    pub library: String,
    /// `cpu`, `cuda` or `tensorrt`.
    pub provider: String,
    /// ONNX Runtime's intra-op threads (1: six processes share the cores).
    pub intra_threads: usize,
}

impl Default for RuntimeSection {
    fn default() -> Self {
        Self {
            library: String::new(),
            provider: "cpu".into(),
            intra_threads: 1,
        }
    }
}

impl RuntimeSection {
    /// The runtime this section asks for, its library relative to `file` (the model file it
    /// is part of); the error is the `provider` key's.
    pub fn config(&self, file: &Path) -> Result<RuntimeConfig, String> {
        let base = file.parent().unwrap_or(Path::new("."));
        Ok(RuntimeConfig {
            library: (!self.library.is_empty()).then(|| base.join(&self.library)),
            provider: self.provider.parse()?,
            intra_threads: self.intra_threads,
        })
    }
}

/// Why a model file (a TOML file naming an ONNX model: a detector or inpainter file) and its
/// model could not be loaded. `kind` names the file's kind (`detector file`, …).
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the `#[error]` messages say what each variant means
pub enum LoadModelFileError {
    #[error("cannot read {kind} {path}")]
    Read {
        kind: &'static str,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{kind} {path}: {message}")]
    Parse {
        kind: &'static str,
        path: PathBuf,
        message: String,
    },
    #[error("{kind} {path}: key `{key}`: {message}")]
    Invalid {
        kind: &'static str,
        path: PathBuf,
        key: String,
        message: String,
    },
    #[error(transparent)]
    Session(#[from] OpenSessionError),
    #[error(transparent)]
    Signature(#[from] SignatureError),
}

impl LoadModelFileError {
    /// Key `key` of the `kind` at `path` is wrong.
    pub fn invalid(kind: &'static str, path: &Path, key: &str, message: impl Into<String>) -> Self {
        Self::Invalid {
            kind,
            path: path.to_path_buf(),
            key: key.into(),
            message: message.into(),
        }
    }
}

/// Reads and parses the `kind` at `path` (TOML); checking its values is the caller's.
pub fn read_model_file<T: serde::de::DeserializeOwned>(
    kind: &'static str,
    path: &Path,
) -> Result<T, LoadModelFileError> {
    let text = std::fs::read_to_string(path).map_err(|source| LoadModelFileError::Read {
        kind,
        path: path.to_path_buf(),
        source,
    })?;
    toml::from_str(&text).map_err(|e| LoadModelFileError::Parse {
        kind,
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Why one run of a model failed: the run itself, or one of its outputs (every stage's
/// model errors, the model's path in each).
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the `#[error]` messages say what each variant means
pub enum InferenceError {
    #[error("{path}: inference failed: {message}")]
    Run { path: PathBuf, message: String },
    #[error("{path}: output `{tensor}`: {message}")]
    Output {
        path: PathBuf,
        tensor: String,
        message: String,
    },
}

impl InferenceError {
    /// The run of the model at `path` failed.
    pub fn run(path: &Path, error: impl fmt::Display) -> Self {
        Self::Run {
            path: path.to_path_buf(),
            message: error.to_string(),
        }
    }

    /// Output `tensor` of the model at `path` is wrong.
    pub fn output(path: &Path, tensor: &str, message: impl Into<String>) -> Self {
        Self::Output {
            path: path.to_path_buf(),
            tensor: tensor.to_string(),
            message: message.into(),
        }
    }
}

/// The output `name` of a run of the model at `model` as a typed slice with its shape,
/// borrowed from the outputs; the error names the tensor.
pub fn output_tensor<'o, T: ort::value::PrimitiveTensorElementType>(
    outputs: &'o ort::session::SessionOutputs<'_>,
    model: &Path,
    name: &str,
) -> Result<(&'o [i64], &'o [T]), InferenceError> {
    let value = outputs
        .get(name)
        .ok_or_else(|| InferenceError::output(model, name, "missing from the outputs"))?;
    let (shape, data) = value
        .try_extract_tensor::<T>()
        .map_err(|e| InferenceError::output(model, name, e.to_string()))?;
    Ok((&shape[..], data))
}

/// One dimension of an expected tensor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dim {
    /// Exactly this size (a dynamic dimension of the model also passes).
    Fixed(i64),
    /// Any size, fixed or dynamic.
    Any,
}

/// A tensor a stage expects of a model.
#[derive(Clone, Debug, PartialEq)]
pub struct TensorSpec {
    /// The tensor's name in the model.
    pub name: String,
    /// Its element type.
    pub element: TensorElementType,
    /// Its dimensions.
    pub dims: Vec<Dim>,
}

impl TensorSpec {
    /// A tensor named `name` of `element`s with `dims`.
    pub fn new(name: impl Into<String>, element: TensorElementType, dims: &[Dim]) -> Self {
        Self {
            name: name.into(),
            element,
            dims: dims.to_vec(),
        }
    }
}

fn dims_text(dims: &[Dim]) -> String {
    let parts: Vec<String> = dims
        .iter()
        .map(|d| match d {
            Dim::Fixed(n) => n.to_string(),
            Dim::Any => "?".into(),
        })
        .collect();
    format!("[{}]", parts.join(", "))
}

fn shape_text(shape: &[i64]) -> String {
    let parts: Vec<String> = shape
        .iter()
        .map(|&d| if d < 0 { "?".into() } else { d.to_string() })
        .collect();
    format!("[{}]", parts.join(", "))
}

/// Inputs or outputs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// A model input.
    Input,
    /// A model output.
    Output,
}

impl fmt::Display for Side {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Side::Input => "input",
            Side::Output => "output",
        })
    }
}

/// How a model differs from what the stage expects.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[allow(missing_docs)] // the `#[error]` messages say what each variant means
pub enum SignatureError {
    #[error("{model}: no {side} tensor `{name}` (the model's {side}s: {found})")]
    Missing {
        model: String,
        side: Side,
        name: String,
        found: String,
    },
    #[error("{model}: {side} tensor `{name}` is {found}, expected {expected}")]
    ElementType {
        model: String,
        side: Side,
        name: String,
        expected: String,
        found: String,
    },
    #[error("{model}: {side} tensor `{name}` has shape {found}, expected {expected}")]
    Shape {
        model: String,
        side: Side,
        name: String,
        expected: String,
        found: String,
    },
    #[error("{model}: {side} `{name}` is not a tensor")]
    NotTensor {
        model: String,
        side: Side,
        name: String,
    },
}

/// A model tensor as the stage sees it: name, element type, shape (-1 = dynamic).
#[derive(Clone, Debug, PartialEq)]
pub struct ModelTensor {
    /// The tensor's name.
    pub name: String,
    /// Its element type (`None` for a non-tensor value).
    pub element: Option<TensorElementType>,
    /// Its shape (-1: dynamic).
    pub shape: Vec<i64>,
}

/// The inputs and outputs of an open session.
pub fn session_tensors(session: &Session) -> (Vec<ModelTensor>, Vec<ModelTensor>) {
    let list = |outlets: &[ort::value::Outlet]| {
        outlets
            .iter()
            .map(|o| match o.dtype() {
                ValueType::Tensor { ty, shape, .. } => ModelTensor {
                    name: o.name().to_string(),
                    element: Some(*ty),
                    shape: shape.to_vec(),
                },
                _ => ModelTensor {
                    name: o.name().to_string(),
                    element: None,
                    shape: Vec::new(),
                },
            })
            .collect()
    };
    (list(session.inputs()), list(session.outputs()))
}

/// Checks `found` (one side of a model) against `expected`; returns the model's shape of each
/// expected tensor, in order.
pub fn check_tensors(
    model: &str,
    side: Side,
    expected: &[TensorSpec],
    found: &[ModelTensor],
) -> Result<Vec<Vec<i64>>, SignatureError> {
    let mut shapes = Vec::with_capacity(expected.len());
    for spec in expected {
        let Some(t) = found.iter().find(|t| t.name == spec.name) else {
            let names: Vec<String> = found
                .iter()
                .map(|t| format!("`{}` {}", t.name, shape_text(&t.shape)))
                .collect();
            return Err(SignatureError::Missing {
                model: model.into(),
                side,
                name: spec.name.clone(),
                found: names.join(", "),
            });
        };
        let Some(element) = t.element else {
            return Err(SignatureError::NotTensor {
                model: model.into(),
                side,
                name: spec.name.clone(),
            });
        };
        if element != spec.element {
            return Err(SignatureError::ElementType {
                model: model.into(),
                side,
                name: spec.name.clone(),
                expected: format!("{}", spec.element),
                found: format!("{element}"),
            });
        }
        let fits = t.shape.len() == spec.dims.len()
            && t.shape.iter().zip(&spec.dims).all(|(&d, s)| match s {
                Dim::Any => true,
                Dim::Fixed(n) => d < 0 || d == *n,
            });
        if !fits {
            return Err(SignatureError::Shape {
                model: model.into(),
                side,
                name: spec.name.clone(),
                expected: dims_text(&spec.dims),
                found: shape_text(&t.shape),
            });
        }
        shapes.push(t.shape.clone());
    }
    Ok(shapes)
}

/// The shapes of the expected inputs and outputs, or the first mismatch.
pub type Signature = (Vec<Vec<i64>>, Vec<Vec<i64>>);

/// Checks an open session against the expected inputs and outputs.
pub fn check_signature(
    model: &Path,
    session: &Session,
    inputs: &[TensorSpec],
    outputs: &[TensorSpec],
) -> Result<Signature, SignatureError> {
    let name = model.display().to_string();
    let (found_in, found_out) = session_tensors(session);
    Ok((
        check_tensors(&name, Side::Input, inputs, &found_in)?,
        check_tensors(&name, Side::Output, outputs, &found_out)?,
    ))
}

/// Interleaved RGB8 `w`×`h` resized bilinearly (pixel centres at +0.5) to planar
/// `[3, out_h, out_w]`, 0 and 255 mapped to `range[0]` and `range[1]`: the frame input of the
/// point trackers, and of the datasets their models are trained on (one function, so that
/// training and the stage see the same pixels).
pub fn resize_planar(
    rgb: &[u8],
    w: usize,
    h: usize,
    out_hw: [usize; 2],
    range: [f32; 2],
) -> Vec<f32> {
    let [mh, mw] = out_hw;
    let [lo, hi] = range;
    let gain = (hi - lo) / 255.0;
    let (sx, sy) = (w as f32 / mw as f32, h as f32 / mh as f32);
    let mut out = vec![0.0f32; 3 * mw * mh];
    for v in 0..mh {
        let fy = ((v as f32 + 0.5) * sy - 0.5).clamp(0.0, (h - 1) as f32);
        let (y0, ty) = (fy as usize, fy.fract());
        let y1 = (y0 + 1).min(h - 1);
        for u in 0..mw {
            let fx = ((u as f32 + 0.5) * sx - 0.5).clamp(0.0, (w - 1) as f32);
            let (x0, tx) = (fx as usize, fx.fract());
            let x1 = (x0 + 1).min(w - 1);
            for c in 0..3 {
                let p = |x: usize, y: usize| rgb[3 * (y * w + x) + c] as f32;
                let value = (p(x0, y0) * (1.0 - tx) + p(x1, y0) * tx) * (1.0 - ty)
                    + (p(x0, y1) * (1.0 - tx) + p(x1, y1) * tx) * ty;
                out[c * mw * mh + v * mw + u] = lo + gain * value;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tensor(name: &str, shape: &[i64]) -> ModelTensor {
        ModelTensor {
            name: name.into(),
            element: Some(TensorElementType::Float32),
            shape: shape.to_vec(),
        }
    }

    #[test]
    fn signature_names_the_wrong_tensor() {
        let expected = [TensorSpec::new(
            "images",
            TensorElementType::Float32,
            &[Dim::Fixed(1), Dim::Fixed(3), Dim::Any, Dim::Any],
        )];
        let ok = check_tensors(
            "m",
            Side::Input,
            &expected,
            &[tensor("images", &[1, 3, 320, 320])],
        );
        assert_eq!(ok, Ok(vec![vec![1, 3, 320, 320]]));
        let dynamic = check_tensors(
            "m",
            Side::Input,
            &expected,
            &[tensor("images", &[-1, 3, -1, -1])],
        );
        assert!(dynamic.is_ok());
        let renamed = check_tensors(
            "m",
            Side::Input,
            &expected,
            &[tensor("input", &[1, 3, 320, 320])],
        );
        let msg = renamed.unwrap_err().to_string();
        assert!(msg.contains("`images`") && msg.contains("`input`"), "{msg}");
        let wrong = check_tensors(
            "m",
            Side::Input,
            &expected,
            &[tensor("images", &[1, 1, 320, 320])],
        );
        let msg = wrong.unwrap_err().to_string();
        assert!(
            msg.contains("[1, 1, 320, 320]") && msg.contains("[1, 3, ?, ?]"),
            "{msg}"
        );
        let mut int = tensor("images", &[1, 3, 320, 320]);
        int.element = Some(TensorElementType::Int64);
        let msg = check_tensors("m", Side::Input, &expected, &[int])
            .unwrap_err()
            .to_string();
        assert!(msg.contains("is i64, expected f32"), "{msg}");
    }

    #[test]
    fn resizing_keeps_a_flat_image_flat_and_maps_the_range() {
        let rgb = vec![255u8; 3 * 8 * 6];
        let out = resize_planar(&rgb, 8, 6, [3, 4], [-1.0, 1.0]);
        assert_eq!(out.len(), 3 * 3 * 4);
        assert!(out.iter().all(|&v| (v - 1.0).abs() < 1e-6));
        // A left-to-right ramp halves to every other pixel's mean.
        let ramp: Vec<u8> = (0..4u8).flat_map(|x| [x * 10; 3]).collect();
        let half = resize_planar(&ramp, 4, 1, [1, 2], [0.0, 255.0]);
        assert_eq!(&half[..2], &[5.0, 25.0]);
    }

    #[test]
    fn a_missing_library_gives_the_setup_hint() {
        let config = RuntimeConfig {
            library: Some(PathBuf::from("/nonexistent/libonnxruntime.so")),
            ..Default::default()
        };
        let msg = match init(&config) {
            Err(e) => e.to_string(),
            Ok(_) => panic!("a missing library must not start"),
        };
        assert!(msg.contains("scripts/setup-ort.sh"), "{msg}");
        assert!(msg.contains("/nonexistent/libonnxruntime.so"), "{msg}");
    }
}
