//! The whole pipeline as separate OS processes through the supervisor code: a light-button
//! episode judged from simulator truth, and a killed servo whose robot stops by itself.
//! Each test uses its own service prefix and iceoryx2 domain and removes them afterwards.

mod common;
use common::{config_path, shm_files};

use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

use shm_types::{
    monotonic_ns, RobotState, StageHealth, TaskGoal, TaskStatus, INTERACTION_PUSH,
    ROBOT_FLAG_DEADLINE_STOP,
};
use svm::pipeline::{Endpoint, ExtraArgs, Pipeline, PipelineConfig, PrivateDomain, StageLogs};
use svm_stage::Stage;

#[test]
fn a_light_button_episode_succeeds_through_separate_processes() {
    let out_dir = std::env::temp_dir().join(format!("svm-it-run-{}", std::process::id()));
    let output = Command::new(env!("CARGO_BIN_EXE_svm"))
        .args(["run", "--task", "light-button", "--seed", "3", "--out"])
        .arg(&out_dir)
        .output();
    let output = match output {
        Ok(o) => o,
        Err(e) => panic!("cannot run svm: {e}"),
    };
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "svm run failed: {stderr}");
    let result: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap_or_default();
    assert_eq!(result["success"], true, "{result}\n{stderr}");
    assert!(
        result["final_error_m"].as_f64().unwrap_or(1.0) < 0.02,
        "{result}"
    );
    let phases: Vec<&str> = result["phases"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|p| p["phase"].as_str())
        .collect();
    assert_eq!(
        phases,
        ["look-around", "servo", "primitive", "done"],
        "{result}"
    );
    // Six stages, six distinct PIDs, none of them this process or the supervisor.
    let pids: Vec<u64> = result["stage_pids"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|p| p[1].as_u64())
        .collect();
    assert_eq!(pids.len(), 6, "{result}");
    let mut unique = pids.clone();
    unique.sort_unstable();
    unique.dedup();
    assert_eq!(unique.len(), 6);
    assert!(pids.iter().all(|&p| p != std::process::id() as u64));
    let picture = result["picture"]
        .as_str()
        .map(PathBuf::from)
        .unwrap_or_default();
    assert!(
        image::open(&picture).is_ok(),
        "picture {}",
        picture.display()
    );
    let _ = std::fs::remove_dir_all(&out_dir);
}

#[test]
fn bench_pipeline_writes_well_formed_results() {
    let dir = std::env::temp_dir().join(format!("svm-it-bench-{}", std::process::id()));
    let output = Command::new(env!("CARGO_BIN_EXE_svm"))
        .args([
            "bench",
            "pipeline",
            "--seconds",
            "1",
            "--seed",
            "3",
            "--out",
        ])
        .arg(&dir)
        .output();
    let output = match output {
        Ok(o) => o,
        Err(e) => panic!("cannot run svm: {e}"),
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

#[test]
fn killing_the_servo_stops_the_robot_within_the_command_deadline(
) -> Result<(), Box<dyn std::error::Error>> {
    let config = PipelineConfig::load(&config_path())?;
    let endpoint = Endpoint {
        prefix: format!("svmkill{}", std::process::id()),
        domain: format!("svmkill{}_", std::process::id()),
        iceoryx2_config: config.pipeline.iceoryx2_config.clone(),
        start: svm_stage::StartMode::Active,
    };
    // Removes the private domain even when an assertion below panics.
    let guard = PrivateDomain(endpoint.clone());
    let mut extra = ExtraArgs::new();
    extra.insert(
        "robot".into(),
        ["--task", "book-push", "--seed", "2"]
            .map(String::from)
            .to_vec(),
    );
    {
        let mut pipeline = Pipeline::start(&config, &endpoint, &extra, StageLogs::Quiet)?;
        pipeline.wait_ready(Duration::from_secs(30))?;
        let observer = Stage::start(endpoint.config("test", "test"))?;
        let names = observer.names().clone();
        let states = observer.input::<RobotState>(&names.robot_state())?;
        let statuses = observer.input::<TaskStatus>(&names.task_status())?;
        let servo_health = observer.input::<StageHealth>(&names.health("servo"))?;
        let mut goals = observer.output::<TaskGoal>(&names.task_goal())?;
        // A goal on the image centre (a book spine there is enough for the servo to move).
        goals.publish(|g| {
            g.goal_id = 7;
            g.stamp_ns = monotonic_ns();
            g.click_u = 320.0;
            g.click_v = 200.0;
            g.interaction = INTERACTION_PUSH;
        })?;
        // Wait until the robot moves under the servo's commands.
        let start = Instant::now();
        let mut moving = false;
        while start.elapsed() < Duration::from_secs(20) && !moving {
            if let Some(s) = states.latest()? {
                moving = s.velocity[..7].iter().any(|v| v.abs() > 0.005);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        assert!(moving, "the servo never moved the robot");
        let _ = statuses.drain(|_| {});
        // Heartbeats come every 200 ms; wait for the next one.
        let mut servo_pid = 0;
        let asked = Instant::now();
        while servo_pid == 0 && asked.elapsed() < Duration::from_secs(2) {
            servo_pid = servo_health.latest()?.map(|h| h.pid).unwrap_or(0);
            std::thread::sleep(Duration::from_millis(10));
        }
        let expected = pipeline.pid_of("servo").unwrap_or(1);
        assert_eq!(
            servo_pid, expected,
            "the servo's heartbeat names the process we started"
        );
        // SAFETY: SIGKILL to the servo process this test's pipeline started.
        unsafe { libc::kill(servo_pid as i32, libc::SIGKILL) };
        let killed = Instant::now();
        let mut stopped = None;
        while killed.elapsed() < Duration::from_secs(3) && stopped.is_none() {
            if let Some(s) = states.latest()? {
                if s.flags & ROBOT_FLAG_DEADLINE_STOP != 0
                    && s.velocity.iter().all(|v| v.abs() < 1e-9)
                {
                    stopped = Some(killed.elapsed());
                }
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        let Some(after) = stopped else {
            return Err("the robot kept moving after the servo died".into());
        };
        // The last command was valid for 0.25 s; then the robot ramps down within its
        // acceleration limits (at most 0.06 m/s at 0.5 m/s²: 0.12 s).
        assert!(
            after < Duration::from_millis(250 + 200 + 100),
            "stopped {after:?} after the kill"
        );
        // The supervisor restarts the servo; the new one does not take up the old goal on
        // its own: it reports it abandoned and the robot stays still.
        let restarted = Instant::now();
        let mut abandoned = false;
        let mut moved = false;
        while restarted.elapsed() < Duration::from_secs(4) && !abandoned {
            // This goal publisher runs no stage loop: hand the goal to the new servo here.
            goals.update_connections()?;
            statuses.drain(|s| {
                abandoned |= s.goal_id == 7 && s.reason.as_str().contains("servo restarted");
            })?;
            if let Some(s) = states.latest()? {
                moved |= s.velocity[..7].iter().any(|v| v.abs() > 0.005);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(
            abandoned,
            "the restarted servo did not report the goal abandoned"
        );
        assert_ne!(pipeline.pid_of("servo"), Some(servo_pid), "not restarted");
        let still = Instant::now();
        while still.elapsed() < Duration::from_millis(700) {
            if let Some(s) = states.latest()? {
                moved |= s.velocity[..7].iter().any(|v| v.abs() > 0.005);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(!moved, "the robot moved again after the servo's restart");
        pipeline.stop();
    }
    drop(guard);
    assert_eq!(
        shm_files(&endpoint.domain),
        Vec::<String>::new(),
        "iceoryx2 resources left behind"
    );
    Ok(())
}

#[test]
fn a_knob_episode_finds_its_target_with_the_detector() {
    let out_dir = std::env::temp_dir().join(format!("svm-it-knob-{}", std::process::id()));
    let output = Command::new(env!("CARGO_BIN_EXE_svm"))
        .args(["run", "--task", "knob-cabinet", "--seed", "100", "--out"])
        .arg(&out_dir)
        .output()
        .expect("run svm");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "svm run failed: {stderr}");
    let result: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap_or_default();
    // The goal was the label: the detector, not a click, gave the target.
    assert!(result["click_px"][0].is_null(), "{result}");
    let frames = result["detector"]["frames"].as_u64().unwrap_or(0);
    let hits = result["detector"]["hits"].as_u64().unwrap_or(0);
    assert!(frames > 10 && hits * 10 >= frames * 8, "{result}");
    assert_eq!(result["success"], true, "{result}\n{stderr}");
    let _ = std::fs::remove_dir_all(&out_dir);
}

#[test]
fn a_short_eval_writes_the_table_and_one_entry_per_episode() {
    let out_dir = std::env::temp_dir().join(format!("svm-it-eval-{}", std::process::id()));
    let output = Command::new(env!("CARGO_BIN_EXE_svm"))
        .args([
            "eval",
            "--tasks",
            "all",
            "--methods",
            "all",
            "--episodes",
            "1",
            "--out",
        ])
        .arg(&out_dir)
        .output()
        .expect("run svm eval");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "svm eval failed: {stderr}");
    assert!(
        stderr.contains("[18/18]") && stderr.contains("ETA"),
        "{stderr}"
    );
    let table = std::fs::read_to_string(out_dir.join("table.md")).expect("table.md");
    let header = table.lines().next().unwrap_or_default();
    for task in [
        "knob-cabinet",
        "knob-drawer",
        "handle-cabinet",
        "light-button",
        "book-push",
        "toggle-switch",
    ] {
        assert!(header.contains(task), "{table}");
    }
    for method in ["| Open loop |", "| SVM without inpainting |", "| SVM |"] {
        let row = table
            .lines()
            .find(|l| l.starts_with(method))
            .unwrap_or_else(|| panic!("no row {method}: {table}"));
        assert_eq!(row.matches("/1 |").count(), 6, "{row}");
        assert!(row.contains("/6 ("), "{row}");
    }
    assert!(table.contains("Failures by cause"), "{table}");
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out_dir.join("results.json")).expect("results.json"),
    )
    .expect("json");
    let entries = json["entries"].as_array().cloned().unwrap_or_default();
    assert_eq!(entries.len(), 18);
    // Every episode on one running pipeline: the robot confirmed 17 scene resets (the
    // evaluator refuses to go on without the new episode's truth) and no stage failed.
    assert_eq!(json["pipelines_started"], 1, "{table}");
    assert!(table.contains("on one running pipeline"), "{table}");
    for e in &entries {
        for key in [
            "task",
            "method",
            "seed",
            "success",
            "final_error_m",
            "duration_s",
        ] {
            assert!(!e[key].is_null(), "{key} missing: {e}");
        }
        if e["success"] == false {
            assert!(e["failure_category"].is_string(), "{e}");
            let picture = e["picture"].as_str().unwrap_or_default();
            assert!(std::path::Path::new(picture).is_file(), "{e}");
        }
    }
    let _ = std::fs::remove_dir_all(&out_dir);
}
