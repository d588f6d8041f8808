//! `svm eval budget`: the error budget. One method (open loop by default) with every
//! imperfection of the scene file, with none, and with each one alone — the success rate and
//! median final error of each row say which error source limits the method (docs/results.md).
//!
//! Also where `--imperfections none` and `--imperfection KEY=VALUE` become a scene file: the
//! overridden spec is written next to the results and handed to every stage as `--scenes`, so
//! the robot, the camera and the evaluator all simulate the same world.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use serde::Serialize;
use shm_types::TaskFamily;
use svm_sim::spec::{ImperfectionOverrides, ImperfectionSpec};
use svm_sim::SceneSpec;

use crate::result::Method;
use crate::table::{self, EvalOptions, EvalReport};

/// The scene file an episode or evaluation runs with: `scenes` itself without overrides,
/// else the overridden spec written to `dir/scenes.toml`.
pub fn resolved_scenes(
    scenes: Option<&Path>,
    overrides: &ImperfectionOverrides,
    dir: &Path,
) -> Result<Option<PathBuf>> {
    if overrides.is_empty() {
        return Ok(scenes.map(Path::to_path_buf));
    }
    let spec = SceneSpec::load_or_default(scenes)?.with_overrides(overrides)?;
    write_spec(&spec, &dir.join("scenes.toml")).map(Some)
}

fn write_spec(spec: &SceneSpec, path: &Path) -> Result<PathBuf> {
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("cannot create {}", parent.display()))?;
    }
    let text = spec
        .to_toml_string()
        .context("cannot write the scene spec as TOML")?;
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(path.to_path_buf())
}

/// What the error budget runs.
#[derive(Clone, Debug)]
pub struct BudgetOptions {
    /// The pipeline config.
    pub config: PathBuf,
    /// The scene spec whose imperfections are budgeted (`None`: the shipped one).
    pub scenes: Option<PathBuf>,
    /// The task families.
    pub tasks: Vec<TaskFamily>,
    /// The method measured (open loop: the budget of the first estimate).
    pub method: Method,
    /// Episodes per task and row.
    pub episodes: u64,
    /// Episode `i` of every cell uses seed `seed + i`, in every row.
    pub seed: u64,
    /// Only these imperfections get a row of their own (empty: every one that is not zero).
    pub only: Vec<String>,
    /// Where budget.md, budget.json and each row's evaluation go.
    pub out: PathBuf,
    /// Each episode's time limit (s).
    pub timeout_s: f64,
    /// Pipelines run side by side for each row (`--jobs`).
    pub jobs: usize,
}

/// One row of the budget.
#[derive(Clone, Debug, Serialize)]
pub struct BudgetRow {
    /// `all`, `none`, or the one imperfection switched on.
    pub name: String,
    /// The scene file the row ran with.
    pub scenes: PathBuf,
    /// Successes and trials per task, in the options' task order.
    pub per_task: Vec<(TaskFamily, usize, usize)>,
    /// Successes over every task.
    pub successes: usize,
    /// Trials over every task.
    pub trials: usize,
    /// The median final error over every episode (mm).
    pub median_error_mm: f64,
    /// The median final error per task (mm), in the options' task order: a grasp's final
    /// error holds the offset from the face point to where the fingers close, the same in
    /// every row, so a source shows against **none** per family, not in the pooled median.
    pub median_error_mm_per_task: Vec<f64>,
}

/// The error budget.
#[derive(Clone, Debug, Serialize)]
pub struct BudgetReport {
    /// The method measured.
    pub method: Method,
    /// The task families.
    pub tasks: Vec<TaskFamily>,
    /// Episodes per task and row.
    pub episodes: u64,
    /// First seed.
    pub first_seed: u64,
    /// The budgeted scene spec (`None`: the shipped one).
    pub scenes: Option<PathBuf>,
    /// One row per configuration: all, none, then each imperfection alone.
    pub rows: Vec<BudgetRow>,
    /// Wall-clock seconds of the whole budget.
    pub wall_s: f64,
}

/// The rows to run: all, none, then each imperfection (or each of `only`) alone.
pub fn rows(spec: &ImperfectionSpec, only: &[String]) -> Result<Vec<(String, ImperfectionSpec)>> {
    let mut rows = vec![
        ("all".to_string(), spec.clone()),
        ("none".to_string(), ImperfectionSpec::none()),
    ];
    for (key, value) in spec.entries() {
        let wanted = if only.is_empty() {
            value != 0.0
        } else {
            only.iter().any(|k| k == key)
        };
        if wanted {
            rows.push((key.to_string(), spec.only(key)?));
        }
    }
    for key in only {
        if !rows.iter().any(|(name, _)| name == key) {
            spec.only(key)?; // names the unknown key
        }
    }
    Ok(rows)
}

/// Runs every row through the real pipeline (one pipeline per row: the world differs).
pub fn run(opts: &BudgetOptions) -> Result<BudgetReport> {
    let started = Instant::now();
    let spec = SceneSpec::load_or_default(opts.scenes.as_deref())?;
    let rows = rows(&spec.imperfections, &opts.only)?;
    let mut out_rows = Vec::with_capacity(rows.len());
    for (i, (name, imperfections)) in rows.iter().enumerate() {
        eprintln!("budget row {}/{}: {name}", i + 1, rows.len());
        let row_dir = opts.out.join("rows").join(name);
        let row_spec = SceneSpec {
            imperfections: imperfections.clone(),
            ..spec.clone()
        };
        let scenes = write_spec(&row_spec, &row_dir.join("scenes.toml"))?;
        let report = table::run(&EvalOptions {
            config: opts.config.clone(),
            backends: Vec::new(),
            scenes: Some(scenes.clone()),
            tasks: opts.tasks.clone(),
            methods: vec![opts.method],
            episodes: opts.episodes,
            seed: opts.seed,
            out: row_dir.clone(),
            timeout_s: opts.timeout_s,
            jobs: opts.jobs,
        })
        .with_context(|| format!("budget row `{name}`"))?;
        table::write(&report, &row_dir)?;
        out_rows.push(row_of(name, scenes, &report, &opts.tasks));
    }
    Ok(BudgetReport {
        method: opts.method,
        tasks: opts.tasks.clone(),
        episodes: opts.episodes,
        first_seed: opts.seed,
        scenes: opts.scenes.clone(),
        rows: out_rows,
        wall_s: started.elapsed().as_secs_f64(),
    })
}

fn row_of(name: &str, scenes: PathBuf, report: &EvalReport, tasks: &[TaskFamily]) -> BudgetRow {
    let per_task: Vec<(TaskFamily, usize, usize)> = tasks
        .iter()
        .map(|&t| {
            let (ok, n) = table::tally(report.entries.iter().filter(|e| e.task == t));
            (t, ok, n)
        })
        .collect();
    let (successes, trials) = table::tally(report.entries.iter());
    BudgetRow {
        name: name.to_string(),
        scenes,
        per_task,
        successes,
        trials,
        median_error_mm: table::median_error_mm(report.entries.iter()),
        median_error_mm_per_task: tasks
            .iter()
            .map(|&t| table::median_error_mm(report.entries.iter().filter(|e| e.task == t)))
            .collect(),
    }
}

/// The budget as a Markdown table.
pub fn markdown(report: &BudgetReport) -> String {
    let mut s = format!(
        "Error budget of {} ({} episode(s) per task and row, seeds from {}, scenes {}):\n\n",
        report.method.paper_name(),
        report.episodes,
        report.first_seed,
        report
            .scenes
            .as_deref()
            .map_or("default".to_string(), |p| p.display().to_string()),
    );
    s.push_str(&table::task_table_header(
        "imperfections",
        &report.tasks,
        &["total", "median error (mm)"],
    ));
    for row in &report.rows {
        s.push_str(&format!("| {} |", row_label(&row.name)));
        for (_, ok, n) in &row.per_task {
            s.push_str(&format!(" {ok}/{n} |"));
        }
        s.push_str(&format!(
            " {} | {} |\n",
            table::rate_with_interval(row.successes, row.trials),
            table::format_mm(row.median_error_mm)
        ));
    }
    s.push_str("\nMedian final error (mm) per task and row:\n\n");
    s.push_str(&table::task_table_header(
        "imperfections",
        &report.tasks,
        &[],
    ));
    for row in &report.rows {
        s.push_str(&format!("| {} |", row_label(&row.name)));
        for mm in &row.median_error_mm_per_task {
            s.push_str(&format!(" {} |", table::format_mm(*mm)));
        }
        s.push('\n');
    }
    s.push_str(&format!("\n{:.0} s in all.\n", report.wall_s));
    s
}

/// `**all**`, `**none**` or ``only `key` ``.
fn row_label(name: &str) -> String {
    match name {
        "all" | "none" => format!("**{name}**"),
        key => format!("only `{key}`"),
    }
}

/// Writes `budget.md` and `budget.json` into `out`.
pub fn write(report: &BudgetReport, out: &Path) -> Result<()> {
    table::write_report(
        out,
        ("budget.md", &markdown(report)),
        ("budget.json", report),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_all_none_then_each_nonzero_imperfection() {
        let Ok(spec) = SceneSpec::default_spec() else {
            panic!("default spec")
        };
        let Ok(all) = rows(&spec.imperfections, &[]) else {
            panic!("rows")
        };
        let names: Vec<&str> = all.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(&names[..3], ["all", "none", "camera_rotation_deg"]);
        assert_eq!(names.len(), 2 + 24);
        for (name, imperfections) in &all[2..] {
            let on: Vec<&str> = imperfections
                .entries()
                .into_iter()
                .filter(|(_, v)| *v != 0.0)
                .map(|(k, _)| k)
                .collect();
            assert_eq!(on, [name.as_str()]);
        }
        let only = rows(&spec.imperfections, &["arm_sag_per_m".to_string()]).ok();
        assert_eq!(
            only.as_ref().map(|r| r[2].0.as_str()),
            Some("arm_sag_per_m")
        );
        assert_eq!(only.map(|r| r.len()), Some(3));
        assert!(rows(&spec.imperfections, &["nope".to_string()]).is_err());
    }

    #[test]
    fn overrides_become_a_scene_file_and_no_override_keeps_the_given_one() {
        let dir = std::env::temp_dir().join(format!("svm-resolved-{}", std::process::id()));
        let none = ImperfectionOverrides {
            none: true,
            set: vec![("click_noise_px".into(), 1.0)],
        };
        let path = resolved_scenes(None, &none, &dir).ok().flatten();
        let Some(path) = path else {
            panic!("a scene file is written")
        };
        let loaded = SceneSpec::load(&path).ok().map(|s| s.imperfections);
        let expected = ImperfectionSpec {
            click_noise_px: 1.0,
            ..ImperfectionSpec::none()
        };
        assert_eq!(loaded, Some(expected));
        let given = Path::new("config/scenes/v1.toml");
        let kept = resolved_scenes(Some(given), &ImperfectionOverrides::default(), &dir).ok();
        assert_eq!(kept, Some(Some(given.to_path_buf())));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
