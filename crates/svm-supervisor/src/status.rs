//! `svm status`: what every stage's heartbeat says.

use std::time::{Duration, Instant};

use serde::Serialize;
use shm_types::StageHealth;
use svm_stage::Stage;

use crate::STAGES;

/// One stage's line of `svm status --json`.
#[derive(Clone, Debug, Serialize)]
pub struct StageStatus {
    /// The stage's name.
    pub name: String,
    /// Its backend.
    pub backend: String,
    /// The heartbeating instance's process.
    pub pid: u32,
    /// What its heartbeat says (`running`, `standby`, …), or `no heartbeat`.
    pub state: String,
    /// Restarts by the supervisor since the pipeline came up (from the supervisor's answer;
    /// 0 when no supervisor answered).
    pub restarts: u32,
    /// The supervisor's view: running, restarting, failed or stopped (`None`: no answer).
    pub supervision: Option<String>,
    /// The stage's newest supervision event.
    pub last_event: Option<String>,
    /// Items processed per second over the observation window.
    pub rate_hz: f64,
    /// Median processing time (µs).
    pub processing_p50_us: f32,
    /// 99th percentile (µs).
    pub processing_p99_us: f32,
    /// Items dropped.
    pub dropped: u64,
}

/// Fills in what the supervisor says of each stage, and adds the stages it knows that sent
/// no heartbeat (down, restarting).
pub fn merge(stages: &mut Vec<StageStatus>, supervised: &[crate::StageReport]) {
    for r in supervised {
        match stages.iter_mut().find(|s| s.name == r.name) {
            Some(s) => {
                s.restarts = r.restarts;
                s.supervision = Some(r.state.to_string());
                s.last_event = Some(r.last_event.clone());
            }
            None => stages.push(StageStatus {
                name: r.name.clone(),
                backend: r.backend.clone(),
                pid: r.pid,
                state: "no heartbeat".into(),
                restarts: r.restarts,
                supervision: Some(r.state.to_string()),
                last_event: Some(r.last_event.clone()),
                rate_hz: 0.0,
                processing_p50_us: 0.0,
                processing_p99_us: 0.0,
                dropped: 0,
            }),
        }
    }
}

/// Listens to the heartbeats of a pipeline for `window` and summarises them (the newest
/// instance of each stage: during a hot swap, the one that publishes).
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
                // Two instances heartbeat during a swap: follow the publishing one.
                if h.state == shm_types::StageState::Standby.code() && last[i].is_some() {
                    return;
                }
                if first[i].is_none_or(|f| f.pid != h.pid) {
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
                state: shm_types::StageState::try_from(l.state)
                    .map_or_else(|e| e.to_string(), |s| s.to_string()),
                restarts: 0,
                supervision: None,
                last_event: None,
                rate_hz: rate,
                processing_p50_us: l.processing_p50_us,
                processing_p99_us: l.processing_p99_us,
                dropped: l.dropped,
            })
        })
        .collect())
}

/// The table `svm status` prints: one line per stage (the supervisor's state where it is not
/// `running`), then the stages' last supervision events other than their start.
pub fn table(stages: &[StageStatus]) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<11} {:<14} {:>8} {:<11} {:>8} {:>8} {:>9} {:>9} {:>8}",
        "stage", "backend", "pid", "state", "restarts", "rate Hz", "p50 µs", "p99 µs", "dropped"
    );
    for s in stages {
        let state = match &s.supervision {
            Some(sup) if sup != "running" => sup.clone(),
            _ => s.state.clone(),
        };
        let _ = writeln!(
            out,
            "{:<11} {:<14} {:>8} {:<11} {:>8} {:>8.1} {:>9.0} {:>9.0} {:>8}",
            s.name,
            s.backend,
            s.pid,
            state,
            s.restarts,
            s.rate_hz,
            s.processing_p50_us,
            s.processing_p99_us,
            s.dropped
        );
    }
    let events: Vec<&String> = stages
        .iter()
        .filter_map(|s| s.last_event.as_ref())
        .filter(|e| !e.is_empty() && !e.contains(": started `"))
        .collect();
    if !events.is_empty() {
        let _ = writeln!(out, "last supervision events:");
        for e in events {
            let _ = writeln!(out, "  {e}");
        }
    }
    out
}
