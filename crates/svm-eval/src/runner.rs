//! Episodes on a running pipeline: [`EpisodeRunner`] starts the pipeline once (under a
//! private prefix and domain) and runs episode after episode on it — between two, the
//! simulator starts the next scene (`sim/reset`) instead of the pipeline being started again.

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Result};
use shm_types::{monotonic_ns, SimReset, SupervisedState, TaskFamily};
use svm_kinematics::StretchKinematics;
use svm_sim::{GripperModel, SceneSpec, World};
use svm_supervisor::{Endpoint, ExtraArgs, Pipeline, PipelineConfig, PrivateDomain, StageLogs};

use crate::faults::Fault;
use crate::observer::{drive, EpisodeStart, ServoLimits};
use crate::result::{EpisodeResult, Method};

/// What one episode runs.
#[derive(Clone, Debug)]
pub struct EpisodeOptions {
    /// The pipeline config.
    pub config: PathBuf,
    /// Stages run on other backends than the config says (`--backend`).
    pub backends: Vec<svm_supervisor::BackendChoice>,
    /// The scene-distribution spec (`None`: the shipped one).
    pub scenes: Option<PathBuf>,
    /// The task family.
    pub task: TaskFamily,
    /// The scene's seed.
    pub seed: u64,
    /// Open loop, SVM without inpainting, or SVM.
    pub method: Method,
    /// Where the episode's picture goes.
    pub out: PathBuf,
    /// The episode's time limit (s).
    pub timeout_s: f64,
    /// Whether the stages' log lines are forwarded.
    pub log_stages: StageLogs,
    /// Faults to inject during the servo phase.
    pub faults: Vec<Fault>,
    /// Record every camera frame and robot state into this folder (`svm record`).
    pub record: Option<PathBuf>,
    /// Collect the servo's commands, the stages' heartbeats and their CPU time
    /// (`svm bench pipeline`).
    pub telemetry: bool,
    /// Log the episode to Rerun through the viewer stage (`svm run --rerun`).
    pub viewer: Option<crate::viewer::ViewerSink>,
}

/// Runs one episode end to end on a pipeline of its own.
pub fn run_episode(opts: &EpisodeOptions) -> Result<EpisodeResult> {
    let mut runner = EpisodeRunner::start(&RunnerOptions {
        config: opts.config.clone(),
        backends: opts.backends.clone(),
        scenes: opts.scenes.clone(),
        task: opts.task,
        seed: opts.seed,
        log_stages: opts.log_stages,
        viewer: opts.viewer.clone(),
    })?;
    runner.run(opts)
}

/// What an [`EpisodeRunner`]'s pipeline is started with.
#[derive(Clone, Debug)]
pub struct RunnerOptions {
    /// The pipeline config.
    pub config: PathBuf,
    /// Stages run on other backends than the config says.
    pub backends: Vec<svm_supervisor::BackendChoice>,
    /// The scene-distribution spec (`None`: the shipped one).
    pub scenes: Option<PathBuf>,
    /// The scene the robot process starts in (the first episode needs no reset then).
    pub task: TaskFamily,
    /// Its seed.
    pub seed: u64,
    /// A viewer stage added to the pipeline, and where it logs.
    pub viewer: Option<crate::viewer::ViewerSink>,
    /// Whether the stages' log lines are forwarded.
    pub log_stages: StageLogs,
}

/// One running pipeline for episode after episode (`svm eval`). The methods are goal flags
/// (`GOAL_FLAG_OPEN_LOOP` for the servo, `GOAL_FLAG_NO_INPAINT` for the inpainter), so one
/// pipeline serves all three. A pipeline with a stage the supervisor gave up on is replaced
/// by a fresh one before the next episode.
pub struct EpisodeRunner {
    options: RunnerOptions,
    config: PipelineConfig,
    /// The scene distribution, robot model and gripper the robot process uses too: the
    /// evaluator builds its own copy of each episode's world from them.
    spec: SceneSpec,
    kinematics: Arc<StretchKinematics>,
    gripper: Arc<GripperModel>,
    endpoint: Endpoint,
    servo: ServoLimits,
    // Declared before the domain guard: the pipeline stops before its domain is removed.
    pipeline: Option<Pipeline>,
    _domain_guard: PrivateDomain,
    /// The scene the robot process was started in while no episode ran on it yet.
    fresh_scene: Option<(TaskFamily, u64)>,
    last_goal_id: u64,
    last_reset_episode: u64,
    pipelines_started: u32,
}

/// Resets (sim/reset episode numbers) start above any number a robot process starts with
/// (0), so a reset is never mistaken for the current episode, a restarted robot's included.
const FIRST_RESET_EPISODE: u64 = 1;

static RUNNER_COUNT: AtomicU64 = AtomicU64::new(0);

impl EpisodeRunner {
    /// Starts the pipeline (under a private prefix and domain) and waits until every stage
    /// runs.
    pub fn start(options: &RunnerOptions) -> Result<Self> {
        let mut config = PipelineConfig::load(&options.config)?;
        for choice in &options.backends {
            config
                .choose_backend(choice)
                .map_err(|e| anyhow::anyhow!("--backend {choice}: {e}"))?;
        }
        if let Some(sink) = &options.viewer {
            crate::viewer::add_viewer(&mut config, sink)?;
        }
        let spec = SceneSpec::load_or_default(options.scenes.as_deref())?;
        let (kinematics, gripper) = svm_sim::shipped_robot()?;
        // A private prefix and domain per runner: runs never see each other, and cleaning up
        // never touches another pipeline.
        let tag = format!(
            "svmrun{}x{}x{}",
            std::process::id(),
            options.seed,
            RUNNER_COUNT.fetch_add(1, Ordering::Relaxed)
        );
        let endpoint = Endpoint {
            prefix: tag.clone(),
            domain: format!("{tag}_"),
            iceoryx2_config: config.pipeline.iceoryx2_config.clone(),
            start: svm_stage::StartMode::Active,
        };
        let servo = ServoLimits::of(&config);
        let mut runner = Self {
            options: options.clone(),
            config,
            spec,
            kinematics,
            gripper,
            endpoint: endpoint.clone(),
            servo,
            pipeline: None,
            _domain_guard: PrivateDomain(endpoint),
            fresh_scene: None,
            last_goal_id: 0,
            last_reset_episode: FIRST_RESET_EPISODE - 1,
            pipelines_started: 0,
        };
        runner.start_pipeline(options.task, options.seed)?;
        Ok(runner)
    }

    /// How many pipelines this runner started (1 unless a stage failed for good).
    pub fn pipelines_started(&self) -> u32 {
        self.pipelines_started
    }

    fn start_pipeline(&mut self, task: TaskFamily, seed: u64) -> Result<()> {
        if let Some(mut old) = self.pipeline.take() {
            old.stop();
        }
        let mut extra = ExtraArgs::new();
        let mut robot = vec![
            "--task".to_string(),
            task.name().to_string(),
            "--seed".to_string(),
            seed.to_string(),
        ];
        if let Some(p) = &self.options.scenes {
            let p = p.to_string_lossy().into_owned();
            robot.extend(["--scenes".to_string(), p.clone()]);
            extra.insert("camera".into(), vec!["--scenes".into(), p]);
        }
        extra.insert("robot".into(), robot);
        let mut pipeline = Pipeline::start(
            &self.config,
            &self.endpoint,
            &extra,
            self.options.log_stages,
        )?;
        pipeline.wait_ready(Duration::from_secs_f64(
            self.config.pipeline.startup_timeout_s,
        ))?;
        self.pipeline = Some(pipeline);
        self.fresh_scene = Some((task, seed));
        self.pipelines_started += 1;
        Ok(())
    }

    /// Refuses an episode this runner's pipeline cannot run: other config or scenes than it
    /// was started with, or a semantic task without a detector.
    fn check(&self, opts: &EpisodeOptions) -> Result<()> {
        if (&opts.config, &opts.scenes) != (&self.options.config, &self.options.scenes) {
            bail!(
                "an episode must use the config and scenes its runner's pipeline was started with ({} and {})",
                self.options.config.display(),
                self.options.scenes.as_deref().map_or("the default scenes".to_string(), |p| p.display().to_string())
            );
        }
        let has = |name: &str| self.config.stages.iter().any(|s| s.name == name);
        // Perception behind a bridge runs in the other half's config: its backend is that
        // half's to choose.
        let remote_perception = has("bridge") && !has("perception");
        if opts.task.semantic() && !remote_perception {
            let perception = self.config.stages.iter().find(|s| s.name == "perception");
            if perception.is_none_or(|s| s.backend != "detector:onnx") {
                bail!(
                    "{}: `{}` names its target by label (`{}`), so the perception stage needs backend `detector:onnx` with a detector file; this config has {}",
                    self.options.config.display(),
                    opts.task,
                    opts.task.label(),
                    perception.map_or("no perception stage".to_string(), |s| format!("`{}`", s.backend))
                );
            }
        }
        Ok(())
    }

    /// Runs one episode on the running pipeline: resets the scene unless the robot process
    /// was just started in it, sends the goal, waits for the end and judges it.
    pub fn run(&mut self, opts: &EpisodeOptions) -> Result<EpisodeResult> {
        self.check(opts)?;
        // A stage the supervisor gave up on stays down: the episode would measure a broken
        // pipeline, so a fresh one is started (in this episode's scene).
        let broken = self.pipeline.as_ref().is_none_or(|p| {
            !p.is_running()
                || p.report()
                    .iter()
                    .any(|s| s.state == SupervisedState::Failed)
        });
        if broken {
            tracing::warn!("a stage failed for good: starting a fresh pipeline");
            self.start_pipeline(opts.task, opts.seed)?;
        }
        let reset = if self.fresh_scene.take() == Some((opts.task, opts.seed)) {
            None
        } else {
            self.last_reset_episode += 1;
            Some(SimReset {
                stamp_ns: monotonic_ns(),
                episode: self.last_reset_episode,
                scene_seed: opts.seed,
                family: opts.task.code(),
                _pad: 0,
            })
        };
        self.last_goal_id += 1;
        // The evaluator's own copy of the world: same scene and imperfections as the robot's.
        let truth_world = World::new(
            &self.spec,
            opts.task,
            opts.seed,
            self.kinematics.clone(),
            self.gripper.clone(),
        )?;
        let Some(pipeline) = self.pipeline.as_ref() else {
            bail!("the pipeline is not running");
        };
        // Events of earlier episodes are theirs.
        let _ = pipeline.drain_events();
        let episode = EpisodeStart {
            goal_id: self.last_goal_id,
            reset,
        };
        let outcome = drive(
            opts,
            &self.endpoint,
            &truth_world,
            pipeline,
            self.servo,
            episode,
        );
        let events = pipeline.drain_events();
        outcome.map(|mut r| {
            r.supervision = events;
            r
        })
    }
}

impl Drop for EpisodeRunner {
    fn drop(&mut self) {
        if let Some(mut p) = self.pipeline.take() {
            p.stop();
        }
    }
}
