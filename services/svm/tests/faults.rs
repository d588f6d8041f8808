//! Fault injection on the real multi-process pipeline in sim (issue: supervision): crashed,
//! hung and hot-swapped stages mid-servo, a crash loop, and 50 kill/restart cycles. Every
//! test runs its own pipeline under a private prefix and iceoryx2 domain, signals only the
//! PIDs its own supervisor started, and checks that nothing is left behind.

mod common;
use common::{config_path, process_exists, shm_files};

use std::time::{Duration, Instant};

use svm::episode::{run_episode, EpisodeOptions, EpisodeResult, Method};
use svm::faults::Fault;
use svm::pipeline::{
    Endpoint, ExtraArgs, Pipeline, PipelineConfig, PrivateDomain, StageLogs, SupervisorEvent,
};
use svm_sim::TaskFamily;

/// One book-push episode (a clicked target; the task every method solves on seed 2, so a
/// failure is the fault's) with `fault` injected 1 s into the servo phase.
fn episode_with(fault: &str) -> EpisodeResult {
    let fault: Fault = fault.parse().expect("fault");
    let out = std::env::temp_dir().join(format!("svm-faults-{}", std::process::id()));
    let options = EpisodeOptions {
        config: config_path(),
        scenes: None,
        task: TaskFamily::BookPush,
        seed: 2,
        method: Method::Svm,
        out: out.clone(),
        timeout_s: 60.0,
        log_stages: StageLogs::Quiet,
        faults: vec![fault],
        record: None,
        telemetry: false,
    };
    let result = run_episode(&options).expect("the episode ran");
    let _ = std::fs::remove_dir_all(&out);
    result
}

/// The checks every perception-side fault shares: the fault was injected, the stage came
/// back, no moving command acted on a stale target, and the episode succeeded.
fn assert_recovered(result: &EpisodeResult, stage: &str) {
    let summary = serde_json::to_string_pretty(result).unwrap_or_default();
    let fault = &result.faults[0];
    assert!(fault.pid != 0, "{summary}");
    let restarted = result.supervision.iter().any(|e| {
        matches!(e, SupervisorEvent::Started { stage: s, pid, .. } if s == stage && *pid != fault.pid)
    });
    assert!(restarted, "`{stage}` was not started again: {summary}");
    assert!(
        result.supervision.iter().any(
            |e| matches!(e, SupervisorEvent::Exited { stage: s, failure: true, .. } if s == stage)
        ),
        "{summary}"
    );
    assert!(result.safety.servo_commands > 100, "{summary}");
    assert_eq!(
        result.safety.moving_on_stale_target, 0,
        "moving commands from a target older than the servo's limit: {summary}"
    );
    assert!(
        result.success,
        "the episode failed after the fault: {summary}"
    );
}

#[test]
fn a_killed_camera_comes_back_and_the_episode_succeeds() {
    let result = episode_with("kill:camera@1.0");
    assert_recovered(&result, "camera");
}

#[test]
fn a_killed_inpainter_comes_back_and_the_episode_succeeds() {
    let result = episode_with("kill:inpainter@1.0");
    assert_recovered(&result, "inpainter");
}

#[test]
fn a_killed_perception_stage_reacquires_the_target_and_the_episode_succeeds() {
    let result = episode_with("kill:perception@1.0");
    assert_recovered(&result, "perception");
}

#[test]
fn a_killed_lifter_comes_back_and_the_episode_succeeds() {
    let result = episode_with("kill:lifter@1.0");
    assert_recovered(&result, "lifter");
}

#[test]
fn a_hung_stage_is_detected_killed_and_restarted() {
    // SIGSTOP: alive, silent. The supervisor must notice the missing heartbeats.
    let result = episode_with("hang:perception@1.0");
    let summary = serde_json::to_string_pretty(&result).unwrap_or_default();
    let hung = result.supervision.iter().find_map(|e| match e {
        SupervisorEvent::Hung {
            stage, silent_s, ..
        } if stage == "perception" => Some(*silent_s),
        _ => None,
    });
    let Some(silent_s) = hung else {
        panic!("no hang detected: {summary}");
    };
    // Detected after the configured timeout (2 s by default), not before.
    assert!(silent_s >= 2.0, "{summary}");
    assert_recovered(&result, "perception");
}

#[test]
fn a_hot_swap_mid_servo_hands_over_with_one_publisher_and_the_episode_succeeds() {
    let result = episode_with("swap:perception=tracker:klt,points=30@1.0");
    let summary = serde_json::to_string_pretty(&result).unwrap_or_default();
    let swapped = result.supervision.iter().any(|e| {
        matches!(e, SupervisorEvent::Swapped { stage, from, to, .. }
            if stage == "perception" && from == "detector:onnx" && to == "tracker:klt")
    });
    assert!(swapped, "{summary}");
    // Two publishers at once would both answer some frames: every pixel target's frame
    // appears once.
    assert_eq!(result.safety.duplicate_pixels, 0, "{summary}");
    // The control loop does not wait for perception: no command gap near a stall (the
    // per-period accounting is `svm bench swap`'s, on a quiet machine).
    assert!(result.faults[0].command_gap_ms < 100.0, "{summary}");
    assert_eq!(result.safety.moving_on_stale_target, 0, "{summary}");
    assert!(result.success, "{summary}");
}

/// A private endpoint for a pipeline started directly through the library.
fn private_endpoint(tag: &str, config: &PipelineConfig) -> Endpoint {
    Endpoint {
        prefix: format!("{tag}{}", std::process::id()),
        domain: format!("{tag}{}_", std::process::id()),
        iceoryx2_config: config.pipeline.iceoryx2_config.clone(),
        start: svm_stage::StartMode::Active,
    }
}

fn robot_scene() -> ExtraArgs {
    let mut extra = ExtraArgs::new();
    extra.insert(
        "robot".into(),
        ["--task", "light-button", "--seed", "1"]
            .map(String::from)
            .to_vec(),
    );
    extra
}

/// Waits until `stage` runs an instance other than `old` that has sent a heartbeat.
fn wait_for_new_instance(pipeline: &Pipeline, stage: &str, old: u32, timeout: Duration) -> u32 {
    let start = Instant::now();
    while start.elapsed() < timeout {
        if let Some(r) = pipeline.report().into_iter().find(|r| r.name == stage) {
            if r.pid != 0 && r.pid != old && r.state_name() == "running" {
                return r.pid;
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    panic!(
        "`{stage}` did not come back within {timeout:?}: {:?}",
        pipeline.report()
    );
}

#[test]
fn a_crash_loop_stops_after_the_maximum_restarts_with_a_clear_report() {
    let mut config = PipelineConfig::load(&config_path()).expect("config");
    for stage in config.stages.iter_mut().filter(|s| s.name == "lifter") {
        stage.supervision.max_restarts = Some(3);
        stage.supervision.backoff_initial_s = Some(0.05);
    }
    let endpoint = private_endpoint("svmloop", &config);
    let guard = PrivateDomain(endpoint.clone());
    let mut started = Vec::new();
    {
        let mut pipeline =
            Pipeline::start(&config, &endpoint, &robot_scene(), StageLogs::Quiet).expect("start");
        pipeline.wait_ready(Duration::from_secs(30)).expect("ready");
        // The lifter crashes as soon as it is up, again and again.
        let mut pid = pipeline.pid_of("lifter").expect("lifter");
        for _ in 0..3 {
            // SAFETY: SIGKILL to the lifter this test's supervisor started.
            unsafe { libc::kill(pid as i32, libc::SIGKILL) };
            pid = wait_for_new_instance(&pipeline, "lifter", pid, Duration::from_secs(10));
        }
        // SAFETY: as above.
        unsafe { libc::kill(pid as i32, libc::SIGKILL) };
        let deadline = Instant::now() + Duration::from_secs(10);
        let mut report = None;
        while Instant::now() < deadline && report.is_none() {
            match pipeline.next_event(Duration::from_millis(200)) {
                Some(SupervisorEvent::GaveUp { stage, report: r }) if stage == "lifter" => {
                    report = Some(r)
                }
                Some(SupervisorEvent::Started { pid, .. }) => started.push(pid),
                _ => {}
            }
        }
        let Some(report) = report else {
            panic!("the supervisor did not give up: {:?}", pipeline.report());
        };
        assert!(report.contains("crash loop"), "{report}");
        assert!(report.contains("3 restarts"), "{report}");
        assert!(report.contains("SIGKILL"), "{report}");
        let lifter = pipeline
            .report()
            .into_iter()
            .find(|r| r.name == "lifter")
            .expect("lifter row");
        assert_eq!(lifter.state_name(), "failed", "{lifter:?}");
        assert_eq!(lifter.restarts, 3, "{lifter:?}");
        assert!(lifter.last_event.contains("crash loop"), "{lifter:?}");
        // No fourth restart comes.
        std::thread::sleep(Duration::from_millis(500));
        assert_eq!(pipeline.pid_of("lifter"), None);
        started.extend(pipeline.report().iter().map(|r| r.pid).filter(|p| *p != 0));
        pipeline.stop();
    }
    for pid in started {
        assert!(
            !process_exists(pid as u64),
            "pid {pid} outlived the pipeline"
        );
    }
    drop(guard);
    assert_eq!(shm_files(&endpoint.domain), Vec::<String>::new());
}

/// Alive and dead iceoryx2 nodes of the endpoint's domain.
fn node_counts(endpoint: &Endpoint) -> (usize, usize) {
    use iceoryx2::prelude::*;
    let config = svm_stage::iceoryx_config(&endpoint.domain, endpoint.iceoryx2_config.as_deref())
        .expect("iceoryx2 config");
    let (mut alive, mut dead) = (0, 0);
    let _ = Node::<ipc::Service>::list(&config, |state| {
        match state {
            NodeState::Alive(_) => alive += 1,
            NodeState::Dead(_) => dead += 1,
            _ => {}
        }
        CallbackProgression::Continue
    });
    (alive, dead)
}

#[test]
fn fifty_kill_restart_cycles_leak_no_iceoryx2_resources_or_processes() {
    let mut config = PipelineConfig::load(&config_path()).expect("config");
    config.supervision.max_restarts = Some(100);
    config.supervision.backoff_initial_s = Some(0.02);
    config.supervision.backoff_max_s = Some(0.02);
    let endpoint = private_endpoint("svmcycle", &config);
    let guard = PrivateDomain(endpoint.clone());
    let mut pids = Vec::new();
    {
        let mut pipeline =
            Pipeline::start(&config, &endpoint, &robot_scene(), StageLogs::Quiet).expect("start");
        pipeline.wait_ready(Duration::from_secs(30)).expect("ready");
        std::thread::sleep(Duration::from_millis(300));
        let files_before = shm_files(&endpoint.domain).len();
        let stages = ["camera", "inpainter", "perception", "lifter"];
        for cycle in 0..50 {
            let stage = stages[cycle % stages.len()];
            let pid = pipeline.pid_of(stage).expect("running");
            pids.push(pid);
            // SAFETY: SIGKILL to a stage this test's supervisor started.
            unsafe { libc::kill(pid as i32, libc::SIGKILL) };
            wait_for_new_instance(&pipeline, stage, pid, Duration::from_secs(20));
        }
        std::thread::sleep(Duration::from_millis(500));
        // Every dead node was cleaned: the domain holds the six stages and the supervisor,
        // and about the shared memory it held before (connections come and go by a few).
        let (alive, dead) = node_counts(&endpoint);
        assert_eq!((alive, dead), (7, 0), "iceoryx2 nodes alive / dead");
        let files_after = shm_files(&endpoint.domain).len();
        assert!(
            files_after <= files_before + 8,
            "shared-memory files before {files_before}, after 50 cycles {files_after}"
        );
        let restarts: u32 = pipeline.report().iter().map(|r| r.restarts).sum();
        assert_eq!(restarts, 50, "{:?}", pipeline.report());
        pids.extend(pipeline.report().iter().map(|r| r.pid));
        pipeline.stop();
    }
    for pid in pids {
        assert!(
            !process_exists(pid as u64),
            "pid {pid} outlived the pipeline"
        );
    }
    drop(guard);
    assert_eq!(shm_files(&endpoint.domain), Vec::<String>::new());
}
