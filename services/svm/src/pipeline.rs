//! Starting and stopping a pipeline: every stage of a pipeline config as a child process,
//! its log lines forwarded with the stage name, exits watched by one thread per child.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, Sender};
use serde::Deserialize;
use shm_types::StageHealth;
use svm_stage::Stage;
pub use svm_stage::StageArgs as Endpoint;

/// `[pipeline]` of a pipeline config.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PipelineSection {
    pub prefix: String,
    #[serde(default)]
    pub domain: String,
    /// iceoryx2 config file, relative to the pipeline config's folder; iceoryx2's defaults
    /// when absent.
    #[serde(default)]
    pub iceoryx2_config: Option<PathBuf>,
    #[serde(default = "default_startup_timeout")]
    pub startup_timeout_s: f64,
}

fn default_startup_timeout() -> f64 {
    20.0
}

/// One `[[stages]]` entry.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageSection {
    pub name: String,
    pub binary: String,
    pub backend: String,
    #[serde(default)]
    pub args: Vec<String>,
    /// Flags whose value is a file, relative to this config: `files = { detector =
    /// "detectors/sim.toml" }` passes `--detector <config dir>/detectors/sim.toml`.
    #[serde(default)]
    pub files: BTreeMap<String, PathBuf>,
}

/// A pipeline config file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PipelineConfig {
    pub pipeline: PipelineSection,
    pub stages: Vec<StageSection>,
}

/// The stage names a pipeline may have.
pub const STAGES: [&str; 6] = [
    "robot",
    "camera",
    "inpainter",
    "perception",
    "lifter",
    "servo",
];

/// Why a pipeline config was refused or a pipeline could not start.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("cannot read pipeline config {path}: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("pipeline config {path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("pipeline config {path}: key `{key}`: {problem}")]
    Invalid {
        path: PathBuf,
        key: String,
        problem: String,
    },
    #[error("stage `{stage}`: cannot start {binary}: {source}")]
    Spawn {
        stage: String,
        binary: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("stage `{stage}` exited during start-up ({status}){last_line}")]
    EarlyExit {
        stage: String,
        status: String,
        last_line: String,
    },
    #[error("stage `{stage}` sent no heartbeat within {timeout_s} s")]
    NoHeartbeat { stage: String, timeout_s: f64 },
    #[error(transparent)]
    Stage(#[from] svm_stage::StageError),
}

impl PipelineConfig {
    /// Where this config's pipeline runs: its prefix, domain and iceoryx2 config.
    pub fn endpoint(&self) -> Endpoint {
        Endpoint {
            prefix: self.pipeline.prefix.clone(),
            domain: self.pipeline.domain.clone(),
            iceoryx2_config: self.pipeline.iceoryx2_config.clone(),
        }
    }

    pub fn load(path: &Path) -> Result<Self, PipelineError> {
        let text = std::fs::read_to_string(path).map_err(|source| PipelineError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let mut config: PipelineConfig =
            toml::from_str(&text).map_err(|e| PipelineError::Parse {
                path: path.to_path_buf(),
                message: e.to_string(),
            })?;
        let invalid = |key: String, problem: String| PipelineError::Invalid {
            path: path.to_path_buf(),
            key,
            problem,
        };
        if config.pipeline.prefix.is_empty() || config.pipeline.prefix.contains(char::is_whitespace)
        {
            return Err(invalid(
                "pipeline.prefix".into(),
                "must be a non-empty word".into(),
            ));
        }
        if let Some(file) = config.pipeline.iceoryx2_config.as_mut() {
            if file.is_relative() {
                *file = path.parent().unwrap_or(Path::new(".")).join(&*file);
            }
            svm_stage::iceoryx_config(&config.pipeline.domain, Some(file))
                .map_err(|e| invalid("pipeline.iceoryx2_config".into(), e.to_string()))?;
        }
        let base = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        for stage in &mut config.stages {
            for file in stage.files.values_mut() {
                if file.is_relative() {
                    *file = base.join(&*file);
                }
            }
        }
        let mut seen = BTreeMap::new();
        for (i, stage) in config.stages.iter().enumerate() {
            if !STAGES.contains(&stage.name.as_str()) {
                return Err(invalid(
                    format!("stages[{i}].name"),
                    format!(
                        "unknown stage `{}`; stages: {}",
                        stage.name,
                        STAGES.join(", ")
                    ),
                ));
            }
            for (flag, file) in &stage.files {
                if !file.exists() {
                    return Err(invalid(
                        format!("stages[{i}].files.{flag}"),
                        format!("{} does not exist", file.display()),
                    ));
                }
            }
            if seen.insert(stage.name.clone(), i).is_some() {
                return Err(invalid(
                    format!("stages[{i}].name"),
                    format!("stage `{}` appears twice", stage.name),
                ));
            }
        }
        Ok(config)
    }
}

/// Where the stage binaries are: next to the running executable (or one folder up, for test
/// executables in `target/<profile>/deps`), else on PATH.
pub fn resolve_binary(name: &str) -> PathBuf {
    let exe = std::env::current_exe().ok();
    let dir = exe.as_deref().and_then(Path::parent);
    let candidates = [
        dir.map(|d| d.join(name)),
        dir.and_then(Path::parent).map(|d| d.join(name)),
    ];
    candidates
        .into_iter()
        .flatten()
        .find(|p| p.exists())
        .unwrap_or_else(|| PathBuf::from(name))
}

/// Something that happened to a child.
#[derive(Clone, Debug)]
pub enum ChildEvent {
    Exited {
        stage: String,
        pid: u32,
        status: String,
    },
}

/// A running stage process.
#[derive(Clone, Debug)]
pub struct StageProcess {
    pub name: String,
    pub backend: String,
    pub pid: u32,
}

/// A running pipeline.
pub struct Pipeline {
    pub endpoint: Endpoint,
    pub stages: Vec<StageProcess>,
    events: Receiver<ChildEvent>,
    exited: Vec<u32>,
    last_lines: std::sync::Arc<std::sync::Mutex<BTreeMap<String, String>>>,
}

/// Extra arguments per stage for one run (e.g. the robot's scene).
pub type ExtraArgs = BTreeMap<String, Vec<String>>;

impl Pipeline {
    /// Starts every stage of `config` (in order) at `endpoint` (prefix, domain, iceoryx2
    /// config), each with its `extra` arguments.
    pub fn start(
        config: &PipelineConfig,
        endpoint: &Endpoint,
        extra: &ExtraArgs,
        log_to_stderr: bool,
    ) -> Result<Self, PipelineError> {
        let (tx, rx): (Sender<ChildEvent>, Receiver<ChildEvent>) = crossbeam_channel::unbounded();
        let last_lines = std::sync::Arc::new(std::sync::Mutex::new(BTreeMap::new()));
        let mut pipeline = Pipeline {
            endpoint: endpoint.clone(),
            stages: Vec::new(),
            events: rx,
            exited: Vec::new(),
            last_lines: last_lines.clone(),
        };
        for stage in &config.stages {
            let binary = resolve_binary(&stage.binary);
            let mut command = Command::new(&binary);
            command
                .args([
                    "--prefix",
                    &endpoint.prefix,
                    "--domain",
                    &endpoint.domain,
                    "--backend",
                    &stage.backend,
                ])
                .args(
                    endpoint
                        .iceoryx2_config
                        .iter()
                        .flat_map(|f| [std::ffi::OsStr::new("--iceoryx2-config"), f.as_os_str()]),
                )
                .args(&stage.args)
                .args(stage.files.iter().flat_map(|(flag, file)| {
                    [
                        std::ffi::OsString::from(format!("--{flag}")),
                        file.clone().into_os_string(),
                    ]
                }))
                .args(extra.get(&stage.name).into_iter().flatten())
                .stdin(Stdio::null())
                .stdout(Stdio::piped())
                .stderr(Stdio::piped());
            // A stage must not outlive its supervisor: if `svm` is killed (even with SIGKILL),
            // the kernel sends the stage SIGTERM and it stops the robot-facing loop cleanly.
            // SAFETY: the closure runs in the child between fork and exec and only calls
            // prctl, which is async-signal-safe.
            unsafe {
                command.pre_exec(|| {
                    if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                        return Err(std::io::Error::last_os_error());
                    }
                    Ok(())
                });
            }
            let mut child = match command.spawn() {
                Ok(c) => c,
                Err(source) => {
                    pipeline.stop();
                    return Err(PipelineError::Spawn {
                        stage: stage.name.clone(),
                        binary,
                        source,
                    });
                }
            };
            let pid = child.id();
            for pipe in [
                child
                    .stdout
                    .take()
                    .map(|p| Box::new(p) as Box<dyn std::io::Read + Send>),
                child
                    .stderr
                    .take()
                    .map(|p| Box::new(p) as Box<dyn std::io::Read + Send>),
            ]
            .into_iter()
            .flatten()
            {
                let name = stage.name.clone();
                let last = last_lines.clone();
                std::thread::spawn(move || {
                    for line in BufReader::new(pipe).lines().map_while(Result::ok) {
                        if log_to_stderr {
                            eprintln!("[{name}] {line}");
                        }
                        if let Ok(mut map) = last.lock() {
                            map.insert(name.clone(), line);
                        }
                    }
                });
            }
            let name = stage.name.clone();
            let tx = tx.clone();
            std::thread::spawn(move || {
                let status = match child.wait() {
                    Ok(s) => s.to_string(),
                    Err(e) => format!("wait failed: {e}"),
                };
                let _ = tx.send(ChildEvent::Exited {
                    stage: name,
                    pid,
                    status,
                });
            });
            pipeline.stages.push(StageProcess {
                name: stage.name.clone(),
                backend: stage.backend.clone(),
                pid,
            });
        }
        Ok(pipeline)
    }

    /// Waits until every stage has sent a heartbeat; fails if one exits first.
    pub fn wait_ready(&mut self, timeout: Duration) -> Result<(), PipelineError> {
        let config = self.endpoint.config("supervisor", "svm");
        let observer = Stage::start(config)?;
        let names = observer.names().clone();
        let mut inputs = Vec::new();
        for s in &self.stages {
            inputs.push((
                s.name.clone(),
                observer.input::<StageHealth>(&names.health(&s.name))?,
            ));
        }
        let start = Instant::now();
        let mut ready: Vec<String> = Vec::new();
        loop {
            for (name, input) in &inputs {
                if !ready.contains(name) && input.latest()?.is_some() {
                    ready.push(name.clone());
                }
            }
            if ready.len() == inputs.len() {
                return Ok(());
            }
            if let Ok(ChildEvent::Exited { stage, pid, status }) =
                self.events.recv_timeout(Duration::from_millis(50))
            {
                self.exited.push(pid);
                // Give the log threads a moment to take the last line.
                std::thread::sleep(Duration::from_millis(100));
                let last_line = self
                    .last_lines
                    .lock()
                    .ok()
                    .and_then(|m| m.get(&stage).cloned())
                    .map(|l| format!(": {l}"))
                    .unwrap_or_default();
                self.stop();
                return Err(PipelineError::EarlyExit {
                    stage,
                    status,
                    last_line,
                });
            }
            if start.elapsed() > timeout {
                let missing = inputs
                    .iter()
                    .map(|(n, _)| n.clone())
                    .find(|n| !ready.contains(n))
                    .unwrap_or_default();
                self.stop();
                return Err(PipelineError::NoHeartbeat {
                    stage: missing,
                    timeout_s: timeout.as_secs_f64(),
                });
            }
        }
    }

    /// The next child event, if one comes within `timeout`.
    pub fn next_event(&mut self, timeout: Duration) -> Option<ChildEvent> {
        let event = self.events.recv_timeout(timeout).ok();
        if let Some(ChildEvent::Exited { pid, .. }) = &event {
            self.exited.push(*pid);
        }
        event
    }

    /// SIGTERMs every stage still running (only the PIDs this pipeline started), waits up to
    /// five seconds, SIGKILLs the rest, then removes dead nodes' resources of the domain.
    pub fn stop(&mut self) {
        let running: Vec<u32> = self
            .stages
            .iter()
            .map(|s| s.pid)
            .filter(|p| !self.exited.contains(p))
            .collect();
        for pid in &running {
            // SAFETY: `kill` on a PID this pipeline spawned and whose exit was not yet reaped.
            unsafe { libc::kill(*pid as i32, libc::SIGTERM) };
        }
        let deadline = Instant::now() + Duration::from_secs(5);
        while self.stages.iter().any(|s| !self.exited.contains(&s.pid)) {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            match self.events.recv_timeout(left) {
                Ok(ChildEvent::Exited { pid, .. }) => self.exited.push(pid),
                Err(_) => break,
            }
        }
        for s in &self.stages {
            if !self.exited.contains(&s.pid) {
                // SAFETY: as above; the stage ignored SIGTERM for five seconds.
                unsafe { libc::kill(s.pid as i32, libc::SIGKILL) };
            }
        }
        while self.stages.iter().any(|s| !self.exited.contains(&s.pid)) {
            match self.events.recv_timeout(Duration::from_secs(2)) {
                Ok(ChildEvent::Exited { pid, .. }) => self.exited.push(pid),
                Err(_) => break,
            }
        }
        if let Ok(config) = svm_stage::iceoryx_config(
            &self.endpoint.domain,
            self.endpoint.iceoryx2_config.as_deref(),
        ) {
            svm_stage::clean_dead_nodes(&config);
        }
    }
}

impl Drop for Pipeline {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Removes a private iceoryx2 domain when dropped: declare it before the processes and
/// nodes of the domain, so that it is dropped after them, on error paths too.
pub struct PrivateDomain(pub Endpoint);

impl Drop for PrivateDomain {
    fn drop(&mut self) {
        remove_private_domain(&self.0);
    }
}

/// Removes the management segment of a private iceoryx2 domain once nothing uses it.
pub fn remove_private_domain(endpoint: &Endpoint) {
    if endpoint.domain.is_empty() {
        return;
    }
    if let Ok(config) =
        svm_stage::iceoryx_config(&endpoint.domain, endpoint.iceoryx2_config.as_deref())
    {
        // SAFETY: callers pass a domain private to them (named after their PID) after every
        // process of it has exited.
        let _ = unsafe {
            iceoryx2::testing::remove_global_mgmt_segment::<iceoryx2::prelude::ipc::Service>(
                &config,
            )
        };
    }
}
