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
