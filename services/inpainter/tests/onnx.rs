//! `inpainter:onnx` on real ONNX sessions through ort (ONNX Runtime from `scripts/setup-ort.sh`
//! or ORT_DYLIB_PATH): the MI-GAN and LaMa layouts on tiny models of exactly those signatures
//! (`scripts/make_test_models.py`: they paint each hole in the mean colour of the crop's known
//! pixels; the video one from the earlier frames), and models whose tensors do not match their
//! layout refused naming the tensor. The node's `onnx` and `reproject+onnx` backends are tested
//! on the same models in `src/node.rs`.

// A test file: its helpers may panic on a broken fixture, as its tests do.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use svm_inpainter::learned::{crop_boxes, OnnxInpainter};

const W: usize = 640;
const H: usize = 480;
const LEFT: [u8; 3] = [200, 40, 30];
const RIGHT: [u8; 3] = [20, 60, 220];
const GRIPPER: [u8; 3] = [0, 255, 0];

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("svm-inpainter-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// An inpainter file in `dir` for a test model of `models/test`.
fn inpainter_file(dir: &Path, model: &str, body: &str) -> PathBuf {
    let path = dir.join(format!("{model}.toml"));
    let model = workspace().join("models/test").join(model);
    std::fs::write(
        &path,
        format!("model = {:?}\n{body}", model.display().to_string()),
    )
    .expect("write inpainter file");
    path
}

/// Left half red, right half blue; two "gripper" rectangles painted green and masked: one in
/// each half, far enough from the middle that each crop stays in its half.
fn two_colour_frame() -> (Vec<u8>, Vec<u8>) {
    let mut rgb = vec![0u8; 3 * W * H];
    let mut hole = vec![0u8; W * H];
    for y in 0..H {
        for x in 0..W {
            let i = y * W + x;
            let in_hole =
                (300..400).contains(&y) && ((90..170).contains(&x) || (450..540).contains(&x));
            let colour = if in_hole {
                GRIPPER
            } else if x < W / 2 {
                LEFT
            } else {
                RIGHT
            };
            rgb[3 * i..3 * i + 3].copy_from_slice(&colour);
            hole[i] = if in_hole { 255 } else { 0 };
        }
    }
    (rgb, hole)
}

fn assert_filled_by_half(before: &[u8], after: &[u8], hole: &[u8]) {
    for i in 0..W * H {
        let px = &after[3 * i..3 * i + 3];
        if hole[i] == 0 {
            assert_eq!(px, &before[3 * i..3 * i + 3], "known pixel {i} changed");
            continue;
        }
        let want = if i % W < W / 2 { LEFT } else { RIGHT };
        let off = px
            .iter()
            .zip(want)
            .map(|(&a, b)| (a as i32 - b as i32).abs())
            .max()
            .unwrap();
        assert!(
            off <= 2,
            "hole pixel ({}, {}) is {px:?}, its half is {want:?}",
            i % W,
            i / W
        );
    }
}

#[test]
fn the_migan_layout_paints_only_the_holes_each_from_its_own_crop() {
    let dir = temp_dir("migan");
    let file = inpainter_file(
        &dir,
        "migan_tiny.onnx",
        "layout = \"migan\"\ninput_size = 128\n",
    );
    let mut model = OnnxInpainter::load(&file).expect("migan_tiny");
    let (mut rgb, hole) = two_colour_frame();
    assert_eq!(crop_boxes(&hole, W, H, 24).len(), 2, "one crop per hole");
    let before = rgb.clone();
    let report = model.inpaint(&mut rgb, &hole, W, H).expect("inpaint");
    assert_eq!(report.crops, 2);
    assert_eq!(
        report.filled as usize,
        hole.iter().filter(|&&m| m > 0).count()
    );
    // An inverted mask would average the (zeroed) holes and paint them black; a crop taken
    // with x and y swapped would mix the halves.
    assert_filled_by_half(&before, &rgb, &hole);
    // At the crop's own size (input_size 0) the same.
    let native = inpainter_file(
        &dir,
        "migan_tiny.onnx",
        "layout = \"migan\"\ninput_size = 0\n",
    );
    let mut model = OnnxInpainter::load(&native).expect("migan_tiny native");
    let mut rgb = before.clone();
    model.inpaint(&mut rgb, &hole, W, H).expect("inpaint");
    assert_filled_by_half(&before, &rgb, &hole);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_lama_layout_gets_unit_range_and_hole_ones_and_returns_0_to_255() {
    let dir = temp_dir("lama");
    let file = inpainter_file(&dir, "lama_tiny.onnx", "layout = \"lama\"\n");
    let mut model = OnnxInpainter::load(&file).expect("lama_tiny");
    let (mut rgb, hole) = two_colour_frame();
    let before = rgb.clone();
    let report = model.inpaint(&mut rgb, &hole, W, H).expect("inpaint");
    assert_eq!(report.crops, 2);
    // Inputs in 0-255 would saturate the output (255 × 255); an output read as [0, 1] would
    // paint black.
    assert_filled_by_half(&before, &rgb, &hole);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_video_layout_gets_the_earlier_frames_oldest_first_and_the_current_one_last() {
    let dir = temp_dir("video");
    let file = inpainter_file(
        &dir,
        "video_tiny.onnx",
        "layout = \"video\"\ninput_size = 64\n",
    );
    let mut model = OnnxInpainter::load(&file).expect("video_tiny");
    // The current frame: red with a green "gripper" in a masked square.
    let mut current = vec![0u8; 3 * W * H];
    let mut hole = vec![0u8; W * H];
    for (i, px) in current.chunks_mut(3).enumerate() {
        let (x, y) = (i % W, i / W);
        let inside = (200..260).contains(&x) && (200..260).contains(&y);
        px.copy_from_slice(if inside { &GRIPPER } else { &LEFT });
        hole[i] = if inside { 255 } else { 0 };
    }
    // Nothing seen before: the model has no earlier frame that knew the hole (it paints 0).
    let mut rgb = current.clone();
    model.inpaint(&mut rgb, &hole, W, H).expect("inpaint");
    let centre = 3 * (230 * W + 230);
    assert_eq!(&rgb[centre..centre + 3], &[0, 0, 0]);
    // Two earlier frames, blue and unmasked: the hole gets their colour, the known pixels
    // stay the current frame's (a reversed order would hand the model a blue "current" frame).
    let blue = vec![RIGHT; W * H].concat();
    let none = vec![0u8; W * H];
    model.remember(&blue, &none);
    model.remember(&blue, &none);
    assert_eq!(model.remembered(), 2);
    let mut rgb = current.clone();
    model.inpaint(&mut rgb, &hole, W, H).expect("inpaint");
    for i in 0..W * H {
        let px = &rgb[3 * i..3 * i + 3];
        if hole[i] != 0 {
            assert_eq!(px, &RIGHT, "hole pixel {i}");
        } else {
            assert_eq!(px, &current[3 * i..3 * i + 3], "known pixel {i}");
        }
    }
    // At most three earlier frames are kept (the model takes four), and a new task forgets.
    for _ in 0..5 {
        model.remember(&blue, &none);
    }
    assert_eq!(model.remembered(), 3);
    model.forget();
    assert_eq!(model.remembered(), 0);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn models_whose_tensors_do_not_match_their_layout_are_refused_naming_the_tensor() {
    let dir = temp_dir("wrong");
    let float_mask = inpainter_file(&dir, "migan_wrong_mask.onnx", "layout = \"migan\"\n");
    let msg = OnnxInpainter::load(&float_mask)
        .err()
        .expect("refused")
        .to_string();
    assert!(
        msg.contains("`mask`") && msg.contains("f32") && msg.contains("u8"),
        "{msg}"
    );
    let renamed = inpainter_file(
        &dir,
        "migan_tiny.onnx",
        "layout = \"migan\"\n[tensors]\nmask = \"masks\"\n",
    );
    let msg = OnnxInpainter::load(&renamed)
        .err()
        .expect("refused")
        .to_string();
    assert!(msg.contains("`masks`") && msg.contains("`mask`"), "{msg}");
    let wrong_layout = inpainter_file(&dir, "lama_tiny.onnx", "layout = \"migan\"\n");
    let msg = OnnxInpainter::load(&wrong_layout)
        .err()
        .expect("refused")
        .to_string();
    assert!(
        msg.contains("`image`") && msg.contains("is f32, expected u8"),
        "{msg}"
    );
    let image_as_video = inpainter_file(&dir, "migan_tiny.onnx", "layout = \"video\"\n");
    let msg = OnnxInpainter::load(&image_as_video)
        .err()
        .expect("refused")
        .to_string();
    assert!(msg.contains("`frames`") && msg.contains("`image`"), "{msg}");
    let missing = dir.join("missing.toml");
    std::fs::write(&missing, "model = \"nope.onnx\"\nlayout = \"migan\"\n").unwrap();
    let msg = OnnxInpainter::load(&missing)
        .err()
        .expect("refused")
        .to_string();
    assert!(msg.contains("nope.onnx"), "{msg}");
    let _ = std::fs::remove_dir_all(&dir);
}
