//! The viewer stage (`svm-viewer`, Python over `rerun-sdk`): its forward kinematics agree with
//! the Rust kinematics, and `svm run --rerun FILE.rrd` writes a recording that Rerun's own
//! `rerun rrd verify` accepts, holding every entity the viewer promises.
//! `scripts/setup-python.sh` makes the venv.

// A test file: its helpers may panic on a broken fixture, as its tests do.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::PathBuf;
use std::process::Command;

use svm_integration_tests::{
    assert_logged, repo, rerun, target_binary, venv_binary, verified_rrd_listing,
};

fn scratch(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("svmview{tag}{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn the_viewers_kinematics_agree_with_the_rust_kinematics() {
    let joints = r#"{"joint_lift": 0.8, "joint_arm_l0": 0.05, "joint_arm_l1": 0.05,
        "joint_arm_l2": 0.05, "joint_arm_l3": 0.05, "joint_wrist_yaw": 0.3,
        "joint_wrist_pitch": -0.4, "joint_wrist_roll": 0.2,
        "joint_gripper_finger_left": 0.1, "joint_gripper_finger_right": 0.1}"#;
    for frame in ["gripper_camera_color_optical_frame", "link_grasp_center"] {
        let rust = Command::new(target_binary("svm"))
            .args(["sim", "fk", "--joints", joints, "--frame", frame])
            .output()
            .unwrap();
        assert!(
            rust.status.success(),
            "{}",
            String::from_utf8_lossy(&rust.stderr)
        );
        let rust: serde_json::Value = serde_json::from_slice(&rust.stdout).unwrap();
        let script = format!(
            "import json; from svm_hw.urdf_fk import UrdfChain\n\
             chain = UrdfChain({urdf:?})\n\
             print(json.dumps(chain.base_from_link({frame:?}, json.loads({joints:?})).tolist()))",
            urdf = repo()
                .join("assets/stretch_urdf/stretch_description_RE2V0_eoa_wrist_dw3_tool_sg3.urdf")
                .display()
                .to_string(),
        );
        let python = Command::new(venv_binary("python"))
            .args(["-c", &script])
            .output()
            .unwrap();
        assert!(
            python.status.success(),
            "{}",
            String::from_utf8_lossy(&python.stderr)
        );
        let python: serde_json::Value = serde_json::from_slice(&python.stdout).unwrap();
        let rows = |v: &serde_json::Value| -> Vec<Vec<f64>> {
            serde_json::from_value(v.clone()).expect("a 4×4 list of rows")
        };
        let (r, p) = (rows(&rust["base_from_frame"]), rows(&python));
        assert_eq!((r.len(), p.len()), (4, 4));
        for i in 0..4 {
            for j in 0..4 {
                assert!(
                    (r[i][j] - p[i][j]).abs() < 1e-9,
                    "{frame}[{i}][{j}]: Rust {} Python {}",
                    r[i][j],
                    p[i][j]
                );
            }
        }
    }
}

#[test]
fn svm_run_with_rerun_writes_a_verified_recording_with_every_entity() {
    let dir = scratch("run");
    let rrd = dir.join("episode.rrd");
    let out = Command::new(target_binary("svm"))
        .args([
            "run",
            "--task",
            "light-button",
            "--seed",
            "3",
            "--method",
            "svm+tool+click",
            "--out",
        ])
        .arg(dir.join("run"))
        .arg("--rerun")
        .arg(&rrd)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "svm run: {stderr}");
    assert!(rrd.exists(), "no recording at {}", rrd.display());
    let size = std::fs::metadata(&rrd).unwrap().len();
    assert!(size > 100_000, "a recording of {size} bytes");

    let mut disable = rerun(&dir);
    disable.args(["analytics", "disable"]);
    assert!(disable.output().unwrap().status.success());
    let listing = verified_rrd_listing(&dir, &rrd);
    assert_logged(
        &listing,
        &[
            ("/world/camera", "Transform3D"),
            ("/world/camera/image", "Pinhole"),
            ("/world/camera/image/raw", "EncodedImage"),
            ("/world/camera/image/inpainted", "EncodedImage"),
            ("/world/camera/image/depth", "DepthImage"),
            ("/world/camera/image/mask", "SegmentationImage"),
            ("/world/camera/image/target", "Points2D"),
            ("/world/target", "Points3D"),
            ("/world/camera/target", "Points3D"),
            ("/world/tool", "Points3D"),
            ("/world/camera/tool", "Points3D"),
            ("/task/phase", "TextLog"),
            ("/task/goal", "TextLog"),
            ("/metrics/remaining_error_m", "Scalars"),
            ("/metrics/capture_to_command_ms", "Scalars"),
        ],
    );
    let _ = std::fs::remove_dir_all(&dir);
}
