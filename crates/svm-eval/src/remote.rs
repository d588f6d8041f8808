//! The GPU workstation's half of a two-host pipeline (`config/remote-gpu.toml`), run on this
//! machine under a private prefix and iceoryx2 domain of its own, its bridge connected over
//! loopback to the robot half's: the two domains share nothing but the bridges' TCP link.
//! The tests of the bridge and `svm bench bridge` run the robot half as an episode
//! ([`crate::run_episode`] with [`RemoteHalf::robot_backends`]).

use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use anyhow::{Context, Result};
use svm_supervisor::status::{observe, Observed};
use svm_supervisor::{
    BackendChoice, Endpoint, ExtraArgs, Pipeline, PipelineConfig, PrivateDomain, StageLogs,
};

static HALVES: AtomicU64 = AtomicU64::new(0);

/// A free TCP port on 127.0.0.1 (the OS's choice; free when this returns).
pub fn free_loopback_port() -> Result<u16> {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").context("binding 127.0.0.1:0")?;
    Ok(listener.local_addr()?.port())
}

/// The workstation half, running until dropped.
pub struct RemoteHalf {
    // Declared before the domain guard: the pipeline stops before its domain is removed.
    pipeline: Pipeline,
    endpoint: Endpoint,
    _domain: PrivateDomain,
    port: u16,
}

impl RemoteHalf {
    /// Starts the pipeline of `config` (the workstation half) with its bridge connecting to
    /// `tcp/127.0.0.1:port`, and waits until its stages run.
    pub fn start(config: &Path, port: u16, logs: StageLogs) -> Result<Self> {
        let mut pipeline_config = PipelineConfig::load(config)?;
        let connect: BackendChoice = format!("bridge=zenoh,connect=tcp/127.0.0.1:{port}")
            .parse()
            .map_err(|e: String| anyhow::anyhow!(e))?;
        pipeline_config
            .choose_backend(&connect)
            .map_err(|e| anyhow::anyhow!("{}: {e}", config.display()))?;
        let tag = format!(
            "svmgpu{}x{}",
            std::process::id(),
            HALVES.fetch_add(1, Ordering::Relaxed)
        );
        let endpoint = Endpoint {
            prefix: tag.clone(),
            domain: format!("{tag}_"),
            iceoryx2_config: pipeline_config.pipeline.iceoryx2_config.clone(),
            start: svm_stage::StartMode::Active,
        };
        let domain = PrivateDomain(endpoint.clone());
        let mut pipeline = Pipeline::start(&pipeline_config, &endpoint, &ExtraArgs::new(), logs)?;
        pipeline.wait_ready(Duration::from_secs_f64(
            pipeline_config.pipeline.startup_timeout_s,
        ))?;
        Ok(Self {
            pipeline,
            endpoint,
            _domain: domain,
            port,
        })
    }

    /// What the robot half's pipeline runs with: its bridge listening on this half's port.
    pub fn robot_backends(&self) -> Result<Vec<BackendChoice>> {
        let listen = format!("bridge=zenoh,listen=tcp/127.0.0.1:{}", self.port)
            .parse()
            .map_err(|e: String| anyhow::anyhow!(e))?;
        Ok(vec![listen])
    }

    /// What this half's stages and bridge report over `window`.
    pub fn observe(&self, window: Duration) -> Result<Observed> {
        Ok(observe(&self.endpoint, window)?)
    }

    /// The supervisor of this half.
    pub fn pipeline(&self) -> &Pipeline {
        &self.pipeline
    }
}

impl Drop for RemoteHalf {
    fn drop(&mut self) {
        self.pipeline.stop();
    }
}
