//! The `svm` binary as a user runs it.

// A test file: its helpers may panic on a broken fixture, as its tests do.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::PathBuf;
use std::process::{Command, Output};

fn svm(args: &[&str]) -> Output {
    match Command::new(env!("CARGO_BIN_EXE_svm")).args(args).output() {
        Ok(out) => out,
        Err(e) => panic!("cannot run svm: {e}"),
    }
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("svm-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn render_writes_images_and_meta_for_every_family() {
    let dir = temp_dir("all");
    let out = svm(&[
        "sim",
        "render",
        "--task",
        "all",
        "--seed",
        "4",
        "--out",
        &dir.to_string_lossy(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    for family in [
        "knob-cabinet",
        "knob-drawer",
        "handle-cabinet",
        "light-button",
        "book-push",
        "toggle-switch",
    ] {
        let d = dir.join(family);
        let rgb = image::open(d.join("rgb.png")).map(|i| i.to_rgb8());
        assert!(
            matches!(&rgb, Ok(i) if i.dimensions() == (640, 480)),
            "{family}: rgb.png"
        );
        let depth = image::open(d.join("depth.png"));
        assert!(
            matches!(&depth, Ok(image::DynamicImage::ImageLuma16(i)) if i.dimensions() == (640, 480)),
            "{family}: 16-bit depth.png"
        );
        let mask = image::open(d.join("mask.png")).map(|i| i.to_luma8());
        assert!(
            matches!(&mask, Ok(m) if m.pixels().any(|p| p.0[0] == 255)),
            "{family}: mask.png"
        );
        let meta: serde_json::Value = std::fs::read_to_string(d.join("meta.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_default();
        assert_eq!(meta["scene_id"], format!("{family}/4"));
        assert_eq!(meta["intrinsics"]["fx"], 383.0);
        assert!(meta["target_pixel"].is_array(), "{family}: {meta}");
        assert_eq!(
            meta["odom_from_camera_true"].as_array().map(|r| r.len()),
            Some(4)
        );
        assert_eq!(
            meta["odom_from_camera_reported"]
                .as_array()
                .map(|r| r.len()),
            Some(4)
        );
        assert!(meta["target_point_odom"].is_array());
        // The depth at the target pixel is about the camera-to-target distance along z.
        assert!(meta["valid_depth_fraction"].as_f64().unwrap_or(0.0) > 0.5);
    }
    assert!(dir.join("overview.png").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn render_with_joints_moves_the_view() {
    let dir_a = temp_dir("start");
    let dir_b = temp_dir("moved");
    let a = svm(&[
        "sim",
        "render",
        "--task",
        "light-button",
        "--seed",
        "1",
        "--out",
        &dir_a.to_string_lossy(),
    ]);
    let b = svm(&[
        "sim",
        "render",
        "--task",
        "light-button",
        "--seed",
        "1",
        "--joints",
        r#"{"joint_wrist_yaw": 0.15}"#,
        "--out",
        &dir_b.to_string_lossy(),
    ]);
    assert!(
        a.status.success() && b.status.success(),
        "{}{}",
        stderr(&a),
        stderr(&b)
    );
    let pixel = |dir: &PathBuf| -> f64 {
        let meta: serde_json::Value = std::fs::read_to_string(dir.join("meta.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_default();
        meta["target_pixel"][0].as_f64().unwrap_or(f64::NAN)
    };
    // Yawing the wrist by 0.15 rad swings the target sideways by tens of pixels.
    assert!(
        (pixel(&dir_a) - pixel(&dir_b)).abs() > 30.0,
        "{} vs {}",
        pixel(&dir_a),
        pixel(&dir_b)
    );
    let _ = std::fs::remove_dir_all(&dir_a);
    let _ = std::fs::remove_dir_all(&dir_b);
}

#[test]
fn fk_prints_the_pose_of_a_link() {
    let out = svm(&[
        "sim",
        "fk",
        "--joints",
        r#"{"joint_lift": 0.6, "joint_arm_l0": 0.05, "joint_wrist_pitch": -0.3}"#,
        "--frame",
        "link_lift",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_default();
    assert_eq!(v["frame"], "link_lift");
    let z = v["base_from_frame"][2][3].as_f64().unwrap_or(f64::NAN);
    assert!((z - 0.795).abs() < 1e-6, "{v}");
    assert_eq!(
        v["base_from_frame"][3],
        serde_json::json!([0.0, 0.0, 0.0, 1.0])
    );
}

#[test]
fn bad_input_gives_one_clear_error() {
    let dir = temp_dir("bad");
    let d = dir.to_string_lossy().into_owned();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["sim", "render", "--task", "knob-sofa", "--out", &d],
            "unknown task family `knob-sofa`",
        ),
        (
            vec![
                "sim",
                "render",
                "--task",
                "light-button",
                "--joints",
                r#"{"joint_lift": 1.5}"#,
                "--out",
                &d,
            ],
            "joint `joint_lift` = 1.5 is outside its limits",
        ),
        (
            vec![
                "sim",
                "render",
                "--task",
                "light-button",
                "--joints",
                r#"{"joint_knee": 0.1}"#,
                "--out",
                &d,
            ],
            "unknown joint `joint_knee`",
        ),
        (
            vec![
                "sim",
                "render",
                "--task",
                "light-button",
                "--joints",
                "{not json",
                "--out",
                &d,
            ],
            "--joints must be a JSON object",
        ),
        (
            vec![
                "sim",
                "render",
                "--task",
                "light-button",
                "--scenes",
                "/nonexistent/scenes.toml",
                "--out",
                &d,
            ],
            "cannot read scene spec /nonexistent/scenes.toml",
        ),
        (
            vec!["sim", "fk", "--frame", "link_tail"],
            "unknown link `link_tail`",
        ),
        (
            vec![
                "sim",
                "fk",
                "--joints",
                r#"{"joint_wrist_pitch": 2.0}"#,
                "--frame",
                "link_lift",
            ],
            "joint `joint_wrist_pitch` = 2 is outside its limits",
        ),
    ];
    for (args, message) in cases {
        let out = svm(&args);
        assert!(!out.status.success(), "{args:?} succeeded");
        let err = stderr(&out);
        assert!(err.contains(message), "{args:?}: {err}");
        assert_eq!(
            err.lines().filter(|l| l.starts_with("error")).count(),
            1,
            "{args:?}: {err}"
        );
    }
    // A malformed spec names the file and the key.
    let spec = std::env::temp_dir().join(format!("svm-cli-{}-spec.toml", std::process::id()));
    let shipped = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/scenes/default.toml"
    ))
    .unwrap_or_default();
    let _ = std::fs::write(&spec, shipped.replace("fx = 383.0", "fx = -1.0"));
    let out = svm(&[
        "sim",
        "render",
        "--task",
        "light-button",
        "--scenes",
        &spec.to_string_lossy(),
        "--out",
        &d,
    ]);
    let err = stderr(&out);
    assert!(
        !out.status.success()
            && err.contains("camera.fx")
            && err.contains(&*spec.to_string_lossy()),
        "{err}"
    );
    assert!(!dir.exists(), "nothing is written on bad input");
    let _ = std::fs::remove_file(&spec);
}

#[test]
fn bad_pipeline_input_gives_one_clear_error() {
    let dir = temp_dir("pipeline");
    let _ = std::fs::create_dir_all(&dir);
    let shipped = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/sim.toml"
    ))
    .unwrap_or_default()
    .replace(
        "\"detectors/sim.toml\"",
        &format!(
            "{:?}",
            concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../../config/detectors/sim.toml"
            )
        ),
    )
    .replace(
        "\"inpainters/sim.toml\"",
        &format!(
            "{:?}",
            concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../../config/inpainters/sim.toml"
            )
        ),
    );
    let write = |name: &str, text: String| {
        let path = dir.join(name);
        let _ = std::fs::write(&path, text);
        path.to_string_lossy().into_owned()
    };
    // The configs name `iceoryx2.toml` relative to themselves.
    write(
        "iceoryx2.toml",
        std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/iceoryx2.toml"
        ))
        .unwrap_or_default(),
    );
    let missing_iceoryx = write(
        "missing_iceoryx.toml",
        shipped.replace(
            "iceoryx2_config = \"iceoryx2.toml\"",
            "iceoryx2_config = \"nothere.toml\"",
        ),
    );
    let unknown_key = write(
        "unknown_key.toml",
        shipped.replace(
            "startup_timeout_s = 20.0",
            "startup_timeout_s = 20.0\nstartup_timout = 3",
        ),
    );
    let unknown_stage = write(
        "unknown_stage.toml",
        shipped.replace("name = \"lifter\"", "name = \"lifer\""),
    );
    let unknown_backend = write(
        "unknown_backend.toml",
        shipped.replace("backend = \"detector:onnx\"", "backend = \"detector:yolo\""),
    );
    let tracker_only = write(
        "tracker_only.toml",
        shipped.replace("backend = \"detector:onnx\"", "backend = \"tracker:klt\""),
    );
    let missing_detector = write(
        "missing_detector.toml",
        shipped.replace("config/detectors/sim.toml", "config/detectors/nothere.toml"),
    );
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        (
            vec!["run", "--task", "light-button", "--config", &unknown_key],
            vec![&unknown_key, "startup_timout"],
        ),
        (
            vec!["run", "--task", "light-button", "--config", &unknown_stage],
            vec![&unknown_stage, "stages[4].name", "unknown stage `lifer`"],
        ),
        (
            vec![
                "run",
                "--task",
                "light-button",
                "--config",
                "/nonexistent/sim.toml",
            ],
            vec!["cannot read pipeline config /nonexistent/sim.toml"],
        ),
        (
            vec![
                "run",
                "--task",
                "light-button",
                "--config",
                &unknown_backend,
            ],
            vec![
                "stage `perception` exited during start-up",
                "unknown perception backend `detector:yolo`; available: tracker:klt, tracker:onnx, detector:onnx, detector:onnx+tracker:onnx",
            ],
        ),
        (
            vec![
                "run",
                "--task",
                "light-button",
                "--config",
                &missing_iceoryx,
            ],
            vec![&missing_iceoryx, "pipeline.iceoryx2_config", "nothere.toml"],
        ),
        (
            vec!["run", "--task", "light-button", "--method", "fast"],
            vec!["unknown method `fast`"],
        ),
        (
            vec![
                "run",
                "--task",
                "knob-cabinet",
                "--config",
                &missing_detector,
            ],
            vec![
                &missing_detector,
                "stages[3].files.detector",
                "nothere.toml",
            ],
        ),
        (
            vec!["run", "--task", "knob-cabinet", "--config", &tracker_only],
            vec![&tracker_only, "detector:onnx", "`tracker:klt`"],
        ),
    ];
    for (args, messages) in cases {
        let out = svm(&args);
        assert!(!out.status.success(), "{args:?} succeeded");
        let err = stderr(&out);
        for m in messages {
            assert!(err.contains(m), "{args:?}: expected `{m}` in: {err}");
        }
        assert_eq!(
            err.lines().filter(|l| l.starts_with("error")).count(),
            1,
            "{args:?}: {err}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sim_dataset_writes_images_and_yolo_labels() {
    let dir = temp_dir("dataset");
    let out = svm(&[
        "sim",
        "dataset",
        "--n",
        "12",
        "--out",
        &dir.to_string_lossy(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let classes = std::fs::read_to_string(dir.join("classes.txt")).expect("classes.txt");
    assert_eq!(classes.lines().collect::<Vec<_>>(), ["knob", "handle"]);
    let mut boxes = 0;
    for i in 0..12 {
        assert!(dir.join(format!("images/{i:06}.png")).is_file());
        let labels =
            std::fs::read_to_string(dir.join(format!("labels/{i:06}.txt"))).expect("label file");
        for line in labels.lines() {
            let fields: Vec<f64> = line
                .split_whitespace()
                .map(|f| f.parse().expect("number"))
                .collect();
            assert_eq!(fields.len(), 5, "{line}");
            assert!(fields[0] == 0.0 || fields[0] == 1.0, "{line}");
            assert!(
                fields[1..].iter().all(|v| (0.0..=1.0).contains(v)),
                "{line}"
            );
            boxes += 1;
        }
    }
    // The knob and handle families come first in every six images.
    assert!(boxes >= 4, "{boxes} boxes in 12 images");
    let index: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("index.json")).expect("index.json"))
            .expect("json");
    assert_eq!(index.as_array().map(Vec::len), Some(12));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sim_inpaint_dataset_writes_crops_cut_as_the_stage_cuts_them() {
    let dir = temp_dir("inpaint-dataset");
    let out = svm(&[
        "sim",
        "inpaint-dataset",
        "--n",
        "3",
        "--size",
        "64",
        "--out",
        &dir.to_string_lossy(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let index: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("index.json")).expect("index.json"))
            .expect("json");
    let crops = index.as_array().expect("a list");
    assert!(crops.len() >= 3, "one or two crops per view: {index}");
    for crop in crops {
        let name = crop["name"].as_str().expect("name");
        for kind in ["image", "mask", "target"] {
            let path = dir.join(format!("{name}_{kind}.png"));
            let img = image::open(&path).expect("a png");
            assert_eq!((img.width(), img.height()), (64, 64), "{}", path.display());
        }
        // The mask has holes and known pixels; the raw image is black in the holes.
        let mask = image::open(dir.join(format!("{name}_mask.png")))
            .expect("mask")
            .to_luma8();
        let holes = mask.pixels().filter(|p| p[0] == 0).count();
        assert!(holes > 0 && holes < 64 * 64, "{name}: {holes} holes");
        let image = image::open(dir.join(format!("{name}_image.png")))
            .expect("image")
            .to_rgb8();
        for (m, px) in mask.pixels().zip(image.pixels()) {
            if m[0] == 0 {
                assert_eq!(px.0, [0, 0, 0], "{name}: a hole pixel carries the gripper");
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sim_track_dataset_writes_true_tracks_of_points_seen_on_the_first_view() {
    let dir = temp_dir("track-dataset");
    let out = svm(&[
        "sim",
        "track-dataset",
        "--n",
        "2",
        "--views",
        "3",
        "--points",
        "8",
        "--size",
        "48,64",
        "--out",
        &dir.to_string_lossy(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let index: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("index.json")).expect("index.json"))
            .expect("json");
    assert_eq!(index["sequences"], 2, "{index}");
    let size = |name: &str| std::fs::metadata(dir.join(name)).expect(name).len();
    assert_eq!(size("frames.u8"), 2 * 3 * 3 * 48 * 64);
    assert_eq!(size("masks.u8"), 2 * 3 * 48 * 64);
    assert_eq!(size("tracks.f32"), 2 * 8 * 3 * 2 * 4);
    assert_eq!(size("visible.u8"), 2 * 8 * 3);
    let tracks: Vec<f32> = std::fs::read(dir.join("tracks.f32"))
        .expect("tracks")
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    let visible = std::fs::read(dir.join("visible.u8")).expect("visible");
    for s in 0..2 {
        // Every point is seen on the first view, inside the 64×48 input.
        for k in 0..8 {
            assert_eq!(visible[(s * 8 + k) * 3], 1, "sequence {s} point {k}");
            let i = ((s * 8 + k) * 3) * 2;
            assert!(
                (0.0..64.0).contains(&tracks[i]) && (0.0..48.0).contains(&tracks[i + 1]),
                "sequence {s} point {k}: {:?}",
                &tracks[i..i + 2]
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn svm_bench_hands_over_to_the_bench_binary() {
    let out = svm(&["bench", "render", "--frames", "1"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("| toggle-switch |"), "{text}");
    let help = svm(&["bench", "--help"]);
    let text = String::from_utf8_lossy(&help.stdout);
    for bench in ["render", "transport", "pipeline", "detector", "swap"] {
        assert!(
            text.contains(bench),
            "svm bench --help lists {bench}: {text}"
        );
    }
}
