//! The supervisor on the real stage processes: a crash loop stops after its maximum
//! restarts with a clear report, fifty kill/restart cycles leak nothing, and a killed servo
//! leaves the robot to stop by itself. Every test runs its own pipeline under a private
//! prefix and iceoryx2 domain and signals only the PIDs its own supervisor started.

// A test file: its helpers may panic on a broken fixture, as its tests do.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::time::{Duration, Instant};

use shm_types::{
    monotonic_ns, Interaction, RobotState, StageHealth, TaskGoal, TaskStatus,
    ROBOT_FLAG_DEADLINE_STOP,
};
use svm_integration_tests::{config_path, process_exists, shm_files};
use svm_stage::Stage;
use svm_supervisor::{
    Endpoint, ExtraArgs, Pipeline, PipelineConfig, PrivateDomain, StageLogs, SupervisorEvent,
};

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
            if r.pid != 0 && r.pid != old && r.state.name() == "running" {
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
        assert_eq!(lifter.state.name(), "failed", "{lifter:?}");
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
            g.interaction = Interaction::Push.code();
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
