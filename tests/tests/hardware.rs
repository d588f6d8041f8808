//! The Python hardware stages (`python/`: the `stretch` robot over stretch_body, the `d405`
//! camera over pyrealsense2) under the real supervisor (`svm up`), against the fakes of
//! `python/fakes` (a fake stretch_body, and pyrealsense2's own software device fed with
//! synthetic frames): Rust subscribers and publishers read and drive them through the
//! `shm-types` messages, which checks that the Python stages keep the Rust runtime's type
//! names, service settings and heartbeat. Each test uses its own prefix, domain and fake
//! robot folder, and kills only what it started. `scripts/setup-python.sh` makes the venv.

// A test file: its helpers may panic on a broken fixture, as its tests do.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use shm_types::{
    monotonic_ns, RgbdFrame, RobotCommand, RobotState, StageHealth, StageState,
    ROBOT_FLAG_DEADLINE_STOP,
};
use svm_integration_tests::{process_exists, repo, target_binary, venv_binary};
use svm_stage::{Input, Output, Stage, StageConfig};

const URDF: &str = "assets/stretch_urdf/stretch_description_RE2V0_eoa_wrist_dw3_tool_sg3.urdf";

/// One test's private pipeline endpoint and fake-robot folder.
struct Private {
    tag: String,
    prefix: String,
    domain: String,
    dir: PathBuf,
    config: iceoryx2::config::Config,
}

impl Private {
    fn new(tag: &str) -> Self {
        let tag = format!("svmhw{tag}{}", std::process::id());
        let dir = std::env::temp_dir().join(&tag);
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let domain = format!("{tag}_");
        let config = svm_stage::iceoryx_config(&domain, None).unwrap();
        Self {
            prefix: tag.clone(),
            domain,
            dir,
            config,
            tag,
        }
    }

    /// The environment of the stages: the fakes on PYTHONPATH, this test's fake robot.
    fn env(&self, command: &mut Command) {
        command
            .env("PYTHONPATH", repo().join("python/fakes"))
            .env("SVM_FAKE_STRETCH_DIR", &self.dir)
            .env("SVM_D405_SOFTWARE_DEVICE", "svm_fake_d405");
    }

    /// A pipeline config of the given `[[stages]]` under this endpoint.
    fn write_config(&self, stages: &str) -> PathBuf {
        let text = format!(
            "[pipeline]\nprefix = \"{}\"\ndomain = \"{}\"\nstartup_timeout_s = 30.0\n\
             [supervision]\nrestart = \"never\"\n{stages}",
            self.prefix, self.domain
        );
        let path = self.dir.join("pipeline.toml");
        std::fs::write(&path, text).unwrap();
        path
    }

    fn observer(&self) -> Stage {
        let mut config = StageConfig::new("test", "test");
        config.prefix = self.prefix.clone();
        config.domain = self.domain.clone();
        Stage::start(config).unwrap()
    }

    fn events(&self) -> String {
        std::fs::read_to_string(self.dir.join("events.jsonl")).unwrap_or_default()
    }
}

impl Drop for Private {
    fn drop(&mut self) {
        svm_stage::clean_dead_nodes(&self.config);
        // SAFETY: the domain is private to this test and every process using it has exited.
        let _ =
            unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&self.config) };
        let _ = std::fs::remove_dir_all(&self.dir);
        let _ = &self.tag;
    }
}

/// `svm up` (or another child) with its stderr lines on a channel; SIGTERMed, then killed,
/// when dropped.
struct Proc {
    child: Child,
    lines: Receiver<String>,
    seen: Vec<String>,
}

impl Proc {
    fn spawn(mut command: Command) -> Self {
        command
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        let mut child = command.spawn().expect("spawn");
        let stderr = child.stderr.take().unwrap();
        let (tx, lines) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                eprintln!("  | {line}");
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Self {
            child,
            lines,
            seen: Vec::new(),
        }
    }

    /// Waits for a stderr line containing `needle`.
    fn wait_for(&mut self, needle: &str, timeout: Duration) -> bool {
        if self.seen.iter().any(|l| l.contains(needle)) {
            return true;
        }
        let deadline = Instant::now() + timeout;
        while let Some(left) = deadline.checked_duration_since(Instant::now()) {
            match self.lines.recv_timeout(left) {
                Ok(line) => {
                    let found = line.contains(needle);
                    self.seen.push(line);
                    if found {
                        return true;
                    }
                }
                Err(_) => return false,
            }
        }
        false
    }

    fn signal(&self, signal: i32) {
        // SAFETY: kill with the PID of a child this test spawned and has not reaped.
        unsafe { libc::kill(self.child.id() as i32, signal) };
    }

    fn wait_exit(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if let Ok(Some(status)) = self.child.try_wait() {
                return Some(status);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            self.signal(libc::SIGTERM);
            if self.wait_exit(Duration::from_secs(10)).is_none() {
                let _ = self.child.kill();
                let _ = self.child.wait();
            }
        }
    }
}

fn svm_up(private: &Private, config: &Path) -> Proc {
    let mut command = Command::new(target_binary("svm"));
    command.args(["up", "--config"]).arg(config);
    private.env(&mut command);
    let mut up = Proc::spawn(command);
    assert!(
        up.wait_for("up from", Duration::from_secs(60)),
        "the pipeline did not come up: {:?}",
        up.seen
    );
    up
}

fn robot_stage(private: &Private) -> String {
    let _ = private;
    format!(
        "[[stages]]\nname = \"robot\"\nbinary = \"{}\"\nbackend = \"stretch\"\n\
         args = [\"--max-speed-scale\", \"0.5\"]\nfiles = {{ urdf = \"{}\" }}\n",
        venv_binary("svm-robot-stretch").display(),
        repo().join(URDF).display()
    )
}

/// The fake robot logged a `robot.stop()` of process `pid`.
fn assert_robot_stopped(private: &Private, pid: u32) {
    let events = private.events();
    assert!(
        events.contains(&format!("\"pid\": {pid}, \"event\": \"stop\"")),
        "robot.stop() was called by {pid}: {events}"
    );
}

/// The newest heartbeat of `input` within `timeout`.
fn heartbeat(input: &Input<StageHealth>, timeout: Duration) -> Option<StageHealth> {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if let Some(h) = input.latest().unwrap() {
            return Some(*h);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    None
}

/// States received over `window`, oldest first.
fn collect_states(input: &Input<RobotState>, window: Duration) -> Vec<RobotState> {
    let mut out = Vec::new();
    let deadline = Instant::now() + window;
    while Instant::now() < deadline {
        input.drain(|s| out.push(*s)).unwrap();
        std::thread::sleep(Duration::from_millis(5));
    }
    out
}

/// Sends `velocity` (command order) for goal 1 every 20 ms for `duration`, each valid for
/// 300 ms.
fn command_for(
    out: &mut Output<RobotCommand>,
    states: &Input<RobotState>,
    velocity: [f64; 8],
    duration: Duration,
) -> Vec<RobotState> {
    command_goal_for(out, states, 1, velocity, duration)
}

fn command_goal_for(
    out: &mut Output<RobotCommand>,
    states: &Input<RobotState>,
    goal_id: u64,
    velocity: [f64; 8],
    duration: Duration,
) -> Vec<RobotState> {
    let mut seen = Vec::new();
    let deadline = Instant::now() + duration;
    while Instant::now() < deadline {
        let now = monotonic_ns();
        out.publish(|c| {
            c.stamp_ns = now;
            c.valid_until_ns = now + 300_000_000;
            c.velocity = velocity;
            c.goal_id = goal_id;
        })
        .unwrap();
        states.drain(|s| seen.push(*s)).unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    seen
}

#[test]
fn the_stretch_stage_publishes_obeys_limits_stops_at_the_deadline_and_on_sigterm() {
    let private = Private::new("robot");
    let config = private.write_config(&robot_stage(&private));
    let mut up = svm_up(&private, &config);
    let observer = private.observer();
    let names = observer.names().clone();
    let states = observer.input::<RobotState>(&names.robot_state()).unwrap();
    let health = observer
        .input::<StageHealth>(&names.health("robot"))
        .unwrap();
    let mut commands = observer
        .output::<RobotCommand>(&names.robot_command())
        .unwrap();

    // The Python stage's heartbeat, read by the Rust runtime's own subscriber.
    let h = heartbeat(&health, Duration::from_secs(5)).expect("a heartbeat from the robot stage");
    assert_eq!((h.stage.as_str(), h.backend.as_str()), ("robot", "stretch"));
    assert_eq!(h.state, StageState::Running.code());
    let robot_pid = h.pid;
    assert!(process_exists(robot_pid as u64));

    // State at the stepper status rate, stamped on CLOCK_MONOTONIC, at rest, deadline-stopped
    // (no command yet).
    let idle = collect_states(&states, Duration::from_secs(1));
    assert!(
        (15..=60).contains(&idle.len()),
        "robot/state at the 25 Hz status rate: {} in 1 s",
        idle.len()
    );
    let last = idle.last().unwrap();
    let age_s = (monotonic_ns() - last.stamp_ns) as f64 * 1e-9;
    assert!((0.0..0.3).contains(&age_s), "state stamped {age_s} s ago");
    assert!(idle
        .windows(2)
        .all(|w| w[1].sequence > w[0].sequence && w[1].stamp_ns >= w[0].stamp_ns));
    assert!(last.flags & ROBOT_FLAG_DEADLINE_STOP != 0);
    assert!(
        (last.position[3] - 0.85).abs() < 1e-9,
        "the fake's lift: {}",
        last.position[3]
    );

    // A command moves the fake robot: base forward and the lift up, within the limits.
    let moving = command_for(
        &mut commands,
        &states,
        [0.05, 0.0, 0.04, 0.0, 0.0, 0.0, 0.0, 0.0],
        Duration::from_millis(1500),
    );
    let (first, latest) = (moving.first().unwrap(), moving.last().unwrap());
    assert!(
        latest.position[3] > first.position[3] + 0.03,
        "lift {} -> {}",
        first.position[3],
        latest.position[3]
    );
    assert!(
        latest.position[0] > first.position[0] + 0.04,
        "base x {} -> {}",
        first.position[0],
        latest.position[0]
    );
    assert_eq!(latest.flags & ROBOT_FLAG_DEADLINE_STOP, 0);

    // The deadline stops it: no new command, and within the validity plus one stepper
    // period plus the bounded step, everything is still.
    let after = collect_states(&states, Duration::from_millis(1200));
    let settled: Vec<&RobotState> = after
        .iter()
        .filter(|s| s.stamp_ns > latest.stamp_ns + 700_000_000)
        .collect();
    assert!(
        settled.len() > 3,
        "states after the deadline: {}",
        settled.len()
    );
    let (a, b) = (settled.first().unwrap(), settled.last().unwrap());
    assert!(
        b.flags & ROBOT_FLAG_DEADLINE_STOP != 0,
        "the deadline stop is reported"
    );
    assert!(
        (b.position[3] - a.position[3]).abs() < 1e-4
            && (b.position[0] - a.position[0]).abs() < 1e-4
    );
    assert!(
        b.velocity[0].abs() < 1e-9,
        "base stopped: {}",
        b.velocity[0]
    );

    // Limits clip an out-of-range command, whatever it says: 2 m/s of lift becomes the
    // scaled limit (0.15 m/s × 0.5), and the base keeps the same factor.
    let clipped = command_for(
        &mut commands,
        &states,
        [0.5, 0.0, -2.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        Duration::from_millis(1200),
    );
    let fastest_lift = clipped
        .iter()
        .map(|s| s.velocity[2].abs())
        .fold(0.0, f64::max);
    let fastest_base = clipped
        .iter()
        .map(|s| s.velocity[0].abs())
        .fold(0.0, f64::max);
    assert!(
        fastest_lift > 0.03 && fastest_lift <= 0.075 + 1e-6,
        "lift at {fastest_lift} m/s"
    );
    assert!(
        fastest_base <= 0.075 * 0.5 / 2.0 + 1e-6,
        "base at {fastest_base} m/s"
    );
    assert!(up.wait_for("command clipped", Duration::from_secs(2)));

    // A second instance is refused with one clear error, and the first goes on.
    let mut second = Command::new(venv_binary("svm-robot-stretch"));
    second
        .args([
            "--prefix",
            &private.prefix,
            "--domain",
            &private.domain,
            "--urdf",
        ])
        .arg(repo().join(URDF));
    private.env(&mut second);
    let refused = second.output().unwrap();
    assert_eq!(refused.status.code(), Some(1));
    let message = String::from_utf8_lossy(&refused.stderr);
    assert!(
        message.contains("another process holds Stretch"),
        "{message}"
    );
    assert!(heartbeat(&health, Duration::from_secs(2)).is_some_and(|h| h.pid == robot_pid));

    // The runstop: the motors stop; after its release the goal that was running stays held,
    // and only a new goal moves the robot.
    let lift = |states: &[RobotState]| {
        let (a, b) = (states.first().unwrap(), states.last().unwrap());
        b.position[3] - a.position[3]
    };
    let up_slowly = [0.0, 0.0, 0.04, 0.0, 0.0, 0.0, 0.0, 0.0];
    let runstop = private.dir.join("runstop");
    std::fs::write(&runstop, "").unwrap();
    let pressed = command_for(
        &mut commands,
        &states,
        up_slowly,
        Duration::from_millis(800),
    );
    assert!(lift(&pressed[5..]).abs() < 1e-4, "moved while runstopped");
    std::fs::remove_file(&runstop).unwrap();
    let released = command_for(
        &mut commands,
        &states,
        up_slowly,
        Duration::from_millis(800),
    );
    assert!(
        lift(&released).abs() < 1e-4,
        "the held goal moved the robot after the runstop"
    );
    assert!(up.wait_for("runstop released", Duration::from_secs(1)));
    let new_goal = command_goal_for(
        &mut commands,
        &states,
        2,
        up_slowly,
        Duration::from_millis(1000),
    );
    assert!(
        lift(&new_goal) > 0.02,
        "a new goal moves again: {}",
        lift(&new_goal)
    );

    // SIGTERM to the supervisor: it stops the stage, which stops the robot.
    up.signal(libc::SIGTERM);
    let status = up.wait_exit(Duration::from_secs(15)).expect("svm up exits");
    assert!(status.success(), "svm up: {status}");
    assert!(!process_exists(robot_pid as u64));
    assert_robot_stopped(&private, robot_pid);
}

#[test]
fn a_python_stage_in_standby_publishes_nothing_until_the_supervisors_activate() {
    let private = Private::new("standby");
    let mut command = Command::new(venv_binary("svm-robot-stretch"));
    command
        .args([
            "--prefix",
            &private.prefix,
            "--domain",
            &private.domain,
            "--start",
            "standby",
        ])
        .arg("--urdf")
        .arg(repo().join(URDF));
    private.env(&mut command);
    let mut stage_proc = Proc::spawn(command);
    let observer = private.observer();
    let names = observer.names().clone();
    let states = observer.input::<RobotState>(&names.robot_state()).unwrap();
    let health = observer
        .input::<StageHealth>(&names.health("robot"))
        .unwrap();
    let mut control = observer
        .output::<shm_types::StageControl>(&names.stage_control("robot"))
        .unwrap();
    let h = heartbeat(&health, Duration::from_secs(10)).expect("a heartbeat in standby");
    assert_eq!(h.state, StageState::Standby.code());
    assert_eq!(h.pid, stage_proc.child.id());
    assert!(collect_states(&states, Duration::from_millis(500)).is_empty());
    // Another pid's command is not for this instance.
    control
        .send(&shm_types::StageControl {
            stamp_ns: monotonic_ns(),
            pid: h.pid + 1,
            command: shm_types::StageCommand::Activate.code(),
        })
        .unwrap();
    assert!(collect_states(&states, Duration::from_millis(500)).is_empty());
    control
        .send(&shm_types::StageControl {
            stamp_ns: monotonic_ns(),
            pid: h.pid,
            command: shm_types::StageCommand::Activate.code(),
        })
        .unwrap();
    let active = collect_states(&states, Duration::from_millis(800));
    assert!(active.len() > 5, "states once activated: {}", active.len());
    let h = heartbeat(&health, Duration::from_secs(1)).unwrap();
    assert_eq!(h.state, StageState::Running.code());
    stage_proc.signal(libc::SIGTERM);
    let status = stage_proc
        .wait_exit(Duration::from_secs(10))
        .expect("exits on SIGTERM");
    assert!(status.success(), "{status}");
}

#[test]
fn killing_the_supervisor_stops_the_robot() {
    let private = Private::new("kill");
    let config = private.write_config(&robot_stage(&private));
    let mut up = svm_up(&private, &config);
    let observer = private.observer();
    let health = observer
        .input::<StageHealth>(&observer.names().health("robot"))
        .unwrap();
    let robot_pid = heartbeat(&health, Duration::from_secs(5))
        .expect("heartbeat")
        .pid;
    // SIGKILL: the supervisor cannot clean up; the kernel's parent-death signal reaches the
    // stage.
    up.signal(libc::SIGKILL);
    up.wait_exit(Duration::from_secs(5)).expect("svm up died");
    let deadline = Instant::now() + Duration::from_secs(10);
    while process_exists(robot_pid as u64) && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        !process_exists(robot_pid as u64),
        "the stage outlived its supervisor"
    );
    assert_robot_stopped(&private, robot_pid);
}

#[test]
fn the_d405_stage_delivers_frames_with_the_devices_scale_and_intrinsics() {
    let private = Private::new("cam");
    let camera = format!(
        "[[stages]]\nname = \"camera\"\nbinary = \"{}\"\nbackend = \"d405\"\n\
         args = [\"--fps\", \"15\", \"--exposure-us\", \"4000\"]\n",
        venv_binary("svm-camera-d405").display()
    );
    let config = private.write_config(&camera);
    let mut up = svm_up(&private, &config);
    let observer = private.observer();
    let names = observer.names().clone();
    let frames = observer.input::<RgbdFrame>(&names.camera_rgbd()).unwrap();
    let health = observer
        .input::<StageHealth>(&names.health("camera"))
        .unwrap();
    let h = heartbeat(&health, Duration::from_secs(5)).expect("heartbeat");
    assert_eq!(h.backend.as_str(), "d405");

    let mut headers = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(2);
    let mut centre = None;
    while Instant::now() < deadline {
        frames
            .drain(|f| {
                headers.push(f.header);
                centre = Some((f.depth[240 * 640 + 320], f.rgb[3 * (240 * 640 + 320)]));
            })
            .unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(
        (20..=40).contains(&headers.len()),
        "15 fps: {} frames in 2 s",
        headers.len()
    );
    let last = headers.last().unwrap();
    // What svm_fake_d405 declares.
    assert_eq!((last.width, last.height), (640, 480));
    assert_eq!(
        (
            last.intrinsics.fx,
            last.intrinsics.fy,
            last.intrinsics.cx,
            last.intrinsics.cy
        ),
        (385.5, 385.0, 321.25, 239.75)
    );
    assert!((last.depth_scale_m - 1e-4).abs() < 1e-9);
    assert_eq!(
        centre,
        Some((4500, 30)),
        "the wall at 0.45 m, the dark target"
    );
    let age_s = (monotonic_ns() - last.capture_ns) as f64 * 1e-9;
    assert!((0.0..0.5).contains(&age_s), "captured {age_s} s ago");
    assert!(headers
        .windows(2)
        .all(|w| w[1].sequence == w[0].sequence + 1));
    assert!(up.wait_for("exposure fixed at 4000 us", Duration::from_secs(1)));

    // A camera holds its device: no hot swap.
    let swap = Command::new(target_binary("svm"))
        .args(["swap", "camera", "d405", "--config"])
        .arg(&config)
        .output()
        .unwrap();
    let message = String::from_utf8_lossy(&swap.stderr);
    assert!(
        !swap.status.success() && message.contains("cannot be hot-swapped"),
        "{message}"
    );

    // A camera that stops delivering ends its stage with status 1 and says why.
    let mut unplugged = Command::new(venv_binary("svm-camera-d405"));
    unplugged.args([
        "--prefix",
        &format!("{}x", private.prefix),
        "--domain",
        &private.domain,
    ]);
    private.env(&mut unplugged);
    unplugged.env("SVM_FAKE_D405_STOP_AFTER", "10");
    let out = unplugged.output().unwrap();
    let message = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{message}");
    assert!(
        message.contains("unplugged or stopped delivering"),
        "{message}"
    );
}

#[test]
fn an_unplugged_camera_is_restarted_by_the_supervisor_without_reusing_frame_numbers() {
    let private = Private::new("replug");
    let camera = format!(
        "[[stages]]\nname = \"camera\"\nbinary = \"{}\"\nbackend = \"d405\"\n\
         args = [\"--fps\", \"30\", \"--frame-timeout-s\", \"0.5\"]\n\
         supervision = {{ restart = \"on-failure\" }}\n",
        venv_binary("svm-camera-d405").display()
    );
    let config = private.write_config(&camera);
    let mut command = Command::new(target_binary("svm"));
    command.args(["up", "--config"]).arg(&config);
    private.env(&mut command);
    // Each instance's device delivers 20 frames, then goes quiet as an unplugged camera.
    command.env("SVM_FAKE_D405_STOP_AFTER", "20");
    let mut up = Proc::spawn(command);
    assert!(
        up.wait_for("up from", Duration::from_secs(60)),
        "{:?}",
        up.seen
    );
    let observer = private.observer();
    let names = observer.names().clone();
    let frames = observer.input::<RgbdFrame>(&names.camera_rgbd()).unwrap();
    let health = observer
        .input::<StageHealth>(&names.health("camera"))
        .unwrap();
    let mut sequences = Vec::new();
    let mut pids = std::collections::BTreeSet::new();
    let deadline = Instant::now() + Duration::from_secs(20);
    while pids.len() < 2 && Instant::now() < deadline {
        frames.drain(|f| sequences.push(f.header.sequence)).unwrap();
        health
            .drain(|h| {
                pids.insert(h.pid);
            })
            .unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(pids.len() >= 2, "no restarted camera instance: {pids:?}");
    // Frames of the new instance.
    let resumed = Instant::now() + Duration::from_millis(800);
    while Instant::now() < resumed {
        frames.drain(|f| sequences.push(f.header.sequence)).unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(up.wait_for("unplugged or stopped delivering", Duration::from_secs(1)));
    assert!(
        sequences.len() > 25,
        "frames from both instances: {}",
        sequences.len()
    );
    assert!(
        sequences.windows(2).all(|w| w[1] > w[0]),
        "frame numbers only grow across the restart"
    );
}

#[test]
fn the_shipped_stretch_config_runs_a_clicked_goal_to_the_servo_phase_and_shuts_down_clean() {
    let private = Private::new("up");
    // config/stretch.toml as shipped, on this test's endpoint; its relative paths made
    // absolute, since the copy lives elsewhere.
    let shipped = std::fs::read_to_string(repo().join("config/stretch.toml")).unwrap();
    let config_dir = repo().join("config");
    let text = shipped
        .replace(
            "prefix = \"svm\"",
            &format!("prefix = \"{}\"", private.prefix),
        )
        .replace("domain = \"\"", &format!("domain = \"{}\"", private.domain))
        .replace("\"../", &format!("\"{}/../", config_dir.display()))
        .replace(
            "\"iceoryx2.toml\"",
            &format!("\"{}/iceoryx2.toml\"", config_dir.display()),
        )
        .replace(
            "\"inpainters/",
            &format!("\"{}/inpainters/", config_dir.display()),
        );
    assert_ne!(text, shipped);
    let config = private.dir.join("stretch.toml");
    std::fs::write(&config, text).unwrap();
    let mut up = svm_up(&private, &config);

    let mut goal = Command::new(target_binary("svm"));
    goal.args([
        "goal",
        "--click",
        "320,240",
        "--timeout-s",
        "60",
        "--config",
    ])
    .arg(&config);
    let mut goal = Proc::spawn(goal);
    assert!(
        goal.wait_for("goal", Duration::from_secs(10)),
        "{:?}",
        goal.seen
    );
    assert!(
        goal.wait_for("  servo", Duration::from_secs(45)),
        "the goal reached no servo phase: {:?}",
        goal.seen
    );
    // Ctrl-C cancels the goal; then the pipeline goes down clean.
    goal.signal(libc::SIGINT);
    goal.wait_exit(Duration::from_secs(5))
        .expect("svm goal exits");
    assert!(
        goal.wait_for("cancelled", Duration::from_secs(1)),
        "{:?}",
        goal.seen
    );
    let down = Command::new(target_binary("svm"))
        .args(["down", "--config"])
        .arg(&config)
        .output()
        .unwrap();
    assert!(
        down.status.success(),
        "{}",
        String::from_utf8_lossy(&down.stderr)
    );
    let exit = up.wait_exit(Duration::from_secs(20)).expect("svm up exits");
    assert!(exit.success(), "svm up: {exit}");
    assert!(private.events().contains("\"event\": \"stop\""));
    assert!(
        !up.seen.iter().any(|l| l.contains("Traceback")),
        "{:?}",
        up.seen
    );
}
