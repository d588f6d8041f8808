//! The open-vocabulary detector layouts' parts: YOLO-World's run-time text features and
//! `scores`/`boxes` outputs, and OWLv2's preprocessing, token inputs and outputs. The
//! [`crate::detector::Detector`] runs them; these are pure functions with unit tests.
//!
//! - `yolo-world`: the export that takes CLIP text features at run time
//!   (wkentaro/yolo-world-onnx): `images` [1, 3, S, S] letterboxed RGB in [0, 1] and
//!   `text_features` [1, nc, D] (L2-normalised rows, one per class, conventionally a blank
//!   class last) → `scores` [1, N, nc] and `boxes` [1, N, 4] (x0, y0, x1, y1 input pixels,
//!   before NMS). An Ultralytics-style export with a text input and one `output0`
//!   [1, 4 + nc, N] is decoded as the `yolo` layout is. The features come from a JSON file next
//!   to the model ([`TextFeatures`]), so a new label is a new row, not a new export.
//! - `owlv2`: the Hugging Face OWLv2 export (`optimum-cli export onnx --task
//!   zero-shot-object-detection`): `pixel_values` [1, 3, S, S] — the frame padded to a square
//!   at the bottom and right with grey 0.5, resized, CLIP-normalised — with pre-tokenised
//!   `input_ids` [Q, L] and `attention_mask` [Q, L] from the detector file → `logits`
//!   [1, N, Q] (sigmoid: the score) and `pred_boxes` [1, N, 4] (cx, cy, w, h in [0, 1] of the
//!   padded square).

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::detector::{best_wanted, Detection, InputTransform, Wanted};

/// CLIP's image mean (OWL-ViT and OWLv2 normalise with it).
pub const CLIP_MEAN: [f32; 3] = [0.481_454_66, 0.457_827_5, 0.408_210_73];
/// CLIP's image standard deviation.
pub const CLIP_STD: [f32; 3] = [0.268_629_54, 0.261_302_6, 0.275_777_1];

/// CLIP's end-of-text token: the OWL processors' attention mask ends with it.
const CLIP_END_OF_TEXT: i64 = 49407;

/// The text features of a `yolo-world` detector (a JSON file next to the model):
/// `{"classes": ["knob", "handle", " "], "features": [[…D floats…], …]}`, one row per class,
/// in the order of the model's `text_features` rows.
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct TextFeatures {
    /// Each row's prompt (documentation; the detector file's labels name rows by index).
    pub classes: Vec<String>,
    /// Each class's text embedding.
    pub features: Vec<Vec<f32>>,
}

/// Why a text-features file could not be used.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the `#[error]` messages say what each variant means
pub enum TextFeaturesError {
    #[error("cannot read text features {path}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("text features {path}: {message}")]
    Invalid { path: PathBuf, message: String },
}

impl TextFeatures {
    /// Reads `path`, checks every row has the same, non-zero length and norm.
    pub fn load(path: &Path) -> Result<Self, TextFeaturesError> {
        let invalid = |message: String| TextFeaturesError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|source| TextFeaturesError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let file: TextFeatures = serde_json::from_str(&text).map_err(|e| invalid(e.to_string()))?;
        let dim = file.features.first().map_or(0, Vec::len);
        if dim == 0 {
            return Err(invalid(
                "`features` needs one or more non-empty rows".into(),
            ));
        }
        if file.classes.len() != file.features.len() {
            return Err(invalid(format!(
                "{} classes but {} feature rows",
                file.classes.len(),
                file.features.len()
            )));
        }
        for (i, row) in file.features.iter().enumerate() {
            if row.len() != dim {
                return Err(invalid(format!(
                    "row {i} (`{}`) has {} values, row 0 has {dim}",
                    file.classes[i],
                    row.len()
                )));
            }
            if !row.iter().all(|v| v.is_finite()) || row.iter().all(|&v| v == 0.0) {
                return Err(invalid(format!(
                    "row {i} (`{}`) is zero or not finite",
                    file.classes[i]
                )));
            }
        }
        Ok(file)
    }

    /// The embedding size D.
    pub fn dim(&self) -> usize {
        self.features.first().map_or(0, Vec::len)
    }

    /// The rows, each scaled to unit length (as YOLO-World's text features are), flat
    /// `[nc × D]`.
    pub fn normalised(&self) -> Vec<f32> {
        self.features
            .iter()
            .flat_map(|row| {
                let norm = row.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-12);
                row.iter().map(move |v| v / norm)
            })
            .collect()
    }
}

/// Decodes `scores` [N, nc] and `boxes` [N, 4] (x0, y0, x1, y1 input pixels) into frame-pixel
/// detections of the wanted classes, one per box (its best wanted class); the point is the box
/// centre.
pub fn decode_scores_boxes(
    scores: &[f32],
    boxes: &[f32],
    classes: usize,
    transform: &InputTransform,
    wanted: &Wanted,
) -> Vec<Detection> {
    let n = scores
        .len()
        .checked_div(classes)
        .unwrap_or(0)
        .min(boxes.len() / 4);
    let mut out = Vec::new();
    for i in 0..n {
        let Some((score, class)) = best_wanted(wanted, classes, |c| scores[i * classes + c]) else {
            continue;
        };
        let b = &boxes[4 * i..4 * i + 4];
        let [x0, y0] = transform.frame_from_input(b[0], b[1]);
        let [x1, y1] = transform.frame_from_input(b[2], b[3]);
        out.push(Detection {
            bbox: [x0, y0, x1, y1],
            score,
            class,
            point: [(x0 + x1) / 2.0, (y0 + y1) / 2.0],
        });
    }
    out
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// Decodes OWLv2's `logits` [N, Q] and `pred_boxes` [N, 4] (cx, cy, w, h in [0, 1] of the
/// padded square, `side` frame pixels across) into detections of the wanted queries.
pub fn decode_owl(
    logits: &[f32],
    boxes: &[f32],
    queries: usize,
    side: f32,
    wanted: &Wanted,
) -> Vec<Detection> {
    let n = logits
        .len()
        .checked_div(queries)
        .unwrap_or(0)
        .min(boxes.len() / 4);
    let mut out = Vec::new();
    for i in 0..n {
        let Some((score, class)) =
            best_wanted(wanted, queries, |q| sigmoid(logits[i * queries + q]))
        else {
            continue;
        };
        let b = &boxes[4 * i..4 * i + 4];
        let (cx, cy, bw, bh) = (b[0] * side, b[1] * side, b[2] * side, b[3] * side);
        out.push(Detection {
            bbox: [cx - bw / 2.0, cy - bh / 2.0, cx + bw / 2.0, cy + bh / 2.0],
            score,
            class,
            point: [cx, cy],
        });
    }
    out
}

/// OWLv2's preprocessing of interleaved RGB8 `w`×`h`: padded at the bottom and right to a
/// square of grey 0.5, resized bilinearly to `size`, normalised with `mean` and `std`;
/// planar `[3, size, size]` into `out`. Returns the padded square's side in frame pixels.
pub fn owl_pixels(
    rgb: &[u8],
    w: usize,
    h: usize,
    size: usize,
    mean: [f32; 3],
    std: [f32; 3],
    out: &mut Vec<f32>,
) -> f32 {
    let side = w.max(h);
    let scale = side as f32 / size as f32;
    out.clear();
    out.resize(3 * size * size, 0.0);
    let plane = size * size;
    let value = |x: usize, y: usize, c: usize| -> f32 {
        if x < w && y < h {
            rgb[3 * (y * w + x) + c] as f32 / 255.0
        } else {
            0.5
        }
    };
    for v in 0..size {
        let sy = ((v as f32 + 0.5) * scale - 0.5).clamp(0.0, (side - 1) as f32);
        let (y0, fy) = (sy as usize, sy.fract());
        let y1 = (y0 + 1).min(side - 1);
        for u in 0..size {
            let sx = ((u as f32 + 0.5) * scale - 0.5).clamp(0.0, (side - 1) as f32);
            let (x0, fx) = (sx as usize, sx.fract());
            let x1 = (x0 + 1).min(side - 1);
            for c in 0..3 {
                let top = value(x0, y0, c) * (1.0 - fx) + value(x1, y0, c) * fx;
                let bottom = value(x0, y1, c) * (1.0 - fx) + value(x1, y1, c) * fx;
                let p = top * (1.0 - fy) + bottom * fy;
                out[c * plane + v * size + u] = (p - mean[c]) / std[c];
            }
        }
    }
    side as f32
}

/// The attention mask the OWL processors make for `input_ids`: 1 up to and including the
/// first end-of-text token; a row without one, 1 wherever the id is not the padding 0.
pub fn owl_attention_mask(input_ids: &[Vec<i64>]) -> Vec<Vec<i64>> {
    input_ids
        .iter()
        .map(
            |row| match row.iter().position(|&t| t == CLIP_END_OF_TEXT) {
                Some(end) => (0..row.len()).map(|i| i64::from(i <= end)).collect(),
                None => row.iter().map(|&t| i64::from(t != 0)).collect(),
            },
        )
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wanted(classes: &[i64], threshold: f32) -> Wanted {
        Wanted {
            classes: classes.to_vec(),
            score_threshold: threshold,
        }
    }

    const IDENTITY: InputTransform = InputTransform {
        scale_x: 1.0,
        scale_y: 1.0,
        pad_x: 0.0,
        pad_y: 0.0,
    };

    #[test]
    fn scores_and_boxes_give_the_best_wanted_class_per_box() {
        // Two boxes, three classes (knob, handle, blank).
        let scores = [0.9, 0.1, 0.95, 0.2, 0.6, 0.0];
        let boxes = [0.0, 0.0, 10.0, 20.0, 30.0, 30.0, 50.0, 40.0];
        let d = decode_scores_boxes(&scores, &boxes, 3, &IDENTITY, &wanted(&[0], 0.5));
        assert_eq!(d.len(), 1, "the blank class is not wanted: {d:?}");
        assert_eq!((d[0].class, d[0].point), (0, [5.0, 10.0]));
        let d = decode_scores_boxes(&scores, &boxes, 3, &IDENTITY, &wanted(&[0, 1], 0.5));
        assert_eq!(d.len(), 2);
        assert_eq!((d[1].class, d[1].score, d[1].point), (1, 0.6, [40.0, 35.0]));
        assert!(decode_scores_boxes(&scores, &boxes, 3, &IDENTITY, &wanted(&[7], 0.0)).is_empty());
    }

    #[test]
    fn owl_boxes_are_fractions_of_the_padded_square() {
        let logits = [4.0, -4.0, -4.0, 4.0];
        let boxes = [0.5, 0.25, 0.1, 0.1, 0.2, 0.8, 0.2, 0.2];
        let d = decode_owl(&logits, &boxes, 2, 640.0, &wanted(&[1], 0.5));
        assert_eq!(d.len(), 1);
        assert_eq!(d[0].point, [128.0, 512.0]);
        assert!((d[0].bbox[0] - 64.0).abs() < 1e-4 && (d[0].bbox[3] - 576.0).abs() < 1e-4);
        assert!((d[0].score - sigmoid(4.0)).abs() < 1e-6);
    }

    #[test]
    fn owl_pixels_pad_below_and_right_and_normalise() {
        // A white 4×2 frame: its bottom half is the grey padding.
        let rgb = vec![255u8; 3 * 4 * 2];
        let mut out = Vec::new();
        let side = owl_pixels(&rgb, 4, 2, 4, CLIP_MEAN, CLIP_STD, &mut out);
        assert_eq!(side, 4.0);
        let white = (1.0 - CLIP_MEAN[0]) / CLIP_STD[0];
        let grey = (0.5 - CLIP_MEAN[0]) / CLIP_STD[0];
        assert!((out[0] - white).abs() < 1e-5, "{}", out[0]);
        assert!((out[3 * 4 + 3] - grey).abs() < 1e-5, "{}", out[15]);
    }

    #[test]
    fn the_attention_mask_ends_at_the_end_of_text_token() {
        let mask = owl_attention_mask(&[vec![49406, 7, 49407, 0, 0], vec![3, 4, 0]]);
        assert_eq!(mask, vec![vec![1, 1, 1, 0, 0], vec![1, 1, 0]]);
    }

    #[test]
    fn text_features_are_checked_and_normalised() {
        let dir = std::env::temp_dir().join(format!("svm-text-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("t.json");
        std::fs::write(
            &path,
            r#"{"classes": ["a", "b"], "features": [[3, 4], [0, 2]]}"#,
        )
        .expect("write");
        let t = TextFeatures::load(&path).expect("valid");
        assert_eq!(t.dim(), 2);
        assert_eq!(t.normalised(), vec![0.6, 0.8, 0.0, 1.0]);
        std::fs::write(
            &path,
            r#"{"classes": ["a", "b"], "features": [[3, 4], [2]]}"#,
        )
        .expect("write");
        let msg = TextFeatures::load(&path).unwrap_err().to_string();
        assert!(msg.contains("row 1 (`b`) has 1 values"), "{msg}");
        std::fs::write(&path, r#"{"classes": ["a"], "features": [[0, 0]]}"#).expect("write");
        let msg = TextFeatures::load(&path).unwrap_err().to_string();
        assert!(msg.contains("zero"), "{msg}");
    }
}
