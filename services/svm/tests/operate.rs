//! Operating a running pipeline the way a user does, through the CLI: `svm up` in the
//! background, `svm status`, `svm swap` (accepted, refused, and failing while the old
//! instance keeps running), a crashed stage restarted, `svm up --rerun` streaming to a
//! running Rerun viewer, and `svm down`. The pipeline runs under a prefix and iceoryx2 domain
//! of its own.

// A test file: its helpers may panic on a broken fixture, as its tests do.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use svm_integration_tests::{
    assert_logged, process_exists, rerun, shm_files, verified_rrd_listing,
};

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

fn repo() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

fn svm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_svm"))
        .args(args)
        .output()
        .expect("run svm")
}

fn status(config: &str) -> Vec<serde_json::Value> {
    let out = svm(&["status", "--config", config, "--json"]);
    serde_json::from_slice::<serde_json::Value>(&out.stdout)
        .ok()
        .and_then(|v| v["stages"].as_array().cloned())
        .unwrap_or_default()
}

fn stage<'a>(rows: &'a [serde_json::Value], name: &str) -> Option<&'a serde_json::Value> {
    rows.iter().find(|r| r["name"] == name)
}

/// SIGTERM to a process this test started (`svm up`, `rerun`) if the test ends before it
/// stopped it.
struct ChildGuard(Child);

impl Drop for ChildGuard {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            // SAFETY: SIGTERM to a process this test started and has not reaped.
            unsafe { libc::kill(self.0.id() as i32, libc::SIGTERM) };
            let _ = self.0.wait();
        }
    }
}

/// `svm up --config CONFIG --task TASK --seed SEED` in the background, its stderr in
/// `dir/up.log`.
fn spawn_up(dir: &Path, config: &str, task: &str, seed: &str) -> ChildGuard {
    spawn_up_with(dir, config, &["--task", task, "--seed", seed])
}

/// `svm up --config CONFIG ARGS…` in the background, its stderr in `dir/up.log`.
fn spawn_up_with(dir: &Path, config: &str, args: &[&str]) -> ChildGuard {
    let log = std::fs::File::create(dir.join("up.log")).expect("log");
    let child = Command::new(env!("CARGO_BIN_EXE_svm"))
        .args(["up", "--config", config])
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .expect("svm up");
    ChildGuard(child)
}

/// `svm status` until six stages heartbeat and the supervisor says they run (60 s at most).
fn wait_until_up(config: &str) -> Vec<serde_json::Value> {
    wait_until_stages_up(config, 6)
}

/// `svm status` until `stages` stages heartbeat and the supervisor says they run (60 s at
/// most).
fn wait_until_stages_up(config: &str, stages: usize) -> Vec<serde_json::Value> {
    let start = Instant::now();
    let mut rows = Vec::new();
    while start.elapsed() < Duration::from_secs(60) {
        rows = status(config);
        if rows.len() == stages && rows.iter().all(|r| r["supervision"] == "running") {
            break;
        }
        std::thread::sleep(Duration::from_millis(300));
    }
    rows
}

/// The private domain of `private_config(_, tag)`: its resources are removed when it drops.
fn private_domain(tag: &str) -> svm_supervisor::PrivateDomain {
    svm_supervisor::PrivateDomain(svm_supervisor::Endpoint {
        prefix: tag.to_string(),
        domain: format!("{tag}_"),
        iceoryx2_config: Some(repo().join("config/iceoryx2.toml")),
        start: svm_stage::StartMode::Active,
    })
}

fn private_config(dir: &Path, tag: &str) -> PathBuf {
    let shipped = std::fs::read_to_string(repo().join("config/sim.toml")).expect("sim.toml");
    let config_dir = repo().join("config");
    let text = shipped
        .replace("prefix = \"svm\"", &format!("prefix = \"{tag}\""))
        .replace("domain = \"\"", &format!("domain = \"{tag}_\""))
        .replace(
            "iceoryx2_config = \"iceoryx2.toml\"",
            &format!(
                "iceoryx2_config = \"{}\"",
                config_dir.join("iceoryx2.toml").display()
            ),
        )
        .replace(
            "detectors/sim.toml",
            &config_dir.join("detectors/sim.toml").display().to_string(),
        )
        .replace(
            "inpainters/sim.toml",
            &config_dir.join("inpainters/sim.toml").display().to_string(),
        );
    let path = dir.join("pipeline.toml");
    std::fs::write(&path, text).expect("write config");
    path
}

#[test]
fn up_status_swap_restart_and_down_through_the_cli() {
    let tag = format!("svmop{}", std::process::id());
    let dir = std::env::temp_dir().join(&tag);
    std::fs::create_dir_all(&dir).expect("dir");
    let config = private_config(&dir, &tag);
    let config = config.to_string_lossy().into_owned();
    // Removes the domain's last segment when the test ends, after `svm up` (declared below,
    // so dropped first) is gone — on a failed assertion too.
    let domain = private_domain(&tag);
    let mut up = spawn_up(&dir, &config, "light-button", "1");
    let log_text = || std::fs::read_to_string(dir.join("up.log")).unwrap_or_default();

    // Up: six stages heartbeating, the supervisor answering.
    let rows = wait_until_up(&config);
    assert_eq!(rows.len(), 6, "{rows:?}\n{}", log_text());
    assert!(rows.iter().all(|r| r["restarts"] == 0), "{rows:?}");

    // A swap the supervisor refuses, with the reason.
    let refused = svm(&["swap", "servo", "pbvs", "--config", &config]);
    assert!(!refused.status.success());
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(err.contains("cannot be hot-swapped"), "{err}");

    // A swap whose new instance cannot start: the old one keeps publishing.
    let before = status(&config);
    let old_perception = stage(&before, "perception").map(|r| r["pid"].clone());
    let failing = svm(&[
        "swap",
        "perception",
        "tracker:klt",
        "--set",
        "points=many",
        "--config",
        &config,
    ]);
    assert!(!failing.status.success());
    let err = String::from_utf8_lossy(&failing.stderr);
    assert!(err.contains("the new instance exited"), "{err}");
    assert!(
        err.contains("invalid value 'many'"),
        "the stage's own error line: {err}"
    );
    let after = status(&config);
    let perception = stage(&after, "perception").expect("perception row");
    assert_eq!(Some(perception["pid"].clone()), old_perception, "{after:?}");
    assert_eq!(perception["backend"], "detector:onnx", "{after:?}");
    assert_eq!(perception["state"], "running", "{after:?}");

    // A swap that works.
    let swapped = svm(&["swap", "inpainter", "passthrough", "--config", &config]);
    let out = String::from_utf8_lossy(&swapped.stdout);
    assert!(
        swapped.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&swapped.stderr)
    );
    assert!(out.contains("swapped `reproject`"), "{out}");
    let rows = status(&config);
    let inpainter = stage(&rows, "inpainter").expect("inpainter row");
    assert_eq!(inpainter["backend"], "passthrough", "{rows:?}");

    // A crash: the supervisor restarts the stage and `svm status` counts it.
    let lifter_pid = stage(&rows, "lifter")
        .and_then(|r| r["pid"].as_u64())
        .expect("lifter pid");
    // SAFETY: SIGKILL to the lifter of the pipeline this test started.
    unsafe { libc::kill(lifter_pid as i32, libc::SIGKILL) };
    let start = Instant::now();
    let mut restarted = None;
    while start.elapsed() < Duration::from_secs(20) && restarted.is_none() {
        std::thread::sleep(Duration::from_millis(300));
        let rows = status(&config);
        restarted = stage(&rows, "lifter")
            .filter(|r| r["restarts"] == 1 && r["pid"].as_u64() != Some(lifter_pid))
            .cloned();
    }
    let restarted = restarted.unwrap_or_else(|| panic!("no restart: {}", log_text()));
    assert!(
        restarted["last_event"]
            .as_str()
            .is_some_and(|e| e.contains("lifter")),
        "{restarted}"
    );
    let table = String::from_utf8_lossy(&svm(&["status", "--config", &config]).stdout).into_owned();
    assert!(table.contains("restarts"), "{table}");

    // Down: the supervisor stops every stage and exits.
    let pids: Vec<u64> = status(&config)
        .iter()
        .filter_map(|r| r["pid"].as_u64())
        .collect();
    let down = svm(&["down", "--config", &config]);
    assert!(
        down.status.success(),
        "{}",
        String::from_utf8_lossy(&down.stderr)
    );
    let code = up.0.wait().expect("svm up exits");
    assert!(code.success(), "{}", log_text());
    let log = log_text();
    for line in [
        "svm: inpainter: swapped `reproject`",
        "svm: lifter: pid",
        "crashed (signal 9 (SIGKILL))",
        "svm: lifter: restart 1 in",
        "svm: perception: swap failed, the old instance keeps running",
    ] {
        assert!(log.contains(line), "`{line}` not in the log:\n{log}");
    }
    for pid in pids {
        assert!(!process_exists(pid), "pid {pid} outlived the pipeline");
    }
    // `svm up` removed its domain's last segment once no node of it remained.
    assert_eq!(shm_files(&tag), Vec::<String>::new());
    drop(domain);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `svm up` then `svm down` on a pipeline whose `domain` is empty — iceoryx2's domain of the
/// config file, as the shipped config has it — leaves nothing in `/dev/shm` and no node files
/// under iceoryx2's root. The file's `global.prefix` is private to this test, so the check
/// cannot see (or disturb) another program on the machine's default domain.
#[test]
fn up_and_down_on_the_config_files_domain_leave_nothing_behind() {
    let tag = format!("svmud{}", std::process::id());
    let dir = std::env::temp_dir().join(&tag);
    std::fs::create_dir_all(&dir).expect("dir");
    let iceoryx = std::fs::read_to_string(repo().join("config/iceoryx2.toml"))
        .expect("iceoryx2.toml")
        .replace("prefix = \"iox2_\"", &format!("prefix = \"{tag}_\""));
    let iceoryx_path = dir.join("iceoryx2.toml");
    std::fs::write(&iceoryx_path, iceoryx).expect("write iceoryx2.toml");
    let shipped = std::fs::read_to_string(repo().join("config/sim.toml")).expect("sim.toml");
    assert!(
        shipped.contains("domain = \"\""),
        "the shipped config uses the file's domain"
    );
    let text = shipped
        .replace("prefix = \"svm\"", &format!("prefix = \"{tag}\""))
        .replace(
            "iceoryx2_config = \"iceoryx2.toml\"",
            &format!("iceoryx2_config = \"{}\"", iceoryx_path.display()),
        )
        .replace(
            "detectors/sim.toml",
            &repo()
                .join("config/detectors/sim.toml")
                .display()
                .to_string(),
        )
        .replace(
            "inpainters/sim.toml",
            &repo()
                .join("config/inpainters/sim.toml")
                .display()
                .to_string(),
        );
    let config = dir.join("pipeline.toml");
    std::fs::write(&config, text).expect("write config");
    let config = config.to_string_lossy().into_owned();
    let mut up = spawn_up(&dir, &config, "book-push", "2");
    let log_text = || std::fs::read_to_string(dir.join("up.log")).unwrap_or_default();
    let rows = wait_until_up(&config);
    assert_eq!(rows.len(), 6, "{rows:?}\n{}", log_text());
    assert!(
        !shm_files(&format!("{tag}_")).is_empty(),
        "the pipeline runs in the file's domain"
    );
    let down = svm(&["down", "--config", &config]);
    assert!(
        down.status.success(),
        "{}",
        String::from_utf8_lossy(&down.stderr)
    );
    let stopped = Instant::now();
    while stopped.elapsed() < Duration::from_secs(20) {
        if let Ok(Some(_)) = up.0.try_wait() {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        matches!(up.0.try_wait(), Ok(Some(s)) if s.success()),
        "{}",
        log_text()
    );
    assert_eq!(
        shm_files(&format!("{tag}_")),
        Vec::<String>::new(),
        "{}",
        log_text()
    );
    assert_eq!(
        svm_integration_tests::iceoryx_root_files(&format!("{tag}_")),
        Vec::<String>::new(),
        "node files left under iceoryx2's root"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn svm_up_with_rerun_streams_every_stage_to_a_running_viewer() {
    let tag = format!("svmrr{}", std::process::id());
    let dir = std::env::temp_dir().join(&tag);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let config = private_config(&dir, &tag);
    let config = config.to_string_lossy().into_owned();
    let _domain = private_domain(&tag);

    // A viewer without a window: it takes the gRPC stream on a free loopback port and saves
    // what arrives.
    assert!(rerun(&dir)
        .args(["analytics", "disable"])
        .output()
        .unwrap()
        .status
        .success());
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port();
    let saved = dir.join("live.rrd");
    let viewer_log = std::fs::File::create(dir.join("rerun.log")).expect("log");
    let mut viewer = ChildGuard(
        rerun(&dir)
            .args(["--bind", "127.0.0.1", "--port", &port.to_string(), "--save"])
            .arg(&saved)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(viewer_log)
            .spawn()
            .expect("rerun"),
    );
    let listening = Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            listening.elapsed() < Duration::from_secs(30),
            "rerun never listened on {port}: {}",
            std::fs::read_to_string(dir.join("rerun.log")).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(200));
    }

    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let mut up = spawn_up_with(
        &dir,
        &config,
        &["--task", "light-button", "--seed", "1", "--rerun", &url],
    );
    let log_text = || std::fs::read_to_string(dir.join("up.log")).unwrap_or_default();
    let rows = wait_until_stages_up(&config, 7);
    assert!(
        stage(&rows, "viewer").is_some_and(|v| v["backend"] == "rerun"),
        "{rows:?}\n{}",
        log_text()
    );
    // Frames, states and the camera pose stream for a few seconds.
    std::thread::sleep(Duration::from_secs(5));
    assert!(svm(&["down", "--config", &config]).status.success());
    assert!(up.0.wait().expect("svm up").success(), "{}", log_text());
    // SAFETY: SIGINT to the `rerun` process this test started: Ctrl-C, on which it finishes
    // its file (with SIGTERM it leaves the RRD without its footer).
    unsafe { libc::kill(viewer.0.id() as i32, libc::SIGINT) };
    let _ = viewer.0.wait();

    let size = std::fs::metadata(&saved).map(|m| m.len()).unwrap_or(0);
    assert!(size > 100_000, "the viewer saved {size} bytes");
    // A saved stream is the log messages as they came, without the footer (the chunk index)
    // a file written by the SDK ends with; `rrd migrate` adds it, so that `rrd verify` can
    // load and check every chunk.
    let migrate = rerun(&dir)
        .args(["rrd", "migrate"])
        .arg(&saved)
        .output()
        .unwrap();
    assert!(
        migrate.status.success(),
        "rerun rrd migrate: {}",
        String::from_utf8_lossy(&migrate.stderr)
    );
    let listing = verified_rrd_listing(&dir, &saved);
    assert_logged(
        &listing,
        &[
            ("/world/camera", "Transform3D"),
            ("/world/camera/image/raw", "EncodedImage"),
            ("/world/camera/image/depth", "DepthImage"),
        ],
    );
    let _ = std::fs::remove_dir_all(&dir);
}
