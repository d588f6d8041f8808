//! Episodes in the MuJoCo world through the CLI (`--world mujoco`): the same pipeline with the
//! robot and camera stages of `svm_hw` (Python, over MuJoCo; `.venv` from
//! scripts/setup-python.sh). Each run uses its own service prefix and iceoryx2 domain and
//! removes them afterwards.

// A test file: its helpers may panic on a broken fixture, as its tests do.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::process::Command;

use svm_integration_tests::phases;

/// `svm run --world mujoco` with `args`, its JSON result.
fn run(name: &str, args: &[&str]) -> serde_json::Value {
    let out = std::env::temp_dir().join(format!("svm-it-mujoco-{name}-{}", std::process::id()));
    let output = Command::new(env!("CARGO_BIN_EXE_svm"))
        .args(["run", "--world", "mujoco"])
        .args(args)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("run svm");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "svm run failed: {stderr}");
    let result: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap_or_default();
    let picture = result["picture"].as_str().map(std::path::PathBuf::from);
    assert!(
        picture.is_some_and(|p| image::open(p).is_ok()),
        "the episode's picture: {result}"
    );
    let _ = std::fs::remove_dir_all(&out);
    result
}

/// A clicked target through the six processes in MuJoCo: the camera renders the MuJoCo scene
/// of the seed, the tracker follows the click (its pixel near the true one), the servo runs
/// to the push, the robot never moves on a stale target, and the result carries what the
/// button physically did. Whether this push presses the button is not asserted: a marginal
/// episode, not a guarantee.
#[test]
fn a_clicked_button_episode_runs_through_the_mujoco_stages() {
    let result = run(
        "click",
        &[
            "--task",
            "light-button",
            "--seed",
            "1",
            "--method",
            "svm+tool+click",
        ],
    );
    let phases = phases(&result);
    assert!(
        phases.starts_with(&["look-around", "servo", "primitive"]),
        "{result}"
    );
    assert!(result["frames_seen"].as_u64().unwrap_or(0) > 30, "{result}");
    let median_px = result["pixel_error"]["median_px"]
        .as_f64()
        .unwrap_or(f64::NAN);
    assert!(median_px < 40.0, "{result}");
    assert_eq!(result["safety"]["moving_on_stale_target"], 0, "{result}");
    let outcome = &result["outcome"];
    assert_eq!(outcome["kind"], "button", "{result}");
    assert!(
        outcome["peak"].as_f64().is_some_and(f64::is_finite),
        "{result}"
    );
    assert_eq!(outcome["unit"], "m");
}

/// The world is possible: the oracle (the true target, the true hinge) presses the button,
/// flips the rocker, pushes the book in and pulls the cabinet door open past 60°, each judged
/// by the part's joint in MuJoCo's physics.
#[test]
fn the_oracle_does_each_task_in_mujoco() {
    for task in ["light-button", "toggle-switch", "book-push", "knob-cabinet"] {
        let result = run(
            task,
            &["--task", task, "--seed", "20000", "--method", "oracle"],
        );
        assert_eq!(result["success"], true, "{task}: {result}");
        let outcome = &result["outcome"];
        let judged = if outcome["kind"] == "button" {
            outcome["peak"].as_f64()
        } else {
            outcome["position"].as_f64()
        };
        assert!(
            judged.unwrap_or(f64::NAN) >= outcome["success_at"].as_f64().unwrap_or(f64::INFINITY),
            "{task}: {result}"
        );
    }
}

/// `svm sim dataset --world mujoco`: MuJoCo's renders in the Rust world's layout, the families
/// in turn from the MuJoCo default seed, the knob scenes with their knobs boxed.
#[test]
fn the_mujoco_dataset_has_the_rust_worlds_layout() {
    let dir = std::env::temp_dir().join(format!("svm-it-mujoco-dataset-{}", std::process::id()));
    let output = Command::new(env!("CARGO_BIN_EXE_svm"))
        .args(["sim", "dataset", "--world", "mujoco", "--n", "3", "--out"])
        .arg(&dir)
        .output()
        .expect("run svm");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "svm sim dataset failed: {stderr}");
    let classes = std::fs::read_to_string(dir.join("classes.txt")).expect("classes.txt");
    assert_eq!(classes.lines().collect::<Vec<_>>(), ["knob", "handle"]);
    let index: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("index.json")).expect("index.json"))
            .expect("json");
    let images = index.as_array().expect("an array");
    let scenes: Vec<&str> = images.iter().filter_map(|i| i["scene"].as_str()).collect();
    assert_eq!(
        scenes,
        [
            "knob-cabinet/4000000",
            "knob-drawer/4000001",
            "handle-cabinet/4000002"
        ]
    );
    for (i, image) in images.iter().enumerate() {
        let png = image::open(dir.join(format!("images/{i:06}.png"))).expect("a PNG");
        assert_eq!((png.width(), png.height()), (640, 480));
        let labels =
            std::fs::read_to_string(dir.join(format!("labels/{i:06}.txt"))).expect("label file");
        let boxes = image["boxes"].as_array().map_or(0, Vec::len);
        assert_eq!(
            labels.lines().count(),
            boxes,
            "labels/{i:06}.txt against index.json"
        );
    }
    let knobs = images[..2]
        .iter()
        .flat_map(|i| i["boxes"].as_array().cloned().unwrap_or_default())
        .filter(|b| b["label"] == "knob")
        .count();
    assert!(knobs >= 2, "knobs boxed in the knob scenes: {index}");
    let _ = std::fs::remove_dir_all(&dir);
}
