//! Two pipelines on this machine joined only by the bridge stages over Zenoh on
//! `tcp/127.0.0.1`: the robot half (`config/remote-robot.toml`, no perception stage) and the
//! GPU workstation half (`config/remote-gpu.toml`, perception), each in a private prefix and
//! iceoryx2 domain of its own. Zenoh scouting is off in both bridges (the bridge's own unit
//! tests check its session config); nothing leaves loopback.

// A test file: its helpers may panic on a broken fixture, as its tests do.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::PathBuf;
use std::time::Duration;

use shm_types::{TaskFamily, BRIDGE_RECEIVE, BRIDGE_SEND};
use svm_eval::remote::{free_loopback_port, RemoteHalf};
use svm_eval::{run_episode, EpisodeOptions, EpisodeResult, Fault, Method};
use svm_integration_tests::repo;
use svm_supervisor::{PipelineConfig, StageLogs, SupervisorEvent};

fn config(name: &str) -> PathBuf {
    repo().join("config").join(name)
}

/// One book-push episode (a clicked target, tracked on the GPU half) with `faults`.
fn remote_episode(faults: &[&str]) -> (EpisodeResult, RemoteHalf) {
    let port = free_loopback_port().expect("a free port");
    let gpu = RemoteHalf::start(&config("remote-gpu.toml"), port, StageLogs::Quiet)
        .expect("the GPU half starts");
    let out = std::env::temp_dir().join(format!("svm-bridge-{}-{port}", std::process::id()));
    let options = EpisodeOptions {
        config: config("remote-robot.toml"),
        backends: gpu.robot_backends().expect("backends"),
        scenes: None,
        task: TaskFamily::BookPush,
        seed: 2,
        method: Method::Svm,
        out: out.clone(),
        timeout_s: 60.0,
        log_stages: StageLogs::Quiet,
        faults: faults
            .iter()
            .map(|f| f.parse::<Fault>().expect("fault"))
            .collect(),
        record: None,
        telemetry: true,
        viewer: None,
    };
    let result = run_episode(&options).expect("the episode ran");
    let _ = std::fs::remove_dir_all(&out);
    (result, gpu)
}

/// The task ran to its end on the target: phase `done`, the push near the book. (Whether it
/// lands inside the spine's success region is not asserted, as in the fault tests: one
/// episode is not a guarantee.)
fn assert_finished_on_the_target(result: &EpisodeResult, summary: &str) {
    assert!(
        result.phases.iter().any(|p| p.phase == "done"),
        "the episode did not finish: {summary}"
    );
    assert!(
        result.final_error_m < 0.04,
        "the push landed far from the target: {summary}"
    );
}

#[test]
fn a_clicked_target_episode_runs_with_perception_on_the_other_half() {
    let robot = PipelineConfig::load(&config("remote-robot.toml")).expect("robot config");
    assert!(
        robot.stages.iter().all(|s| s.name != "perception"),
        "the robot half has no perception stage: every 2D target crosses the bridge"
    );
    let (result, gpu) = remote_episode(&[]);
    let summary = serde_json::to_string_pretty(&result).unwrap_or_default();
    assert!(result.frames_seen > 0, "{summary}");
    assert_finished_on_the_target(&result, &summary);
    assert_eq!(result.safety.moving_on_stale_target, 0, "{summary}");

    // The robot half's bridge: its peer answered, frames went out, targets came back.
    let link = result
        .telemetry
        .as_ref()
        .and_then(|t| t.bridge)
        .expect("the robot bridge's link report");
    assert!(
        link.pongs > 0,
        "the GPU half's bridge answered no ping: {summary}"
    );
    let topic = |name: &str| {
        link.topics[..link.topic_count as usize]
            .iter()
            .find(|t| t.name.as_str() == name)
            .copied()
            .unwrap_or_else(|| panic!("no `{name}` in the link report"))
    };
    let frames = topic("inpainter/frame");
    assert_eq!(frames.direction, BRIDGE_SEND);
    assert!(frames.messages > 10, "{frames:?}");
    // Compressed: far below the 1.8 MB of an InpaintedFrame in shared memory.
    assert!(
        frames.wire_bytes / frames.messages < 600_000,
        "{} bytes per frame",
        frames.wire_bytes / frames.messages
    );
    let pixels = topic("perception/pixel");
    assert_eq!(pixels.direction, BRIDGE_RECEIVE);
    assert!(pixels.messages > 10, "{pixels:?}");
    assert_eq!(pixels.refused, 0);

    // The GPU half saw the same link from its side, and its perception processed frames.
    let seen = gpu.observe(Duration::from_millis(800)).expect("observe");
    let perception = seen
        .stages
        .iter()
        .find(|s| s.name == "perception")
        .expect("the GPU half's perception heartbeats");
    assert!(perception.remote_via.is_none(), "perception is local there");
    let gpu_link = seen.links.first().expect("the GPU bridge's link");
    let received = gpu_link
        .topics
        .iter()
        .find(|t| t.topic == "inpainter/frame")
        .expect("frames received");
    assert!(
        received.messages > 10 && received.refused == 0,
        "{gpu_link:?}"
    );
}

#[test]
fn a_killed_bridge_holds_the_robot_still_and_the_episode_resumes_after_its_restart() {
    let (result, _gpu) = remote_episode(&["kill:bridge@1.0"]);
    let summary = serde_json::to_string_pretty(&result).unwrap_or_default();
    let fault = &result.faults[0];
    assert!(fault.pid != 0, "{summary}");
    let restarted = result.supervision.iter().any(|e| {
        matches!(e, SupervisorEvent::Started { stage, pid, .. } if stage == "bridge" && *pid != fault.pid)
    });
    assert!(restarted, "the bridge was not started again: {summary}");
    // The link really went down: no 2D target for longer than the restart's backoff.
    assert!(fault.pixel_gap_ms > 250.0, "{summary}");
    // While the link was down no target arrived: the servo held the robot still (no moving
    // command on a target older than its limit), and the robot never stopped being
    // commanded.
    assert_eq!(
        result.safety.moving_on_stale_target, 0,
        "moving commands from a target older than the servo's limit: {summary}"
    );
    assert!(result.safety.servo_commands > 100, "{summary}");
    // The GPU half reconnected by itself and the episode went on to its end.
    assert_finished_on_the_target(&result, &summary);
}
