//! The robot and camera stages as separate OS processes over iceoryx2, in a private service
//! prefix and iceoryx2 domain: state at 100 Hz, frames from the sim camera, heartbeats with
//! the children's PIDs, the command deadline, and a clean shutdown that leaves nothing behind.

// A test file: its helpers may panic on a broken fixture, as its tests do.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use shm_types::{
    monotonic_ns, RgbdFrame, RobotCommand, RobotState, SimReset, SimWorld, StageHealth,
    ROBOT_FLAG_DEADLINE_STOP,
};
use svm_stage::{Stage, StageConfig};

fn binary(name: &str) -> PathBuf {
    // Test executables live in target/<profile>/deps; the workspace's binaries one level up.
    let exe = std::env::current_exe().unwrap_or_default();
    let dir = exe
        .parent()
        .and_then(|d| d.parent())
        .map(|d| d.to_path_buf())
        .unwrap_or_default();
    dir.join(name)
}

/// Children that are SIGTERMed (then killed) when dropped: only the PIDs this test started.
struct Children(Vec<Child>);

impl Drop for Children {
    fn drop(&mut self) {
        for child in &mut self.0 {
            // SAFETY: `kill` with a PID this test spawned and has not reaped yet.
            unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        }
        let deadline = Instant::now() + Duration::from_secs(5);
        for child in &mut self.0 {
            while Instant::now() < deadline {
                if let Ok(Some(_)) = child.try_wait() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// A private iceoryx2 domain, whose management segment is removed when dropped (declare it
/// first so that it drops after every node and child of the test).
struct Domain(iceoryx2::config::Config);

impl Drop for Domain {
    fn drop(&mut self) {
        // SAFETY: the domain is private to this test and every process using it has exited.
        let _ = unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&self.0) };
    }
}

fn spawn(name: &str, args: &[&str]) -> Child {
    let path = binary(name);
    match Command::new(&path)
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
    {
        Ok(c) => c,
        Err(e) => panic!(
            "cannot start {} (build the workspace first): {e}",
            path.display()
        ),
    }
}

fn shm_files(domain: &str) -> Vec<String> {
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(domain))
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn robot_and_camera_run_as_processes() -> Result<(), Box<dyn std::error::Error>> {
    let prefix = format!("svmit{}", std::process::id());
    let domain = format!("svmit{}_", std::process::id());
    let common = ["--prefix", prefix.as_str(), "--domain", domain.as_str()];
    let guard = Domain(svm_stage::iceoryx_config(&domain, None)?);
    {
        let mut robot_args = vec!["--task", "light-button", "--seed", "2"];
        robot_args.extend_from_slice(&common);
        let mut camera_args = vec!["--fps", "15"];
        camera_args.extend_from_slice(&common);
        let children = Children(vec![
            spawn("svm-robot", &robot_args),
            spawn("svm-camera", &camera_args),
        ]);
        let pids: Vec<u32> = children.0.iter().map(|c| c.id()).collect();

        let mut config = StageConfig::new("test", "test");
        config.prefix = prefix.clone();
        config.domain = domain.clone();
        let stage = Stage::start(config)?;
        let names = stage.names().clone();
        let states = stage.input::<RobotState>(&names.robot_state())?;
        let frames = stage.input::<RgbdFrame>(&names.camera_rgbd())?;
        let robot_health = stage.input::<StageHealth>(&names.health("robot"))?;
        let camera_health = stage.input::<StageHealth>(&names.health("camera"))?;
        let mut commands = stage.output::<RobotCommand>(&names.robot_command())?;

        // Wait for the first frame (the camera builds its scene on the first sim/world).
        let start = Instant::now();
        let mut first_frame = None;
        while first_frame.is_none() && start.elapsed() < Duration::from_secs(20) {
            if let Some(f) = frames.latest()? {
                first_frame = Some(f.header);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let Some(header) = first_frame else {
            return Err("no frame from the camera process".into());
        };
        assert_eq!((header.width, header.height), (640, 480));
        assert!(header.capture_ns > 0 && header.intrinsics.fx > 300.0);

        // Traffic until both streams have shown enough messages. How many arrive in a wall
        // second depends on what else the machine runs (CI runs tests beside each other on two
        // cores), so the rates are read from the messages' own stamps: each stage is paced by
        // its timer, never faster than configured, with stamps and sequence numbers that only
        // go up.
        let t0 = Instant::now();
        let mut state_stamps = Vec::new();
        let mut frame_stamps: Vec<(u64, u64)> = Vec::new();
        let mut last_state: Option<RobotState> = None;
        while (state_stamps.len() < 50 || frame_stamps.len() < 8)
            && t0.elapsed() < Duration::from_secs(20)
        {
            states.drain(|s| {
                state_stamps.push(s.stamp_ns);
                last_state = Some(*s);
            })?;
            frames.drain(|f| frame_stamps.push((f.header.sequence, f.header.capture_ns)))?;
            std::thread::sleep(Duration::from_millis(5));
        }
        assert!(
            state_stamps.len() >= 50,
            "robot/state: {} in 20 s",
            state_stamps.len()
        );
        assert!(
            frame_stamps.len() >= 8,
            "camera frames: {} in 20 s",
            frame_stamps.len()
        );
        assert!(
            state_stamps.windows(2).all(|w| w[1] > w[0]),
            "state stamps go up"
        );
        assert!(
            frame_stamps
                .windows(2)
                .all(|w| w[1].0 > w[0].0 && w[1].1 > w[0].1),
            "frame sequence numbers and capture stamps go up: {frame_stamps:?}"
        );
        let mean_interval_ms =
            |first: u64, last: u64, n: usize| (last - first) as f64 / 1e6 / (n - 1) as f64;
        let state_ms = mean_interval_ms(
            state_stamps[0],
            state_stamps[state_stamps.len() - 1],
            state_stamps.len(),
        );
        let frame_ms = mean_interval_ms(
            frame_stamps[0].1,
            frame_stamps[frame_stamps.len() - 1].1,
            frame_stamps.len(),
        );
        // 100 Hz and 15 fps at most (a late tick lengthens an interval; none shortens one
        // below the period by more than the timer's jitter).
        assert!(
            state_ms >= 9.0,
            "robot/state every {state_ms:.1} ms, 10 ms configured"
        );
        assert!(
            frame_ms >= 60.0,
            "a frame every {frame_ms:.1} ms, 66.7 ms configured"
        );
        // Heartbeats, with the PIDs of the processes this test started.
        let mut health_pids = Vec::new();
        let wanted = [
            ("robot".to_string(), pids[0]),
            ("camera".to_string(), pids[1]),
        ];
        let wall_limit = Instant::now() + Duration::from_secs(10);
        while !wanted.iter().all(|w| health_pids.contains(w)) && Instant::now() < wall_limit {
            robot_health.drain(|h| health_pids.push((h.stage.as_str().to_string(), h.pid)))?;
            camera_health.drain(|h| health_pids.push((h.stage.as_str().to_string(), h.pid)))?;
            std::thread::sleep(Duration::from_millis(20));
        }
        assert!(
            health_pids.contains(&("robot".to_string(), pids[0])),
            "{health_pids:?} vs {pids:?}"
        );
        assert!(
            health_pids.contains(&("camera".to_string(), pids[1])),
            "{health_pids:?} vs {pids:?}"
        );
        assert!(pids.iter().all(|&p| p != std::process::id()));

        // A command valid for 300 ms: the lift moves, then stops by itself.
        let lift0 = last_state.map(|s| s.position[3]).unwrap_or(f64::NAN);
        let now = monotonic_ns();
        let valid_until_ns = now + 300_000_000;
        commands.publish(|c| {
            c.stamp_ns = now;
            c.valid_until_ns = valid_until_ns;
            c.velocity[2] = -0.1;
        })?;
        let mut moving = false;
        let mut stopped_at = None;
        // Read from the states' own stamps: when the robot stopped in its own clock, not when
        // this test got round to seeing it.
        let wall_limit = Instant::now() + Duration::from_secs(5);
        while Instant::now() < wall_limit && stopped_at.is_none() {
            states.drain(|s| {
                if s.velocity[2] < -0.01 {
                    moving = true;
                }
                if moving
                    && stopped_at.is_none()
                    && s.velocity[2] == 0.0
                    && s.flags & ROBOT_FLAG_DEADLINE_STOP != 0
                {
                    stopped_at = Some((s.stamp_ns, s.position[3]));
                }
            })?;
            std::thread::sleep(Duration::from_millis(2));
        }
        assert!(moving, "the command moved the lift");
        let Some((stopped_ns, lift1)) = stopped_at else {
            return Err("the robot did not stop after the command deadline".into());
        };
        // Stopping takes the deadline plus the deceleration (0.1 m/s at 0.5 m/s²: 0.2 s).
        assert!(
            stopped_ns <= valid_until_ns + 400_000_000,
            "stopped {:.0} ms after the deadline",
            stopped_ns.saturating_sub(valid_until_ns) as f64 / 1e6
        );
        assert!(lift1 < lift0 - 0.02, "lift {lift0} -> {lift1}");

        // A sim/reset: the robot starts the new scene's episode at rest, the camera renders
        // the new scene, and frames are stamped with the truth they show.
        let truths = stage.input::<SimWorld>(&names.sim_world())?;
        let mut resets = stage.output::<SimReset>(&names.sim_reset())?;
        let before: Vec<u8> = match frames.latest()? {
            Some(f) => f.rgb[..3 * f.header.pixels()].to_vec(),
            None => return Err("no frame before the reset".into()),
        };
        let reset = SimReset {
            stamp_ns: monotonic_ns(),
            episode: 1,
            scene_seed: 5,
            family: 4, // book-push
            _pad: 0,
        };
        let start = Instant::now();
        let mut new_truth: Option<SimWorld> = None;
        while new_truth.is_none() && start.elapsed() < Duration::from_secs(10) {
            resets.publish(|r| *r = reset)?;
            std::thread::sleep(Duration::from_millis(50));
            truths.drain(|t| {
                if t.episode == 1 && new_truth.is_none() {
                    new_truth = Some(*t);
                }
            })?;
        }
        let Some(t0) = new_truth else {
            return Err("the robot did not start the reset's episode".into());
        };
        assert_eq!((t0.scene_seed, t0.family, t0.contacts), (5, 4, 0));
        let mut state_stamps = std::collections::HashSet::new();
        let mut after: Option<(u64, Vec<u8>)> = None;
        let mut at_rest = true;
        let start = Instant::now();
        while after.is_none() && start.elapsed() < Duration::from_secs(10) {
            states.drain(|s| {
                if s.stamp_ns >= t0.stamp_ns {
                    state_stamps.insert(s.stamp_ns);
                    at_rest &= s.velocity.iter().all(|v| *v == 0.0);
                }
            })?;
            if let Some(f) = frames.latest()? {
                if f.header.capture_ns >= t0.stamp_ns {
                    after = Some((f.header.capture_ns, f.rgb[..3 * f.header.pixels()].to_vec()));
                }
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let Some((capture_ns, after)) = after else {
            return Err("no frame of the new episode".into());
        };
        states.drain(|s| {
            state_stamps.insert(s.stamp_ns);
        })?;
        assert!(at_rest, "the new episode starts at rest");
        assert!(
            state_stamps.contains(&capture_ns),
            "the frame is stamped with a robot state's time"
        );
        let changed = before
            .iter()
            .zip(&after)
            .filter(|(a, b)| a.abs_diff(**b) > 30)
            .count();
        assert!(
            changed > before.len() / 10,
            "the camera shows another scene: {changed} of {} channels changed",
            before.len()
        );

        // A robot restarted mid-evaluation (killed, and started again with its command-line
        // scene) comes back in the running episode's scene: the evaluator's last reset
        // reaches it from the topic's history, which the evaluator's stage delivers to new
        // subscribers on each heartbeat (as this loop does). Until then it publishes its own
        // scene as episode 0, which the evaluator does not take for the running episode's.
        let mut children = children;
        children.0[0].kill()?;
        children.0[0].wait()?;
        children.0[0] = spawn("svm-robot", &robot_args);
        let restarted_ns = monotonic_ns();
        let start = Instant::now();
        let mut back: Option<SimWorld> = None;
        let mut episodes_seen = std::collections::BTreeSet::new();
        while back.is_none() && start.elapsed() < Duration::from_secs(20) {
            resets.update_connections()?;
            truths.drain(|t| {
                if t.stamp_ns > restarted_ns {
                    episodes_seen.insert(t.episode);
                    if t.episode == 1 && back.is_none() {
                        back = Some(*t);
                    }
                }
            })?;
            std::thread::sleep(Duration::from_millis(20));
        }
        let Some(back) = back else {
            return Err(format!("the restarted robot never took the running episode (saw episodes {episodes_seen:?})").into());
        };
        assert_eq!(
            (back.scene_seed, back.family),
            (5, 4),
            "the running episode's scene (book-push seed 5), not the robot's own"
        );
        assert!(
            episodes_seen.iter().all(|e| *e == 0 || *e == 1),
            "{episodes_seen:?}"
        );
        drop(children);
    }
    // Our stage's node is dropped and the children exited on SIGTERM: nothing of the domain
    // is left but its own management segment, which the guard removes.
    let left: Vec<String> = shm_files(&domain)
        .into_iter()
        .filter(|f| !f.ends_with("global_mgmt"))
        .collect();
    assert_eq!(left, Vec::<String>::new());
    drop(guard);
    assert_eq!(shm_files(&domain), Vec::<String>::new());
    Ok(())
}

#[test]
fn the_replay_camera_plays_a_recording() -> Result<(), Box<dyn std::error::Error>> {
    let prefix = format!("svmrp{}", std::process::id());
    let domain = format!("svmrp{}_", std::process::id());
    let dir = std::env::temp_dir().join(format!("svm-replay-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    // A three-frame recording written with the recorder `svm record` uses.
    {
        let mut recorder = svm_recording::Recorder::new(&dir)?;
        let mut slot = Box::<RgbdFrame>::new_uninit();
        let frame = shm_types::zeroed_in_place(&mut *slot);
        for seq in 1..=3u64 {
            frame.header.sequence = seq;
            frame.header.capture_ns = seq * 50_000_000;
            frame.header.width = 640;
            frame.header.height = 480;
            frame.header.depth_scale_m = 1e-4;
            frame.header.intrinsics = shm_types::Intrinsics {
                fx: 383.0,
                fy: 383.0,
                cx: 320.0,
                cy: 240.0,
            };
            frame.rgb[0] = seq as u8 * 10;
            frame.depth[0] = seq as u16 * 1000;
            recorder.add_frame(frame)?;
        }
        recorder.finish()?;
    }
    let guard = Domain(svm_stage::iceoryx_config(&domain, None)?);
    {
        let rec = dir.to_string_lossy().into_owned();
        let children = Children(vec![spawn(
            "svm-camera",
            &[
                "--backend",
                "replay",
                "--recording",
                &rec,
                "--prefix",
                &prefix,
                "--domain",
                &domain,
            ],
        )]);
        let mut config = StageConfig::new("test", "test");
        config.prefix = prefix.clone();
        config.domain = domain.clone();
        let stage = Stage::start(config)?;
        let frames = stage.input::<RgbdFrame>(&stage.names().camera_rgbd())?;
        let mut seen: Vec<(u64, u8, u16)> = Vec::new();
        let start = Instant::now();
        while seen.len() < 3 && start.elapsed() < Duration::from_secs(10) {
            frames.drain(|f| seen.push((f.header.sequence, f.rgb[0], f.depth[0])))?;
            std::thread::sleep(Duration::from_millis(10));
        }
        assert_eq!(
            seen.first().map(|s| (s.1, s.2)),
            Some((10, 1000)),
            "{seen:?}"
        );
        assert!(seen.len() >= 3, "{seen:?}");
        assert_eq!(seen[2].1, 30);
        drop(children);
    }
    drop(guard);
    assert_eq!(shm_files(&domain), Vec::<String>::new());
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
