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
    /// Pipelines run side by side, the episodes split between them (at least 1).
    pub jobs: usize,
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
    /// Execution, in a world with physics: the tool reached the target as the region rule
    /// wants, but what it did there did not work (a pull slipped off, a push did not press
    /// far enough).
    Slip,
}

impl FailureCategory {
    /// Every category, perception's first.
    pub const ALL: [FailureCategory; 8] = [
        FailureCategory::Misdetection,
        FailureCategory::TrackLost,
        FailureCategory::BadDepth,
        FailureCategory::Imprecise,
        FailureCategory::JointLimit,
        FailureCategory::Timeout,
        FailureCategory::Collision,
        FailureCategory::Slip,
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
            FailureCategory::Slip => "slip",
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
    categorize_outcome(task, failure_reason, judgement, detector, None)
}

/// [`categorize`] in a world with physics: a failed outcome whose geometry the region rule
/// accepted (a grasp's when its pull began) is a slip; otherwise the region rule's verdict
/// says where the tool went, even where the servo felt the grasp go (a grasp the rule
/// rejects was not on the target to slip from).
pub fn categorize_outcome(
    task: TaskFamily,
    failure_reason: &str,
    judgement: &str,
    detector: Option<&DetectorHits>,
    outcome: Option<&crate::result::PhysicalOutcome>,
) -> FailureCategory {
    let judgement = outcome.map_or(judgement, |o| o.region_judgement.as_str());
    let semantic_miss = detector.is_some_and(|d| d.hits * 2 < d.frames);
    // "imprecise": the servo finished, the truth judged the end a failure.
    let finished = failure_reason.starts_with("imprecise");
    // The servo's own word for a grasp that slipped during the opening.
    let lost_grasp = failure_reason.starts_with("opening lost the grasp");
    let slip = match outcome {
        Some(o) => o.region_success && (finished || lost_grasp),
        None => lost_grasp,
    };
    if slip {
        FailureCategory::Slip
    } else if failure_reason.contains("joint limit") {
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
    /// In a world where the target moves: what it did.
    pub outcome: Option<crate::result::PhysicalOutcome>,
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
        // The oracle is given the truth: what the detector boxed meanwhile is not its failure.
        let detector = r.detector.as_ref().filter(|_| r.method != Method::Oracle);
        let failure_category = r.failure_reason.as_deref().map(|reason| {
            categorize_outcome(r.task, reason, &r.judgement, detector, r.outcome.as_ref())
        });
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
            outcome: r.outcome.clone(),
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
    /// The simulated world the episodes ran in.
    pub world: Option<svm_supervisor::World>,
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
    /// Pipelines run side by side (`--jobs`, at most one per episode).
    pub jobs: usize,
    /// Episodes finished per wall-clock minute, all pipelines together.
    pub episodes_per_minute: f64,
    /// CPU seconds (user + system) of every stage process of every pipeline.
    pub stage_cpu_s: f64,
    /// CPU seconds of the evaluator itself (its observers and supervisors).
    pub evaluator_cpu_s: f64,
    /// Cores each pipeline's stages kept busy on average: `stage_cpu_s / wall_s / jobs`.
    pub cores_per_pipeline: f64,
    /// Pipelines started: one per job, plus one for each time a stage failed for good (the
    /// supervisor gave up on it) and was replaced before the next episode.
    pub pipelines_started: u32,
    /// Wall-clock seconds of the first pipeline's start-up (before the first episode).
    pub startup_s: f64,
    /// One entry per episode.
    pub entries: Vec<EvalEntry>,
}

/// One episode of the evaluation's grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PlannedEpisode {
    /// The task family.
    pub task: TaskFamily,
    /// The method.
    pub method: Method,
    /// The scene's seed.
    pub seed: u64,
}

/// Every episode of the grid, in the table's order: task by task, method by method, seed by
/// seed. The same list whatever the number of jobs.
pub fn plan(opts: &EvalOptions) -> Vec<PlannedEpisode> {
    let mut planned = Vec::new();
    for &task in &opts.tasks {
        for &method in &opts.methods {
            for i in 0..opts.episodes {
                planned.push(PlannedEpisode {
                    task,
                    method,
                    seed: opts.seed + i,
                });
            }
        }
    }
    planned
}

/// Which episodes (indices into the plan) each of `jobs` pipelines runs: round robin, so that
/// every job gets a share of every task and method (and of the slow ones).
pub fn split(planned: usize, jobs: usize) -> Vec<Vec<usize>> {
    let jobs = jobs.clamp(1, planned.max(1));
    (0..jobs)
        .map(|job| (job..planned).step_by(jobs).collect())
        .collect()
}

/// What a job tells the evaluation's thread.
enum JobEvent {
    /// Its pipeline runs (after this many seconds).
    Started(f64),
    /// Episode `index` of the plan ended.
    Episode(usize, Box<EvalEntry>),
    /// It stopped: its pipelines, and whether it ran everything.
    Finished(u32, Result<()>),
}

/// CPU seconds (user + system) of this process and of its children that have been waited
/// for, from `getrusage`.
fn cpu_seconds_of(who: libc::c_int) -> f64 {
    // SAFETY: an all-zero rusage is a valid value of the plain C struct.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: `usage` is valid and writable; RUSAGE_SELF and RUSAGE_CHILDREN exist on Linux.
    if unsafe { libc::getrusage(who, &mut usage) } != 0 {
        return f64::NAN;
    }
    let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 / 1e6;
    s(usage.ru_utime) + s(usage.ru_stime)
}

/// Runs the episodes of `indices` on one pipeline of its own (private prefix and domain),
/// until done or `abort` is set.
fn run_job(
    opts: &EvalOptions,
    planned: &[PlannedEpisode],
    indices: &[usize],
    abort: &std::sync::atomic::AtomicBool,
    events: &crossbeam_channel::Sender<JobEvent>,
) -> (u32, Result<()>) {
    use std::sync::atomic::Ordering;
    let Some(first) = indices.first().map(|&i| planned[i]) else {
        return (0, Ok(()));
    };
    let pictures = opts.out.join("pictures");
    let started = Instant::now();
    // The pipeline starts in the scene of its first episode.
    let mut runner = match EpisodeRunner::start(&RunnerOptions {
        config: opts.config.clone(),
        backends: opts.backends.clone(),
        scenes: opts.scenes.clone(),
        task: first.task,
        seed: first.seed,
        log_stages: svm_supervisor::StageLogs::Quiet,
        viewer: None,
    }) {
        Ok(runner) => runner,
        Err(e) => return (0, Err(e)),
    };
    let _ = events.send(JobEvent::Started(started.elapsed().as_secs_f64()));
    for &index in indices {
        if abort.load(Ordering::Relaxed) {
            break;
        }
        let PlannedEpisode { task, method, seed } = planned[index];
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
            .with_context(|| format!("{task} {} seed {seed}", method.name()));
        let result = match result {
            Ok(result) => result,
            Err(e) => return (runner.pipelines_started(), Err(e)),
        };
        let entry = EvalEntry::from_result(&result, episode_started.elapsed().as_secs_f64());
        if result.success {
            // Pictures are kept for failed episodes only.
            let _ = std::fs::remove_file(&result.picture);
        }
        let _ = events.send(JobEvent::Episode(index, Box::new(entry)));
    }
    // The pipeline stops here, in this thread, so that its stages are waited for (their CPU
    // time counted) before the job reports.
    let pipelines = runner.pipelines_started();
    drop(runner);
    (pipelines, Ok(()))
}

/// Runs every episode on `opts.jobs` pipelines side by side (each in its own iceoryx2 domain
/// and service prefix, the episodes split round robin), printing a progress line per episode
/// to stderr. The entries come back in the plan's order whatever the number of jobs.
pub fn run(opts: &EvalOptions) -> Result<EvalReport> {
    use std::sync::atomic::{AtomicBool, Ordering};
    let pictures = opts.out.join("pictures");
    std::fs::create_dir_all(&pictures)
        .with_context(|| format!("cannot create {}", pictures.display()))?;
    let planned = plan(opts);
    let total = planned.len();
    if total == 0 {
        anyhow::bail!("nothing to evaluate: no task, no method or no episode");
    }
    let shares = split(total, opts.jobs);
    let jobs = shares.len();
    let started = Instant::now();
    let (self_cpu_before, children_cpu_before) = (
        cpu_seconds_of(libc::RUSAGE_SELF),
        cpu_seconds_of(libc::RUSAGE_CHILDREN),
    );
    let abort = AtomicBool::new(false);
    let (sender, events) = crossbeam_channel::unbounded();
    let mut entries: Vec<Option<EvalEntry>> = vec![None; total];
    let mut startup_s = f64::NAN;
    let mut pipelines_started = 0;
    let mut first_error = None;
    std::thread::scope(|scope| {
        for share in &shares {
            let sender = sender.clone();
            let (planned, abort) = (&planned, &abort);
            scope.spawn(move || {
                let (pipelines, outcome) = run_job(opts, planned, share, abort, &sender);
                let _ = sender.send(JobEvent::Finished(pipelines, outcome));
            });
        }
        drop(sender);
        let (mut done, mut finished) = (0, 0);
        while finished < jobs {
            let Ok(event) = events.recv() else { break };
            match event {
                JobEvent::Started(s) => {
                    if startup_s.is_nan() {
                        startup_s = s;
                        eprintln!(
                            "pipeline running ({s:.1} s to start); {total} episodes on {jobs} pipeline{}",
                            if jobs == 1 { "" } else { "s" }
                        );
                    }
                }
                JobEvent::Episode(index, entry) => {
                    done += 1;
                    let elapsed = started.elapsed().as_secs_f64();
                    let eta = elapsed / done as f64 * (total - done) as f64;
                    // Where the target moves, what it did; elsewhere the judged point's error.
                    let measure = if entry.outcome.is_some() {
                        entry.judgement.clone()
                    } else {
                        format!("{:.1} mm", 1e3 * entry.final_error_m)
                    };
                    eprintln!(
                        "[{done}/{total}] {} {} seed {}: {} ({measure}) | {} elapsed, ETA {}",
                        entry.task,
                        entry.method.name(),
                        entry.seed,
                        match &entry.failure_reason {
                            None => "success".to_string(),
                            Some(r) => format!("failed: {r}"),
                        },
                        clock(elapsed),
                        clock(eta)
                    );
                    entries[index] = Some(*entry);
                }
                JobEvent::Finished(pipelines, outcome) => {
                    finished += 1;
                    pipelines_started += pipelines;
                    if let Err(e) = outcome {
                        // One failed job ends the evaluation: the others stop after their
                        // current episode.
                        abort.store(true, Ordering::Relaxed);
                        first_error.get_or_insert(e);
                    }
                }
            }
        }
    });
    if let Some(e) = first_error {
        return Err(e);
    }
    let entries: Vec<EvalEntry> = entries.into_iter().flatten().collect();
    if entries.len() != total {
        anyhow::bail!(
            "{} of {total} episodes reported no result",
            total - entries.len()
        );
    }
    let wall_s = started.elapsed().as_secs_f64();
    let mean_episode_s =
        entries.iter().map(|e| e.wall_s).sum::<f64>() / entries.len().max(1) as f64;
    let stage_cpu_s = cpu_seconds_of(libc::RUSAGE_CHILDREN) - children_cpu_before;
    let evaluator_cpu_s = cpu_seconds_of(libc::RUSAGE_SELF) - self_cpu_before;
    Ok(EvalReport {
        world: svm_supervisor::PipelineConfig::load(&opts.config)?.world(),
        tasks: opts.tasks.clone(),
        methods: opts.methods.clone(),
        episodes_per_cell: opts.episodes,
        first_seed: opts.seed,
        scenes: opts.scenes.clone(),
        backends: opts.backends.iter().map(ToString::to_string).collect(),
        wall_s,
        speed: 1.0,
        mean_episode_s,
        jobs,
        episodes_per_minute: 60.0 * total as f64 / wall_s.max(1e-9),
        stage_cpu_s,
        evaluator_cpu_s,
        cores_per_pipeline: stage_cpu_s / wall_s.max(1e-9) / jobs as f64,
        pipelines_started,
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
    let mut s = report
        .world
        .map_or(String::new(), |w| format!("World: {w}.\n\n"));
    if !report.backends.is_empty() {
        s.push_str(&format!(
            "Stages on other backends than the config's: {}.\n\n",
            report.backends.join(", ")
        ));
    }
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
        "\n{} episodes per cell ({seeds}), scenes {}; {:.0} s in all ({:.1} s per episode, {:.1} episodes a minute) on {}, the simulator at {:.0}× real time; the stages used {:.2} cores per pipeline.\n",
        report.episodes_per_cell,
        report
            .scenes
            .as_deref()
            .map_or("default".to_string(), |p| p.display().to_string()),
        report.wall_s,
        report.mean_episode_s,
        report.episodes_per_minute,
        match (report.jobs, report.pipelines_started) {
            (1, 1) => "one running pipeline (the scene reset between episodes)".to_string(),
            (1, n) => format!("{n} pipelines (a stage failed for good and its pipeline was replaced)"),
            (jobs, n) if n as usize == jobs => format!("{jobs} pipelines side by side (`--jobs {jobs}`, the scene reset between episodes)"),
            (jobs, n) => format!("{jobs} pipelines side by side, {n} started (a stage failed for good and its pipeline was replaced)"),
        },
        report.speed,
        report.cores_per_pipeline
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

    fn grid(episodes: u64, jobs: usize) -> EvalOptions {
        EvalOptions {
            config: PathBuf::from("config/sim.toml"),
            backends: Vec::new(),
            scenes: None,
            tasks: vec![TaskFamily::KnobCabinet, TaskFamily::LightButton],
            methods: vec![Method::Svm, Method::OpenLoop],
            episodes,
            seed: 40,
            out: PathBuf::from("out"),
            timeout_s: 10.0,
            jobs,
        }
    }

    #[test]
    fn the_plan_is_task_by_method_by_seed() {
        let planned = plan(&grid(3, 1));
        assert_eq!(planned.len(), 2 * 2 * 3);
        assert_eq!(
            planned[0],
            PlannedEpisode {
                task: TaskFamily::KnobCabinet,
                method: Method::Svm,
                seed: 40
            }
        );
        assert_eq!(planned[2].seed, 42);
        assert_eq!(planned[3].method, Method::OpenLoop);
        assert_eq!(planned[6].task, TaskFamily::LightButton);
        // The plan does not depend on the number of jobs.
        assert_eq!(plan(&grid(3, 4)), planned);
    }

    #[test]
    fn every_episode_goes_to_exactly_one_job_and_no_job_is_empty() {
        for (total, jobs) in [(12, 1), (12, 2), (12, 5), (3, 8), (1, 2)] {
            let shares = split(total, jobs);
            assert_eq!(shares.len(), jobs.min(total), "{total} on {jobs}");
            assert!(shares.iter().all(|s| !s.is_empty()));
            let mut all: Vec<usize> = shares.concat();
            all.sort_unstable();
            assert_eq!(all, (0..total).collect::<Vec<_>>(), "{total} on {jobs}");
            // Round robin: shares differ by at most one episode.
            let sizes: Vec<usize> = shares.iter().map(Vec::len).collect();
            assert!(sizes.iter().max().unwrap() - sizes.iter().min().unwrap() <= 1);
        }
        assert_eq!(split(5, 2), vec![vec![0, 2, 4], vec![1, 3]]);
    }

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
            outcome: None,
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
    fn a_physical_failure_where_the_region_rule_held_is_a_slip() {
        let outcome = |region_success| crate::result::PhysicalOutcome {
            kind: svm_sim::scene::ArticulationKind::Door,
            position: 0.2,
            peak: 0.3,
            success_at: 1.05,
            unit: "rad",
            region_success,
            region_judgement: if region_success {
                "the fingertips close behind the knob".into()
            } else {
                "pushed a Static object, not the target".into()
            },
        };
        let c = |reason, o| {
            categorize_outcome(
                TaskFamily::KnobCabinet,
                reason,
                "door opening 11.5° (60.0° needed): not far enough",
                None,
                Some(&o),
            )
        };
        assert_eq!(
            c("imprecise: door opening", outcome(true)),
            FailureCategory::Slip
        );
        assert_eq!(
            c("imprecise: door opening", outcome(false)),
            FailureCategory::Collision,
            "the region rule's verdict says where the tool went"
        );
        assert_eq!(
            c("timeout: the servo reported no end", outcome(true)),
            FailureCategory::Timeout
        );
        let lost = "opening lost the grasp: the gripper closed on nothing";
        assert_eq!(c(lost, outcome(true)), FailureCategory::Slip);
        assert_eq!(
            c(lost, outcome(false)),
            FailureCategory::Collision,
            "felt going, but the rule says it never held the target"
        );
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
