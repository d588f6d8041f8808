//! The benchmarks through their binary, as `svm bench` runs them: each prints its table and
//! writes well-formed results. They assert what was measured is there and consistent, never
//! how fast it was (these machines are noisy).

// A test file: its helpers may panic on a broken fixture, as its tests do.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bench(args: &[&str]) -> Output {
    match Command::new(env!("CARGO_BIN_EXE_svm-bench"))
        .args(args)
        .output()
    {
        Ok(o) => o,
        Err(e) => panic!("cannot run svm-bench: {e}"),
    }
}

fn temp_dir(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("svm-bench-test-{name}-{}", std::process::id()))
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn bench_render_prints_a_table() {
    let out = bench(&["render", "--frames", "2"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("| knob-cabinet |") && text.contains("frame budget"),
        "{text}"
    );
}

#[test]
fn bench_transport_quick_writes_well_formed_results() {
    let dir = temp_dir("transport");
    let out = bench(&["transport", "--quick", "--out", &dir.to_string_lossy()]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("| RgbdFrame 640x480 |"), "{text}");
    let json = std::fs::read_to_string(dir.join("transport.json")).unwrap_or_default();
    let rows: Vec<serde_json::Value> = serde_json::from_str(&json).unwrap_or_default();
    assert_eq!(
        rows.len(),
        5 * 3 * 2 * 2,
        "5 sizes × 3 transports × 2 modes × 2 waits: {json}"
    );
    for row in &rows {
        let num = |k: &str| row[k].as_f64().unwrap_or(f64::NAN);
        assert!(
            row["transport"].is_string() && row["size_bytes"].as_u64().is_some(),
            "{row}"
        );
        assert!(
            num("p50_us") > 0.0 && num("p50_us") <= num("p99_us") && num("p99_us") <= num("max_us"),
            "{row}"
        );
        // Each side measured its own CPU time.
        assert!(
            num("sender_cpu_us") > 0.0 && num("receiver_cpu_us") > 0.0,
            "{row}"
        );
    }
    for transport in ["iceoryx2", "uds", "tcp"] {
        for mode in ["handoff", "read"] {
            for wait in ["event", "poll"] {
                assert!(
                    rows.iter().any(|r| r["transport"] == transport
                        && r["mode"] == mode
                        && r["wait"] == wait),
                    "{transport} {mode} {wait}"
                );
            }
        }
    }
    // A socket copies the whole frame to hand it over; reading it on top costs the receiver
    // more CPU, never less (the sum over 1.5 MB is real work).
    let frame = |transport: &str, mode: &str, key: &str| {
        rows.iter()
            .find(|r| {
                r["transport"] == transport
                    && r["mode"] == mode
                    && r["wait"] == "poll"
                    && r["payload"] == "RgbdFrame 640x480"
            })
            .and_then(|r| r[key].as_f64())
            .unwrap_or(f64::NAN)
    };
    assert!(
        frame("iceoryx2", "read", "receiver_cpu_us")
            > frame("iceoryx2", "handoff", "receiver_cpu_us"),
        "{json}"
    );
    assert!(
        std::fs::metadata(dir.join("transport.png")).is_ok_and(|m| m.len() > 1000),
        "transport.png"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bench_detector_writes_hit_rates() {
    let dir = temp_dir("bench-detector");
    let out = bench(&[
        "detector",
        "--tasks",
        "knob-cabinet",
        "--episodes",
        "1",
        "--views",
        "3",
        "--out",
        &dir.to_string_lossy(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("| knob-cabinet | 3 |"), "{stdout}");
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("detector.json")).expect("detector.json"),
    )
    .expect("json");
    let row = &json["rows"][0];
    for kind in ["raw", "inpainted", "gripper_free"] {
        assert_eq!(row[kind]["views"], 3, "{json}");
    }
    assert!(json["inference_ms_p50"].as_f64().is_some_and(|v| v > 0.0));
    assert!(dir.join("views_knob-cabinet.png").is_file());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bench_models_compares_the_inpainters_and_trackers_on_the_same_views() {
    let dir = temp_dir("bench-models");
    // The tiny TAPIR-layout test model as the learned tracker: the mechanism, not its skill.
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/test");
    let tracker = dir.join("tapir_tiny.toml");
    std::fs::create_dir_all(&dir).expect("dir");
    std::fs::write(
        &tracker,
        format!(
            "layout = \"tapir\"\nmodel = {:?}\n[encoder]\nmodel = {:?}\n\
             from_step = {{ feature_grid = \"feature_grid\", hires_feats_grid = \"hires_feats_grid\" }}\n\
             to_step = {{ query_feats = \"query_feats\", hires_query_feats = \"hires_query_feats\" }}\n\
             [state]\nnew_causal_state = \"causal_state\"\n",
            models.join("tapir_tiny.onnx"),
            models.join("tapir_tiny_encoder.onnx")
        ),
    )
    .expect("tracker file");
    let out = bench(&[
        "models",
        "--tasks",
        "knob-cabinet,light-button",
        "--episodes",
        "1",
        "--views",
        "4",
        "--track-views",
        "6",
        "--tracker",
        &tracker.to_string_lossy(),
        "--out",
        &dir.to_string_lossy(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("| reproject+onnx | 8 |"), "{stdout}");
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("models.json")).expect("models.json"),
    )
    .expect("json");
    let rows = json["backends"].as_array().expect("backends");
    let names: Vec<&str> = rows.iter().filter_map(|r| r["backend"].as_str()).collect();
    assert_eq!(names, ["none", "reproject", "onnx", "reproject+onnx"]);
    let psnr = |k: usize| rows[k]["psnr_mask_db"].as_f64().expect("psnr");
    // Painting the gripper out brings the masked pixels nearer the gripper-free render than
    // the gripper itself is, whichever backend paints.
    for k in 1..4 {
        assert!(psnr(k) > psnr(0), "{json}");
    }
    // Only the knob family has a detector label: 4 views judged per backend.
    assert_eq!(rows[2]["detector_views"], 4, "{json}");
    assert!(rows[2]["ms_p50"].as_f64().is_some_and(|v| v > 0.0));
    assert!(dir.join("inpaint_light-button.png").is_file());
    // Both trackers on the same 5 views after the first of each approach.
    let trackers = json["trackers"].as_array().expect("trackers");
    let names: Vec<&str> = trackers
        .iter()
        .filter_map(|r| r["backend"].as_str())
        .collect();
    assert_eq!(names, ["klt", "onnx"], "{json}");
    for t in trackers {
        assert_eq!(t["views"], trackers[0]["views"], "{json}");
        assert!(
            t["views"].as_u64().is_some_and(|v| v > 0 && v <= 10),
            "{json}"
        );
        assert!(t["covered_views"].as_u64() <= t["views"].as_u64(), "{json}");
        assert!(t["ms_p50"].as_f64().is_some_and(|v| v > 0.0), "{json}");
    }
    assert!(
        stdout.contains("| klt |") && stdout.contains("| onnx |"),
        "{stdout}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bench_pipeline_writes_well_formed_results() {
    let dir = std::env::temp_dir().join(format!("svm-it-bench-{}", std::process::id()));
    let output = Command::new(env!("CARGO_BIN_EXE_svm-bench"))
        .args(["pipeline", "--seconds", "1", "--seed", "3", "--out"])
        .arg(&dir)
        .output();
    let output = match output {
        Ok(o) => o,
        Err(e) => panic!("cannot run svm-bench: {e}"),
    };
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        output.status.success(),
        "svm bench pipeline failed: {stderr}"
    );
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains("capture → command (end to end)"),
        "{stdout}"
    );
    let json = std::fs::read_to_string(dir.join("pipeline.json")).unwrap_or_default();
    let report: serde_json::Value = serde_json::from_str(&json).unwrap_or_default();
    let stages: Vec<&str> = report["stages"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|s| s["name"].as_str())
        .collect();
    assert_eq!(
        stages,
        [
            "robot",
            "camera",
            "inpainter",
            "perception",
            "lifter",
            "servo"
        ],
        "{json}"
    );
    for key in ["end_to_end_ms", "servo_period_ms", "servo_jitter_ms"] {
        let spread = &report[key];
        assert!(spread["n"].as_u64().unwrap_or(0) > 0, "{key}: {json}");
        let (p50, p99, max) = (
            spread["p50"].as_f64().unwrap_or(f64::NAN),
            spread["p99"].as_f64().unwrap_or(f64::NAN),
            spread["max"].as_f64().unwrap_or(f64::NAN),
        );
        assert!(p50 <= p99 && p99 <= max, "{key}: {spread}");
    }
    for png in ["pipeline_latency.png", "servo_period.png"] {
        assert!(
            std::fs::metadata(dir.join(png)).is_ok_and(|m| m.len() > 1000),
            "{png}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
