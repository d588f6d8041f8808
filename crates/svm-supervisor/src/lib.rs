//! The supervisor of an SVM pipeline: its config ([`PipelineConfig`]: the stages, their
//! backends and arguments, restart policies), the supervisor that runs every stage as a child
//! process and keeps it alive ([`Pipeline`]: restarts with backoff, hang detection,
//! make-before-break hot swap), the client of its control service ([`control`]: `svm status`,
//! `svm swap`, `svm down`), the heartbeat view of `svm status` ([`status`]), and the clean-up
//! of iceoryx2 domains ([`domain`]).

pub mod config;
pub mod control;
pub mod domain;
pub mod status;
mod supervisor;

use std::path::{Path, PathBuf};

pub use config::{
    BackendChoice, Endpoint, ExtraArgs, PipelineConfig, PipelineError, RestartPolicy, StageSection,
    Supervision, EXCLUSIVE_BACKENDS, STAGES, SWAPPABLE,
};
pub use domain::PrivateDomain;
pub use supervisor::{Pipeline, StageLogs, StageReport, SupervisorEvent};

/// Where the shipped pipeline config lives, relative to the installation (see `svm-paths`).
pub const DEFAULT_CONFIG: &str = "config/sim.toml";

/// The default pipeline config: `config/sim.toml` of the checkout or installation the
/// executable belongs to (or of `$SVM_HOME`, or of the working directory).
pub fn default_config() -> PathBuf {
    svm_paths::shipped(DEFAULT_CONFIG)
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
