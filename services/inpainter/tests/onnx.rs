//! `inpainter:onnx` on real ONNX sessions through ort (ONNX Runtime from `scripts/setup-ort.sh`
//! or ORT_DYLIB_PATH): the MI-GAN and LaMa layouts on tiny models of exactly those signatures
//! (`scripts/make_test_models.py`: they paint each hole in the mean colour of the crop's known
//! pixels), the node's `onnx` and `reproject+onnx` backends, models whose tensors do not match
//! their layout refused naming the tensor, and the shipped learned inpainter on rendered frames.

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

mod node {
    use super::*;
    use shm_types::{InpaintedFrame, RgbdFrame, RobotState};
    use svm_inpainter::fingers::{FingerModel, FingerObserver, FitParams};
    use svm_inpainter::mask::{GripperMask, MaskConfig};
    use svm_inpainter::node::{InpainterNode, Painter};
    use svm_kinematics::StretchKinematics;

    fn node(painter: Painter) -> InpainterNode {
        let kinematics = StretchKinematics::load_default().expect("the shipped URDF");
        let model = FingerModel::load(&kinematics, 0.003).expect("finger meshes");
        let fingers = FingerObserver::new(model, FitParams::default());
        InpainterNode::new(painter, 10, kinematics, fingers)
    }

    fn frame(sequence: u64, capture_ns: u64) -> Box<RgbdFrame> {
        let mut f: Box<RgbdFrame> = bytemuck::zeroed_box();
        f.header.sequence = sequence;
        f.header.capture_ns = capture_ns;
        f.header.width = W as u32;
        f.header.height = H as u32;
        f.header.depth_scale_m = 1e-4;
        f.header.intrinsics = shm_types::Intrinsics {
            fx: 383.0,
            fy: 383.0,
            cx: 319.5,
            cy: 239.5,
        };
        for (i, px) in f.rgb[..3 * W * H].chunks_mut(3).enumerate() {
            px.copy_from_slice(if i % W < W / 2 { &LEFT } else { &RIGHT });
        }
        f.depth[..W * H].fill(4000);
        f
    }

    fn state(stamp_ns: u64) -> RobotState {
        let mut s = RobotState {
            stamp_ns,
            ..RobotState::default()
        };
        s.position[3] = 0.8;
        s.position[8] = 0.5; // open
        s
    }

    fn model() -> Box<OnnxInpainter> {
        let dir = temp_dir("node");
        let file = inpainter_file(&dir, "migan_tiny.onnx", "layout = \"migan\"\n");
        Box::new(OnnxInpainter::load(&file).expect("migan_tiny"))
    }

    fn open_mask() -> Vec<u8> {
        GripperMask::new(&MaskConfig::default(), W, H).for_gripper(0.5)[..W * H].to_vec()
    }

    #[test]
    fn the_onnx_backend_paints_the_whole_mask_with_the_model() {
        let mut node = node(Painter::Model(model()));
        node.on_state(&state(900));
        node.on_state(&state(1200));
        let f = frame(1, 1000);
        let mut out: Box<InpaintedFrame> = bytemuck::zeroed_box();
        node.on_frame(&f, &mut out);
        assert_eq!(out.inpainted, 2, "painted by the model");
        let mask = open_mask();
        let (mut differs, mut masked) = (0, 0);
        for (i, &m) in mask.iter().enumerate() {
            if m == 0 {
                assert_eq!(out.rgb[3 * i..3 * i + 3], f.rgb[3 * i..3 * i + 3]);
            } else {
                masked += 1;
                // The finger regions lie in the red left and the blue right: the mean of
                // their crops' known pixels is that half's colour.
                let want = if i % W < W / 2 { LEFT } else { RIGHT };
                let px = &out.rgb[3 * i..3 * i + 3];
                differs += usize::from(px.iter().zip(want).any(|(&a, b)| a.abs_diff(b) > 2));
            }
        }
        assert!(masked > 0);
        assert_eq!(differs, 0, "hole pixels off their half's colour");
        assert!(
            out.depth[..W * H].iter().all(|&d| d > 0),
            "depth filled under the mask"
        );
    }

    #[test]
    fn reproject_then_model_paints_with_the_model_only_what_no_frame_saw() {
        let mut node = node(Painter::ReprojectThenModel(model()));
        node.on_state(&state(900));
        node.on_state(&state(1200));
        let mut first: Box<InpaintedFrame> = bytemuck::zeroed_box();
        node.on_frame(&frame(1, 1000), &mut first);
        assert_eq!(first.source_count, 0);
        assert_eq!(
            first.inpainted, 2,
            "nothing seen before: the model paints it all"
        );
        assert!(first.filled_by_fallback > 0);
        // The same view again: the first frame's (unmasked) pixels do not cover its own mask,
        // so what is left unseen goes to the model again; the counts must add up.
        let mut second: Box<InpaintedFrame> = bytemuck::zeroed_box();
        node.on_frame(&frame(2, 1100), &mut second);
        assert_eq!(second.source_count, 1);
        let masked = open_mask().iter().filter(|&&m| m > 0).count() as u32;
        assert_eq!(
            second.filled_from_sources + second.filled_by_fallback,
            masked
        );
        assert!(second.inpainted >= 1);
    }
}
