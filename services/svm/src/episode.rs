//! One episode (`svm run`): start a pipeline for the scene, give the goal (for clicked targets
//! the true target pixel plus click noise on the first frame), wait for done or failed, judge
//! from simulator truth, and draw a picture of what happened.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;
use shm_types::{
    monotonic_ns, InpaintedFrame, PixelSource, PixelTarget, RgbdFrame, SimReset, SimWorld,
    TargetStatus, TaskGoal, TaskPhase, TaskStatus, Text64, GOAL_FLAG_NO_INPAINT,
    GOAL_FLAG_OPEN_LOOP, INTERACTION_GRASP, INTERACTION_PUSH,
};
use svm_kinematics::StretchKinematics;
use svm_sim::{Contact, GripperModel, Interaction, SceneSpec, TaskFamily, World};
use svm_stage::{Flow, Stage, Wake};

use crate::bench_pipeline::{cpu_seconds, Telemetry};
use crate::faults::{Fault, FaultAction, FaultRecord, SafetyReport, SeenCommand};
use crate::picture::{contact_sheet, Snapshot};
use crate::pipeline::{
    Endpoint, ExtraArgs, Pipeline, PipelineConfig, PrivateDomain, StageLogs, SupervisorEvent,
};

/// The methods of the paper's Table I.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    Svm,
    SvmNoInpaint,
    OpenLoop,
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "svm" => Ok(Method::Svm),
            "svm-no-inpaint" => Ok(Method::SvmNoInpaint),
            "open-loop" => Ok(Method::OpenLoop),
            other => Err(format!(
                "unknown method `{other}`; methods: svm, svm-no-inpaint, open-loop"
            )),
        }
    }
}

/// What to run.
pub struct EpisodeOptions {
    pub config: PathBuf,
    pub scenes: Option<PathBuf>,
    pub task: TaskFamily,
    pub seed: u64,
    pub method: Method,
    pub out: PathBuf,
    pub timeout_s: f64,
    pub log_stages: StageLogs,
    /// Faults to inject during the servo phase.
    pub faults: Vec<Fault>,
    /// Record every camera frame and robot state into this folder (`svm record`).
    pub record: Option<PathBuf>,
    /// Collect the servo's commands, the stages' heartbeats and their CPU time
    /// (`svm bench pipeline`).
    pub telemetry: bool,
}

/// Margin around a detector's box within which the true target pixel counts as a hit (the
/// truth is sampled when the box arrives, a frame or two after its capture).
const HIT_MARGIN_PX: f64 = 6.0;

/// How the detector did on the frames of a semantic episode.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct DetectorHits {
    /// Detector outputs judged.
    pub frames: u64,
    /// Outputs with a detection.
    pub detected: u64,
    /// Outputs whose chosen box held the true target.
    pub hits: u64,
}

/// How far the pipeline's pixel target was from the true target, over the valid and occluded
/// pixel targets (those the servo acts on) from the goal to the end: the truth is the target's projection for the true joints
/// at the pixel's capture stamp (the sim camera stamps a frame with the state it shows).
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct PixelErrors {
    /// Pixel targets judged.
    pub n: u64,
    pub median_px: f64,
    pub p90_px: f64,
    pub max_px: f64,
    /// The last one before the end (what the servo last acted on).
    pub last_px: f64,
}

impl PixelErrors {
    /// The figures of `errors` in the order they arrived; `None` when empty.
    pub fn of(errors: &[f64]) -> Option<Self> {
        let last = *errors.last()?;
        let mut sorted = errors.to_vec();
        sorted.sort_by(f64::total_cmp);
        let at = |q: f64| sorted[((sorted.len() - 1) as f64 * q).round() as usize];
        Some(Self {
            n: errors.len() as u64,
            median_px: at(0.5),
            p90_px: at(0.9),
            max_px: at(1.0),
            last_px: last,
        })
    }
}

/// A phase change with its time since the goal.
#[derive(Clone, Debug, Serialize)]
pub struct PhaseMark {
    pub phase: String,
    pub t_s: f64,
}

/// The result printed by `svm run`.
#[derive(Clone, Debug, Serialize)]
pub struct EpisodeResult {
    pub task: TaskFamily,
    pub seed: u64,
    pub method: Method,
    pub success: bool,
    pub final_error_m: f64,
    pub duration_s: f64,
    pub phases: Vec<PhaseMark>,
    pub failure_reason: Option<String>,
    pub judgement: String,
    pub offset_m: [f64; 3],
    pub click_px: [f64; 2],
    pub picture: PathBuf,
    pub frames_seen: u64,
    /// Semantic tasks: the detector's outputs during the episode.
    pub detector: Option<DetectorHits>,
    /// The pixel target against the true target (none when no valid one arrived).
    pub pixel_error: Option<PixelErrors>,
    /// The lifter's newest point when the primitive began (the one the servo commits to)
    /// minus the true target, both in the camera frame at that point's capture (x right,
    /// y down, z forward; the truth through the true camera pose): what perception got wrong,
    /// apart from the robot's kinematic errors. None when the primitive did not begin or no
    /// point had arrived.
    pub lifted_error_at_primitive_m: Option<[f64; 3]>,
    pub stage_pids: Vec<(String, u32)>,
    /// The injected faults and what followed each.
    pub faults: Vec<FaultRecord>,
    /// Stale-target commands, command and pixel gaps, missed control periods.
    pub safety: SafetyReport,
    /// What the supervisor did (restarts, hangs, swaps).
    pub supervision: Vec<SupervisorEvent>,
    #[serde(skip)]
    pub telemetry: Option<Telemetry>,
}

fn phase_name(p: TaskPhase) -> &'static str {
    match p {
        TaskPhase::Idle => "idle",
        TaskPhase::LookAround => "look-around",
        TaskPhase::Servo => "servo",
        TaskPhase::Primitive => "primitive",
        TaskPhase::Done => "done",
        TaskPhase::Failed => "failed",
    }
}

fn phase_of(v: u32) -> TaskPhase {
    match v {
        1 => TaskPhase::LookAround,
        2 => TaskPhase::Servo,
        3 => TaskPhase::Primitive,
        4 => TaskPhase::Done,
        5 => TaskPhase::Failed,
        _ => TaskPhase::Idle,
    }
}

/// Runs one episode end to end on a pipeline of its own.
pub fn run_episode(opts: &EpisodeOptions) -> anyhow::Result<EpisodeResult> {
    let mut runner = EpisodeRunner::start(&RunnerOptions {
        config: opts.config.clone(),
        scenes: opts.scenes.clone(),
        task: opts.task,
        seed: opts.seed,
        log_stages: opts.log_stages,
    })?;
    runner.run(opts)
}

/// What an [`EpisodeRunner`]'s pipeline is started with.
#[derive(Clone, Debug)]
pub struct RunnerOptions {
    pub config: PathBuf,
    pub scenes: Option<PathBuf>,
    /// The scene the robot process starts in (the first episode needs no reset then).
    pub task: TaskFamily,
    pub seed: u64,
    pub log_stages: StageLogs,
}

/// One running pipeline for episode after episode (`svm eval`): between two episodes the
/// simulator starts the next scene (`sim/reset`) instead of the pipeline being started again.
/// The methods are goal flags ([`GOAL_FLAG_OPEN_LOOP`] for the servo, [`GOAL_FLAG_NO_INPAINT`]
/// for the inpainter), so one pipeline serves all three. A pipeline with a stage the
/// supervisor gave up on is replaced by a fresh one before the next episode.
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

impl EpisodeRunner {
    /// Starts the pipeline (under a private prefix and domain) and waits until every stage
    /// runs.
    pub fn start(options: &RunnerOptions) -> anyhow::Result<Self> {
        let config = PipelineConfig::load(&options.config)?;
        let spec = match &options.scenes {
            Some(p) => SceneSpec::load(p)?,
            None => SceneSpec::default_spec()?,
        };
        let kinematics = Arc::new(StretchKinematics::load_default()?);
        let gripper = Arc::new(GripperModel::load(&kinematics)?);
        // A private prefix and domain per runner: runs never see each other, and cleaning up
        // never touches another pipeline.
        let tag = format!(
            "svmrun{}x{}x{}",
            std::process::id(),
            options.seed,
            RUNNER_COUNT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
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

    fn start_pipeline(&mut self, task: TaskFamily, seed: u64) -> anyhow::Result<()> {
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

    /// Runs one episode on the running pipeline: resets the scene unless the robot process
    /// was just started in it, sends the goal, waits for the end and judges it.
    pub fn run(&mut self, opts: &EpisodeOptions) -> anyhow::Result<EpisodeResult> {
        if (&opts.config, &opts.scenes) != (&self.options.config, &self.options.scenes) {
            anyhow::bail!(
                "an episode must use the config and scenes its runner's pipeline was started with ({} and {})",
                self.options.config.display(),
                self.options.scenes.as_deref().map_or("the default scenes".to_string(), |p| p.display().to_string())
            );
        }
        if opts.task.semantic() {
            let perception = self.config.stages.iter().find(|s| s.name == "perception");
            if perception.is_none_or(|s| s.backend != "detector:onnx") {
                anyhow::bail!(
                    "{}: `{}` names its target by label (`{}`), so the perception stage needs backend `detector:onnx` with a detector file; this config has {}",
                    self.options.config.display(),
                    opts.task,
                    opts.task.label(),
                    perception.map_or("no perception stage".to_string(), |s| format!("`{}`", s.backend))
                );
            }
        }
        // A stage the supervisor gave up on stays down: the episode would measure a broken
        // pipeline, so a fresh one is started (in this episode's scene).
        let broken = self.pipeline.as_ref().is_none_or(|p| {
            !p.is_running()
                || p.report()
                    .iter()
                    .any(|s| s.state == shm_types::SUPERVISED_FAILED)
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
                family: opts.task.index(),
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
            anyhow::bail!("the pipeline is not running");
        };
        // Events of earlier episodes are theirs.
        let _ = pipeline.drain_events();
        let pids: Vec<(String, u32)> = pipeline
            .report()
            .into_iter()
            .map(|s| (s.name, s.pid))
            .collect();
        let episode = EpisodeStart {
            goal_id: self.last_goal_id,
            reset,
        };
        let outcome = drive(
            opts,
            &self.endpoint,
            &truth_world,
            pids,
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

static RUNNER_COUNT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// How an episode begins on the running pipeline.
#[derive(Clone, Copy, Debug)]
struct EpisodeStart {
    /// Greater than every goal sent on this pipeline before.
    goal_id: u64,
    /// The scene to start first, unless the robot process was just started in it.
    reset: Option<SimReset>,
}

/// How long the robot process may take to start a reset's episode.
const RESET_TIMEOUT: Duration = Duration::from_secs(10);

/// The servo's rate and target-age limit, from its arguments in the config.
#[derive(Clone, Copy, Debug)]
struct ServoLimits {
    period_ns: u64,
    max_target_age_s: f64,
}

impl ServoLimits {
    fn of(config: &PipelineConfig) -> Self {
        let arg = |flag: &str| {
            let servo = config.stages.iter().find(|s| s.name == "servo")?;
            let i = servo.args.iter().position(|a| a == flag)?;
            servo.args.get(i + 1)?.parse::<f64>().ok()
        };
        let rate = arg("--rate-hz").unwrap_or(100.0);
        Self {
            period_ns: (1e9 / rate) as u64,
            max_target_age_s: arg("--max-target-age-s").unwrap_or(0.5),
        }
    }
}

/// A fault waiting for its time, or injected and waiting for its outcome.
struct PendingFault {
    fault: Fault,
    record: Option<FaultRecord>,
    swap_answer: Option<crossbeam_channel::Receiver<Result<String, String>>>,
}

fn drive(
    opts: &EpisodeOptions,
    endpoint: &Endpoint,
    world: &World,
    pids: Vec<(String, u32)>,
    pipeline: &Pipeline,
    servo: ServoLimits,
    episode: EpisodeStart,
) -> anyhow::Result<EpisodeResult> {
    let mut stage = Stage::start(endpoint.config("evaluator", "sim"))?;
    let names = stage.names().clone();
    let frames = stage.input::<RgbdFrame>(&names.camera_rgbd())?;
    let inpainted = stage.input::<InpaintedFrame>(&names.inpainter_frame())?;
    let pixels = stage.input::<PixelTarget>(&names.perception_pixel())?;
    let statuses = stage.input::<TaskStatus>(&names.task_status())?;
    let truths = stage.input::<SimWorld>(&names.sim_world())?;
    let states = stage.input::<shm_types::RobotState>(&names.robot_state())?;
    let mut recorder = opts
        .record
        .as_deref()
        .map(svm_camera::recording::Recorder::new)
        .transpose()?;
    let mut goals = stage.output::<TaskGoal>(&names.task_goal())?;
    let mut resets = stage.output::<SimReset>(&names.sim_reset())?;
    // A reset is sent again every tick until the robot's truth shows its episode; frames count
    // from the first one stamped at or after that truth (the sim camera stamps a frame with
    // the truth it shows), so no frame of the previous scene is judged or clicked on.
    let reset_sent = Instant::now();
    let mut reset_confirmed_ns: Option<u64> = None;
    // After a reset, the goal waits until the inpainter published a frame of the new scene:
    // the frames still in flight behind it show the previous one.
    let mut inpainter_caught_up = episode.reset.is_none();
    if let Some(r) = episode.reset {
        resets.publish(|m| *m = r)?;
    }
    let is_this_episode = |t: &SimWorld| episode.reset.is_none_or(|r| t.episode == r.episode);
    // A frame captured before the reset's first truth shows the previous scene.
    let of_previous_scene = |capture_ns: u64, confirmed: Option<u64>| {
        episode.reset.is_some() && confirmed.is_none_or(|t0| capture_ns < t0)
    };
    // The targets the servo acts on.
    let usable = |status: u32| {
        status == TargetStatus::Valid as u32 || status == TargetStatus::Occluded as u32
    };
    let commands = stage.input::<shm_types::RobotCommand>(&names.robot_command())?;
    let healths = crate::pipeline::STAGES
        .iter()
        .map(|s| {
            stage
                .input::<shm_types::StageHealth>(&names.health(s))
                .map(|i| (s.to_string(), i))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut telemetry = opts.telemetry.then(Telemetry::default);
    let mut cpu_at_goal: Vec<(String, f64)> = Vec::new();

    let family = opts.task;
    let interaction = match family.interaction() {
        Interaction::Grasp => INTERACTION_GRASP,
        Interaction::Push => INTERACTION_PUSH,
    };
    let mut flags = 0;
    // Each method is a flag of the goal: one pipeline runs all three.
    match opts.method {
        Method::OpenLoop => flags |= GOAL_FLAG_OPEN_LOOP,
        Method::SvmNoInpaint => flags |= GOAL_FLAG_NO_INPAINT,
        Method::Svm => {}
    }
    let noise = Normal::new(0.0, world.robot.imperfections().click_noise_px.max(1e-9))
        .map_err(|e| anyhow::anyhow!("click noise: {e}"))?;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed ^ 0xc1c4);

    let mut truth: Option<SimWorld> = None;
    // This episode's true joints of the last 3 s: a pixel or 3D target is judged against the
    // truth at its capture stamp.
    let mut true_history = svm_state::StateHistory::new(300);
    let mut pixel_errors: Vec<f64> = Vec::new();
    let lifted = stage.input::<shm_types::PointTarget>(&names.lifter_point())?;
    let mut latest_lifted: Option<shm_types::PointTarget> = None;
    let mut lifted_error_at_primitive: Option<[f64; 3]> = None;
    let mut goal_sent: Option<(TaskGoal, Instant)> = None;
    let mut phases: Vec<PhaseMark> = Vec::new();
    let mut last_phase = TaskPhase::Idle;
    let mut terminal: Option<(TaskPhase, String, f64)> = None;
    let mut snapshots: Vec<Snapshot> = Vec::new();
    let mut last_snapshot = Instant::now() - Duration::from_secs(10);
    let mut latest_pixel: Option<PixelTarget> = None;
    // Semantic tasks: the newest detector output not judged yet, and the tally.
    let mut fresh_pixel: Option<PixelTarget> = None;
    let mut detector_hits = family.semantic().then(DetectorHits::default);
    let mut latest_inpainted: Option<(u64, Vec<u8>, Vec<u8>)> = None;
    let mut frames_seen = 0u64;
    let mut click = [f64::NAN; 2];
    let started = Instant::now();
    let mut done_at: Option<Instant> = None;
    let mut failure: Option<anyhow::Error> = None;
    // Faults, and the streams their effects are read from.
    let mut pending: Vec<PendingFault> = opts
        .faults
        .iter()
        .map(|f| PendingFault {
            fault: f.clone(),
            record: None,
            swap_answer: None,
        })
        .collect();
    let mut servo_since: Option<Instant> = None;
    let mut seen_commands: Vec<SeenCommand> = Vec::new();
    let mut pixel_stamps: Vec<u64> = Vec::new();
    let mut pixel_frames = std::collections::HashSet::new();
    let mut duplicate_pixels = 0u64;
    // (stamp, phase) at every phase change the servo reported.
    let mut phase_marks: Vec<(u64, TaskPhase)> = Vec::new();
    let mut goal_stamp_ns = 0u64;
    let mut end_stamp_ns = 0u64;
    // A killed servo: when, and when the robot then reported its deadline stop.
    let mut servo_killed_at: Option<u64> = None;
    let mut robot_stopped_at: Option<u64> = None;

    let inputs = [
        frames.listener(),
        statuses.listener(),
        truths.listener(),
        pixels.listener(),
        inpainted.listener(),
    ];
    stage.run(&inputs, &[Duration::from_millis(100)], |wake, _| {
        let step = (|| -> anyhow::Result<Flow> {
            // From the goal to the end only: the stages' start-up is not the pipeline's
            // steady state.
            let measuring = goal_sent.is_some() && terminal.is_none();
            commands.drain(|c| {
                if !measuring {
                    return;
                }
                seen_commands.push(SeenCommand {
                    stamp_ns: c.stamp_ns,
                    target_capture_ns: c.trace.capture_ns,
                    moving: c.velocity.iter().any(|v| v.abs() > 1e-9),
                });
                if let Some(t) = telemetry.as_mut() {
                    t.commands.push(*c);
                }
            })?;
            states.drain(|s| {
                if let Some(r) = recorder.as_mut() {
                    r.add_state(s);
                }
                if servo_killed_at.is_some()
                    && robot_stopped_at.is_none()
                    && s.flags & shm_types::ROBOT_FLAG_DEADLINE_STOP != 0
                    && s.velocity.iter().all(|v| v.abs() < 1e-9)
                {
                    robot_stopped_at = Some(s.stamp_ns);
                }
            })?;
            inject_faults(&mut pending, servo_since, pipeline, &mut servo_killed_at)?;
            // Truth on every wake: a pixel or 3D target is judged against the truth at its
            // capture stamp, which must have been taken in before.
            truths.drain(|t| {
                if !is_this_episode(t) {
                    return;
                }
                if reset_confirmed_ns.is_none() {
                    reset_confirmed_ns = Some(t.stamp_ns);
                }
                truth = Some(*t);
                true_history.push_position(t.stamp_ns, &t.true_position);
            })?;
            lifted.drain(|p| {
                if usable(p.status) && goal_sent.is_some_and(|(g, _)| g.goal_id == p.goal_id) {
                    latest_lifted = Some(*p);
                }
            })?;
            match wake {
                Wake::Input(2) => {}
                Wake::Input(3) => {
                    pixels.drain(|p| {
                        if goal_sent.is_some() && terminal.is_none() {
                            pixel_stamps.push(p.trace.localized_ns);
                            if !pixel_frames.insert(p.frame_sequence) {
                                duplicate_pixels += 1;
                            }
                            let at_capture = true_history.at(p.capture_ns);
                            if let (true, Ok(joints)) = (usable(p.status), at_capture) {
                                if let Some([u, v]) = world
                                    .project_for_true_joints(&joints, &world.scene.target.point)
                                {
                                    pixel_errors.push((p.u - u).hypot(p.v - v));
                                }
                            }
                        }
                        latest_pixel = Some(*p);
                        if p.source == PixelSource::Detector as u32 {
                            fresh_pixel = Some(*p);
                        }
                    })?;
                }
                Wake::Input(4) => {
                    if let Some(f) = inpainted.latest()? {
                        if of_previous_scene(f.header.capture_ns, reset_confirmed_ns) {
                            // Still on its way through the inpainter.
                            return Ok(Flow::Continue);
                        }
                        inpainter_caught_up = true;
                        let n = f.header.pixels();
                        latest_inpainted = Some((
                            f.header.sequence,
                            f.rgb[..3 * n].to_vec(),
                            f.mask[..n].to_vec(),
                        ));
                    }
                }
                Wake::Input(0) => {
                    let Some(frame) = frames.latest()? else {
                        return Ok(Flow::Continue);
                    };
                    if of_previous_scene(frame.header.capture_ns, reset_confirmed_ns) {
                        return Ok(Flow::Continue);
                    }
                    frames_seen += 1;
                    if let Some(r) = recorder.as_mut() {
                        r.add_frame(&frame)?;
                    }
                    let h = frame.header;
                    let Some(t) = truth else {
                        return Ok(Flow::Continue);
                    };
                    let joints = svm_state::joints(&t.true_position);
                    if let (Some(p), Some(hits)) = (fresh_pixel.take(), detector_hits.as_mut()) {
                        // Was the true target inside the box the detector chose?
                        hits.frames += 1;
                        if p.status == TargetStatus::Valid as u32 {
                            hits.detected += 1;
                            let truth_px =
                                world.project_for_true_joints(&joints, &world.scene.target.point);
                            if truth_px.is_some_and(|[u, v]| {
                                let b = p.bbox.map(f64::from);
                                u >= b[0] - HIT_MARGIN_PX
                                    && u <= b[2] + HIT_MARGIN_PX
                                    && v >= b[1] - HIT_MARGIN_PX
                                    && v <= b[3] + HIT_MARGIN_PX
                            }) {
                                hits.hits += 1;
                            }
                        }
                    }
                    if goal_sent.is_none() && inpainter_caught_up {
                        // Semantic tasks name the target (the detector finds it); the others
                        // click it on this first frame: truth plus click noise.
                        let (label, click_uv) = if family.semantic() {
                            (Text64::new(family.label()), [f64::NAN; 2])
                        } else {
                            let Some([u, v]) =
                                world.project_for_true_joints(&joints, &world.scene.target.point)
                            else {
                                anyhow::bail!(
                                    "the target is not in front of the camera at the start pose"
                                );
                            };
                            click = [u + noise.sample(&mut rng), v + noise.sample(&mut rng)];
                            (Text64::default(), click)
                        };
                        let goal = TaskGoal {
                            goal_id: episode.goal_id,
                            stamp_ns: monotonic_ns(),
                            label,
                            click_u: click_uv[0],
                            click_v: click_uv[1],
                            click_frame_sequence: h.sequence,
                            interaction,
                            flags,
                        };
                        goals.publish(|g| *g = goal)?;
                        goal_sent = Some((goal, Instant::now()));
                        goal_stamp_ns = goal.stamp_ns;
                        if telemetry.is_some() {
                            cpu_at_goal = pids
                                .iter()
                                .filter_map(|(n, pid)| cpu_seconds(*pid).map(|s| (n.clone(), s)))
                                .collect();
                        }
                    }
                    if last_snapshot.elapsed() >= Duration::from_millis(400) {
                        last_snapshot = Instant::now();
                        let n = h.pixels();
                        let tool_point = if interaction == INTERACTION_PUSH {
                            world.push_tip_for_true_joints(&joints)
                        } else {
                            world.grasp_center_for_true_joints(&joints)
                        };
                        let (inp, mask) = match &latest_inpainted {
                            Some((_, rgb, mask)) => (Some(rgb.clone()), Some(mask.clone())),
                            None => (None, None),
                        };
                        snapshots.push(Snapshot {
                            t_s: started.elapsed().as_secs_f64(),
                            width: h.width,
                            height: h.height,
                            rgb: frame.rgb[..3 * n].to_vec(),
                            inpainted: inp,
                            mask,
                            tracked: latest_pixel
                                .map(|p| ([p.u, p.v], p.status == TargetStatus::Valid as u32)),
                            true_target: world
                                .project_for_true_joints(&joints, &world.scene.target.point),
                            tool: world.project_for_true_joints(&joints, &tool_point),
                            phase: last_phase,
                        });
                    }
                }
                Wake::Input(_) => {
                    let mut newest = None;
                    statuses.drain(|s| newest = Some(*s))?;
                    if let (Some(s), Some((goal, sent))) = (newest, goal_sent) {
                        if s.goal_id == goal.goal_id {
                            let phase = phase_of(s.phase);
                            if phase == TaskPhase::Servo && servo_since.is_none() {
                                servo_since = Some(Instant::now());
                            }
                            if phase == TaskPhase::Primitive && lifted_error_at_primitive.is_none() {
                                // The point the servo committed to, against the truth in the
                                // camera that captured it.
                                lifted_error_at_primitive = latest_lifted.and_then(|p| {
                                    let joints = true_history.at(p.capture_ns).ok()?;
                                    let truth = world.camera_for_true_joints(&joints).inverse()
                                        * world.scene.target.point;
                                    Some([
                                        p.point_camera[0] - truth.x,
                                        p.point_camera[1] - truth.y,
                                        p.point_camera[2] - truth.z,
                                    ])
                                });
                            }
                            if phase != last_phase {
                                phase_marks.push((s.stamp_ns, phase));
                                phases.push(PhaseMark {
                                    phase: phase_name(phase).into(),
                                    t_s: sent.elapsed().as_secs_f64(),
                                });
                                last_phase = phase;
                            }
                            if matches!(phase, TaskPhase::Done | TaskPhase::Failed)
                                && terminal.is_none()
                            {
                                terminal = Some((
                                    phase,
                                    s.reason.as_str().to_string(),
                                    sent.elapsed().as_secs_f64(),
                                ));
                                done_at = Some(Instant::now());
                                end_stamp_ns = s.stamp_ns;
                            }
                        }
                    }
                }
                Wake::Tick(_) => {
                    if let (Some(r), None) = (episode.reset, reset_confirmed_ns) {
                        if reset_sent.elapsed() > RESET_TIMEOUT {
                            anyhow::bail!(
                                "the robot process did not start episode {} ({} seed {}) within {} s of the sim/reset",
                                r.episode,
                                family,
                                r.scene_seed,
                                RESET_TIMEOUT.as_secs()
                            );
                        }
                        resets.publish(|m| *m = r)?;
                    }
                    // Let the robot settle and its truth arrive after the end, then stop.
                    if done_at.is_some_and(|t| t.elapsed() > Duration::from_millis(400)) {
                        return Ok(Flow::Stop);
                    }
                    if started.elapsed().as_secs_f64() > opts.timeout_s {
                        return Ok(Flow::Stop);
                    }
                }
            }
            Ok(Flow::Continue)
        })();
        match step {
            Ok(flow) => flow,
            Err(e) => {
                failure = Some(e);
                Flow::Stop
            }
        }
    })?;
    if let Some(e) = failure {
        return Err(e);
    }
    if end_stamp_ns == 0 {
        end_stamp_ns = monotonic_ns();
    }
    let command_stamps: Vec<u64> = seen_commands.iter().map(|c| c.stamp_ns).collect();
    let safety = SafetyReport {
        duplicate_pixels,
        ..safety_report(
            &seen_commands,
            &command_stamps,
            &pixel_stamps,
            &phase_marks,
            (goal_stamp_ns, end_stamp_ns),
            servo,
        )
    };
    let faults: Vec<FaultRecord> = pending
        .into_iter()
        .map(|p| {
            let mut record = p.record.unwrap_or_else(|| FaultRecord {
                fault: describe_fault(&p.fault),
                outcome: "not injected: the servo phase did not last long enough".into(),
                ..FaultRecord::default()
            });
            if record.at_ns > 0 {
                // The window after the fault: 3 s, or up to the end of the episode.
                let to = (record.at_ns + 3_000_000_000).min(end_stamp_ns.max(record.at_ns));
                record.pixel_gap_ms =
                    crate::faults::longest_gap_ms(&pixel_stamps, record.at_ns, to);
                record.command_gap_ms =
                    crate::faults::longest_gap_ms(&command_stamps, record.at_ns, to);
                record.missed_periods = crate::faults::missed_periods(
                    &command_stamps,
                    record.at_ns,
                    to,
                    servo.period_ns,
                );
                if p.fault.stage == "servo" && p.fault.action == FaultAction::Kill {
                    record.robot_stopped_after_ms =
                        robot_stopped_at.map(|t| t.saturating_sub(record.at_ns) as f64 * 1e-6);
                }
            }
            record
        })
        .collect();
    if let Some(t) = telemetry.as_mut() {
        t.window_s = goal_sent.map_or(0.0, |(_, sent)| {
            done_at
                .unwrap_or_else(Instant::now)
                .duration_since(sent)
                .as_secs_f64()
        });
        t.cpu_s = cpu_at_goal
            .iter()
            .filter_map(|(n, before)| {
                let pid = pids.iter().find(|(m, _)| m == n)?.1;
                cpu_seconds(pid).map(|now| (n.clone(), now - before))
            })
            .collect();
        for (name, input) in &healths {
            if let Some(h) = input.latest()? {
                t.health.push((name.clone(), *h));
            }
        }
    }
    if let Some(r) = recorder {
        let frames = r.finish()?;
        if let Some(dir) = &opts.record {
            eprintln!("recorded {frames} frames into {}", dir.display());
        }
    }
    // One last look at the truth.
    truths.drain(|t| {
        if is_this_episode(t) {
            truth = Some(*t);
        }
    })?;
    let Some(t) = truth else {
        anyhow::bail!("no simulator truth was received from the robot process");
    };
    let joints = svm_state::joints(&t.true_position);
    let contact = (t.contacts > 0).then(|| Contact {
        point: nalgebra::Point3::from(t.last_contact_point),
        solid: t.last_contact_solid as usize,
        object: t.last_contact_object as usize,
        role: world
            .scene
            .solids
            .get(t.last_contact_solid as usize)
            .map(|s| s.role)
            .unwrap_or(svm_sim::geometry::Role::Static),
        time_s: 0.0,
    });
    let judgement = world.judge_from_truth(&joints, contact.as_ref());
    let (phase, reason, duration) = terminal.unwrap_or((
        TaskPhase::Failed,
        "timeout: the servo reported no end".into(),
        started.elapsed().as_secs_f64(),
    ));
    let success = judgement.success && phase == TaskPhase::Done;
    let failure_reason = if success {
        None
    } else if phase == TaskPhase::Failed {
        Some(reason.clone())
    } else {
        Some(format!("imprecise: {}", judgement.reason))
    };
    if let Some(s) = snapshots.last_mut() {
        s.phase = phase;
    }
    std::fs::create_dir_all(&opts.out)
        .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", opts.out.display()))?;
    let picture = opts.out.join(format!(
        "{}-{}-{}.png",
        family.name(),
        opts.seed,
        method_name(opts.method)
    ));
    contact_sheet(&snapshots, 6)
        .save(&picture)
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", picture.display()))?;
    Ok(EpisodeResult {
        task: family,
        seed: opts.seed,
        method: opts.method,
        success,
        final_error_m: judgement.error_m,
        duration_s: duration,
        phases,
        failure_reason,
        judgement: judgement.reason,
        offset_m: judgement.offset_m,
        click_px: click,
        picture,
        frames_seen,
        detector: detector_hits,
        pixel_error: PixelErrors::of(&pixel_errors),
        lifted_error_at_primitive_m: lifted_error_at_primitive,
        stage_pids: pids,
        faults,
        safety,
        supervision: Vec::new(),
        telemetry,
    })
}

fn describe_fault(f: &Fault) -> String {
    match &f.action {
        FaultAction::Kill => format!("kill:{}@{}", f.stage, f.after_servo_s),
        FaultAction::Hang => format!("hang:{}@{}", f.stage, f.after_servo_s),
        FaultAction::Mark => format!("mark:{}@{}", f.stage, f.after_servo_s),
        FaultAction::Swap { backend, settings } => {
            let mut target = backend.clone();
            for (k, v) in settings {
                target.push_str(&format!(",{k}={v}"));
            }
            format!("swap:{}={target}@{}", f.stage, f.after_servo_s)
        }
    }
}

/// Injects the faults whose time has come and collects swap answers.
fn inject_faults(
    pending: &mut [PendingFault],
    servo_since: Option<Instant>,
    pipeline: &Pipeline,
    servo_killed_at: &mut Option<u64>,
) -> anyhow::Result<()> {
    let Some(since) = servo_since else {
        return Ok(());
    };
    for p in pending.iter_mut() {
        if let (Some(answer), Some(record)) = (&p.swap_answer, p.record.as_mut()) {
            if let Ok(result) = answer.try_recv() {
                record.outcome = match result {
                    Ok(m) => m,
                    Err(e) => format!("swap failed: {e}"),
                };
                p.swap_answer = None;
            }
        }
        if p.record.is_some() || since.elapsed().as_secs_f64() < p.fault.after_servo_s {
            continue;
        }
        let at_ns = monotonic_ns();
        let mut record = FaultRecord {
            fault: describe_fault(&p.fault),
            at_ns,
            ..FaultRecord::default()
        };
        match &p.fault.action {
            FaultAction::Kill | FaultAction::Hang => match pipeline.pid_of(&p.fault.stage) {
                Some(pid) => {
                    let signal = if p.fault.action == FaultAction::Kill {
                        libc::SIGKILL
                    } else {
                        libc::SIGSTOP
                    };
                    // SAFETY: a signal to the stage process this episode's supervisor
                    // started (its PID from the supervisor's own report).
                    unsafe { libc::kill(pid as i32, signal) };
                    record.pid = pid;
                    record.outcome = "injected".into();
                    if p.fault.stage == "servo" && signal == libc::SIGKILL {
                        *servo_killed_at = Some(at_ns);
                    }
                }
                None => record.outcome = format!("no running instance of `{}`", p.fault.stage),
            },
            FaultAction::Swap { backend, settings } => {
                p.swap_answer = Some(pipeline.swap_async(&p.fault.stage, backend, settings));
                record.outcome = "swap requested".into();
            }
            FaultAction::Mark => record.outcome = "reference window, nothing injected".into(),
        }
        p.record = Some(record);
    }
    Ok(())
}

/// The episode's safety figures from what the evaluator saw.
fn safety_report(
    commands: &[SeenCommand],
    command_stamps: &[u64],
    pixel_stamps: &[u64],
    phase_marks: &[(u64, TaskPhase)],
    (from, to): (u64, u64),
    servo: ServoLimits,
) -> SafetyReport {
    let phase_at = |t: u64| {
        phase_marks
            .iter()
            .take_while(|(stamp, _)| *stamp <= t)
            .last()
            .map(|(_, p)| *p)
            .unwrap_or(TaskPhase::Idle)
    };
    let (servo_commands, moving_on_stale_target, max_target_age_moving_s) =
        crate::faults::stale_commands(
            commands,
            |t| phase_at(t) == TaskPhase::Servo,
            servo.max_target_age_s,
            servo.period_ns,
        );
    // The first command comes a period after the goal at the earliest.
    let first = command_stamps.first().copied().unwrap_or(from);
    SafetyReport {
        servo_commands,
        moving_on_stale_target,
        max_target_age_moving_s,
        longest_command_gap_ms: crate::faults::longest_gap_ms(command_stamps, first, to),
        longest_pixel_gap_ms: crate::faults::longest_gap_ms(
            pixel_stamps,
            pixel_stamps.first().copied().unwrap_or(from),
            to,
        ),
        missed_periods: crate::faults::missed_periods(command_stamps, first, to, servo.period_ns),
        duplicate_pixels: 0,
    }
}

pub fn method_name(m: Method) -> &'static str {
    match m {
        Method::Svm => "svm",
        Method::SvmNoInpaint => "svm-no-inpaint",
        Method::OpenLoop => "open-loop",
    }
}

/// The default pipeline config: `config/sim.toml` of the repository.
pub fn default_config() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/sim.toml")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixel_errors_are_order_statistics_and_the_last_one() {
        assert!(PixelErrors::of(&[]).is_none());
        let errors: Vec<f64> = (1..=10).rev().map(f64::from).collect();
        let Some(e) = PixelErrors::of(&errors) else {
            panic!("ten errors")
        };
        assert_eq!(e.n, 10);
        assert_eq!((e.median_px, e.p90_px, e.max_px), (6.0, 9.0, 10.0));
        assert_eq!(e.last_px, 1.0, "the last to arrive, not the smallest");
    }
}
