//! `tracker:onnx` on real ONNX sessions (ONNX Runtime from `scripts/setup-ort.sh` or
//! ORT_DYLIB_PATH): the TAPIR-online and CoTracker3-online (window) layouts on tiny models of
//! exactly those signatures (`scripts/make_test_models.py`), whose tracks move by a count the
//! carried state keeps, and tracker files that do not match their model refused naming the
//! tensor.

// A test file: its helpers may panic on a broken fixture, as its tests do.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use svm_perception::onnx_tracker::{OnnxPointTracker, RecurrentRunner};
use svm_perception::tracker::TrackerParams;

const W: usize = 640;
const H: usize = 480;

fn models() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/test")
}

fn tracker_file(tag: &str, body: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("svm-tracker-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("tracker.toml");
    std::fs::write(&path, body).expect("write tracker file");
    path
}

fn tapir_body(state: &str) -> String {
    let m = models();
    format!(
        r#"
layout = "tapir"
model = "{}"

[encoder]
model = "{}"
from_step = {{ feature_grid = "feature_grid", hires_feats_grid = "hires_feats_grid" }}
to_step = {{ query_feats = "query_feats", hires_query_feats = "hires_query_feats" }}

[state]
{state}
"#,
        m.join("tapir_tiny.onnx").display(),
        m.join("tapir_tiny_encoder.onnx").display()
    )
}

fn window_body(state: &str) -> String {
    format!(
        r#"
layout = "window"
model = "{}"

[state]
{state}
"#,
        models().join("cotracker_tiny.onnx").display()
    )
}

fn grey(value: u8) -> Vec<u8> {
    vec![value; 3 * W * H]
}

fn tracker(tag: &str, body: &str) -> OnnxPointTracker {
    OnnxPointTracker::load(&tracker_file(tag, body), TrackerParams::default())
        .expect("tracker loads")
}

/// Each frame the tiny models move every point one input pixel right: 10 frame pixels for a
/// 640×480 frame at 64 input pixels across. Without the state carried the target would move
/// once and stop; with (y, x) queries read as (x, y) it would jump across the image.
fn assert_moves_ten_pixels_a_frame(mut t: OnnxPointTracker) {
    let click = [200.0, 150.0];
    t.start(&grey(128), W, H, click, None, None).expect("start");
    assert_eq!(t.points().len(), TrackerParams::default().points + 1);
    for k in 1..=3 {
        let u = t
            .update(&grey(128), W, H, None)
            .expect("step")
            .expect("the model runs on every frame");
        assert!(!u.lost && !u.occluded, "frame {k}: {u:?}");
        assert_eq!(u.inliers, t.points().len(), "frame {k}");
        let expected = [click[0] + 10.0 * k as f32, click[1]];
        assert!(
            (u.target[0] - expected[0]).abs() < 1e-2 && (u.target[1] - expected[1]).abs() < 1e-2,
            "frame {k}: target {:?}, expected {expected:?}",
            u.target
        );
    }
}

#[test]
fn tapir_layout_carries_its_state_and_reads_yx_queries_and_xy_tracks() {
    let t = tracker("tapir", &tapir_body(r#"new_causal_state = "causal_state""#));
    assert_eq!(t.runner().points(), 48);
    assert_eq!(t.runner().input_hw(), [64, 64]);
    assert_eq!(t.runner().window(), 1);
    assert_moves_ten_pixels_a_frame(t);
}

#[test]
fn window_layout_carries_its_state_and_reads_the_newest_frame() {
    let t = tracker(
        "window",
        &window_body(
            r#"o_ind = "ind"
o_coords_predicted = "coords_predicted""#,
        ),
    );
    assert_eq!(t.runner().points(), 48);
    assert_eq!(t.runner().input_hw(), [48, 64]);
    assert_eq!(t.runner().window(), 4);
    // The tiny model's older rows sit 5 px higher per frame back: only the newest row keeps
    // the click's row.
    assert_moves_ten_pixels_a_frame(t);
}

/// The tiny TAPIR model sees its points while the frame's mean is above -0.5 in [-1, 1]: a
/// black frame hides them, which a runner sending [0, 1] or 0–255 would not.
#[test]
fn frames_go_in_the_layouts_value_range_and_unseen_points_lose_the_track() {
    let mut t = tracker("range", &tapir_body(r#"new_causal_state = "causal_state""#));
    t.start(&grey(128), W, H, [300.0, 200.0], None, None)
        .expect("start");
    let u = t.update(&grey(0), W, H, None).expect("step").expect("ran");
    assert!(u.lost && u.inliers == 0, "{u:?}");
    // The window model: the newest frame's mean above 64 of 0–255; grey history, black now.
    let mut t = tracker(
        "range-window",
        &window_body("o_ind = \"ind\"\no_coords_predicted = \"coords_predicted\""),
    );
    t.start(&grey(128), W, H, [300.0, 200.0], None, None)
        .expect("start");
    let seen = t
        .update(&grey(128), W, H, None)
        .expect("step")
        .expect("ran");
    assert!(!seen.lost, "{seen:?}");
    let hidden = t.update(&grey(10), W, H, None).expect("step").expect("ran");
    assert!(hidden.lost, "the newest frame is the black one: {hidden:?}");
}

#[test]
fn points_under_the_gripper_mask_do_not_vote_and_a_covered_target_is_occluded() {
    let mut t = tracker("mask", &tapir_body(r#"new_causal_state = "causal_state""#));
    t.start(&grey(128), W, H, [300.0, 200.0], None, None)
        .expect("start");
    let mask = vec![255u8; W * H];
    let u = t
        .update(&grey(128), W, H, Some(&mask))
        .expect("step")
        .expect("ran");
    assert!(u.occluded && !u.lost && u.inliers == 0, "{u:?}");
    assert_eq!(u.target, [300.0, 200.0], "nothing seen, nothing moved");
}

#[test]
fn a_window_model_run_every_second_frame_gives_no_estimate_between() {
    let body = window_body("o_ind = \"ind\"\no_coords_predicted = \"coords_predicted\"")
        .replace("[state]", "stride = 2\n\n[state]");
    let mut t = tracker("stride", &body);
    t.start(&grey(128), W, H, [100.0, 100.0], None, None)
        .expect("start");
    assert!(t.update(&grey(128), W, H, None).expect("step").is_none());
    let u = t
        .update(&grey(128), W, H, None)
        .expect("step")
        .expect("ran");
    assert!((u.target[0] - 110.0).abs() < 1e-2, "one run: {u:?}");
}

fn load_error(tag: &str, body: &str) -> String {
    match RecurrentRunner::load(&tracker_file(tag, body)) {
        Ok(_) => panic!("{tag}: a mismatched tracker file must be refused"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn tracker_files_that_do_not_match_their_model_are_refused_naming_the_tensor() {
    let unfed = load_error("unfed", &tapir_body(""));
    assert!(
        unfed.contains("step input `causal_state` is fed by nothing"),
        "{unfed}"
    );
    let renamed = load_error(
        "renamed",
        &tapir_body(r#"new_causal_state = "causal_state""#)
            .replace("[encoder]", "[tensors]\ntracks = \"points\"\n\n[encoder]"),
    );
    assert!(
        renamed.contains("no output tensor `points`") && renamed.contains("`tracks`"),
        "{renamed}"
    );
    let mistyped = load_error(
        "mistyped",
        &window_body("o_ind = \"coords_predicted\"\no_coords_predicted = \"ind\""),
    );
    assert!(
        mistyped.contains("state.o_coords_predicted") || mistyped.contains("state.o_ind"),
        "{mistyped}"
    );
    let order = load_error(
        "order",
        &window_body("o_ind = \"ind\"\no_coords_predicted = \"coords_predicted\"")
            .replace("[state]", "query_order = \"yx\"\n\n[state]"),
    );
    assert!(order.contains("key `query_order`"), "{order}");
    let no_encoder = load_error(
        "no-encoder",
        &format!(
            "layout = \"tapir\"\nmodel = \"{}\"\n",
            models().join("tapir_tiny.onnx").display()
        ),
    );
    assert!(no_encoder.contains("key `encoder`"), "{no_encoder}");
}
