//! The semantic localizer (`detector:onnx`): an ONNX detector export, its decoder, NMS and the
//! paper's rule that the detection nearest the image centre is the target.
//!
//! Four export layouts are decoded:
//! - [`Layout::Yolo`] — Ultralytics YOLOv8/YOLO11 and YOLO-World with baked-in classes: input
//!   `[1, 3, S, S]` float32 RGB in [0, 1] on a letterboxed image (gray 114), output
//!   `[1, 4 + nc, N]` with cx, cy, w, h in input pixels and per-class scores. The 2D point is the
//!   box centre.
//! - [`Layout::Detic`] — Detectron2/Detic instance segmentation (e.g. the LVIS export, where
//!   `handle` is class 540 and `knob` 617): input `[3, H, W]` float32 in 0–255 (BGR by
//!   default; the model normalises), outputs boxes `[N, 4]` (x0, y0, x1, y1 in input pixels),
//!   scores `[N]`, classes `[N]` int64 and masks `[N, 1, M, M]` per-box mask probabilities. The
//!   2D point is the mask's centre, as in the paper.
//! - [`Layout::YoloWorld`] — YOLO-World with text features given at run time (a JSON file of
//!   CLIP embeddings next to the model, so a new label needs no re-export), and
//!   [`Layout::Owlv2`] — OWLv2 with pre-tokenised queries in the detector file. See
//!   [`crate::open_vocabulary`].
//!
//! A TOML file describes a detector (see `config/detectors/`); the decoders are pure functions
//! with unit tests, [`Detector`] runs them on an ort session.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::open_vocabulary::{
    decode_owl, decode_scores_boxes, owl_attention_mask, owl_pixels, TextFeatures, CLIP_MEAN,
    CLIP_STD,
};

use serde::Deserialize;
use svm_onnx::ort::session::Session;
use svm_onnx::ort::value::TensorRef;
pub use svm_onnx::RuntimeSection;
use svm_onnx::{Dim, InferenceError, RuntimeConfig, TensorElementType, TensorSpec};

/// Which export layout the model has.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Layout {
    /// Ultralytics YOLOv8/YOLO11 and YOLO-World: one output `[1, 4 + nc, N]`.
    Yolo,
    /// Detic / Detectron2 instance segmentation: boxes, scores, classes, masks.
    Detic,
    /// YOLO-World with run-time text features: `images` + `text_features` → `scores`,
    /// `boxes` (or one `output0` [1, 4 + nc, N]).
    #[serde(rename = "yolo-world")]
    YoloWorld,
    /// OWLv2: `pixel_values` + `input_ids` (+ `attention_mask`) → `logits`, `pred_boxes`.
    Owlv2,
}

/// Which frame the detector sees.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FrameSource {
    /// The inpainter's frame (the gripper painted out, or passed through).
    #[default]
    Inpainted,
    /// The camera's frame, gripper and all.
    Raw,
}

/// Channel order of the model's input.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Channels {
    /// Red, green, blue.
    Rgb,
    /// Blue, green, red.
    Bgr,
}

/// One label of the task (`knob`) and the model classes that mean it.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LabelClasses {
    /// The model's class ids.
    pub classes: Vec<i64>,
    /// Overrides the file's `score_threshold` for this label.
    pub score_threshold: Option<f32>,
}

/// Tensor names of the export.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TensorNames {
    /// The input (default: the model's only input).
    pub input: Option<String>,
    /// YOLO: the one output.
    pub output: String,
    /// Detic: the four outputs.
    pub boxes: String,
    /// Detic: the scores.
    pub scores: String,
    /// Detic: the class ids.
    pub classes: String,
    /// Detic: the masks.
    pub masks: String,
    /// YOLO-World: the text-features input.
    pub text: String,
    /// OWLv2: the token ids input.
    pub input_ids: String,
    /// OWLv2: the attention-mask input (fed when the model has it).
    pub attention_mask: String,
    /// OWLv2: the logits output.
    pub logits: String,
    /// OWLv2: the boxes output.
    pub pred_boxes: String,
}

impl Default for TensorNames {
    fn default() -> Self {
        Self {
            input: None,
            output: "output0".into(),
            boxes: "boxes".into(),
            scores: "scores".into(),
            classes: "classes".into(),
            masks: "masks".into(),
            text: "text_features".into(),
            input_ids: "input_ids".into(),
            attention_mask: "attention_mask".into(),
            logits: "logits".into(),
            pred_boxes: "pred_boxes".into(),
        }
    }
}

/// A detector file (`config/detectors/*.toml`).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DetectorFile {
    /// The ONNX model, relative to the file.
    pub model: PathBuf,
    /// The export's layout.
    pub layout: Layout,
    /// Which frame the detector sees.
    #[serde(default)]
    pub source: FrameSource,
    /// Detections below this score are dropped.
    #[serde(default = "default_threshold")]
    pub score_threshold: f32,
    /// NMS overlap threshold.
    #[serde(default = "default_nms")]
    pub nms_iou: f32,
    /// Boxes with more than this fraction of their pixels on the gripper mask are taken for
    /// the gripper and never chosen (1.0: keep all; needs the inpainter's frame, which carries
    /// the mask).
    #[serde(default = "default_max_on_mask")]
    pub max_box_on_mask: f32,
    /// Input side for models with a dynamic input size (YOLO: square side; Detic: ignored,
    /// the frame goes in at its own size).
    #[serde(default = "default_input_size")]
    pub input_size: usize,
    /// Channel order of the input (default: the layout's).
    pub channels: Option<Channels>,
    /// `yolo-world`: the text features (JSON, relative to this file; see
    /// [`TextFeatures`]). A label's `classes` are rows of it.
    #[serde(default)]
    pub text_features: Option<PathBuf>,
    /// `owlv2`: the queries, pre-tokenised (CLIP BPE, padded to the model's length). A
    /// label's `classes` are rows of it.
    #[serde(default)]
    pub input_ids: Vec<Vec<i64>>,
    /// `owlv2`: the attention mask (default: 1 up to each row's end-of-text token).
    #[serde(default)]
    pub attention_mask: Option<Vec<Vec<i64>>>,
    /// `owlv2`: per-channel mean and standard deviation of the normalisation (default:
    /// CLIP's).
    #[serde(default)]
    pub mean: Option<[f32; 3]>,
    /// See `mean`.
    #[serde(default)]
    pub std: Option<[f32; 3]>,
    /// Tensor names.
    #[serde(default)]
    pub tensors: TensorNames,
    /// `[runtime]`: library, provider, threads.
    #[serde(default)]
    pub runtime: RuntimeSection,
    /// Each task label and the model classes that mean it.
    pub labels: BTreeMap<String, LabelClasses>,
}

fn default_threshold() -> f32 {
    0.4
}
fn default_nms() -> f32 {
    0.5
}
fn default_max_on_mask() -> f32 {
    0.5
}
fn default_input_size() -> usize {
    640
}

/// Why a detector could not be loaded (its errors name the `detector file`).
pub type LoadDetectorError = svm_onnx::LoadModelFileError;

const FILE_KIND: &str = "detector file";

/// A box in frame pixels with its score, model class and 2D target point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Detection {
    /// `[x0, y0, x1, y1]` in frame pixels.
    pub bbox: [f32; 4],
    /// Its score.
    pub score: f32,
    /// The model's class id.
    pub class: i64,
    /// The point to reach: the box centre (YOLO) or the mask centre (Detic), frame pixels.
    pub point: [f32; 2],
}

/// The map from model input pixels back to frame pixels: `frame = (input - pad) / scale`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InputTransform {
    /// Input pixels per frame pixel along x.
    pub scale_x: f32,
    /// Input pixels per frame pixel along y.
    pub scale_y: f32,
    /// Padding left of the frame in the input (pixels).
    pub pad_x: f32,
    /// Padding above the frame in the input (pixels).
    pub pad_y: f32,
}

impl InputTransform {
    /// The frame pixel of input pixel (x, y).
    pub fn frame_from_input(&self, x: f32, y: f32) -> [f32; 2] {
        [
            (x - self.pad_x) / self.scale_x,
            (y - self.pad_y) / self.scale_y,
        ]
    }
}

/// Letterboxes interleaved RGB8 `w`×`h` into a planar float `[3, size, size]` buffer (values
/// `/ 255`, gray 114 padding, bilinear), the Ultralytics preprocessing.
pub fn letterbox(
    rgb: &[u8],
    w: usize,
    h: usize,
    size: usize,
    channels: Channels,
    out: &mut Vec<f32>,
) -> InputTransform {
    let scale = (size as f32 / w as f32).min(size as f32 / h as f32);
    let nw = ((w as f32 * scale).round() as usize).min(size);
    let nh = ((h as f32 * scale).round() as usize).min(size);
    let px = (size - nw) / 2;
    let py = (size - nh) / 2;
    out.clear();
    out.resize(3 * size * size, 114.0 / 255.0);
    let plane = size * size;
    let order: [usize; 3] = match channels {
        Channels::Rgb => [0, 1, 2],
        Channels::Bgr => [2, 1, 0],
    };
    for y in 0..nh {
        let sy = ((y as f32 + 0.5) / scale - 0.5).clamp(0.0, (h - 1) as f32);
        let y0 = sy as usize;
        let y1 = (y0 + 1).min(h - 1);
        let fy = sy - y0 as f32;
        for x in 0..nw {
            let sx = ((x as f32 + 0.5) / scale - 0.5).clamp(0.0, (w - 1) as f32);
            let x0 = sx as usize;
            let x1 = (x0 + 1).min(w - 1);
            let fx = sx - x0 as f32;
            let o = (y + py) * size + x + px;
            for (c, &src) in order.iter().enumerate() {
                let p = |xx: usize, yy: usize| rgb[3 * (yy * w + xx) + src] as f32;
                let top = p(x0, y0) * (1.0 - fx) + p(x1, y0) * fx;
                let bottom = p(x0, y1) * (1.0 - fx) + p(x1, y1) * fx;
                out[c * plane + o] = (top * (1.0 - fy) + bottom * fy) / 255.0;
            }
        }
    }
    InputTransform {
        scale_x: scale,
        scale_y: scale,
        pad_x: px as f32,
        pad_y: py as f32,
    }
}

/// Class ids wanted for a label and their score threshold.
#[derive(Clone, Debug, PartialEq)]
pub struct Wanted {
    /// The model's class ids.
    pub classes: Vec<i64>,
    /// Their score threshold.
    pub score_threshold: f32,
}

/// The best of the `wanted` classes at or above their threshold, as `(score, class)`: class
/// `c`'s score is `score(c)`; classes outside `0..count` are skipped; the first of equals wins.
pub fn best_wanted(
    wanted: &Wanted,
    count: usize,
    score: impl Fn(usize) -> f32,
) -> Option<(f32, i64)> {
    let mut best: Option<(f32, i64)> = None;
    for &class in &wanted.classes {
        if class < 0 || class as usize >= count {
            continue;
        }
        let s = score(class as usize);
        if s >= wanted.score_threshold && best.is_none_or(|(b, _)| s > b) {
            best = Some((s, class));
        }
    }
    best
}

/// Decodes a YOLO `[1, 4 + nc, n]` output (channel-major, as exported) into frame-pixel
/// detections of the wanted classes; one detection per anchor (its best wanted class).
pub fn decode_yolo(
    output: &[f32],
    channels: usize,
    n: usize,
    transform: &InputTransform,
    wanted: &Wanted,
) -> Vec<Detection> {
    let mut out = Vec::new();
    if channels < 5 || output.len() < channels * n {
        return out;
    }
    let at = |c: usize, i: usize| output[c * n + i];
    for i in 0..n {
        let Some((score, class)) = best_wanted(wanted, channels - 4, |c| at(4 + c, i)) else {
            continue;
        };
        let (cx, cy, bw, bh) = (at(0, i), at(1, i), at(2, i), at(3, i));
        let [x0, y0] = transform.frame_from_input(cx - bw / 2.0, cy - bh / 2.0);
        let [x1, y1] = transform.frame_from_input(cx + bw / 2.0, cy + bh / 2.0);
        out.push(Detection {
            bbox: [x0, y0, x1, y1],
            score,
            class,
            point: [(x0 + x1) / 2.0, (y0 + y1) / 2.0],
        });
    }
    out
}

/// Decodes Detic/Detectron2 outputs: `boxes [N, 4]` xyxy in input pixels, `scores [N]`,
/// `classes [N]`, `masks [N, 1, m, m]` probabilities over each box. The point is the centroid
/// of the mask above 0.5 (the box centre where the mask is empty).
pub fn decode_detic(
    boxes: &[f32],
    scores: &[f32],
    classes: &[i64],
    masks: &[f32],
    mask_side: usize,
    transform: &InputTransform,
    wanted: &Wanted,
) -> Vec<Detection> {
    let n = scores.len().min(classes.len()).min(boxes.len() / 4);
    let per_mask = mask_side * mask_side;
    let mut out = Vec::new();
    for i in 0..n {
        if scores[i] < wanted.score_threshold || !wanted.classes.contains(&classes[i]) {
            continue;
        }
        let b = &boxes[4 * i..4 * i + 4];
        let mut point_in = [(b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0];
        if per_mask > 0 && masks.len() >= (i + 1) * per_mask {
            let m = &masks[i * per_mask..(i + 1) * per_mask];
            let (mut sx, mut sy, mut count) = (0.0f32, 0.0f32, 0.0f32);
            for (k, &p) in m.iter().enumerate() {
                if p > 0.5 {
                    sx += (k % mask_side) as f32 + 0.5;
                    sy += (k / mask_side) as f32 + 0.5;
                    count += 1.0;
                }
            }
            if count > 0.0 {
                let side = mask_side as f32;
                point_in = [
                    b[0] + (b[2] - b[0]) * sx / count / side,
                    b[1] + (b[3] - b[1]) * sy / count / side,
                ];
            }
        }
        let [x0, y0] = transform.frame_from_input(b[0], b[1]);
        let [x1, y1] = transform.frame_from_input(b[2], b[3]);
        out.push(Detection {
            bbox: [x0, y0, x1, y1],
            score: scores[i],
            class: classes[i],
            point: transform.frame_from_input(point_in[0], point_in[1]),
        });
    }
    out
}

fn iou(a: &[f32; 4], b: &[f32; 4]) -> f32 {
    let ix = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let iy = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = ix * iy;
    let area = |r: &[f32; 4]| (r[2] - r[0]).max(0.0) * (r[3] - r[1]).max(0.0);
    inter / (area(a) + area(b) - inter).max(1e-9)
}

/// Greedy non-maximum suppression (class-agnostic: every wanted class means the same label).
pub fn nms(mut detections: Vec<Detection>, iou_threshold: f32) -> Vec<Detection> {
    detections.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut kept: Vec<Detection> = Vec::new();
    for d in detections {
        if kept.iter().all(|k| iou(&k.bbox, &d.bbox) < iou_threshold) {
            kept.push(d);
        }
    }
    kept
}

/// The fraction of a box's pixels that are on the mask (255 = gripper).
pub fn masked_fraction(bbox: [f32; 4], mask: &[u8], width: usize, height: usize) -> f32 {
    let clamp = |v: f32, hi: usize| (v.max(0.0) as usize).min(hi);
    let (x0, x1) = (clamp(bbox[0], width), clamp(bbox[2].ceil(), width));
    let (y0, y1) = (clamp(bbox[1], height), clamp(bbox[3].ceil(), height));
    if x1 <= x0 || y1 <= y0 {
        return 0.0;
    }
    let masked: usize = (y0..y1)
        .map(|y| {
            mask[y * width + x0..y * width + x1]
                .iter()
                .filter(|&&m| m > 0)
                .count()
        })
        .sum();
    masked as f32 / ((x1 - x0) * (y1 - y0)) as f32
}

/// Where the target was last seen, projected into this frame: the detection nearest it,
/// within `gate_px`, is the target again.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prior {
    /// The pixel (frame pixels).
    pub pixel: [f32; 2],
    /// How far from it a detection may be (px).
    pub gate_px: f32,
}

/// The target among the detections: boxes lying mostly on the gripper mask are the gripper
/// (a detector that never saw this gripper fires on its fingers); of the rest, the one
/// nearest the `prior` within its gate (the same object as before: a frame in which the
/// detector misses the target or a neighbour comes nearer the centre does not switch the
/// target), else the paper's nearest-to-centre rule. `max_on_mask` ≥ 1 or no mask keeps every
/// box.
pub fn select_target(
    detections: &[Detection],
    mask: Option<&[u8]>,
    width: usize,
    height: usize,
    max_on_mask: f32,
    prior: Option<Prior>,
) -> Option<Detection> {
    let kept: Vec<Detection> = match mask {
        Some(m) if max_on_mask < 1.0 => detections
            .iter()
            .copied()
            .filter(|d| masked_fraction(d.bbox, m, width, height) <= max_on_mask)
            .collect(),
        _ => detections.to_vec(),
    };
    let distance = |d: &Detection, [u, v]: [f32; 2]| (d.point[0] - u).hypot(d.point[1] - v);
    let near_prior = prior.and_then(|prior| {
        kept.iter()
            .copied()
            .filter(|d| distance(d, prior.pixel) <= prior.gate_px)
            .min_by(|a, b| distance(a, prior.pixel).total_cmp(&distance(b, prior.pixel)))
    });
    near_prior.or_else(|| nearest_to_centre(&kept, width, height))
}

/// The detector's target over frames: [`select_target`] with the lifter's last point as the
/// prior, holding on to that object through frames in which the detector misses it. Without
/// the hold one missed frame handed the goal to the neighbour nearest the centre for good (the
/// lifter's point, and with it the prior, moved there): handle-cabinet seed 9400 lost its
/// handle to the other door's during the look-around. Only after `patience_s` without a
/// detection near the prior does the centre rule choose again.
#[derive(Clone, Copy, Debug)]
pub struct Association {
    patience_ns: u64,
    /// Capture time of the first frame since the last match with no detection near the prior.
    unmatched_since_ns: Option<u64>,
}

impl Association {
    /// An association that waits `patience_s` for the target to be detected again.
    pub fn new(patience_s: f64) -> Self {
        Self {
            patience_ns: (patience_s.max(0.0) * 1e9) as u64,
            unmatched_since_ns: None,
        }
    }

    /// The target in a frame captured at `capture_ns`; `None` while the object of the prior
    /// is missed and the patience lasts.
    #[allow(clippy::too_many_arguments)]
    pub fn choose(
        &mut self,
        detections: &[Detection],
        mask: Option<&[u8]>,
        width: usize,
        height: usize,
        max_on_mask: f32,
        prior: Option<Prior>,
        capture_ns: u64,
    ) -> Option<Detection> {
        let chosen = select_target(detections, mask, width, height, max_on_mask, prior);
        let Some(prior) = prior else {
            self.unmatched_since_ns = None;
            return chosen;
        };
        let matched = chosen.is_some_and(|d| {
            (d.point[0] - prior.pixel[0]).hypot(d.point[1] - prior.pixel[1]) <= prior.gate_px
        });
        if matched {
            self.unmatched_since_ns = None;
            return chosen;
        }
        let since = *self.unmatched_since_ns.get_or_insert(capture_ns);
        if capture_ns.saturating_sub(since) >= self.patience_ns {
            chosen
        } else {
            None
        }
    }
}

/// The paper's rule: the detection whose point is nearest the image centre.
pub fn nearest_to_centre(
    detections: &[Detection],
    width: usize,
    height: usize,
) -> Option<Detection> {
    let (cx, cy) = (width as f32 / 2.0, height as f32 / 2.0);
    detections.iter().copied().min_by(|a, b| {
        let da = (a.point[0] - cx).powi(2) + (a.point[1] - cy).powi(2);
        let db = (b.point[0] - cx).powi(2) + (b.point[1] - cy).powi(2);
        da.total_cmp(&db)
    })
}

/// Why a frame could not be run.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the `#[error]` messages say what each variant means
pub enum DetectError {
    #[error("no class of detector {path} is mapped to label `{label}` (labels: {known})")]
    UnknownLabel {
        path: PathBuf,
        label: String,
        known: String,
    },
    #[error(transparent)]
    Inference(#[from] svm_onnx::InferenceError),
}

/// A loaded detector: an ort session checked against its layout.
pub struct Detector {
    /// The detector file.
    pub file: DetectorFile,
    /// Where it was read from.
    pub path: PathBuf,
    /// The model it names.
    pub model_path: PathBuf,
    session: Session,
    input_name: String,
    /// YOLO: square input side. Detic: fixed `[h, w]` or `None` for the frame's own size.
    input_hw: Option<[usize; 2]>,
    /// What the layout feeds beside the image and how its outputs are read.
    decoder: Decoder,
    buffer: Vec<f32>,
}

/// A layout as the load found it in the model: what it feeds beside the image and how its
/// outputs are read.
enum Decoder {
    /// `yolo`: `output0`'s channels (4 + nc) when the model fixes them.
    Yolo { channels: Option<usize> },
    /// `detic`: boxes, scores, classes, masks.
    Detic,
    /// `yolo-world`: the normalised text features `[1, classes, dim]`.
    YoloWorld {
        features: Vec<f32>,
        classes: usize,
        dim: usize,
        /// The export has one `output0` [1, 4 + nc, N] instead of `scores` and `boxes`.
        yolo_output: bool,
    },
    /// `owlv2`: the queries' ids and attention mask `[queries, length]`.
    Owlv2 {
        ids: Vec<i64>,
        /// Fed when the model has the input.
        mask: Option<Vec<i64>>,
        queries: usize,
        length: usize,
    },
}

/// The side of a square `[1, 3, S, S]` image input (the file's `input_size` when dynamic).
fn square_side(
    model_path: &Path,
    name: &str,
    shape: &[i64],
    input_size: usize,
) -> Result<usize, LoadDetectorError> {
    match (shape[2], shape[3]) {
        (h, w) if h > 0 && w > 0 && h == w => Ok(h as usize),
        (h, w) if h < 0 && w < 0 => Ok(input_size),
        _ => Err(svm_onnx::SignatureError::Shape {
            model: model_path.display().to_string(),
            side: svm_onnx::Side::Input,
            name: name.to_string(),
            expected: "[1, 3, S, S] (a square input)".into(),
            found: format!("{shape:?}"),
        }
        .into()),
    }
}

/// Every label's classes are below `count` (the model's classes, rows or queries).
fn check_label_classes(
    path: &Path,
    file: &DetectorFile,
    count: usize,
    what: &str,
) -> Result<(), LoadDetectorError> {
    for (label, l) in &file.labels {
        if let Some(c) = l.classes.iter().find(|&&c| c as usize >= count) {
            return Err(invalid(
                path,
                &format!("labels.{label}.classes"),
                format!("class {c} does not exist: {what} has {count}"),
            ));
        }
    }
    Ok(())
}

fn shape_mismatch(
    model_path: &Path,
    side: svm_onnx::Side,
    name: &str,
    expected: String,
    found: &[i64],
) -> LoadDetectorError {
    svm_onnx::SignatureError::Shape {
        model: model_path.display().to_string(),
        side,
        name: name.to_string(),
        expected,
        found: format!("{found:?}"),
    }
    .into()
}

fn invalid(path: &Path, key: &str, message: impl Into<String>) -> LoadDetectorError {
    LoadDetectorError::invalid(FILE_KIND, path, key, message)
}

impl DetectorFile {
    /// Reads and checks a detector file.
    pub fn load(path: &Path) -> Result<Self, LoadDetectorError> {
        let file: DetectorFile = svm_onnx::read_model_file(FILE_KIND, path)?;
        if !(0.0..=1.0).contains(&file.score_threshold) {
            return Err(invalid(path, "score_threshold", "must be within [0, 1]"));
        }
        if !(0.0..=1.0).contains(&file.nms_iou) {
            return Err(invalid(path, "nms_iou", "must be within [0, 1]"));
        }
        if !(0.0..=1.0).contains(&file.max_box_on_mask) {
            return Err(invalid(path, "max_box_on_mask", "must be within [0, 1]"));
        }
        if file.labels.is_empty() {
            return Err(invalid(
                path,
                "labels",
                "map at least one label to class ids",
            ));
        }
        for (label, l) in &file.labels {
            if l.classes.is_empty() || l.classes.iter().any(|&c| c < 0) {
                return Err(invalid(
                    path,
                    &format!("labels.{label}.classes"),
                    "needs one or more class ids ≥ 0",
                ));
            }
        }
        file.runtime
            .config(path)
            .map_err(|e| invalid(path, "runtime.provider", e))?;
        Ok(file)
    }

    /// The runtime this file asks for (library relative to the file; the provider was
    /// checked by [`DetectorFile::load`]).
    pub fn runtime_config(&self, path: &Path) -> RuntimeConfig {
        self.runtime.config(path).unwrap_or_default()
    }

    /// What to keep for `label`.
    pub fn wanted(&self, path: &Path, label: &str) -> Result<Wanted, DetectError> {
        let Some(l) = self.labels.get(label) else {
            return Err(DetectError::UnknownLabel {
                path: path.to_path_buf(),
                label: label.into(),
                known: self.labels.keys().cloned().collect::<Vec<_>>().join(", "),
            });
        };
        Ok(Wanted {
            classes: l.classes.clone(),
            score_threshold: l.score_threshold.unwrap_or(self.score_threshold),
        })
    }
}

impl Detector {
    /// Loads the file, opens the model and checks its inputs and outputs against the layout.
    pub fn load(path: &Path) -> Result<Self, LoadDetectorError> {
        let file = DetectorFile::load(path)?;
        let model_path = path.parent().unwrap_or(Path::new(".")).join(&file.model);
        let session = svm_onnx::open_session(&model_path, &file.runtime_config(path))?;
        let f32t = TensorElementType::Float32;
        let (input_name, input_hw, decoder) = match file.layout {
            Layout::Yolo => {
                let name = file
                    .tensors
                    .input
                    .clone()
                    .unwrap_or_else(|| "images".into());
                let (ins, outs) = svm_onnx::check_signature(
                    &model_path,
                    &session,
                    &[TensorSpec::new(
                        &name,
                        f32t,
                        &[Dim::Fixed(1), Dim::Fixed(3), Dim::Any, Dim::Any],
                    )],
                    &[TensorSpec::new(
                        &file.tensors.output,
                        f32t,
                        &[Dim::Fixed(1), Dim::Any, Dim::Any],
                    )],
                )?;
                let side = square_side(&model_path, &name, &ins[0], file.input_size)?;
                let channels = outs[0][1];
                if (0..5).contains(&channels) {
                    return Err(svm_onnx::SignatureError::Shape {
                        model: model_path.display().to_string(),
                        side: svm_onnx::Side::Output,
                        name: file.tensors.output.clone(),
                        expected: "[1, 4 + classes, N]".into(),
                        found: format!("{:?}", outs[0]),
                    }
                    .into());
                }
                if channels > 0 {
                    for (label, l) in &file.labels {
                        if let Some(c) = l.classes.iter().find(|&&c| 4 + c >= channels) {
                            return Err(invalid(
                                path,
                                &format!("labels.{label}.classes"),
                                format!(
                                    "class {c} does not exist: `{}` has {} classes",
                                    file.tensors.output,
                                    channels - 4
                                ),
                            ));
                        }
                    }
                }
                (
                    name,
                    Some([side, side]),
                    Decoder::Yolo {
                        channels: (channels > 0).then_some(channels as usize),
                    },
                )
            }
            Layout::YoloWorld => {
                let name = file
                    .tensors
                    .input
                    .clone()
                    .unwrap_or_else(|| "images".into());
                let t = &file.tensors;
                let (_, found_out) = svm_onnx::session_tensors(&session);
                let yolo_output = found_out.iter().any(|o| o.name == t.output);
                let outputs = if yolo_output {
                    vec![TensorSpec::new(
                        &t.output,
                        f32t,
                        &[Dim::Fixed(1), Dim::Any, Dim::Any],
                    )]
                } else {
                    vec![
                        TensorSpec::new(&t.scores, f32t, &[Dim::Fixed(1), Dim::Any, Dim::Any]),
                        TensorSpec::new(&t.boxes, f32t, &[Dim::Fixed(1), Dim::Any, Dim::Fixed(4)]),
                    ]
                };
                let (ins, outs) = svm_onnx::check_signature(
                    &model_path,
                    &session,
                    &[
                        TensorSpec::new(
                            &name,
                            f32t,
                            &[Dim::Fixed(1), Dim::Fixed(3), Dim::Any, Dim::Any],
                        ),
                        TensorSpec::new(&t.text, f32t, &[Dim::Fixed(1), Dim::Any, Dim::Any]),
                    ],
                    &outputs,
                )?;
                let side = square_side(&model_path, &name, &ins[0], file.input_size)?;
                let Some(features_file) = &file.text_features else {
                    return Err(invalid(
                        path,
                        "text_features",
                        "layout `yolo-world` needs the text features file (JSON, next to the model)",
                    ));
                };
                let features_path = path.parent().unwrap_or(Path::new(".")).join(features_file);
                let features = TextFeatures::load(&features_path)
                    .map_err(|e| invalid(path, "text_features", e.to_string()))?;
                let (classes, dim) = (features.features.len(), features.dim());
                let text_shape = &ins[1];
                if (text_shape[1] > 0 && text_shape[1] != classes as i64)
                    || (text_shape[2] > 0 && text_shape[2] != dim as i64)
                {
                    return Err(shape_mismatch(
                        &model_path,
                        svm_onnx::Side::Input,
                        &t.text,
                        format!(
                            "[1, {classes}, {dim}] (the rows of {})",
                            features_path.display()
                        ),
                        text_shape,
                    ));
                }
                let per_box = if yolo_output { outs[0][1] } else { outs[0][2] };
                let expected = if yolo_output { 4 + classes } else { classes } as i64;
                if per_box > 0 && per_box != expected {
                    let (name, form) = if yolo_output {
                        (
                            &t.output,
                            format!("[1, {expected}, N] (4 + the {classes} text rows)"),
                        )
                    } else {
                        (&t.scores, format!("[1, N, {classes}] (the text rows)"))
                    };
                    return Err(shape_mismatch(
                        &model_path,
                        svm_onnx::Side::Output,
                        name,
                        form,
                        &outs[0],
                    ));
                }
                check_label_classes(path, &file, classes, "the text features' row count")?;
                (
                    name,
                    Some([side, side]),
                    Decoder::YoloWorld {
                        features: features.normalised(),
                        classes,
                        dim,
                        yolo_output,
                    },
                )
            }
            Layout::Owlv2 => {
                let name = file
                    .tensors
                    .input
                    .clone()
                    .unwrap_or_else(|| "pixel_values".into());
                let t = &file.tensors;
                let (found_in, _) = svm_onnx::session_tensors(&session);
                let has_mask = found_in.iter().any(|i| i.name == t.attention_mask);
                let i64t = TensorElementType::Int64;
                let mut inputs = vec![
                    TensorSpec::new(
                        &name,
                        f32t,
                        &[Dim::Fixed(1), Dim::Fixed(3), Dim::Any, Dim::Any],
                    ),
                    TensorSpec::new(&t.input_ids, i64t, &[Dim::Any, Dim::Any]),
                ];
                if has_mask {
                    inputs.push(TensorSpec::new(
                        &t.attention_mask,
                        i64t,
                        &[Dim::Any, Dim::Any],
                    ));
                }
                let (ins, _) = svm_onnx::check_signature(
                    &model_path,
                    &session,
                    &inputs,
                    &[
                        TensorSpec::new(&t.logits, f32t, &[Dim::Fixed(1), Dim::Any, Dim::Any]),
                        TensorSpec::new(
                            &t.pred_boxes,
                            f32t,
                            &[Dim::Fixed(1), Dim::Any, Dim::Fixed(4)],
                        ),
                    ],
                )?;
                let side = square_side(&model_path, &name, &ins[0], file.input_size)?;
                let queries = file.input_ids.len();
                let length = file.input_ids.first().map_or(0, Vec::len);
                if queries == 0 || length == 0 {
                    return Err(invalid(
                        path,
                        "input_ids",
                        "layout `owlv2` needs the queries' token ids (one row per query)",
                    ));
                }
                if let Some(i) = file.input_ids.iter().position(|r| r.len() != length) {
                    return Err(invalid(
                        path,
                        "input_ids",
                        format!(
                            "row {i} has {} ids, row 0 has {length}",
                            file.input_ids[i].len()
                        ),
                    ));
                }
                let ids_shape = &ins[1];
                if (ids_shape[0] > 0 && ids_shape[0] != queries as i64)
                    || (ids_shape[1] > 0 && ids_shape[1] != length as i64)
                {
                    return Err(shape_mismatch(
                        &model_path,
                        svm_onnx::Side::Input,
                        &t.input_ids,
                        format!("[{queries}, {length}] (the detector file's input_ids)"),
                        ids_shape,
                    ));
                }
                let mask = file
                    .attention_mask
                    .clone()
                    .unwrap_or_else(|| owl_attention_mask(&file.input_ids));
                if mask.len() != queries || mask.iter().any(|r| r.len() != length) {
                    return Err(invalid(
                        path,
                        "attention_mask",
                        format!("must have the shape of input_ids, [{queries}, {length}]"),
                    ));
                }
                check_label_classes(path, &file, queries, "input_ids' query count")?;
                (
                    name,
                    Some([side, side]),
                    Decoder::Owlv2 {
                        ids: file.input_ids.concat(),
                        mask: has_mask.then(|| mask.concat()),
                        queries,
                        length,
                    },
                )
            }
            Layout::Detic => {
                let name = file.tensors.input.clone().unwrap_or_else(|| "image".into());
                let t = &file.tensors;
                let (ins, _) = svm_onnx::check_signature(
                    &model_path,
                    &session,
                    &[TensorSpec::new(
                        &name,
                        f32t,
                        &[Dim::Fixed(3), Dim::Any, Dim::Any],
                    )],
                    &[
                        TensorSpec::new(&t.boxes, f32t, &[Dim::Any, Dim::Fixed(4)]),
                        TensorSpec::new(&t.scores, f32t, &[Dim::Any]),
                        TensorSpec::new(&t.classes, TensorElementType::Int64, &[Dim::Any]),
                        TensorSpec::new(
                            &t.masks,
                            f32t,
                            &[Dim::Any, Dim::Fixed(1), Dim::Any, Dim::Any],
                        ),
                    ],
                )?;
                let (h, w) = (ins[0][1], ins[0][2]);
                let hw = (h > 0 && w > 0).then_some([h as usize, w as usize]);
                (name, hw, Decoder::Detic)
            }
        };
        tracing::info!(
            model = %model_path.display(),
            layout = ?file.layout,
            input = %input_name,
            "detector loaded"
        );
        Ok(Self {
            path: path.to_path_buf(),
            model_path,
            file,
            session,
            input_name,
            input_hw,
            decoder,
            buffer: Vec::new(),
        })
    }

    /// Detections of `label` in an interleaved RGB8 frame, after NMS, best first. Resolves the
    /// label on every call; a stage resolves it once per goal and calls [`Detector::detect_wanted`].
    pub fn detect(
        &mut self,
        rgb: &[u8],
        width: usize,
        height: usize,
        label: &str,
    ) -> Result<Vec<Detection>, DetectError> {
        let wanted = self.file.wanted(&self.path, label)?;
        self.detect_wanted(rgb, width, height, &wanted)
    }

    /// Detections of the `wanted` classes in an interleaved RGB8 frame, after NMS, best first.
    pub fn detect_wanted(
        &mut self,
        rgb: &[u8],
        width: usize,
        height: usize,
        wanted: &Wanted,
    ) -> Result<Vec<Detection>, DetectError> {
        let model = self.model_path.as_path();
        let run_error = |e: svm_onnx::ort::Error| InferenceError::run(model, e);
        let channels = self.file.channels.unwrap_or(match self.file.layout {
            Layout::Yolo | Layout::YoloWorld | Layout::Owlv2 => Channels::Rgb,
            Layout::Detic => Channels::Bgr,
        });
        let detections = match &self.decoder {
            Decoder::Yolo { channels: expected } => {
                let side = self.input_hw.map_or(self.file.input_size, |[s, _]| s);
                let transform = letterbox(rgb, width, height, side, channels, &mut self.buffer);
                let input = TensorRef::from_array_view(([1usize, 3, side, side], &self.buffer[..]))
                    .map_err(run_error)?;
                let outputs = self
                    .session
                    .run(svm_onnx::ort::inputs![self.input_name.as_str() => input])
                    .map_err(run_error)?;
                let name = &self.file.tensors.output;
                let (shape, data) = svm_onnx::output_tensor::<f32>(&outputs, model, name)?;
                let wrong = |message: String| {
                    DetectError::from(InferenceError::output(model, name, message))
                };
                if shape.len() != 3 || shape[0] != 1 {
                    return Err(wrong(format!("shape {shape:?}, expected [1, 4 + nc, N]")));
                }
                let (c, n) = (shape[1] as usize, shape[2] as usize);
                if expected.is_some_and(|e| e != c) || c < 5 {
                    return Err(wrong(format!("{c} channels per box")));
                }
                decode_yolo(data, c, n, &transform, wanted)
            }
            Decoder::YoloWorld {
                features,
                classes,
                dim,
                yolo_output,
            } => {
                let side = self.input_hw.map_or(self.file.input_size, |[s, _]| s);
                let transform = letterbox(rgb, width, height, side, channels, &mut self.buffer);
                let input = TensorRef::from_array_view(([1usize, 3, side, side], &self.buffer[..]))
                    .map_err(run_error)?;
                let text = TensorRef::from_array_view(([1usize, *classes, *dim], &features[..]))
                    .map_err(run_error)?;
                let outputs = self
                    .session
                    .run(svm_onnx::ort::inputs![
                        self.input_name.as_str() => input,
                        self.file.tensors.text.as_str() => text,
                    ])
                    .map_err(run_error)?;
                let t = &self.file.tensors;
                if *yolo_output {
                    let (shape, data) = svm_onnx::output_tensor::<f32>(&outputs, model, &t.output)?;
                    let c = 4 + classes;
                    if shape.len() != 3 || shape[1] as usize != c {
                        return Err(InferenceError::output(
                            model,
                            &t.output,
                            format!("shape {shape:?}, expected [1, {c}, N]"),
                        )
                        .into());
                    }
                    decode_yolo(data, c, shape[2] as usize, &transform, wanted)
                } else {
                    let (_, scores) = svm_onnx::output_tensor::<f32>(&outputs, model, &t.scores)?;
                    let (_, boxes) = svm_onnx::output_tensor::<f32>(&outputs, model, &t.boxes)?;
                    decode_scores_boxes(scores, boxes, *classes, &transform, wanted)
                }
            }
            Decoder::Owlv2 {
                ids,
                mask,
                queries,
                length,
            } => {
                let side = self.input_hw.map_or(self.file.input_size, |[s, _]| s);
                let mean = self.file.mean.unwrap_or(CLIP_MEAN);
                let std = self.file.std.unwrap_or(CLIP_STD);
                let square = owl_pixels(rgb, width, height, side, mean, std, &mut self.buffer);
                let t = &self.file.tensors;
                let mut inputs: Vec<(String, svm_onnx::ort::session::SessionInputValue<'_>)> = vec![
                    (
                        self.input_name.clone(),
                        TensorRef::from_array_view(([1usize, 3, side, side], &self.buffer[..]))
                            .map_err(run_error)?
                            .into(),
                    ),
                    (
                        t.input_ids.clone(),
                        TensorRef::from_array_view(([*queries, *length], &ids[..]))
                            .map_err(run_error)?
                            .into(),
                    ),
                ];
                if let Some(mask) = mask {
                    inputs.push((
                        t.attention_mask.clone(),
                        TensorRef::from_array_view(([*queries, *length], &mask[..]))
                            .map_err(run_error)?
                            .into(),
                    ));
                }
                let outputs = self.session.run(inputs).map_err(run_error)?;
                let (_, logits) = svm_onnx::output_tensor::<f32>(&outputs, model, &t.logits)?;
                let (_, boxes) = svm_onnx::output_tensor::<f32>(&outputs, model, &t.pred_boxes)?;
                decode_owl(logits, boxes, *queries, square, wanted)
            }
            Decoder::Detic => {
                let [h, w] = self.input_hw.unwrap_or([height, width]);
                let transform = planar_resize(rgb, width, height, w, h, channels, &mut self.buffer);
                let input = TensorRef::from_array_view(([3usize, h, w], &self.buffer[..]))
                    .map_err(run_error)?;
                let outputs = self
                    .session
                    .run(svm_onnx::ort::inputs![self.input_name.as_str() => input])
                    .map_err(run_error)?;
                let t = &self.file.tensors;
                let (_, boxes) = svm_onnx::output_tensor::<f32>(&outputs, model, &t.boxes)?;
                let (_, scores) = svm_onnx::output_tensor::<f32>(&outputs, model, &t.scores)?;
                let (_, classes) = svm_onnx::output_tensor::<i64>(&outputs, model, &t.classes)?;
                let (mask_shape, masks) =
                    svm_onnx::output_tensor::<f32>(&outputs, model, &t.masks)?;
                let side = mask_shape.last().copied().unwrap_or(0).max(0) as usize;
                decode_detic(boxes, scores, classes, masks, side, &transform, wanted)
            }
        };
        Ok(nms(detections, self.file.nms_iou))
    }
}

/// Resizes interleaved RGB8 to a planar `[3, h, w]` float buffer in 0–255 (nearest pixel; a
/// no-op copy at the frame's own size).
fn planar_resize(
    rgb: &[u8],
    width: usize,
    height: usize,
    w: usize,
    h: usize,
    channels: Channels,
    out: &mut Vec<f32>,
) -> InputTransform {
    out.clear();
    out.resize(3 * w * h, 0.0);
    let order: [usize; 3] = match channels {
        Channels::Rgb => [0, 1, 2],
        Channels::Bgr => [2, 1, 0],
    };
    let (sx, sy) = (w as f32 / width as f32, h as f32 / height as f32);
    for y in 0..h {
        let src_y = (((y as f32 + 0.5) / sy) as usize).min(height - 1);
        for x in 0..w {
            let src_x = (((x as f32 + 0.5) / sx) as usize).min(width - 1);
            let p = 3 * (src_y * width + src_x);
            for (c, &o) in order.iter().enumerate() {
                out[c * w * h + y * w + x] = rgb[p + o] as f32;
            }
        }
    }
    InputTransform {
        scale_x: sx,
        scale_y: sy,
        pad_x: 0.0,
        pad_y: 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 20 px detection centred at (u, v).
    fn at(u: f32, v: f32) -> Detection {
        Detection {
            bbox: [u - 10.0, v - 10.0, u + 10.0, v + 10.0],
            score: 0.8,
            class: 0,
            point: [u, v],
        }
    }

    fn wanted(classes: &[i64]) -> Wanted {
        Wanted {
            classes: classes.to_vec(),
            score_threshold: 0.5,
        }
    }

    #[test]
    fn letterbox_maps_back_to_frame_pixels() {
        let (w, h) = (640, 480);
        let mut rgb = vec![0u8; 3 * w * h];
        // A white square at (400..440, 100..140).
        for y in 100..140 {
            for x in 400..440 {
                rgb[3 * (y * w + x)..3 * (y * w + x) + 3].copy_from_slice(&[255, 255, 255]);
            }
        }
        let mut buf = Vec::new();
        let t = letterbox(&rgb, w, h, 320, Channels::Rgb, &mut buf);
        assert_eq!((t.scale_x, t.pad_x, t.pad_y), (0.5, 0.0, 40.0));
        // Input pixel (210, 100) is frame (420, 120): inside the square.
        assert!(buf[100 * 320 + 210] > 0.99);
        assert!(
            (buf[10 * 320 + 10] - 114.0 / 255.0).abs() < 1e-6,
            "padding is gray 114"
        );
        assert_eq!(t.frame_from_input(210.0, 100.0), [420.0, 120.0]);
    }

    #[test]
    fn yolo_decoder_keeps_wanted_classes_above_threshold() {
        // nc = 2, n = 3 anchors, channel-major.
        let n = 3;
        let mut out = vec![0.0f32; 6 * n];
        let set = |out: &mut Vec<f32>, i: usize, v: [f32; 6]| {
            for (c, x) in v.iter().enumerate() {
                out[c * n + i] = *x;
            }
        };
        set(&mut out, 0, [100.0, 100.0, 20.0, 10.0, 0.9, 0.1]);
        set(&mut out, 1, [200.0, 150.0, 40.0, 40.0, 0.2, 0.8]);
        set(&mut out, 2, [50.0, 50.0, 10.0, 10.0, 0.3, 0.3]);
        let t = InputTransform {
            scale_x: 0.5,
            scale_y: 0.5,
            pad_x: 0.0,
            pad_y: 40.0,
        };
        let knobs = decode_yolo(&out, 6, n, &t, &wanted(&[0]));
        assert_eq!(knobs.len(), 1);
        assert_eq!(knobs[0].bbox, [180.0, 110.0, 220.0, 130.0]);
        assert_eq!(knobs[0].point, [200.0, 120.0]);
        let handles = decode_yolo(&out, 6, n, &t, &wanted(&[1]));
        assert_eq!(handles.len(), 1);
        assert_eq!(handles[0].class, 1);
        assert!(
            decode_yolo(&out, 6, n, &t, &wanted(&[7])).is_empty(),
            "no such class"
        );
    }

    #[test]
    fn detic_point_is_the_mask_centre() {
        let side = 4;
        // One box 0..40 × 0..40; its mask lights only the right column.
        let boxes = [0.0, 0.0, 40.0, 40.0, 0.0, 0.0, 10.0, 10.0];
        let scores = [0.9, 0.95];
        let classes = [617i64, 3];
        let mut masks = vec![0.0f32; 2 * side * side];
        for r in 0..side {
            masks[r * side + 3] = 1.0;
        }
        let identity = InputTransform {
            scale_x: 1.0,
            scale_y: 1.0,
            pad_x: 0.0,
            pad_y: 0.0,
        };
        let d = decode_detic(
            &boxes,
            &scores,
            &classes,
            &masks,
            side,
            &identity,
            &wanted(&[617]),
        );
        assert_eq!(d.len(), 1, "class 3 is not wanted");
        assert_eq!(d[0].point, [35.0, 20.0]);
        assert_eq!(d[0].bbox, [0.0, 0.0, 40.0, 40.0]);
    }

    #[test]
    fn nms_and_centre_rule() {
        let d = |x: f32, s: f32| Detection {
            bbox: [x, 100.0, x + 40.0, 140.0],
            score: s,
            class: 0,
            point: [x + 20.0, 120.0],
        };
        let kept = nms(vec![d(100.0, 0.6), d(105.0, 0.9), d(300.0, 0.5)], 0.5);
        assert_eq!(kept.len(), 2);
        assert_eq!(kept[0].score, 0.9);
        let centre = nearest_to_centre(&kept, 640, 480).expect("one");
        assert_eq!(
            centre.bbox[0], 300.0,
            "the box nearer (320, 240) wins over the higher score"
        );
    }

    #[test]
    fn boxes_on_the_gripper_mask_are_not_chosen() {
        let (w, h) = (640, 480);
        let mut mask = vec![0u8; w * h];
        for y in 300..480 {
            for x in 250..400 {
                mask[y * w + x] = 255;
            }
        }
        let gripper = Detection {
            bbox: [280.0, 310.0, 360.0, 380.0],
            score: 0.9,
            class: 0,
            point: [320.0, 345.0],
        };
        let target = Detection {
            bbox: [500.0, 40.0, 540.0, 80.0],
            score: 0.8,
            class: 0,
            point: [520.0, 60.0],
        };
        assert_eq!(masked_fraction(gripper.bbox, &mask, w, h), 1.0);
        assert_eq!(masked_fraction(target.bbox, &mask, w, h), 0.0);
        let both = [gripper, target];
        assert_eq!(
            nearest_to_centre(&both, w, h),
            Some(gripper),
            "the centre rule alone"
        );
        assert_eq!(
            select_target(&both, Some(&mask), w, h, 0.5, None),
            Some(target)
        );
        assert_eq!(
            select_target(&both, Some(&mask), w, h, 1.0, None),
            Some(gripper)
        );
        assert_eq!(select_target(&both, None, w, h, 0.5, None), Some(gripper));
    }

    #[test]
    fn the_target_stays_the_object_seen_before() {
        let (w, h) = (640, 480);
        // The neighbour is nearer the centre now, the target where it was last seen.
        let (neighbour, target) = (at(330.0, 250.0), at(420.0, 250.0));
        let both = [neighbour, target];
        let prior = |u: f32| Prior {
            pixel: [u, 252.0],
            gate_px: 60.0,
        };
        assert_eq!(select_target(&both, None, w, h, 1.0, None), Some(neighbour));
        assert_eq!(
            select_target(&both, None, w, h, 1.0, Some(prior(410.0))),
            Some(target)
        );
        // Missed in this frame: nothing within the gate, so the centre rule decides.
        assert_eq!(
            select_target(&[neighbour], None, w, h, 1.0, Some(prior(500.0))),
            Some(neighbour)
        );
    }

    #[test]
    fn a_missed_target_is_waited_for_before_the_centre_rule_chooses_again() {
        let (w, h) = (640, 480);
        let (neighbour, target) = (at(330.0, 250.0), at(420.0, 250.0));
        let prior = Some(Prior {
            pixel: [418.0, 251.0],
            gate_px: 60.0,
        });
        let ms = 1_000_000u64;
        let mut a = Association::new(1.0);
        let mut choose =
            |d: &[Detection], t_ms: u64| a.choose(d, None, w, h, 1.0, prior, t_ms * ms);
        assert_eq!(choose(&[neighbour, target], 0), Some(target));
        // The detector misses the target: no target, not the neighbour ...
        assert_eq!(choose(&[neighbour], 70), None);
        assert_eq!(choose(&[neighbour], 900), None);
        // ... until it is seen again,
        assert_eq!(choose(&[neighbour, target], 1000), Some(target));
        // or a whole second has passed without it.
        assert_eq!(choose(&[neighbour], 1100), None);
        assert_eq!(choose(&[neighbour], 2100), Some(neighbour));
        // Without a prior (no 3D point yet) the centre rule decides at once.
        let mut fresh = Association::new(1.0);
        assert_eq!(
            fresh.choose(&[neighbour, target], None, w, h, 1.0, None, 0),
            Some(neighbour)
        );
    }

    #[test]
    fn bad_detector_files_name_the_key() {
        let dir = std::env::temp_dir().join(format!("svm-det-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let write = |name: &str, text: &str| {
            let p = dir.join(name);
            std::fs::write(&p, text).expect("write");
            p
        };
        let p = write("a.toml", "model = \"m.onnx\"\nlayout = \"yolo\"\nscore_threshold = 2.0\n[labels.knob]\nclasses = [0]\n");
        assert!(DetectorFile::load(&p)
            .unwrap_err()
            .to_string()
            .contains("score_threshold"));
        let p = write(
            "b.toml",
            "model = \"m.onnx\"\nlayout = \"ssd\"\n[labels.knob]\nclasses = [0]\n",
        );
        let msg = DetectorFile::load(&p).unwrap_err().to_string();
        assert!(msg.contains("b.toml") && msg.contains("ssd"), "{msg}");
        let p = write(
            "c.toml",
            "model = \"m.onnx\"\nlayout = \"yolo\"\n[labels.knob]\nclasses = []\n",
        );
        assert!(DetectorFile::load(&p)
            .unwrap_err()
            .to_string()
            .contains("labels.knob.classes"));
        let p = write(
            "d.toml",
            "model = \"m.onnx\"\nlayout = \"yolo\"\n[labels.knob]\nclasses = [0]\n",
        );
        let file = DetectorFile::load(&p).expect("valid");
        assert!(file
            .wanted(&p, "handle")
            .unwrap_err()
            .to_string()
            .contains("label `handle`"));
        let err = match Detector::load(&p) {
            Err(e) => e.to_string(),
            Ok(_) => panic!("missing model"),
        };
        assert!(err.contains("m.onnx") && err.contains("not found"), "{err}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
