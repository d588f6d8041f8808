//! `svm bench swap`: what a hot swap and a restart cost the running pipeline. Episodes of a
//! clicked-target task, each with one event one second into the servo phase — nothing (the
//! reference window), a hot swap of the inpainter and of the perception stage, and a
//! `kill -9` restart of each — and, over the three seconds after it, the longest gap in
//! `perception/pixel` and in `robot/command`, and the servo's missed control periods.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde::Serialize;

use shm_types::TaskFamily;
use svm_eval::{run_episode, EpisodeOptions, Fault, Method};
use svm_supervisor::{StageLogs, SupervisorEvent};

/// One row of `swap.json`.
#[derive(Clone, Debug, Serialize)]
pub struct SwapRow {
    /// What happened (`none (reference window)`, `swap inpainter …`).
    pub event: String,
    /// The `--fault` that made it happen.
    pub fault: String,
    /// The longest gap in `perception/pixel` in the 3 s after it (ms).
    pub pixel_gap_ms: f64,
    /// The longest gap in `robot/command` in those 3 s (ms).
    pub command_gap_ms: f64,
    /// The servo's missed control periods in those 3 s.
    pub missed_periods: u64,
    /// Swaps: the time with no instance publishing, from the supervisor.
    pub handover_ms: Option<f64>,
    /// The episode's success, judged from truth.
    pub success: bool,
    /// The fault's outcome (the swap's answer, or `injected`).
    pub outcome: String,
}

/// The events measured, as faults 1 s into the servo phase.
pub const EVENTS: [(&str, &str); 5] = [
    ("none (reference window)", "mark:servo@1.0"),
    (
        "swap inpainter reproject → passthrough",
        "swap:inpainter=passthrough@1.0",
    ),
    (
        "swap perception detector:onnx → tracker:klt",
        "swap:perception=tracker:klt@1.0",
    ),
    ("restart inpainter (kill -9)", "kill:inpainter@1.0"),
    ("restart perception (kill -9)", "kill:perception@1.0"),
];

/// Runs one episode per event.
pub fn run(config: &Path, task: TaskFamily, seed: u64) -> Result<Vec<SwapRow>> {
    let pictures = std::env::temp_dir().join(format!("svm-bench-swap-{}", std::process::id()));
    let mut rows = Vec::new();
    for (event, fault) in EVENTS {
        let parsed: Fault = fault.parse().map_err(|e: String| anyhow::anyhow!(e))?;
        let options = EpisodeOptions {
            config: config.to_path_buf(),
            backends: Vec::new(),
            scenes: None,
            task,
            seed,
            method: Method::Svm,
            out: pictures.clone(),
            timeout_s: 90.0,
            log_stages: StageLogs::Quiet,
            faults: vec![parsed],
            record: None,
            telemetry: false,
            viewer: None,
        };
        let result = run_episode(&options).with_context(|| format!("episode with {fault}"))?;
        let record = result.faults.first().cloned().unwrap_or_default();
        let handover_ms = result.supervision.iter().find_map(|e| match e {
            SupervisorEvent::Swapped { handover_ms, .. } => Some(*handover_ms),
            _ => None,
        });
        eprintln!(
            "{event}: pixel gap {:.0} ms, command gap {:.1} ms, {} missed periods, {}",
            record.pixel_gap_ms,
            record.command_gap_ms,
            record.missed_periods,
            if result.success { "success" } else { "failure" }
        );
        rows.push(SwapRow {
            event: event.to_string(),
            fault: fault.to_string(),
            pixel_gap_ms: record.pixel_gap_ms,
            command_gap_ms: record.command_gap_ms,
            missed_periods: record.missed_periods,
            handover_ms,
            success: result.success,
            outcome: record.outcome,
        });
    }
    let _ = std::fs::remove_dir_all(&pictures);
    Ok(rows)
}

/// The table printed on stdout.
pub fn markdown(rows: &[SwapRow], task: &str, seed: u64) -> String {
    let mut out = format!(
        "svm bench swap — {task}, seed {seed}; each event 1 s into the servo phase, measured over the 3 s after it\n\n| event | longest perception/pixel gap | longest robot/command gap | missed servo periods | hand-over (no publisher) | episode |\n|---|---|---|---|---|---|\n"
    );
    for r in rows {
        out.push_str(&format!(
            "| {} | {:.0} ms | {:.1} ms | {} | {} | {} |\n",
            r.event,
            r.pixel_gap_ms,
            r.command_gap_ms,
            r.missed_periods,
            r.handover_ms
                .map_or("—".to_string(), |h| format!("{h:.1} ms")),
            if r.success { "success" } else { "failure" }
        ));
    }
    out.push_str(
        "\nA missed period is a gap of more than 1.5 servo periods between consecutive commands (k periods count k − 1).\n",
    );
    out
}

/// Writes `swap.json` into `dir`.
pub fn write_json(dir: &Path, rows: &[SwapRow]) -> Result<PathBuf> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let path = dir.join("swap.json");
    std::fs::write(&path, serde_json::to_string_pretty(rows)?)
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(path)
}
