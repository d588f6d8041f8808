//! The stage runtime every SVM process uses: the iceoryx2 node and ports from config,
//! event-driven waiting on a WaitSet (never a busy loop), samples written in place, the
//! `StageHealth` heartbeat with the processing-time statistics, tracing setup, clean
//! shutdown on SIGTERM/SIGINT and dead-node cleanup at start, and the supervisor's hand-over
//! protocol: an instance started with `--start standby` runs its handlers on live inputs but
//! sends nothing until the supervisor tells it (by pid, on `<stage>/control`) to activate.
//!
//! A stage is a [`Node`]: a struct whose handlers (`on_input` for each named input,
//! `on_tick` for each named interval) the runtime calls from [`Stage::run_node`]. The
//! runtime owns the loop, the heartbeat, the timing of every handler and the `main` of the
//! binary ([`main`]); a stage holds only its own logic. No stage copies this boilerplate.

mod node;
mod ports;
mod stage;
mod wake;

use std::path::{Path, PathBuf};
use std::time::Duration;

use iceoryx2::prelude::*;
use shm_types::ServiceNames;

pub use node::{Handled, HealthStats, Never, Node, StopReason, Wakes};
pub use ports::{Input, Output};
pub use stage::Stage;
pub use wake::{ExternalWake, ExternalWaker};

/// How an instance starts: publishing at once, or in standby until the supervisor activates
/// it (the new instance of a make-before-break hot swap).
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum StartMode {
    /// Publish from the start.
    #[default]
    Active,
    /// Process inputs, publish nothing until activated.
    Standby,
}

/// Where and as whom a stage runs.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StageConfig {
    /// Stage name, e.g. `camera`.
    pub stage: String,
    /// Backend name, e.g. `sim`.
    pub backend: String,
    /// Service-name prefix (`svm` by default); two pipelines with different prefixes do not
    /// see each other.
    pub prefix: String,
    /// iceoryx2 domain: the prefix of every shared-memory file (empty: iceoryx2's default).
    /// Tests use a private domain so that cleaning up never touches another pipeline.
    pub domain: String,
    /// An iceoryx2 config file (`config/iceoryx2.toml`); `None` for iceoryx2's defaults. The
    /// domain, when set, overrides the file's `global.prefix`.
    pub iceoryx2_config: Option<PathBuf>,
    /// How often the heartbeat is published.
    pub heartbeat_period: Duration,
    /// Publishing at once, or in standby.
    pub start: StartMode,
}

impl StageConfig {
    /// `stage` running `backend` on the default prefix and domain.
    pub fn new(stage: &str, backend: &str) -> Self {
        Self {
            stage: stage.to_string(),
            backend: backend.to_string(),
            prefix: ServiceNames::DEFAULT_PREFIX.to_string(),
            domain: String::new(),
            iceoryx2_config: None,
            heartbeat_period: Duration::from_millis(200),
            start: StartMode::Active,
        }
    }
}

/// The command-line options every stage binary takes; the supervisor passes them from the
/// pipeline config. Stages flatten this into their own `clap` arguments.
#[derive(clap::Args, Clone, Debug, PartialEq, Eq)]
pub struct StageArgs {
    /// Service-name prefix.
    #[arg(long, default_value = ServiceNames::DEFAULT_PREFIX)]
    pub prefix: String,
    /// iceoryx2 domain (shared-memory file prefix); empty for the config file's or the default.
    #[arg(long, default_value = "")]
    pub domain: String,
    /// iceoryx2 config file (TOML, as `config/iceoryx2.toml`).
    #[arg(long)]
    pub iceoryx2_config: Option<PathBuf>,
    /// `standby`: process inputs but publish nothing until the supervisor activates this
    /// instance (hot swap).
    #[arg(long, value_enum, default_value_t = StartMode::Active)]
    pub start: StartMode,
}

impl StageArgs {
    /// The stage config of `stage` running `backend`.
    pub fn config(&self, stage: &str, backend: &str) -> StageConfig {
        StageConfig {
            prefix: self.prefix.clone(),
            domain: self.domain.clone(),
            iceoryx2_config: self.iceoryx2_config.clone(),
            start: self.start,
            ..StageConfig::new(stage, backend)
        }
    }
}

/// Why a stage could not start, open a port, send or wait.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the variants' messages say what they mean
pub enum StageError {
    #[error("iceoryx2 domain `{domain}`: {message}")]
    Domain { domain: String, message: String },
    #[error("iceoryx2 config file `{}`: {message}", path.display())]
    ConfigFile { path: PathBuf, message: String },
    #[error("cannot create the iceoryx2 node of stage `{stage}`: {message}")]
    Node { stage: String, message: String },
    #[error("cannot open service `{service}`: {message}")]
    Service { service: String, message: String },
    #[error("cannot create a port on `{service}`: {message}")]
    Port { service: String, message: String },
    #[error("cannot publish on `{service}`: {message}")]
    Send { service: String, message: String },
    #[error("cannot receive from `{service}`: {message}")]
    Receive { service: String, message: String },
    #[error("the stage's WaitSet failed: {0}")]
    WaitSet(String),
}

/// The iceoryx2 config of a domain: iceoryx2's defaults, or `file` when given, with the
/// domain (when not empty) as `global.prefix`.
pub fn iceoryx_config(domain: &str, file: Option<&Path>) -> Result<Config, StageError> {
    let mut config = match file {
        None => Config::default(),
        Some(path) => load_iceoryx_config(path)?,
    };
    if !domain.is_empty() {
        config.global.prefix = domain.try_into().map_err(|e| StageError::Domain {
            domain: domain.to_string(),
            message: format!("not a valid file-name prefix: {e:?}"),
        })?;
    }
    Ok(config)
}

/// Reads an iceoryx2 config file. iceoryx2's own loader reports errors through its log only,
/// so the file is parsed here to name the offending key.
fn load_iceoryx_config(path: &Path) -> Result<Config, StageError> {
    let error = |message: String| StageError::ConfigFile {
        path: path.to_path_buf(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| error(e.to_string()))?;
    toml::from_str::<Config>(&text).map_err(|e| error(e.to_string()))
}

/// Removes the shared-memory resources of dead nodes of `domain` (a crashed stage leaves
/// them behind). Returns how many dead nodes were cleaned.
pub fn clean_dead_nodes(config: &Config) -> usize {
    let mut cleaned = 0;
    let _ = iceoryx2::node::Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    });
    cleaned
}

/// Sets up `tracing` for a stage process: `RUST_LOG` or `info`, to stderr (the supervisor
/// prefixes each line with the stage name).
pub fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
}

/// The `main` of a stage binary: tracing set up, the arguments parsed, `run` called, and its
/// error — with its chain of causes — logged and printed as one line, exit status 1. The
/// supervisor reports that line when a stage exits during start-up.
pub fn main<A: clap::Parser, E: std::fmt::Display>(run: impl FnOnce(A) -> Result<(), E>) {
    init_tracing();
    if let Err(e) = run(A::parse()) {
        tracing::error!("{e:#}");
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped_config() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/iceoryx2.toml")
    }

    #[test]
    fn the_shipped_iceoryx2_config_loads_and_the_domain_overrides_its_prefix() {
        let file = iceoryx_config("", Some(&shipped_config())).expect("config/iceoryx2.toml");
        assert_eq!(
            file,
            Config::default(),
            "the shipped file documents the defaults"
        );
        let domain = iceoryx_config("svmtest_", Some(&shipped_config())).expect("domain");
        assert_eq!(domain.global.prefix.to_string(), "svmtest_");
    }

    #[test]
    fn a_malformed_iceoryx2_config_is_refused_naming_the_file_and_key() {
        let dir = std::env::temp_dir().join(format!("svm-stage-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("bad.toml");
        std::fs::write(
            &path,
            "[defaults.publish-subscribe]\nmax-subscribers = \"many\"\n",
        )
        .expect("write");
        let message = iceoryx_config("", Some(&path))
            .expect_err("refused")
            .to_string();
        assert!(message.contains("bad.toml"), "{message}");
        assert!(message.contains("max-subscribers"), "{message}");
        let missing = iceoryx_config("", Some(&dir.join("none.toml")))
            .expect_err("refused")
            .to_string();
        assert!(missing.contains("none.toml"), "{message}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
