//! Fault injection on the real multi-process pipeline in sim: crashed, hung and hot-swapped
//! stages mid-servo, through the evaluator's episode runner. Every test runs its own
//! pipeline under a private prefix and iceoryx2 domain, signals only the PIDs its own
//! supervisor started, and checks what followed from the messages.

// A test file: its helpers may panic on a broken fixture, as its tests do.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use shm_types::TaskFamily;
use svm_eval::{run_episode, EpisodeOptions, EpisodeResult, Fault, Method};
use svm_integration_tests::config_path;
use svm_supervisor::{StageLogs, SupervisorEvent};

/// One book-push episode (a clicked target) with `fault` injected 1 s into the servo phase.
fn episode_with(fault: &str) -> EpisodeResult {
    episode_with_faults(&[fault])
}

/// One book-push episode with `faults` injected during the servo phase.
fn episode_with_faults(faults: &[&str]) -> EpisodeResult {
    let faults: Vec<Fault> = faults.iter().map(|f| f.parse().expect("fault")).collect();
    let out = std::env::temp_dir().join(format!("svm-faults-{}", std::process::id()));
    let options = EpisodeOptions {
        config: config_path(),
        backends: Vec::new(),
        scenes: None,
        task: TaskFamily::BookPush,
        seed: 2,
        method: Method::Svm,
        out: out.clone(),
        timeout_s: 60.0,
        log_stages: StageLogs::Quiet,
        faults,
        record: None,
        telemetry: false,
        viewer: None,
    };
    let result = run_episode(&options).expect("the episode ran");
    let _ = std::fs::remove_dir_all(&out);
    result
}

/// The checks every perception-side fault shares: the fault was injected, the stage came
/// back, no moving command acted on a stale target, and the task ran to its end on the
/// target. Whether the push lands inside the spine's success region is not asserted: in
/// version 2 of the world the camera-to-tool error alone can put it outside (one episode is
/// not a guarantee, docs/results.md).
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
    assert_ran_to_the_end_on_the_target(result, &summary);
}

/// After the fault the pipeline finished the push (phase `done`) and its contact landed on
/// or near the target book: the tracked target survived the fault.
fn assert_ran_to_the_end_on_the_target(result: &EpisodeResult, summary: &str) {
    assert!(
        result.phases.iter().any(|p| p.phase == "done"),
        "the episode did not finish after the fault: {summary}"
    );
    assert!(
        result.final_error_m < 0.04,
        "the push landed far from the target: {summary}"
    );
}

#[test]
fn a_killed_camera_comes_back_and_the_episode_finishes() {
    let result = episode_with("kill:camera@1.0");
    assert_recovered(&result, "camera");
}

#[test]
fn a_killed_inpainter_comes_back_and_the_episode_finishes() {
    let result = episode_with("kill:inpainter@1.0");
    assert_recovered(&result, "inpainter");
}

#[test]
fn a_killed_perception_stage_reacquires_the_target_and_the_episode_finishes() {
    let result = episode_with("kill:perception@1.0");
    assert_recovered(&result, "perception");
}

#[test]
fn a_killed_lifter_comes_back_and_the_episode_finishes() {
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
fn a_hot_swap_mid_servo_hands_over_with_one_publisher_and_the_episode_finishes() {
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
    assert_ran_to_the_end_on_the_target(&result, &summary);
}

#[test]
fn the_inpainter_swaps_to_the_learned_model_and_back_mid_servo() {
    // The shipped config's inpainter file (models/sim-inpainter, the learned model). The
    // swap back is due 2 s after the first; should the model take longer to warm up (a
    // loaded CI machine), it is requested once the first swap is answered.
    let result = episode_with_faults(&[
        "swap:inpainter=reproject+onnx@0.5",
        "swap:inpainter=reproject@2.5",
    ]);
    let summary = serde_json::to_string_pretty(&result).unwrap_or_default();
    for (from, to) in [
        ("reproject", "reproject+onnx"),
        ("reproject+onnx", "reproject"),
    ] {
        let swapped = result.supervision.iter().any(|e| {
            matches!(e, SupervisorEvent::Swapped { stage, from: f, to: t, .. }
                if stage == "inpainter" && f == from && t == to)
        });
        assert!(swapped, "no swap {from} → {to}: {summary}");
    }
    // Frames painted both ways reached the evaluator: the model ran in the pipeline.
    let counts = result.inpainted_frames;
    assert!(counts.model > 0 && counts.fill > 0, "{summary}");
    assert!(result.faults[0].command_gap_ms < 100.0, "{summary}");
    assert!(result.faults[1].command_gap_ms < 100.0, "{summary}");
    assert_eq!(result.safety.moving_on_stale_target, 0, "{summary}");
    assert_ran_to_the_end_on_the_target(&result, &summary);
}
