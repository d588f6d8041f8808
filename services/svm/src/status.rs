//! `svm status`: what every stage's heartbeat says.

use std::time::{Duration, Instant};

use serde::Serialize;
use shm_types::StageHealth;
use svm_stage::Stage;

use crate::pipeline::STAGES;

/// One stage's line of `svm status --json`.
#[derive(Clone, Debug, Serialize)]
pub struct StageStatus {
    pub name: String,
    pub backend: String,
    pub pid: u32,
    pub state: String,
    /// Restarts by the supervisor (restart policies are not implemented yet: always 0).
    pub restarts: u32,
    /// Items processed per second over the observation window.
    pub rate_hz: f64,
    pub processing_p50_us: f32,
    pub processing_p99_us: f32,
    pub dropped: u64,
}

fn state_name(s: u32) -> &'static str {
    match s {
        1 => "starting",
        2 => "running",
        3 => "warming-up",
        4 => "stopping",
        _ => "unknown",
    }
}

/// Listens to the heartbeats of a pipeline for `window` and summarises them.
pub fn observe(
    endpoint: &svm_stage::StageArgs,
    window: Duration,
) -> Result<Vec<StageStatus>, svm_stage::StageError> {
    let observer = Stage::start(endpoint.config("status", "svm"))?;
    let names = observer.names().clone();
    let inputs = STAGES
        .iter()
        .map(|s| {
            observer
                .input::<StageHealth>(&names.health(s))
                .map(|i| (s.to_string(), i))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut first: Vec<Option<StageHealth>> = vec![None; inputs.len()];
    let mut last: Vec<Option<StageHealth>> = vec![None; inputs.len()];
    let start = Instant::now();
    while start.elapsed() < window {
        for (i, (_, input)) in inputs.iter().enumerate() {
            input.drain(|h| {
                if first[i].is_none() {
                    first[i] = Some(*h);
                }
                last[i] = Some(*h);
            })?;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(inputs
        .iter()
        .enumerate()
        .filter_map(|(i, (name, _))| {
            let l = last[i]?;
            let f = first[i].unwrap_or(l);
            let dt = (l.stamp_ns.saturating_sub(f.stamp_ns)) as f64 * 1e-9;
            let rate = if dt > 0.0 {
                (l.processed - f.processed) as f64 / dt
            } else {
                0.0
            };
            Some(StageStatus {
                name: name.clone(),
                backend: l.backend.as_str().to_string(),
                pid: l.pid,
                state: state_name(l.state).to_string(),
                restarts: 0,
                rate_hz: rate,
                processing_p50_us: l.processing_p50_us,
                processing_p99_us: l.processing_p99_us,
                dropped: l.dropped,
            })
        })
        .collect())
}
