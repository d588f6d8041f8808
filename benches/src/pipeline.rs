//! `svm bench pipeline`: the full simulated pipeline running a task, measured from the outside
//! through the messages themselves — the servo's commands (their `LatencyTrace` carries the
//! stamps of the frame each acts on), every stage's heartbeat, and each process's CPU time
//! from `/proc`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde::Serialize;
use shm_types::StageHealth;

use svm_eval::stats::{percentile, sorted_finite};
pub use svm_eval::telemetry::{cpu_seconds, Telemetry};

/// p50 / p99 / max of a series.
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct Spread {
    /// Finite values in the series.
    pub n: usize,
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

impl Spread {
    /// The spread of `values` (NaNs and infinities left out).
    pub fn of(values: &[f64]) -> Self {
        let v = sorted_finite(values);
        if v.is_empty() {
            return Self::default();
        }
        Self {
            n: v.len(),
            p50: percentile(&v, 0.5),
            p99: percentile(&v, 0.99),
            max: percentile(&v, 1.0),
        }
    }
}

/// One stage in `pipeline.json`.
#[derive(Clone, Debug, Serialize)]
pub struct StageReport {
    /// The stage's name.
    pub name: String,
    /// Its backend.
    pub backend: String,
    /// Items processed over the measured episodes.
    pub processed: u64,
    /// Items dropped over them.
    pub dropped: u64,
    /// Median processing time of its last heartbeat (ms).
    pub processing_p50_ms: f64,
    /// 99th percentile of it (ms).
    pub processing_p99_ms: f64,
    /// CPU use in percent of one core over the measured window.
    pub cpu_percent: f64,
}

/// `pipeline.json`.
#[derive(Clone, Debug, Serialize)]
pub struct PipelineReport {
    /// The task family measured.
    pub task: String,
    /// Episodes run.
    pub episodes: usize,
    /// Seconds measured (goal to end of each episode, summed).
    pub seconds_measured: f64,
    /// Per stage: processing, drops, CPU.
    pub stages: Vec<StageReport>,
    /// Capture → the first servo command acting on that frame's target (ms).
    pub end_to_end_ms: Spread,
    /// The same, split at each stage's stamp (ms): camera→inpainted, →localized, →lifted,
    /// →commanded.
    pub to_inpainted_ms: Spread,
    /// Inpainted → localized (ms).
    pub to_localized_ms: Spread,
    /// Localized → lifted (ms).
    pub to_lifted_ms: Spread,
    /// Lifted → commanded (ms).
    pub to_commanded_ms: Spread,
    /// Servo command period (ms) and its deviation from the nominal period (ms).
    pub servo_period_ms: Spread,
    /// `abs(period − nominal)` (ms).
    pub servo_jitter_ms: Spread,
    /// The servo's nominal period (ms).
    pub servo_nominal_period_ms: f64,
    /// Periods longer than 1.5 nominal ones.
    pub servo_missed_periods: usize,
    /// Camera frames the perception stage produced a target for, over frames captured.
    pub frames_localized: usize,
    /// Camera frames captured.
    pub frames_captured: u64,
}

/// Accumulates the telemetry of several episodes.
#[derive(Default)]
pub struct PipelineAggregate {
    e2e: Vec<f64>,
    inpainted: Vec<f64>,
    localized: Vec<f64>,
    lifted: Vec<f64>,
    commanded: Vec<f64>,
    periods: Vec<f64>,
    health: Vec<(String, StageHealth)>,
    cpu_s: Vec<(String, f64)>,
    seconds: f64,
    episodes: usize,
    frames_captured: u64,
    /// Each episode's last bridge link report (a pipeline with a bridge stage).
    bridge: Vec<shm_types::BridgeLink>,
}

const NOMINAL_PERIOD_MS: f64 = 10.0;

impl PipelineAggregate {
    /// Adds one episode's telemetry.
    pub fn add(&mut self, t: &Telemetry) {
        self.episodes += 1;
        self.bridge.extend(t.bridge);
        self.seconds += t.window_s;
        let ms = |a: u64, b: u64| (b as f64 - a as f64) * 1e-6;
        let mut seen = std::collections::BTreeSet::new();
        for c in &t.commands {
            let tr = c.trace;
            if tr.capture_ns == 0 || tr.lifted_ns == 0 || !seen.insert(tr.capture_ns) {
                continue;
            }
            self.e2e.push(ms(tr.capture_ns, tr.commanded_ns));
            self.inpainted.push(ms(tr.capture_ns, tr.inpainted_ns));
            self.localized.push(ms(tr.inpainted_ns, tr.localized_ns));
            self.lifted.push(ms(tr.localized_ns, tr.lifted_ns));
            self.commanded.push(ms(tr.lifted_ns, tr.commanded_ns));
        }
        for w in t.commands.windows(2) {
            self.periods.push(ms(w[0].stamp_ns, w[1].stamp_ns));
        }
        for (name, h) in &t.health {
            match self.health.iter_mut().find(|(n, _)| n == name) {
                Some((_, old)) => {
                    // Counters add up over episodes; processing times keep the latest window.
                    let (processed, dropped) =
                        (old.processed + h.processed, old.dropped + h.dropped);
                    *old = *h;
                    old.processed = processed;
                    old.dropped = dropped;
                }
                None => self.health.push((name.clone(), *h)),
            }
            if name == "camera" {
                self.frames_captured += h.processed;
            }
        }
        for (name, s) in &t.cpu_s {
            match self.cpu_s.iter_mut().find(|(n, _)| n == name) {
                Some((_, old)) => *old += s,
                None => self.cpu_s.push((name.clone(), *s)),
            }
        }
    }

    /// Each episode's last bridge link report.
    pub fn bridge_links(&self) -> &[shm_types::BridgeLink] {
        &self.bridge
    }

    /// Seconds measured so far.
    pub fn seconds(&self) -> f64 {
        self.seconds
    }

    /// The report over every episode added, for `task`.
    pub fn report(&self, task: &str) -> PipelineReport {
        let stages = self
            .health
            .iter()
            .map(|(name, h)| StageReport {
                name: name.clone(),
                backend: h.backend.as_str().to_string(),
                processed: h.processed,
                dropped: h.dropped,
                processing_p50_ms: h.processing_p50_us as f64 / 1e3,
                processing_p99_ms: h.processing_p99_us as f64 / 1e3,
                cpu_percent: self
                    .cpu_s
                    .iter()
                    .find(|(n, _)| n == name)
                    .map_or(f64::NAN, |(_, s)| 100.0 * s / self.seconds.max(1e-9)),
            })
            .collect();
        let jitter: Vec<f64> = self
            .periods
            .iter()
            .map(|p| (p - NOMINAL_PERIOD_MS).abs())
            .collect();
        PipelineReport {
            task: task.to_string(),
            episodes: self.episodes,
            seconds_measured: self.seconds,
            stages,
            end_to_end_ms: Spread::of(&self.e2e),
            to_inpainted_ms: Spread::of(&self.inpainted),
            to_localized_ms: Spread::of(&self.localized),
            to_lifted_ms: Spread::of(&self.lifted),
            to_commanded_ms: Spread::of(&self.commanded),
            servo_period_ms: Spread::of(&self.periods),
            servo_jitter_ms: Spread::of(&jitter),
            servo_nominal_period_ms: NOMINAL_PERIOD_MS,
            servo_missed_periods: self
                .periods
                .iter()
                .filter(|&&p| p > 1.5 * NOMINAL_PERIOD_MS)
                .count(),
            frames_localized: self.e2e.len(),
            frames_captured: self.frames_captured,
        }
    }

    /// The CDF plots: end-to-end latency with its parts, and the servo period.
    pub fn plots(&self, dir: &Path) -> Result<Vec<PathBuf>> {
        let latency = crate::plots::cdf(
            dir,
            "pipeline_latency.png",
            "capture → command latency per frame (CDF)",
            "ms",
            &[
                ("end to end".into(), self.e2e.clone()),
                ("camera → inpainted".into(), self.inpainted.clone()),
                ("inpainted → localized".into(), self.localized.clone()),
                ("localized → lifted".into(), self.lifted.clone()),
                ("lifted → commanded".into(), self.commanded.clone()),
            ],
        )?;
        let period = crate::plots::cdf(
            dir,
            "servo_period.png",
            "servo command period (CDF; nominal 10 ms)",
            "ms",
            &[("period".into(), self.periods.clone())],
        )?;
        Ok(vec![latency, period])
    }
}

/// The Markdown summary.
pub fn markdown(r: &PipelineReport) -> String {
    let mut s = format!(
        "pipeline `{}`: {} episode(s), {:.1} s measured\n\n| stage | backend | processed | dropped | p50 ms | p99 ms | CPU % |\n|---|---|---:|---:|---:|---:|---:|\n",
        r.task, r.episodes, r.seconds_measured
    );
    for st in &r.stages {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {:.2} | {:.2} | {:.0} |\n",
            st.name,
            st.backend,
            st.processed,
            st.dropped,
            st.processing_p50_ms,
            st.processing_p99_ms,
            st.cpu_percent
        ));
    }
    s.push_str("\n| latency (ms) | n | p50 | p99 | max |\n|---|---:|---:|---:|---:|\n");
    for (name, sp) in [
        ("capture → command (end to end)", r.end_to_end_ms),
        ("capture → inpainted", r.to_inpainted_ms),
        ("inpainted → localized", r.to_localized_ms),
        ("localized → lifted", r.to_lifted_ms),
        ("lifted → commanded", r.to_commanded_ms),
        ("servo period", r.servo_period_ms),
        ("servo jitter |period − 10 ms|", r.servo_jitter_ms),
    ] {
        s.push_str(&format!(
            "| {name} | {} | {:.2} | {:.2} | {:.2} |\n",
            sp.n, sp.p50, sp.p99, sp.max
        ));
    }
    s.push_str(&format!(
        "\nservo missed periods (> 15 ms): {}; frames localized / captured: {} / {}\n",
        r.servo_missed_periods, r.frames_localized, r.frames_captured
    ));
    s
}

/// Writes `pipeline.json` into `dir`.
pub fn write_json(dir: &Path, report: &PipelineReport) -> Result<PathBuf> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let path = dir.join("pipeline.json");
    std::fs::write(&path, serde_json::to_string_pretty(report)?)
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(path)
}

/// What `svm bench pipeline` runs.
pub struct Measure {
    /// The task family.
    pub family: shm_types::TaskFamily,
    /// The first episode's seed.
    pub seed: u64,
    /// Seconds of episodes to measure.
    pub seconds: f64,
    /// The viewer stage too, logging there.
    pub viewer: Option<svm_eval::viewer::ViewerSink>,
    /// Stages on other backends or settings than the config says (`svm bench bridge`: the
    /// camera's rate, the bridge's port).
    pub backends: Vec<svm_supervisor::BackendChoice>,
}

/// Runs `svm run` episodes of `what.family` (seeds from `what.seed`) back to back until `what.seconds` of
/// episodes are measured; with `out`, writes `pipeline.json` and the plots there.
pub fn measure(config: &Path, what: &Measure, out: Option<&Path>) -> Result<PipelineReport> {
    Ok(measure_aggregate(config, what, out)?.1)
}

/// [`measure`], with the aggregate the report was made of.
pub fn measure_aggregate(
    config: &Path,
    what: &Measure,
    out: Option<&Path>,
) -> Result<(PipelineAggregate, PipelineReport)> {
    let Measure {
        family,
        seed,
        seconds,
        ..
    } = *what;
    let pictures = std::env::temp_dir().join(format!("svm-bench-pipeline-{}", std::process::id()));
    let mut aggregate = PipelineAggregate::default();
    let mut next_seed = seed;
    while aggregate.seconds() < seconds {
        let options = svm_eval::EpisodeOptions {
            config: config.to_path_buf(),
            backends: what.backends.clone(),
            scenes: None,
            task: family,
            seed: next_seed,
            method: svm_eval::Method::Svm,
            out: pictures.clone(),
            timeout_s: 90.0,
            log_stages: svm_supervisor::StageLogs::Quiet,
            faults: Vec::new(),
            record: None,
            telemetry: true,
            viewer: what.viewer.clone(),
        };
        let result = svm_eval::run_episode(&options)?;
        eprintln!(
            "seed {next_seed}: {} in {:.1} s ({:.0} of {seconds:.0} s measured)",
            if result.success { "success" } else { "failure" },
            result.duration_s,
            aggregate.seconds() + result.telemetry.as_ref().map_or(0.0, |t| t.window_s)
        );
        if let Some(t) = &result.telemetry {
            aggregate.add(t);
        }
        next_seed += 1;
    }
    let _ = std::fs::remove_dir_all(&pictures);
    let report = aggregate.report(family.name());
    if let Some(dir) = out {
        let json = write_json(dir, &report)?;
        let plots = aggregate.plots(dir)?;
        println!(
            "wrote {} and {}",
            json.display(),
            plots
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    Ok((aggregate, report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_types::RobotCommand;

    fn command(stamp_ms: f64, capture_ms: f64) -> RobotCommand {
        let ns = |ms: f64| (ms * 1e6) as u64;
        let mut c = RobotCommand {
            stamp_ns: ns(stamp_ms),
            ..RobotCommand::default()
        };
        c.trace.capture_ns = ns(capture_ms);
        c.trace.inpainted_ns = ns(capture_ms + 5.0);
        c.trace.localized_ns = ns(capture_ms + 20.0);
        c.trace.lifted_ns = ns(capture_ms + 21.0);
        c.trace.commanded_ns = ns(stamp_ms);
        c
    }

    #[test]
    fn latencies_count_each_frame_once_and_periods_find_missed_ticks() {
        // Commands every 10 ms, one late tick (25 ms); a new frame every 5 commands.
        let mut stamps: Vec<f64> = (0..10).map(|i| 1000.0 + 10.0 * i as f64).collect();
        stamps.push(1000.0 + 90.0 + 25.0);
        let commands: Vec<RobotCommand> = stamps
            .iter()
            .enumerate()
            .map(|(i, &s)| command(s, 970.0 + 50.0 * (i / 5) as f64))
            .collect();
        let mut agg = PipelineAggregate::default();
        agg.add(&Telemetry {
            commands,
            window_s: 1.0,
            ..Telemetry::default()
        });
        let r = agg.report("test");
        assert_eq!(r.end_to_end_ms.n, 3, "three frames");
        assert!(
            (r.end_to_end_ms.p50 - 30.0).abs() < 1e-6,
            "{:?}",
            r.end_to_end_ms
        );
        assert!((r.to_localized_ms.p50 - 15.0).abs() < 1e-6);
        assert_eq!(r.servo_missed_periods, 1);
        assert!((r.servo_period_ms.max - 25.0).abs() < 1e-6);
        assert!((r.servo_period_ms.p50 - 10.0).abs() < 1e-6);
    }
}
