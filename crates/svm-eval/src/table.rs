//! `svm eval`: tasks × methods × N seeded episodes through the real multi-process pipeline, as
//! the paper's Table I, with a failure breakdown, one JSON entry per episode and a picture of
//! every failed episode.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use serde::Serialize;
use shm_types::TaskFamily;

use crate::result::{DetectorHits, EpisodeResult, Method, PixelErrors};
use crate::runner::{EpisodeOptions, EpisodeRunner, RunnerOptions};

/// What to evaluate.
#[derive(Clone, Debug)]
pub struct EvalOptions {
    /// The pipeline config.
    pub config: PathBuf,
    /// Stages run on other backends than the config says (`--backend`).
    pub backends: Vec<svm_supervisor::BackendChoice>,
    /// The scene-distribution spec (`None`: the shipped one).
    pub scenes: Option<PathBuf>,
    /// The task families (Table I's columns).
    pub tasks: Vec<TaskFamily>,
    /// The methods (Table I's rows).
    pub methods: Vec<Method>,
    /// Episodes per task and method.
    pub episodes: u64,
    /// Episode `i` of every cell uses seed `seed + i`.
    pub seed: u64,
    /// Where table.md, results.json and pictures/ go.
    pub out: PathBuf,
    /// Each episode's time limit (s).
    pub timeout_s: f64,
}

/// Why an episode failed, in the paper's two groups.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FailureCategory {
    /// Perception: the detector did not find the target, or chose another object.
    Misdetection,
    /// Perception: the tracked (clicked) target was lost.
    TrackLost,
    /// Perception: no valid 3D target when the primitive started.
    BadDepth,
    /// Execution: the tool ended outside the success region.
    Imprecise,
    /// Execution: a joint limit or an obstacle stopped the motion.
    JointLimit,
    /// Execution: the servo did not finish in time.
    Timeout,
    /// Execution: the tool pushed something that is not the target.
    Collision,
}

impl FailureCategory {
    /// Every category, perception's first.
    pub const ALL: [FailureCategory; 7] = [
        FailureCategory::Misdetection,
        FailureCategory::TrackLost,
        FailureCategory::BadDepth,
        FailureCategory::Imprecise,
        FailureCategory::JointLimit,
        FailureCategory::Timeout,
        FailureCategory::Collision,
    ];

    /// The name in the failure table.
    pub fn name(self) -> &'static str {
        match self {
            FailureCategory::Misdetection => "misdetection",
            FailureCategory::TrackLost => "track lost",
            FailureCategory::BadDepth => "bad depth",
            FailureCategory::Imprecise => "imprecise",
            FailureCategory::JointLimit => "joint limit",
            FailureCategory::Timeout => "timeout",
            FailureCategory::Collision => "collision",
        }
    }

    /// `perception` or `execution`, the paper's two groups.
    pub fn group(self) -> &'static str {
        match self {
            FailureCategory::Misdetection
            | FailureCategory::TrackLost
            | FailureCategory::BadDepth => "perception",
            _ => "execution",
        }
    }
}

/// The category of a failed episode, from the servo's reason, the judgement and (semantic
/// tasks) how often the detector's chosen box held the target.
pub fn categorize(
    task: TaskFamily,
    failure_reason: &str,
    judgement: &str,
    detector: Option<&DetectorHits>,
) -> FailureCategory {
    let semantic_miss = detector.is_some_and(|d| d.hits * 2 < d.frames);
    if failure_reason.contains("joint limit") {
        FailureCategory::JointLimit
    } else if failure_reason.starts_with("timeout") {
        FailureCategory::Timeout
    } else if failure_reason.contains("track lost") {
        if task.semantic() {
            FailureCategory::Misdetection
        } else {
            FailureCategory::TrackLost
        }
    } else if failure_reason.contains("no target for the") {
        FailureCategory::BadDepth
    } else if judgement.contains("not the target") {
        if semantic_miss {
            FailureCategory::Misdetection
        } else {
            FailureCategory::Collision
        }
    } else if semantic_miss {
        FailureCategory::Misdetection
    } else {
        FailureCategory::Imprecise
    }
}

/// One episode of the evaluation.
#[derive(Clone, Debug, Serialize)]
pub struct EvalEntry {
    /// The task family.
    pub task: TaskFamily,
    /// The method.
    pub method: Method,
    /// The scene's seed.
    pub seed: u64,
    /// Judged a success from truth.
    pub success: bool,
    /// Why it failed, as the episode said.
    pub failure_reason: Option<String>,
    /// The failure's category.
    pub failure_category: Option<FailureCategory>,
    /// The truth's judgement in words.
    pub judgement: String,
    /// The judged contact's distance to the target (m).
    pub final_error_m: f64,
    /// The judged contact's offset in the target's frame (m).
    pub offset_m: [f64; 3],
    /// From the goal to done or failed (simulated time runs at wall-clock speed).
    pub duration_s: f64,
    /// The whole episode: the scene reset, the goal, the end and the settling after it.
    pub wall_s: f64,
    /// Semantic tasks: the detector's outputs.
    pub detector: Option<DetectorHits>,
    /// The pixel target against the true target's projection (px).
    pub pixel_error: Option<PixelErrors>,
    /// The inpainter's frames by how they were painted.
    pub inpainted_frames: crate::result::InpaintedCounts,
    /// The lifted point the primitive began with, minus the true target (m, camera frame).
    pub lifted_error_at_primitive_m: Option<[f64; 3]>,
    /// The true tool point against the target (region u, v, normal; m) when the primitive
    /// began.
    pub tool_offset_at_primitive_m: Option<[f64; 3]>,
    /// The episode picture (failed episodes only).
    pub picture: Option<PathBuf>,
    /// What the supervisor did during the episode (restarts, hangs); empty when nothing
    /// happened.
    pub supervision: Vec<svm_supervisor::SupervisorEvent>,
}

impl EvalEntry {
    fn from_result(r: &EpisodeResult, wall_s: f64) -> Self {
        let failure_category = r
            .failure_reason
            .as_deref()
            .map(|reason| categorize(r.task, reason, &r.judgement, r.detector.as_ref()));
        Self {
            task: r.task,
            method: r.method,
            seed: r.seed,
            success: r.success,
            failure_reason: r.failure_reason.clone(),
            failure_category,
            judgement: r.judgement.clone(),
            final_error_m: r.final_error_m,
            offset_m: r.offset_m,
            duration_s: r.duration_s,
            wall_s,
            detector: r.detector,
            pixel_error: r.pixel_error,
            inpainted_frames: r.inpainted_frames,
            lifted_error_at_primitive_m: r.lifted_error_at_primitive_m,
            tool_offset_at_primitive_m: r.tool_offset_at_primitive_m,
            picture: (!r.success).then(|| r.picture.clone()),
            supervision: r.supervision.clone(),
        }
    }
}

/// The evaluation's report.
#[derive(Clone, Debug, Serialize)]
pub struct EvalReport {
    /// The task families evaluated.
    pub tasks: Vec<TaskFamily>,
    /// The methods evaluated.
    pub methods: Vec<Method>,
    /// Episodes per cell.
    pub episodes_per_cell: u64,
    /// Episode `i` of every cell used seed `first_seed + i`.
    pub first_seed: u64,
    /// The scene-distribution spec (`None`: the shipped one).
    pub scenes: Option<PathBuf>,
    /// Stages run on other backends than the config says (`--backend`).
    pub backends: Vec<String>,
    /// Wall-clock seconds of the whole evaluation.
    pub wall_s: f64,
    /// Simulated seconds per wall-clock second: 1, the robot and camera processes step in real
    /// time (100 Hz, 15 fps) so that the stages run as they would on the robot.
    pub speed: f64,
    /// Mean wall-clock seconds per episode, its scene reset included.
    pub mean_episode_s: f64,
    /// Pipelines started: one for the whole evaluation, plus one for each time a stage
    /// failed for good (the supervisor gave up on it) and was replaced before the next episode.
    pub pipelines_started: u32,
    /// Wall-clock seconds of the first pipeline's start-up (before the first episode).
    pub startup_s: f64,
    /// One entry per episode.
    pub entries: Vec<EvalEntry>,
}

/// Runs every episode, printing a progress line per episode to stderr.
pub fn run(opts: &EvalOptions) -> Result<EvalReport> {
    let pictures = opts.out.join("pictures");
    std::fs::create_dir_all(&pictures)
        .with_context(|| format!("cannot create {}", pictures.display()))?;
    let total = opts.tasks.len() * opts.methods.len() * opts.episodes as usize;
    let started = Instant::now();
    let mut entries = Vec::with_capacity(total);
    let (Some(&first_task), true) = (opts.tasks.first(), total > 0) else {
        anyhow::bail!("nothing to evaluate: no task, no method or no episode");
    };
    // One pipeline for every episode: the simulator resets the scene in between.
    let mut runner = EpisodeRunner::start(&RunnerOptions {
        config: opts.config.clone(),
        backends: opts.backends.clone(),
        scenes: opts.scenes.clone(),
        task: first_task,
        seed: opts.seed,
        log_stages: svm_supervisor::StageLogs::Quiet,
        viewer: None,
    })?;
    let startup_s = started.elapsed().as_secs_f64();
    eprintln!("pipeline running ({startup_s:.1} s to start); {total} episodes");
    for &task in &opts.tasks {
        for &method in &opts.methods {
            for i in 0..opts.episodes {
                let seed = opts.seed + i;
                let episode_started = Instant::now();
                let result = runner
                    .run(&EpisodeOptions {
                        config: opts.config.clone(),
                        backends: opts.backends.clone(),
                        scenes: opts.scenes.clone(),
                        task,
                        seed,
                        method,
                        out: pictures.clone(),
                        timeout_s: opts.timeout_s,
                        log_stages: svm_supervisor::StageLogs::Quiet,
                        faults: Vec::new(),
                        record: None,
                        telemetry: false,
                        viewer: None,
                    })
                    .with_context(|| format!("{task} {} seed {seed}", method.name()))?;
                let entry =
                    EvalEntry::from_result(&result, episode_started.elapsed().as_secs_f64());
                if result.success {
                    // Pictures are kept for failed episodes only.
                    let _ = std::fs::remove_file(&result.picture);
                }
                entries.push(entry);
                let done = entries.len();
                let elapsed = started.elapsed().as_secs_f64();
                let eta = elapsed / done as f64 * (total - done) as f64;
                let last = &entries[done - 1];
                eprintln!(
                    "[{done}/{total}] {task} {} seed {seed}: {} ({:.1} mm) | {} elapsed, ETA {}",
                    method.name(),
                    match &last.failure_reason {
                        None => "success".to_string(),
                        Some(r) => format!("failed: {r}"),
                    },
                    1e3 * last.final_error_m,
                    clock(elapsed),
                    clock(eta)
                );
            }
        }
    }
    let wall_s = started.elapsed().as_secs_f64();
    let mean_episode_s =
        entries.iter().map(|e| e.wall_s).sum::<f64>() / entries.len().max(1) as f64;
    Ok(EvalReport {
        tasks: opts.tasks.clone(),
        methods: opts.methods.clone(),
        episodes_per_cell: opts.episodes,
        first_seed: opts.seed,
        scenes: opts.scenes.clone(),
        backends: opts.backends.iter().map(ToString::to_string).collect(),
        wall_s,
        speed: 1.0,
        mean_episode_s,
        pipelines_started: runner.pipelines_started(),
        startup_s,
        entries,
    })
}

/// Successes and trials of some entries.
pub fn tally<'a>(entries: impl Iterator<Item = &'a EvalEntry>) -> (usize, usize) {
    entries.fold((0, 0), |(ok, n), e| (ok + usize::from(e.success), n + 1))
}

/// `a/b (p %, 95 % CI lo–hi %)`, the Wilson score interval.
pub fn rate_with_interval(successes: usize, trials: usize) -> String {
    let (lo, hi) = crate::stats::wilson_95(successes, trials);
    let pct = 100.0 * successes as f64 / trials.max(1) as f64;
    format!(
        "{successes}/{trials} ({pct:.0} %, 95 % CI {:.0}–{:.0} %)",
        100.0 * lo,
        100.0 * hi
    )
}

/// The median final error (mm) of some entries; NaN when none has one.
pub fn median_error_mm<'a>(entries: impl Iterator<Item = &'a EvalEntry>) -> f64 {
    let errors: Vec<f64> = entries.map(|e| 1e3 * e.final_error_m).collect();
    crate::stats::percentile(&crate::stats::sorted_finite(&errors), 0.5)
}

/// A millimetre figure for a table, `—` when there is none.
pub fn format_mm(mm: f64) -> String {
    if mm.is_finite() {
        format!("{mm:.1}")
    } else {
        "—".into()
    }
}

fn clock(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    format!("{}:{:02}", s / 60, s % 60)
}

/// A Markdown table's header and rule: `first`, a column per task, then `extra` columns.
pub(crate) fn task_table_header(first: &str, tasks: &[TaskFamily], extra: &[&str]) -> String {
    let mut s = format!("| {first} |");
    for t in tasks {
        s.push_str(&format!(" {t} |"));
    }
    for e in extra {
        s.push_str(&format!(" {e} |"));
    }
    s.push_str("\n|---|");
    for _ in 0..tasks.len() + extra.len() {
        s.push_str("---|");
    }
    s.push('\n');
    s
}

/// The table in the paper's layout (methods as rows, tasks as columns, successes/trials) and
/// the failure breakdown, as Markdown.
pub fn markdown(report: &EvalReport) -> String {
    let mut s = if report.backends.is_empty() {
        String::new()
    } else {
        format!(
            "Stages on other backends than the config's: {}.\n\n",
            report.backends.join(", ")
        )
    };
    s.push_str(&task_table_header("method", &report.tasks, &["total"]));
    for &m in &report.methods {
        s.push_str(&format!("| {} |", m.paper_name()));
        let mut all = (0, 0);
        for &t in &report.tasks {
            let (ok, n) = tally(
                report
                    .entries
                    .iter()
                    .filter(|e| e.task == t && e.method == m),
            );
            all.0 += ok;
            all.1 += n;
            s.push_str(&format!(" {ok}/{n} |"));
        }
        s.push_str(&format!(" **{}** |\n", rate_with_interval(all.0, all.1)));
    }
    s.push_str("\nMedian final error (mm) per cell — the judged contact or grasp centre to the target point:\n\n");
    s.push_str(&task_table_header("method", &report.tasks, &[]));
    for &m in &report.methods {
        s.push_str(&format!("| {} |", m.paper_name()));
        for &t in &report.tasks {
            let median = median_error_mm(
                report
                    .entries
                    .iter()
                    .filter(|e| e.task == t && e.method == m),
            );
            s.push_str(&format!(" {} |", format_mm(median)));
        }
        s.push('\n');
    }
    s.push_str("\nFailures by cause:\n\n| method | group | cause | count |\n|---|---|---|---|\n");
    let mut any = false;
    for &m in &report.methods {
        for c in FailureCategory::ALL {
            let n = report
                .entries
                .iter()
                .filter(|e| e.method == m && e.failure_category == Some(c))
                .count();
            if n > 0 {
                any = true;
                s.push_str(&format!(
                    "| {} | {} | {} | {n} |\n",
                    m.paper_name(),
                    c.group(),
                    c.name()
                ));
            }
        }
    }
    if !any {
        s.push_str("| — | — | none | 0 |\n");
    }
    let ambiguous = ambiguous_starts(&report.entries);
    if ambiguous > 0 {
        s.push_str(&format!(
            "\nOf the misdetections, {ambiguous} began from an ambiguous start: another object of the target's label lay nearer the image centre than the target in the true start view (`start_label_margin_px` < 0 in results.json), so the paper's nearest-to-centre rule takes it.\n"
        ));
    }
    let seeds = if report.episodes_per_cell == 1 {
        format!("seed {}", report.first_seed)
    } else {
        format!(
            "seeds {}–{}",
            report.first_seed,
            report.first_seed + report.episodes_per_cell - 1
        )
    };
    s.push_str(&format!(
        "\n{} episodes per cell ({seeds}), scenes {}; {:.0} s in all ({:.1} s per episode) on {}, the simulator at {:.0}× real time.\n",
        report.episodes_per_cell,
        report
            .scenes
            .as_deref()
            .map_or("default".to_string(), |p| p.display().to_string()),
        report.wall_s,
        report.mean_episode_s,
        match report.pipelines_started {
            1 => "one running pipeline (the scene reset between episodes)".to_string(),
            n => format!("{n} pipelines (a stage failed for good and its pipeline was replaced)"),
        },
        report.speed
    ));
    s
}

/// Writes `table.md` and `results.json` into `out`.
pub fn write(report: &EvalReport, out: &Path) -> Result<()> {
    write_report(
        out,
        ("table.md", &markdown(report)),
        ("results.json", report),
    )
}

/// Writes a report's Markdown and JSON files into `out` (created if missing).
pub(crate) fn write_report<T: Serialize>(
    out: &Path,
    (md_name, md): (&str, &str),
    (json_name, value): (&str, &T),
) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let md_path = out.join(md_name);
    std::fs::write(&md_path, md).with_context(|| format!("write {}", md_path.display()))?;
    let json_path = out.join(json_name);
    std::fs::write(&json_path, serde_json::to_string_pretty(value)?)
        .with_context(|| format!("write {}", json_path.display()))?;
    Ok(())
}

/// Misdetections whose goal frame showed another object of the target's label nearer the
/// image centre than the target, in the true camera (the world's, not the pipeline's, fault).
pub fn ambiguous_starts(entries: &[EvalEntry]) -> usize {
    entries
        .iter()
        .filter(|e| e.failure_category == Some(FailureCategory::Misdetection))
        .filter(|e| {
            e.detector
                .and_then(|d| d.start_label_margin_px)
                .is_some_and(|m| m < 0.0)
        })
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_misdetection_from_a_start_where_a_neighbour_lay_nearer_the_centre_is_counted_ambiguous() {
        let entry = |category: Option<FailureCategory>, margin| EvalEntry {
            task: TaskFamily::HandleCabinet,
            method: Method::OpenLoop,
            seed: 1,
            success: category.is_none(),
            failure_reason: None,
            failure_category: category,
            judgement: String::new(),
            final_error_m: 0.1,
            offset_m: [0.0; 3],
            duration_s: 1.0,
            wall_s: 1.0,
            detector: Some(DetectorHits {
                frames: 10,
                detected: 10,
                hits: 0,
                start_label_margin_px: margin,
            }),
            pixel_error: None,
            inpainted_frames: Default::default(),
            lifted_error_at_primitive_m: None,
            tool_offset_at_primitive_m: None,
            picture: None,
            supervision: Vec::new(),
        };
        let miss = Some(FailureCategory::Misdetection);
        let entries = [
            entry(miss, Some(-12.0)), // the neighbour nearer: ambiguous
            entry(miss, Some(110.0)), // the target nearer: the detector's miss
            entry(miss, None),        // no neighbour of the label
            entry(None, Some(-3.0)),  // a success from a near tie
            entry(Some(FailureCategory::Imprecise), Some(-5.0)),
        ];
        assert_eq!(ambiguous_starts(&entries), 1);
    }

    #[test]
    fn failures_fall_into_the_papers_categories() {
        let hits = |hits, frames| DetectorHits {
            frames,
            detected: frames,
            hits,
            start_label_margin_px: None,
        };
        let c = |task, reason, judgement, d: Option<DetectorHits>| {
            categorize(task, reason, judgement, d.as_ref())
        };
        assert_eq!(
            c(
                TaskFamily::LightButton,
                "track lost: no valid target",
                "",
                None
            ),
            FailureCategory::TrackLost
        );
        assert_eq!(
            c(
                TaskFamily::KnobCabinet,
                "track lost: no valid target",
                "",
                Some(hits(0, 40))
            ),
            FailureCategory::Misdetection
        );
        assert_eq!(
            c(
                TaskFamily::BookPush,
                "push blocked: no progress for 2 s (joint limit?)",
                "",
                None
            ),
            FailureCategory::JointLimit
        );
        assert_eq!(
            c(TaskFamily::BookPush, "timeout", "", None),
            FailureCategory::Timeout
        );
        assert_eq!(
            c(TaskFamily::BookPush, "no target for the push", "", None),
            FailureCategory::BadDepth
        );
        assert_eq!(
            c(
                TaskFamily::ToggleSwitch,
                "imprecise: pushed Static solid 3, not the target",
                "pushed Static solid 3, not the target",
                None
            ),
            FailureCategory::Collision
        );
        assert_eq!(
            c(
                TaskFamily::KnobDrawer,
                "imprecise: grasp centre outside the capture region",
                "grasp centre outside the capture region",
                Some(hits(90, 100))
            ),
            FailureCategory::Imprecise
        );
        assert_eq!(
            c(
                TaskFamily::KnobDrawer,
                "imprecise: grasp centre outside the capture region",
                "grasp centre outside the capture region",
                Some(hits(10, 100))
            ),
            FailureCategory::Misdetection
        );
    }
}
