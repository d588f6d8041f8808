//! Real ONNX sessions through ort (ONNX Runtime from `scripts/setup-ort.sh` or ORT_DYLIB_PATH):
//! the shipped sim detector on a rendered frame, the Detic-layout decoder on a model of exactly
//! that signature, and models with the wrong tensors refused at load and at stage start.

// A test file: its helpers may panic on a broken fixture, as its tests do.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::sync::Arc;

use svm_perception::detector::{nearest_to_centre, Detector};
use svm_sim::{Frame, GripperModel, SceneSpec, TaskFamily, World};

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("svm-onnx-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn detector_file(dir: &Path, name: &str, body: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, body).expect("write detector file");
    path
}

#[test]
fn the_sim_detector_finds_the_knob_on_rendered_frames() {
    let mut detector =
        Detector::load(&workspace().join("config/detectors/sim.toml")).expect("sim detector");
    let spec = SceneSpec::default_spec().expect("spec");
    let kinematics = Arc::new(svm_kinematics::StretchKinematics::load_default().expect("urdf"));
    let gripper = Arc::new(GripperModel::load(&kinematics).expect("meshes"));
    let mut frame = Frame::new(
        spec.camera.width,
        spec.camera.height,
        spec.camera.depth_scale_m,
    );
    let (mut hits, mut trials) = (0, 0);
    // Evaluation seeds, not the training ones (those start at 1 000 000).
    for (family, label) in [
        (TaskFamily::KnobCabinet, "knob"),
        (TaskFamily::KnobDrawer, "knob"),
        (TaskFamily::HandleCabinet, "handle"),
    ] {
        for seed in 0..3 {
            let mut world = World::new(&spec, family, seed, kinematics.clone(), gripper.clone())
                .expect("world");
            world.render_without_robot(&mut frame);
            let [u, v] = world.target_pixel().expect("target in view");
            let detections = detector
                .detect(
                    &frame.rgb,
                    frame.width as usize,
                    frame.height as usize,
                    label,
                )
                .expect("inference");
            let chosen =
                nearest_to_centre(&detections, frame.width as usize, frame.height as usize);
            trials += 1;
            if chosen.is_some_and(|d| {
                let b = d.bbox.map(f64::from);
                u >= b[0] && u <= b[2] && v >= b[1] && v <= b[3]
            }) {
                hits += 1;
            } else {
                eprintln!("{family} seed {seed}: target ({u:.0}, {v:.0}) not in {chosen:?}");
            }
        }
    }
    // A trained detector on its own world: nearly every start view.
    assert!(hits >= trials - 1, "hit {hits} of {trials} start views");
}

#[test]
fn detic_layout_decodes_boxes_classes_and_mask_centres() {
    let dir = temp_dir("detic");
    let model = workspace().join("models/test/detic_tiny.onnx");
    let file = detector_file(
        &dir,
        "detic.toml",
        &format!(
            "model = {model:?}\nlayout = \"detic\"\nscore_threshold = 0.3\n\
             [labels.knob]\nclasses = [617]\n[labels.handle]\nclasses = [540]\n"
        ),
    );
    let mut detector = Detector::load(&file).expect("detic signature accepted");
    let (w, h) = (640usize, 480usize);
    let white = vec![255u8; 3 * w * h];
    let knobs = detector.detect(&white, w, h, "knob").expect("inference");
    assert_eq!(knobs.len(), 1, "{knobs:?}");
    assert_eq!(knobs[0].class, 617);
    assert_eq!(knobs[0].bbox, [100.0, 80.0, 180.0, 160.0]);
    // The mask lights the right half of the box: its centre, not the box centre, is the point.
    assert_eq!(knobs[0].point, [160.0, 120.0]);
    assert!((knobs[0].score - 0.9).abs() < 1e-5);
    let handles = detector.detect(&white, w, h, "handle").expect("inference");
    assert_eq!(handles.len(), 1);
    assert_eq!(handles[0].point, [360.0, 215.0]);
    // The scores follow the image: nothing on a black frame.
    let black = vec![0u8; 3 * w * h];
    assert!(detector
        .detect(&black, w, h, "knob")
        .expect("inference")
        .is_empty());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn models_with_the_wrong_tensors_are_refused_naming_the_tensor() {
    let dir = temp_dir("wrong");
    let body = |model: &str| {
        let path = workspace().join("models/test").join(model);
        format!("model = {path:?}\nlayout = \"yolo\"\n[labels.knob]\nclasses = [0]\n")
    };
    let wrong_input = detector_file(&dir, "a.toml", &body("yolo_wrong_input.onnx"));
    let msg = Detector::load(&wrong_input)
        .err()
        .expect("refused")
        .to_string();
    assert!(
        msg.contains("no input tensor `images`") && msg.contains("`input`"),
        "{msg}"
    );
    let wrong_output = detector_file(&dir, "b.toml", &body("yolo_wrong_output.onnx"));
    let msg = Detector::load(&wrong_output)
        .err()
        .expect("refused")
        .to_string();
    assert!(
        msg.contains("`output0`") && msg.contains("[1, 3, 16]"),
        "{msg}"
    );
    // A Detic model under the YOLO layout: its input is `image`, not `images`.
    let detic_as_yolo = detector_file(&dir, "c.toml", &body("detic_tiny.onnx"));
    let msg = Detector::load(&detic_as_yolo)
        .err()
        .expect("refused")
        .to_string();
    assert!(msg.contains("`images`"), "{msg}");

    // The stage refuses to start on it, with the same message, and exits non-zero.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_svm-perception"))
        .args(["--backend", "detector:onnx", "--detector"])
        .arg(&wrong_input)
        .args(["--prefix", &format!("svmtestonnx{}", std::process::id())])
        .output()
        .expect("run svm-perception");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("no input tensor `images`"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_missing_runtime_library_is_a_setup_hint_at_stage_start() {
    let dir = temp_dir("nolib");
    let model = workspace().join("models/sim-detector/model.onnx");
    let file = detector_file(
        &dir,
        "d.toml",
        &format!(
            "model = {model:?}\nlayout = \"yolo\"\n[runtime]\nlibrary = \"/nonexistent/libonnxruntime.so\"\n\
             [labels.knob]\nclasses = [0]\n"
        ),
    );
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_svm-perception"))
        .args(["--backend", "detector:onnx", "--detector"])
        .arg(&file)
        .args(["--prefix", &format!("svmtestnolib{}", std::process::id())])
        .output()
        .expect("run svm-perception");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("scripts/setup-ort.sh")
            && stderr.contains("/nonexistent/libonnxruntime.so"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// `models/test/yolo_world_tiny.onnx`: anchor i scores class c by e_i · text_features[c]
/// times the brightest input value; anchor boxes in 64-pixel input space, letterboxed from
/// 640×480 (scale 0.1, 8 rows of padding above).
#[test]
fn yolo_world_layout_takes_its_text_features_from_the_file_and_a_new_label_needs_no_export() {
    let dir = temp_dir("world");
    let model = workspace().join("models/test/yolo_world_tiny.onnx");
    let body = |features: &Path| {
        format!(
            "model = {model:?}\nlayout = \"yolo-world\"\ntext_features = {features:?}\n\
             score_threshold = 0.5\n[tensors]\ninput = \"images\"\n\
             [labels.knob]\nclasses = [0]\n[labels.handle]\nclasses = [1]\n"
        )
    };
    let shipped = workspace().join("models/test/yolo_world_tiny.json");
    let mut detector =
        Detector::load(&detector_file(&dir, "world.toml", &body(&shipped))).expect("loads");
    let (w, h) = (640usize, 480usize);
    let white = vec![255u8; 3 * w * h];
    let knobs = detector.detect(&white, w, h, "knob").expect("inference");
    assert_eq!(knobs.len(), 1, "{knobs:?}");
    assert_eq!(knobs[0].point, [80.0, 0.0], "anchor 0's box: {knobs:?}");
    let handles = detector.detect(&white, w, h, "handle").expect("inference");
    assert_eq!(handles.len(), 1, "{handles:?}");
    assert_eq!(handles[0].point, [160.0, 400.0], "anchor 2's box");
    // The file's handle row is 2 e_2: normalised, it scores 1, not 2.
    assert!((handles[0].score - 1.0).abs() < 1e-5, "{handles:?}");
    // Nothing on a black frame (its brightest input value is the grey padding, 0.45).
    let black = vec![0u8; 3 * w * h];
    assert!(detector
        .detect(&black, w, h, "knob")
        .expect("run")
        .is_empty());

    // A new embedding for `knob` (e_3): found at anchor 3, with the same model.
    let renamed = dir.join("new.json");
    std::fs::write(
        &renamed,
        r#"{"classes": ["knob", "handle"], "features": [[0,0,0,1,0,0,0,0], [0,0,1,0,0,0,0,0]]}"#,
    )
    .expect("write");
    let mut detector =
        Detector::load(&detector_file(&dir, "new.toml", &body(&renamed))).expect("loads");
    let knobs = detector.detect(&white, w, h, "knob").expect("inference");
    assert_eq!(knobs.len(), 1);
    assert_eq!(knobs[0].point, [520.0, 440.0], "anchor 3's box");

    // The same model with one Ultralytics-style `output0` [1, 4 + nc, N] (cx, cy, w, h).
    let single = workspace().join("models/test/yolo_world_output0_tiny.onnx");
    let one_output = body(&shipped).replace(&format!("{model:?}"), &format!("{single:?}"));
    let mut detector =
        Detector::load(&detector_file(&dir, "output0.toml", &one_output)).expect("loads");
    let handles = detector.detect(&white, w, h, "handle").expect("inference");
    assert_eq!(handles.len(), 1, "{handles:?}");
    assert_eq!(
        handles[0].point,
        [160.0, 400.0],
        "anchor 2's box from output0"
    );

    // Features of the wrong size are refused naming the tensor.
    let short = dir.join("short.json");
    std::fs::write(
        &short,
        r#"{"classes": ["knob"], "features": [[1, 0, 0, 0]]}"#,
    )
    .expect("write");
    let msg = Detector::load(&detector_file(&dir, "short.toml", &body(&short)))
        .err()
        .expect("refused")
        .to_string();
    assert!(
        msg.contains("`text_features`") && msg.contains("[1, 1, 4]"),
        "{msg}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// `models/test/owlv2_tiny.onnx`: query q matches anchor input_ids[q, 1] mod 4, its logit
/// lowered on a dark (CLIP-normalised) image; boxes are fractions of the padded square.
#[test]
fn owlv2_layout_feeds_tokens_and_clip_normalised_pixels_and_decodes_the_padded_square() {
    let dir = temp_dir("owl");
    let model = workspace().join("models/test/owlv2_tiny.onnx");
    let ids = |len: usize| {
        let row = |token: i64| {
            let mut r = vec![0i64; len];
            r[..3].copy_from_slice(&[49406, token, 49407]);
            format!("{r:?}")
        };
        format!("[{}, {}]", row(5), row(2))
    };
    let body = |len: usize| {
        format!(
            "model = {model:?}\nlayout = \"owlv2\"\nscore_threshold = 0.6\ninput_ids = {}\n\
             [labels.knob]\nclasses = [0]\n[labels.handle]\nclasses = [1]\n",
            ids(len)
        )
    };
    let mut detector = Detector::load(&detector_file(&dir, "owl.toml", &body(16))).expect("loads");
    let (w, h) = (640usize, 480usize);
    let grey = vec![128u8; 3 * w * h];
    let knobs = detector.detect(&grey, w, h, "knob").expect("inference");
    assert_eq!(knobs.len(), 1, "{knobs:?}");
    // Anchor 1: (0.5, 0.25) of the 640-pixel square.
    assert_eq!(knobs[0].point, [320.0, 160.0]);
    let handles = detector.detect(&grey, w, h, "handle").expect("inference");
    assert_eq!(handles.len(), 1);
    assert_eq!(handles[0].point, [160.0, 384.0], "anchor 2");
    // A black frame is dark after CLIP's normalisation (unnormalised it would not be).
    let black = vec![0u8; 3 * w * h];
    assert!(detector
        .detect(&black, w, h, "knob")
        .expect("run")
        .is_empty());
    let msg = Detector::load(&detector_file(&dir, "short.toml", &body(8)))
        .err()
        .expect("refused")
        .to_string();
    assert!(
        msg.contains("`input_ids`") && msg.contains("[2, 8]"),
        "{msg}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
