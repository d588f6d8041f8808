//! `inpainter:onnx`: an image-inpainting ONNX export fills the holes of a frame.
//!
//! Two export layouts:
//! - [`ModelLayout::Migan`] — the official MI-GAN ONNX pipeline: inputs `image` uint8
//!   `[1, 3, H, W]` RGB and `mask` uint8 `[1, 1, H, W]` with 255 = known, 0 = hole; output
//!   `result` uint8 `[1, 3, H, W]`. H and W may be dynamic (the pipeline resizes inside).
//! - [`ModelLayout::Lama`] — the usual LaMa exports: `image` float32 `[1, 3, S, S]` RGB in
//!   [0, 1] and `mask` float32 `[1, 1, S, S]` with 1 = hole; output `output` float32
//!   `[1, 3, S, S]` in 0–255 (S = 512 in the common export).
//! - [`ModelLayout::Video`] — a video inpainter in the way of ProPainter (which has no ONNX
//!   export itself): `frames` uint8 `[1, T, 3, H, W]` RGB, oldest first and the current frame
//!   last, `masks` uint8 `[1, T, 1, H, W]` with 255 = known, output `result` uint8
//!   `[1, 3, H, W]`, the current frame painted. The earlier frames are the raw frames the
//!   stage saw before, with their gripper masks (the paper: 10 of them, T = 11), cut at the
//!   current frame's crop.
//!
//! The holes of a 640×480 wrist frame are two finger-sized regions, or one: each connected
//! region, grown by a context margin and made as square as the frame allows, is one crop
//! ([`crop_boxes`]); the crop is resized to the model's input (bilinear; the hole mask so
//! that every hole pixel stays a hole), the model runs, and its output is resized back and
//! composited into the hole pixels only. Known pixels are never changed.
//!
//! A TOML file describes the model (`config/inpainters/`, [`InpainterFile`]).

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use svm_onnx::ort::session::Session;
use svm_onnx::ort::value::TensorRef;
use svm_onnx::{Dim, RuntimeConfig, RuntimeSection, TensorElementType, TensorSpec};

/// Which export layout the model has.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ModelLayout {
    /// MI-GAN's ONNX pipeline: uint8 image and mask (255 = known), uint8 result.
    Migan,
    /// LaMa: float image in [0, 1], float mask (1 = hole), float output in 0–255.
    Lama,
    /// A video inpainter: T uint8 frames and masks (255 = known), the current one last; the
    /// current frame painted.
    Video,
}

impl ModelLayout {
    fn default_names(self) -> [&'static str; 3] {
        match self {
            ModelLayout::Migan => ["image", "mask", "result"],
            ModelLayout::Lama => ["image", "mask", "output"],
            ModelLayout::Video => ["frames", "masks", "result"],
        }
    }

    fn element(self) -> TensorElementType {
        match self {
            ModelLayout::Migan | ModelLayout::Video => TensorElementType::Uint8,
            ModelLayout::Lama => TensorElementType::Float32,
        }
    }
}

/// Tensor names of the export (default: the layout's).
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InpainterTensors {
    /// The image input.
    pub image: Option<String>,
    /// The mask input.
    pub mask: Option<String>,
    /// The painted image.
    pub output: Option<String>,
}

/// An inpainter file (`config/inpainters/*.toml`).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InpainterFile {
    /// The ONNX model, relative to the file.
    pub model: PathBuf,
    /// The export's layout.
    pub layout: ModelLayout,
    /// Side of the square the crop is resized to, for a model whose input size is dynamic
    /// (0: the crop goes in at its own size). A model with a fixed input gets that size.
    #[serde(default = "default_input_size")]
    pub input_size: usize,
    /// Context around each hole region in the crop (frame pixels).
    #[serde(default = "default_margin")]
    pub crop_margin_px: usize,
    /// `video`: frames given to a model whose frame count is dynamic, the current one
    /// included (a fixed count is read from the model).
    #[serde(default = "default_window")]
    pub window: usize,
    /// Tensor names.
    #[serde(default)]
    pub tensors: InpainterTensors,
    /// `[runtime]`: library, provider, threads.
    #[serde(default)]
    pub runtime: RuntimeSection,
}

fn default_input_size() -> usize {
    256
}
fn default_margin() -> usize {
    24
}
fn default_window() -> usize {
    11
}

/// Why an inpainter could not be loaded (its errors name the `inpainter file`).
pub type LoadInpainterError = svm_onnx::LoadModelFileError;

const FILE_KIND: &str = "inpainter file";

/// Why one inpainting failed.
pub type InpaintModelError = svm_onnx::InferenceError;

impl InpainterFile {
    /// Reads and checks `path`.
    pub fn load(path: &Path) -> Result<Self, LoadInpainterError> {
        let file: InpainterFile = svm_onnx::read_model_file(FILE_KIND, path)?;
        let invalid =
            |key: &str, message: String| LoadInpainterError::invalid(FILE_KIND, path, key, message);
        if file.input_size > 2048 {
            return Err(invalid("input_size", "must be at most 2048".into()));
        }
        if !(2..=32).contains(&file.window) {
            return Err(invalid("window", "must lie in [2, 32]".into()));
        }
        file.runtime
            .config(path)
            .map_err(|e| invalid("runtime.provider", e))?;
        Ok(file)
    }

    /// The runtime this file asks for (the provider was checked by [`InpainterFile::load`]).
    pub fn runtime_config(&self, path: &Path) -> RuntimeConfig {
        self.runtime.config(path).unwrap_or_default()
    }

    /// The image, mask and output tensor names.
    pub fn names(&self) -> [String; 3] {
        let [i, m, o] = self.layout.default_names();
        let t = &self.tensors;
        [
            t.image.clone().unwrap_or_else(|| i.into()),
            t.mask.clone().unwrap_or_else(|| m.into()),
            t.output.clone().unwrap_or_else(|| o.into()),
        ]
    }
}

/// A crop of the frame, `[x0, y0, x1, y1)` in pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CropBox {
    /// Left column.
    pub x0: usize,
    /// Top row.
    pub y0: usize,
    /// One past the right column.
    pub x1: usize,
    /// One past the bottom row.
    pub y1: usize,
}

impl CropBox {
    /// Columns.
    pub fn width(&self) -> usize {
        self.x1 - self.x0
    }
    /// Rows.
    pub fn height(&self) -> usize {
        self.y1 - self.y0
    }
    fn overlaps(&self, o: &CropBox) -> bool {
        self.x0 < o.x1 && o.x0 < self.x1 && self.y0 < o.y1 && o.y0 < self.y1
    }
    fn union(&self, o: &CropBox) -> CropBox {
        CropBox {
            x0: self.x0.min(o.x0),
            y0: self.y0.min(o.y0),
            x1: self.x1.max(o.x1),
            y1: self.y1.max(o.y1),
        }
    }
}

/// Grows `[a0, a1)` to `len` (at most `n`) about its centre, shifted to lie in `[0, n)`.
fn widen(a0: usize, a1: usize, len: usize, n: usize) -> (usize, usize) {
    let len = len.min(n).max(a1 - a0);
    let centre = (a0 + a1) / 2;
    let start = centre.saturating_sub(len / 2).min(n - len);
    (start, start + len)
}

/// The crops that cover the holes (`hole[i] != 0`) of a `w`×`h` frame: each 8-connected hole
/// region's bounding box grown by `margin` on every side, boxes that overlap merged, each then
/// made square where the frame allows (its shorter side grown about its centre).
pub fn crop_boxes(hole: &[u8], w: usize, h: usize, margin: usize) -> Vec<CropBox> {
    let mut seen = vec![false; w * h];
    let mut boxes: Vec<CropBox> = Vec::new();
    let mut stack = Vec::new();
    for start in 0..w * h {
        if hole[start] == 0 || seen[start] {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
        while let Some(i) = stack.pop() {
            let (x, y) = (i % w, i / w);
            x0 = x0.min(x);
            y0 = y0.min(y);
            x1 = x1.max(x + 1);
            y1 = y1.max(y + 1);
            for ny in y.saturating_sub(1)..(y + 2).min(h) {
                for nx in x.saturating_sub(1)..(x + 2).min(w) {
                    let j = ny * w + nx;
                    if hole[j] != 0 && !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        boxes.push(CropBox {
            x0: x0.saturating_sub(margin),
            y0: y0.saturating_sub(margin),
            x1: (x1 + margin).min(w),
            y1: (y1 + margin).min(h),
        });
    }
    // Merge until no two overlap (a merged box can reach a third).
    let mut merged = true;
    while merged {
        merged = false;
        'outer: for a in 0..boxes.len() {
            for b in a + 1..boxes.len() {
                if boxes[a].overlaps(&boxes[b]) {
                    boxes[a] = boxes[a].union(&boxes[b]);
                    boxes.swap_remove(b);
                    merged = true;
                    break 'outer;
                }
            }
        }
    }
    for b in &mut boxes {
        let side = b.width().max(b.height());
        (b.x0, b.x1) = widen(b.x0, b.x1, side, w);
        (b.y0, b.y1) = widen(b.y0, b.y1, side, h);
    }
    boxes.sort_by_key(|b| (b.y0, b.x0));
    boxes
}

/// The model's input for one crop: the crop of interleaved RGB8 `rgb` (frame width `w`)
/// resized bilinearly to `mw`×`mh` from its known pixels only (the gripper never bleeds into
/// the known pixels around a hole), planar `[3, mh, mw]` in 0–255, hole pixels zero; and the
/// hole mask at that size (true = hole), conservative: a model pixel is a hole if any frame
/// pixel it covers is one, or all four it interpolates from are.
pub fn model_input(
    rgb: &[u8],
    hole: &[u8],
    w: usize,
    crop: CropBox,
    mw: usize,
    mh: usize,
) -> (Vec<f32>, Vec<bool>) {
    let (cw, ch) = (crop.width(), crop.height());
    let sx = cw as f32 / mw as f32;
    let sy = ch as f32 / mh as f32;
    let mut holes = vec![false; mw * mh];
    for y in crop.y0..crop.y1 {
        for x in crop.x0..crop.x1 {
            if hole[y * w + x] != 0 {
                let u = (((x - crop.x0) as f32 / sx) as usize).min(mw - 1);
                let v = (((y - crop.y0) as f32 / sy) as usize).min(mh - 1);
                holes[v * mw + u] = true;
            }
        }
    }
    let plane = mw * mh;
    let mut planar = vec![0.0f32; 3 * plane];
    for v in 0..mh {
        let fy = ((v as f32 + 0.5) * sy - 0.5).clamp(0.0, (ch - 1) as f32);
        let (y0, ty) = (fy as usize, fy.fract());
        let y1 = (y0 + 1).min(ch - 1);
        for u in 0..mw {
            let o = v * mw + u;
            if holes[o] {
                continue;
            }
            let fx = ((u as f32 + 0.5) * sx - 0.5).clamp(0.0, (cw - 1) as f32);
            let (x0, tx) = (fx as usize, fx.fract());
            let x1 = (x0 + 1).min(cw - 1);
            let mut sum = [0.0f32; 3];
            let mut weight = 0.0f32;
            for (xx, yy, wgt) in [
                (x0, y0, (1.0 - tx) * (1.0 - ty)),
                (x1, y0, tx * (1.0 - ty)),
                (x0, y1, (1.0 - tx) * ty),
                (x1, y1, tx * ty),
            ] {
                let i = (crop.y0 + yy) * w + crop.x0 + xx;
                if hole[i] != 0 || wgt <= 0.0 {
                    continue;
                }
                for (c, s) in sum.iter_mut().enumerate() {
                    *s += wgt * rgb[3 * i + c] as f32;
                }
                weight += wgt;
            }
            if weight <= 0.0 {
                holes[o] = true;
                continue;
            }
            for (c, s) in sum.iter().enumerate() {
                planar[c * plane + o] = s / weight;
            }
        }
    }
    (planar, holes)
}

/// Writes the model's planar `[3, mh, mw]` output (0–255) back into the hole pixels of the
/// crop (bilinear); returns how many pixels it wrote.
pub fn composite(
    output: &[f32],
    mw: usize,
    mh: usize,
    hole: &[u8],
    w: usize,
    crop: CropBox,
    rgb: &mut [u8],
) -> u32 {
    let (cw, ch) = (crop.width(), crop.height());
    let sx = mw as f32 / cw as f32;
    let sy = mh as f32 / ch as f32;
    let plane = mw * mh;
    let mut written = 0;
    for y in crop.y0..crop.y1 {
        for x in crop.x0..crop.x1 {
            let i = y * w + x;
            if hole[i] == 0 {
                continue;
            }
            let fy = (((y - crop.y0) as f32 + 0.5) * sy - 0.5).clamp(0.0, (mh - 1) as f32);
            let fx = (((x - crop.x0) as f32 + 0.5) * sx - 0.5).clamp(0.0, (mw - 1) as f32);
            let (v0, ty) = (fy as usize, fy.fract());
            let (u0, tx) = (fx as usize, fx.fract());
            let (v1, u1) = ((v0 + 1).min(mh - 1), (u0 + 1).min(mw - 1));
            for c in 0..3 {
                let p = |u: usize, v: usize| output[c * plane + v * mw + u];
                let top = p(u0, v0) * (1.0 - tx) + p(u1, v0) * tx;
                let bottom = p(u0, v1) * (1.0 - tx) + p(u1, v1) * tx;
                rgb[3 * i + c] = (top * (1.0 - ty) + bottom * ty).round().clamp(0.0, 255.0) as u8;
            }
            written += 1;
        }
    }
    written
}

/// What one inpainting did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ModelReport {
    /// Model runs (one per crop).
    pub crops: u32,
    /// Hole pixels written.
    pub filled: u32,
}

/// An inpainting model on an ort session.
pub struct OnnxInpainter {
    /// The file it was loaded from.
    pub path: PathBuf,
    /// Its contents.
    pub file: InpainterFile,
    model_path: PathBuf,
    session: Session,
    names: [String; 3],
    /// The model's fixed input size `[h, w]`, if it has one.
    fixed_hw: Option<[usize; 2]>,
    /// Frames per run: 1 for the image layouts, T for `video`.
    window: usize,
    /// `video`: the raw frames seen before the current one and their masks, oldest first
    /// (at most `window - 1`).
    history: VecDeque<(Vec<u8>, Vec<u8>)>,
}

impl OnnxInpainter {
    /// Loads the file at `path` and its model, checking the model's tensors against the
    /// layout (a mismatch names the tensor).
    pub fn load(path: &Path) -> Result<Self, LoadInpainterError> {
        let file = InpainterFile::load(path)?;
        let model_path = path.parent().unwrap_or(Path::new(".")).join(&file.model);
        let session = svm_onnx::open_session(&model_path, &file.runtime_config(path))?;
        let names = file.names();
        let element = file.layout.element();
        let image_dims = [Dim::Fixed(1), Dim::Fixed(3), Dim::Any, Dim::Any];
        let video = file.layout == ModelLayout::Video;
        let (frames_dims, mask_dims) = if video {
            (
                vec![Dim::Fixed(1), Dim::Any, Dim::Fixed(3), Dim::Any, Dim::Any],
                vec![Dim::Fixed(1), Dim::Any, Dim::Fixed(1), Dim::Any, Dim::Any],
            )
        } else {
            (
                image_dims.to_vec(),
                vec![Dim::Fixed(1), Dim::Fixed(1), Dim::Any, Dim::Any],
            )
        };
        let (mut ins, outs) = svm_onnx::check_signature(
            &model_path,
            &session,
            &[
                TensorSpec::new(&names[0], element, &frames_dims),
                TensorSpec::new(&names[1], element, &mask_dims),
            ],
            &[TensorSpec::new(&names[2], element, &image_dims)],
        )?;
        let shape_error =
            |side, name: &str, expected: &str, found: &[i64]| svm_onnx::SignatureError::Shape {
                model: model_path.display().to_string(),
                side,
                name: name.to_string(),
                expected: expected.to_string(),
                found: format!("{found:?}"),
            };
        let mut window = 1;
        if video {
            // The frame count: the model's, else the file's; the masks must agree.
            window = match ins[0][1] {
                t if t > 0 => t as usize,
                _ => file.window,
            };
            if ins[1][1] > 0 && ins[1][1] != window as i64 {
                let expected = format!("[1, {window}, 1, H, W] (the frames of `{}`)", names[0]);
                return Err(
                    shape_error(svm_onnx::Side::Input, &names[1], &expected, &ins[1]).into(),
                );
            }
            if window < 2 {
                let expected = "[1, T, 3, H, W] with T ≥ 2 (the current frame and earlier ones)";
                return Err(
                    shape_error(svm_onnx::Side::Input, &names[0], expected, &ins[0]).into(),
                );
            }
            // From here on the frames and masks read as one frame's image and mask.
            for shape in &mut ins {
                shape.remove(1);
            }
        }
        let fixed_hw = match (ins[0][2], ins[0][3]) {
            (h, w) if h > 0 && w > 0 => Some([h as usize, w as usize]),
            (h, w) if h < 0 && w < 0 => None,
            _ => {
                return Err(shape_error(
                    svm_onnx::Side::Input,
                    &names[0],
                    "[1, 3, H, W] with H and W both fixed or both dynamic",
                    &ins[0],
                )
                .into())
            }
        };
        if let Some([h, w]) = fixed_hw {
            let fits = |shape: &[i64]| {
                (shape[2] < 0 || shape[2] == h as i64) && (shape[3] < 0 || shape[3] == w as i64)
            };
            if !fits(&ins[1]) {
                let expected = format!("[1, 1, {h}, {w}] (the size of `{}`)", names[0]);
                return Err(
                    shape_error(svm_onnx::Side::Input, &names[1], &expected, &ins[1]).into(),
                );
            }
            if !fits(&outs[0]) {
                let expected = format!("[1, 3, {h}, {w}] (the size of `{}`)", names[0]);
                return Err(
                    shape_error(svm_onnx::Side::Output, &names[2], &expected, &outs[0]).into(),
                );
            }
        }
        tracing::info!(
            model = %model_path.display(),
            layout = ?file.layout,
            input = ?fixed_hw.map_or([file.input_size; 2], |hw| hw),
            frames = window,
            "inpainting model loaded"
        );
        Ok(Self {
            path: path.to_path_buf(),
            file,
            model_path,
            session,
            names,
            fixed_hw,
            window,
            history: VecDeque::new(),
        })
    }

    /// Keeps a raw frame and its gripper mask for the frames after it (`video` only; the
    /// image layouts keep nothing).
    pub fn remember(&mut self, rgb: &[u8], mask: &[u8]) {
        if self.window < 2 {
            return;
        }
        if self.history.len() == self.window - 1 {
            self.history.pop_front();
        }
        self.history.push_back((rgb.to_vec(), mask.to_vec()));
    }

    /// Forgets the kept frames (a new task).
    pub fn forget(&mut self) {
        self.history.clear();
    }

    /// Frames kept for a `video` model.
    pub fn remembered(&self) -> usize {
        self.history.len()
    }

    /// The model's input `[h, w]` for a crop.
    fn input_hw(&self, crop: CropBox) -> [usize; 2] {
        self.fixed_hw.unwrap_or(match self.file.input_size {
            0 => [crop.height(), crop.width()],
            s => [s, s],
        })
    }

    /// Paints the hole pixels (`hole[i] != 0`) of interleaved RGB8 `rgb` (`w`×`h`) in place.
    pub fn inpaint(
        &mut self,
        rgb: &mut [u8],
        hole: &[u8],
        w: usize,
        h: usize,
    ) -> Result<ModelReport, InpaintModelError> {
        let mut report = ModelReport::default();
        for crop in crop_boxes(&hole[..w * h], w, h, self.file.crop_margin_px) {
            let [mh, mw] = self.input_hw(crop);
            let (mut planar, mut holes) = model_input(rgb, hole, w, crop, mw, mh);
            if self.window > 1 {
                // Oldest first, the current frame last; too short a history repeats its
                // oldest frame (or the current one) at the front.
                let mut sequence: Vec<(Vec<f32>, Vec<bool>)> = self
                    .history
                    .iter()
                    .map(|(past, mask)| model_input(past, mask, w, crop, mw, mh))
                    .collect();
                let filler = sequence
                    .first()
                    .cloned()
                    .unwrap_or_else(|| (planar.clone(), holes.clone()));
                while sequence.len() < self.window - 1 {
                    sequence.insert(0, filler.clone());
                }
                sequence.push((planar, holes));
                planar = sequence
                    .iter()
                    .flat_map(|(p, _)| p.iter().copied())
                    .collect();
                holes = sequence
                    .iter()
                    .flat_map(|(_, m)| m.iter().copied())
                    .collect();
            }
            let output = self.run(&planar, &holes, mw, mh)?;
            report.filled += composite(&output, mw, mh, hole, w, crop, rgb);
            report.crops += 1;
        }
        Ok(report)
    }

    /// One model run on a planar 0–255 image and its hole mask; the output, planar 0–255.
    fn run(
        &mut self,
        planar: &[f32],
        holes: &[bool],
        mw: usize,
        mh: usize,
    ) -> Result<Vec<f32>, InpaintModelError> {
        let model = self.model_path.clone();
        let run_error = |e: svm_onnx::ort::Error| InpaintModelError::run(&model, e);
        let [image, mask, output] = &self.names;
        let output_error = |message: String| InpaintModelError::output(&model, output, message);
        let check_shape = |shape: &[i64]| {
            if shape == [1, 3, mh as i64, mw as i64] {
                Ok(())
            } else {
                Err(output_error(format!(
                    "shape {shape:?}, expected [1, 3, {mh}, {mw}] (the input's size)"
                )))
            }
        };
        // One frame `[1, C, H, W]`, or the video layout's `[1, T, C, H, W]`.
        let shape = |channels: usize| -> Vec<usize> {
            match self.window {
                1 => vec![1, channels, mh, mw],
                t => vec![1, t, channels, mh, mw],
            }
        };
        let values: Vec<f32> = match self.file.layout {
            ModelLayout::Migan | ModelLayout::Video => {
                let image_u8: Vec<u8> = planar.iter().map(|&v| v.round() as u8).collect();
                let mask_u8: Vec<u8> = holes.iter().map(|&h| if h { 0 } else { 255 }).collect();
                let outputs = self
                    .session
                    .run(svm_onnx::ort::inputs![
                        image.as_str() => TensorRef::from_array_view((shape(3), &image_u8[..])).map_err(run_error)?,
                        mask.as_str() => TensorRef::from_array_view((shape(1), &mask_u8[..])).map_err(run_error)?,
                    ])
                    .map_err(run_error)?;
                let (found, data) = svm_onnx::output_tensor::<u8>(&outputs, &model, output)?;
                check_shape(found)?;
                data.iter().map(|&v| v as f32).collect()
            }
            ModelLayout::Lama => {
                let image_f: Vec<f32> = planar.iter().map(|&v| v / 255.0).collect();
                let mask_f: Vec<f32> = holes.iter().map(|&h| f32::from(u8::from(h))).collect();
                let outputs = self
                    .session
                    .run(svm_onnx::ort::inputs![
                        image.as_str() => TensorRef::from_array_view((shape(3), &image_f[..])).map_err(run_error)?,
                        mask.as_str() => TensorRef::from_array_view((shape(1), &mask_f[..])).map_err(run_error)?,
                    ])
                    .map_err(run_error)?;
                let (found, data) = svm_onnx::output_tensor::<f32>(&outputs, &model, output)?;
                check_shape(found)?;
                data.to_vec()
            }
        };
        Ok(values)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_fingers_are_two_square_crops_and_touching_regions_merge() {
        let (w, h) = (640, 480);
        let mut hole = vec![0u8; w * h];
        for y in 300..480 {
            for x in 0..150 {
                hole[y * w + x] = 255;
            }
            for x in 520..640 {
                hole[y * w + x] = 255;
            }
        }
        let boxes = crop_boxes(&hole, w, h, 20);
        assert_eq!(boxes.len(), 2, "{boxes:?}");
        for b in &boxes {
            assert_eq!(b.width(), b.height(), "square: {b:?}");
            assert!(b.x1 <= w && b.y1 <= h);
        }
        // Every hole pixel lies in a box.
        for y in 0..h {
            for x in 0..w {
                if hole[y * w + x] != 0 {
                    assert!(boxes
                        .iter()
                        .any(|b| (b.x0..b.x1).contains(&x) && (b.y0..b.y1).contains(&y)));
                }
            }
        }
        // Two blobs 10 px apart with a 20 px margin are one crop.
        let mut near = vec![0u8; w * h];
        near[200 * w + 100] = 255;
        near[200 * w + 110] = 255;
        assert_eq!(crop_boxes(&near, w, h, 20).len(), 1);
        assert!(crop_boxes(&vec![0u8; w * h], w, h, 20).is_empty());
    }

    #[test]
    fn the_resized_mask_keeps_every_hole_and_the_composite_only_writes_holes() {
        let (w, h) = (64, 48);
        let mut rgb = vec![0u8; 3 * w * h];
        for (i, px) in rgb.chunks_mut(3).enumerate() {
            px.copy_from_slice(&[(i % 200) as u8, 50, 100]);
        }
        let mut hole = vec![0u8; w * h];
        hole[20 * w + 30] = 255; // one pixel: must survive a 2× downscale
        let crop = CropBox {
            x0: 0,
            y0: 0,
            x1: w,
            y1: h,
        };
        let (planar, holes) = model_input(&rgb, &hole, w, crop, 32, 24);
        assert!(holes[10 * 32 + 15], "the hole's model pixel");
        assert_eq!(holes.iter().filter(|&&h| h).count(), 1);
        assert_eq!(planar[10 * 32 + 15], 0.0, "hole pixels are zeroed");
        assert!(planar[24 * 32 + 2] > 0.0 || planar[32 * 24 + 24 * 32 + 2] > 0.0);
        let output = vec![7.0f32; 3 * 32 * 24];
        let before = rgb.clone();
        let written = composite(&output, 32, 24, &hole, w, crop, &mut rgb);
        assert_eq!(written, 1);
        let i = 20 * w + 30;
        assert_eq!(&rgb[3 * i..3 * i + 3], &[7, 7, 7]);
        let changed = rgb.iter().zip(&before).filter(|(a, b)| a != b).count();
        assert_eq!(changed, 3, "only the hole pixel's three channels");
    }

    #[test]
    fn a_bad_file_names_its_key() {
        let dir = std::env::temp_dir().join(format!("svm-inpainter-file-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("bad.toml");
        std::fs::write(
            &path,
            "model = \"m.onnx\"\nlayout = \"migan\"\n[runtime]\nprovider = \"tpu\"\n",
        )
        .expect("write");
        let msg = InpainterFile::load(&path).unwrap_err().to_string();
        assert!(
            msg.contains("runtime.provider") && msg.contains("tpu"),
            "{msg}"
        );
        std::fs::write(&path, "model = \"m.onnx\"\nlayout = \"propainter\"\n").expect("write");
        let msg = InpainterFile::load(&path).unwrap_err().to_string();
        assert!(
            msg.contains("layout") || msg.contains("propainter"),
            "{msg}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
