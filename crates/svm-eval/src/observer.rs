//! One episode as the evaluator watches it: [`EpisodeObserver`] takes every message of the
//! running pipeline through one method per input — frames, the inpainter's frames, pixel and
//! 3D targets, commands, robot states, the servo's status, the simulator's truth — gives the
//! goal when the episode's first frame arrives (for clicked targets, the true target pixel
//! plus click noise), injects the faults when their time comes, and [`EpisodeObserver::finish`]
//! judges the end from simulator truth and draws the episode's picture.

use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Result};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use shm_types::{
    monotonic_ns, BridgeLink, InpaintedFrame, OpeningHint, OpeningKind, PixelSource, PixelTarget,
    PointTarget, RgbdFrame, RobotCommand, RobotState, SimReset, SimWorld, StageHealth,
    TargetStatus, TaskGoal, TaskPhase, TaskStatus, Text64, ROBOT_FLAG_DEADLINE_STOP,
};
use svm_recording::Recorder;
use svm_sim::scene::ArticulationKind;
use svm_sim::{Contact, Interaction, TruePoses, World};
use svm_stage::{Handled, Input, Output, Stage, Wakes};
use svm_supervisor::{Endpoint, Pipeline, PipelineConfig};

use crate::faults::{FaultPlan, SafetyLog};
use crate::picture::{contact_sheet, Snapshot};
use crate::result::{DetectorHits, EpisodeResult, Method, PhaseMark, PhysicalOutcome, PixelErrors};
use crate::runner::EpisodeOptions;
use crate::telemetry::{cpu_seconds, Telemetry};
use crate::truth::{true_poses, TruthHistory};

/// Margin around a detector's box within which the true target pixel counts as a hit (the
/// truth is sampled when the box arrives, a frame or two after its capture).
const HIT_MARGIN_PX: f64 = 6.0;

/// How long the robot process may take to start a reset's episode.
const RESET_TIMEOUT: Duration = Duration::from_secs(10);

/// How an episode begins on the running pipeline.
#[derive(Clone, Copy, Debug)]
pub struct EpisodeStart {
    /// Greater than every goal sent on this pipeline before.
    pub goal_id: u64,
    /// The scene to start first, unless the robot process was just started in it.
    pub reset: Option<SimReset>,
}

/// The servo's rate and target-age limit: its flags in the config, else its defaults.
#[derive(Clone, Copy, Debug)]
pub struct ServoLimits {
    /// The control period (ns).
    pub period_ns: u64,
    /// Older targets hold the robot still (s).
    pub max_target_age_s: f64,
}

impl ServoLimits {
    /// The limits the servo of `config` runs with.
    pub fn of(config: &PipelineConfig) -> Self {
        let arg = |flag: &str| {
            let servo = config.stages.iter().find(|s| s.name == "servo")?;
            let i = servo.args.iter().position(|a| a == flag)?;
            servo.args.get(i + 1)?.parse::<f64>().ok()
        };
        let rate = arg("--rate-hz").unwrap_or(shm_types::control::SERVO_RATE_HZ);
        Self {
            period_ns: (1e9 / rate) as u64,
            max_target_age_s: arg("--max-target-age-s")
                .unwrap_or(shm_types::control::MAX_TARGET_AGE_S),
        }
    }
}

/// The scene reset that starts the episode: sent again every tick until the robot's truth
/// shows its episode. Frames count from the first one stamped at or after that truth (the
/// sim camera stamps a frame with the truth it shows), so no frame of the previous scene is
/// judged or clicked on.
struct SceneReset {
    reset: Option<SimReset>,
    sent: Instant,
    confirmed_ns: Option<u64>,
    /// After a reset, the goal waits until the inpainter published a frame of the new scene:
    /// the frames still in flight behind it show the previous one.
    inpainter_caught_up: bool,
}

impl SceneReset {
    fn new(reset: Option<SimReset>) -> Self {
        Self {
            reset,
            sent: Instant::now(),
            confirmed_ns: None,
            inpainter_caught_up: reset.is_none(),
        }
    }

    fn is_this_episode(&self, t: &SimWorld) -> bool {
        self.reset.is_none_or(|r| t.episode == r.episode)
    }

    /// A frame captured before the reset's first truth shows the previous scene.
    fn of_previous_scene(&self, capture_ns: u64) -> bool {
        self.reset.is_some() && self.confirmed_ns.is_none_or(|t0| capture_ns < t0)
    }

    /// The reset to send again, until confirmed; an error once it timed out.
    fn due(&self, family: shm_types::TaskFamily) -> Result<Option<SimReset>> {
        let (Some(r), None) = (self.reset, self.confirmed_ns) else {
            return Ok(None);
        };
        if self.sent.elapsed() > RESET_TIMEOUT {
            bail!(
                "the robot process did not start episode {} ({} seed {}) within {} s of the sim/reset",
                r.episode,
                family,
                r.scene_seed,
                RESET_TIMEOUT.as_secs()
            );
        }
        Ok(Some(r))
    }
}

/// The contact sheet's frames, one every 0.4 s.
struct Sheet {
    snapshots: Vec<Snapshot>,
    last: Instant,
    /// The newest inpainted frame of this episode: RGB and mask.
    latest_inpainted: Option<(Vec<u8>, Vec<u8>)>,
}

/// What the goal asks for.
struct GoalSpec {
    interaction: Interaction,
    flags: u32,
    click_noise: Normal<f64>,
    rng: ChaCha8Rng,
}

/// What an episode's tick asks of the ports.
#[derive(Clone, Copy, Debug, Default)]
pub struct TickAction {
    /// Send the scene reset (again).
    pub reset: Option<SimReset>,
    /// The episode is over.
    pub stop: bool,
}

/// Everything the evaluator follows during one episode.
pub struct EpisodeObserver<'a> {
    opts: &'a EpisodeOptions,
    world: &'a World,
    servo: ServoLimits,
    goal_id: u64,
    pids: Vec<(String, u32)>,
    scene: SceneReset,
    goal_spec: GoalSpec,
    faults: FaultPlan,
    safety: SafetyLog,
    sheet: Sheet,
    recorder: Option<Recorder>,
    telemetry: Option<Telemetry>,
    cpu_at_goal: Vec<(String, f64)>,
    truth: Option<SimWorld>,
    /// The newest reported robot state (the oracle's targets correct for the robot's own
    /// errors with it).
    latest_state: Option<RobotState>,
    /// The furthest the target's articulation went this episode (NaN in a world where it does
    /// not move).
    articulation_peak: f64,
    /// The region rule's verdict on the grasp when the opening began (the grasp it pulled
    /// with; at the end the gripper is wherever the door took it).
    region_at_grasp: Option<svm_sim::Judgement>,
    /// This episode's true poses of the last 3 s: a pixel or 3D target is judged against the
    /// truth at its capture stamp.
    true_history: TruthHistory,
    pixel_errors: Vec<f64>,
    latest_lifted: Option<PointTarget>,
    lifted_error_at_primitive: Option<[f64; 3]>,
    tool_offset_at_primitive: Option<[f64; 3]>,
    goal_sent: Option<(TaskGoal, Instant)>,
    phases: Vec<PhaseMark>,
    last_phase: TaskPhase,
    terminal: Option<(TaskPhase, String, f64)>,
    latest_pixel: Option<PixelTarget>,
    /// Semantic tasks: the newest detector output not judged yet, and the tally.
    fresh_pixel: Option<PixelTarget>,
    detector_hits: Option<DetectorHits>,
    frames_seen: u64,
    inpainted_frames: crate::result::InpaintedCounts,
    click: [f64; 2],
    started: Instant,
    done_at: Option<Instant>,
}

/// The targets the servo acts on.
fn usable(status: u32) -> bool {
    status == TargetStatus::Valid.code() || status == TargetStatus::Occluded.code()
}

impl<'a> EpisodeObserver<'a> {
    /// The observer of one episode of `opts` in `world` (the evaluator's own copy of the
    /// robot process's world), on a pipeline whose stages run as `pids`.
    pub fn new(
        opts: &'a EpisodeOptions,
        world: &'a World,
        pids: Vec<(String, u32)>,
        servo: ServoLimits,
        episode: EpisodeStart,
    ) -> Result<Self> {
        // Each method is a flag of the goal: one pipeline runs all three.
        let flags = opts.method.goal_flags();
        let click_noise = Normal::new(0.0, world.robot.imperfections().click_noise_px.max(1e-9))
            .map_err(|e| anyhow!("click noise: {e}"))?;
        Ok(Self {
            opts,
            world,
            servo,
            goal_id: episode.goal_id,
            pids,
            scene: SceneReset::new(episode.reset),
            goal_spec: GoalSpec {
                interaction: opts.task.interaction(),
                flags,
                click_noise,
                rng: ChaCha8Rng::seed_from_u64(opts.seed ^ 0xc1c4),
            },
            faults: FaultPlan::new(&opts.faults),
            safety: SafetyLog::default(),
            sheet: Sheet {
                snapshots: Vec::new(),
                last: Instant::now() - Duration::from_secs(10),
                latest_inpainted: None,
            },
            recorder: opts.record.as_deref().map(Recorder::new).transpose()?,
            telemetry: opts.telemetry.then(Telemetry::default),
            cpu_at_goal: Vec::new(),
            truth: None,
            latest_state: None,
            articulation_peak: f64::NAN,
            region_at_grasp: None,
            true_history: TruthHistory::new(300),
            pixel_errors: Vec::new(),
            latest_lifted: None,
            lifted_error_at_primitive: None,
            tool_offset_at_primitive: None,
            goal_sent: None,
            phases: Vec::new(),
            last_phase: TaskPhase::Idle,
            terminal: None,
            latest_pixel: None,
            fresh_pixel: None,
            detector_hits: opts.task.semantic().then(DetectorHits::default),
            frames_seen: 0,
            inpainted_frames: crate::result::InpaintedCounts::default(),
            click: [f64::NAN; 2],
            started: Instant::now(),
            done_at: None,
        })
    }

    /// The reset to send first, if the episode starts with one.
    pub fn first_reset(&self) -> Option<SimReset> {
        self.scene.reset
    }

    /// From the goal to the end only: the stages' start-up is not the pipeline's steady
    /// state.
    fn measuring(&self) -> bool {
        self.goal_sent.is_some() && self.terminal.is_none()
    }

    /// A servo command.
    pub fn on_command(&mut self, c: &RobotCommand) {
        if !self.measuring() {
            return;
        }
        self.safety.on_command(c);
        if let Some(t) = self.telemetry.as_mut() {
            t.commands.push(*c);
        }
    }

    /// A robot state: recorded, and watched for the deadline stop after a killed servo. The
    /// oracle's targets take the newest one of this scene only: a state still queued from
    /// before the reset holds the previous episode's pose, and a target moved by its belief
    /// against this scene's truth lay tens of centimetres off (the servo took its approach
    /// direction from that first target).
    pub fn on_state(&mut self, s: &RobotState) {
        if !self.scene.of_previous_scene(s.stamp_ns) {
            self.latest_state = Some(*s);
        }
        if let Some(r) = self.recorder.as_mut() {
            r.add_state(s);
        }
        let stopped =
            s.flags & ROBOT_FLAG_DEADLINE_STOP != 0 && s.velocity.iter().all(|v| v.abs() < 1e-9);
        self.faults.on_robot_state(s.stamp_ns, stopped);
    }

    /// Injects the faults whose time has come, through the supervisor of `pipeline`.
    pub fn inject_faults(&mut self, pipeline: &Pipeline) {
        self.faults.inject(pipeline);
    }

    /// Simulator truth of this episode (a previous episode's is ignored).
    pub fn on_truth(&mut self, t: &SimWorld) {
        if !self.scene.is_this_episode(t) {
            return;
        }
        if self.scene.confirmed_ns.is_none() {
            self.scene.confirmed_ns = Some(t.stamp_ns);
        }
        self.truth = Some(*t);
        if t.articulation.is_finite() {
            self.articulation_peak = self.articulation_peak.max(t.articulation);
        }
        self.true_history.push(t.stamp_ns, true_poses(t));
    }

    /// A 3D target of this episode's goal.
    pub fn on_lifted(&mut self, p: &PointTarget) {
        if self.goal_sent.is_none_or(|(g, _)| g.goal_id != p.goal_id) {
            return;
        }
        // An occluded target without a point (the tracker could not move it) carries nothing
        // the servo takes.
        let untracked = p.status == TargetStatus::Occluded.code() && p.point_odom == [0.0; 3];
        if usable(p.status) && !untracked && !self.primitive_began() {
            self.latest_lifted = Some(*p);
        }
    }

    /// The primitive began (or the episode ended): the servo acts on its committed estimate.
    fn primitive_began(&self) -> bool {
        matches!(
            self.last_phase,
            TaskPhase::Primitive | TaskPhase::Opening | TaskPhase::Done | TaskPhase::Failed
        )
    }

    /// A 2D target of this episode's goal: its stamp, a duplicate check, and its error against
    /// the true target's projection at its capture stamp. Another goal's (the previous
    /// episode's, still queued at the reset) is ignored: judged against this scene's truth it
    /// put the first pixel error of most episodes of an eval 40–140 px off.
    pub fn on_pixel(&mut self, p: &PixelTarget) {
        if self.goal_sent.is_none_or(|(g, _)| g.goal_id != p.goal_id) {
            return;
        }
        if self.measuring() {
            self.safety.on_pixel(p);
            // A hidden target the tracker could not move (no inliers) carries no position the
            // servo takes; from the primitive on, the servo acts on the estimate it committed to.
            let untracked = p.status == TargetStatus::Occluded.code() && p.inliers == 0;
            let acted_on = usable(p.status) && !untracked && !self.primitive_began();
            let at_capture = self.true_history.at(p.capture_ns);
            if let (true, Some(poses)) = (acted_on, at_capture) {
                if let Some([u, v]) = self.true_target_pixel(&poses) {
                    self.pixel_errors.push((p.u - u).hypot(p.v - v));
                }
            }
        }
        self.latest_pixel = Some(*p);
        if p.source == PixelSource::Detector.code() {
            self.fresh_pixel = Some(*p);
        }
    }

    /// An inpainted frame of this episode, for the picture.
    pub fn on_inpainted(&mut self, f: &InpaintedFrame) {
        if self.scene.of_previous_scene(f.header.capture_ns) {
            // Still on its way through the inpainter.
            return;
        }
        self.scene.inpainter_caught_up = true;
        let counts = &mut self.inpainted_frames;
        match f.inpainted {
            0 => counts.passthrough += 1,
            1 => counts.fill += 1,
            _ => counts.model += 1,
        }
        let n = f.header.pixels();
        self.sheet.latest_inpainted = Some((f.rgb[..3 * n].to_vec(), f.mask[..n].to_vec()));
    }

    /// A camera frame of this episode: recorded, the detector's newest box judged, the goal
    /// made on the first one (returned, to be sent) and a snapshot taken now and then.
    pub fn on_frame(&mut self, frame: &RgbdFrame) -> Result<Option<TaskGoal>> {
        if self.scene.of_previous_scene(frame.header.capture_ns) {
            return Ok(None);
        }
        self.frames_seen += 1;
        if let Some(r) = self.recorder.as_mut() {
            r.add_frame(frame)?;
        }
        let Some(t) = self.truth else {
            return Ok(None);
        };
        let poses = true_poses(&t);
        self.judge_detection(&poses);
        let goal = if self.goal_sent.is_none() && self.scene.inpainter_caught_up {
            Some(self.make_goal(frame.header.sequence, &poses)?)
        } else {
            None
        };
        if self.sheet.last.elapsed() >= Duration::from_millis(400) {
            self.snapshot(frame, &poses);
        }
        Ok(goal)
    }

    /// The true target's pixel in a true camera.
    fn true_target_pixel(&self, poses: &TruePoses) -> Option<[f64; 2]> {
        poses.project(&self.world.intrinsics, &self.world.scene.target.point)
    }

    /// Was the true target inside the box the detector chose? Judged until the primitive
    /// begins: from then on the servo acts on the estimate it committed to, and the target is
    /// between the fingers, where no detector is expected to see it.
    fn judge_detection(&mut self, poses: &TruePoses) {
        if self.primitive_began() {
            self.fresh_pixel = None;
            return;
        }
        let truth_px = self.true_target_pixel(poses);
        let (Some(p), Some(hits)) = (self.fresh_pixel.take(), self.detector_hits.as_mut()) else {
            return;
        };
        hits.frames += 1;
        if p.status != TargetStatus::Valid.code() {
            return;
        }
        hits.detected += 1;
        let b = p.bbox.map(f64::from);
        let m = HIT_MARGIN_PX;
        if truth_px
            .is_some_and(|[u, v]| u >= b[0] - m && u <= b[2] + m && v >= b[1] - m && v <= b[3] + m)
        {
            hits.hits += 1;
        }
    }

    /// The goal: semantic tasks name the target (the detector finds it); the others click it
    /// on this first frame — truth plus click noise.
    fn make_goal(&mut self, frame_sequence: u64, poses: &TruePoses) -> Result<TaskGoal> {
        let family = self.opts.task;
        if let Some(hits) = self.detector_hits.as_mut() {
            let camera_from_odom = poses.odom_from_camera.inverse();
            hits.start_label_margin_px = self
                .world
                .scene
                .label_margin_px(&camera_from_odom, &self.world.intrinsics);
        }
        let (label, click_uv) = if family.semantic() {
            (Text64::new(family.label()), [f64::NAN; 2])
        } else {
            let Some([u, v]) = self.true_target_pixel(poses) else {
                bail!("the target is not in front of the camera at the start pose");
            };
            let spec = &mut self.goal_spec;
            self.click = [
                u + spec.click_noise.sample(&mut spec.rng),
                v + spec.click_noise.sample(&mut spec.rng),
            ];
            (Text64::default(), self.click)
        };
        let goal = TaskGoal {
            goal_id: self.goal_id,
            stamp_ns: monotonic_ns(),
            label,
            click_u: click_uv[0],
            click_v: click_uv[1],
            click_frame_sequence: frame_sequence,
            interaction: self.goal_spec.interaction.code(),
            flags: self.goal_spec.flags,
            opening: self.opening_hint(),
        };
        self.goal_sent = Some((goal, Instant::now()));
        self.safety.goal_stamp_ns = goal.stamp_ns;
        if self.telemetry.is_some() {
            self.cpu_at_goal = self
                .pids
                .iter()
                .filter_map(|(n, pid)| cpu_seconds(*pid).map(|s| (n.clone(), s)))
                .collect();
        }
        Ok(goal)
    }

    /// After a grasp, in a world where the door or drawer moves (its truth carries the
    /// articulation): the head-camera estimate of its hinge or slide, as MOSART's step after
    /// the paper's grasp had it. The Rust world's targets do not move: no opening there.
    fn opening_hint(&self) -> OpeningHint {
        let moves = self.truth.is_some_and(|t| t.articulation.is_finite());
        if !moves || self.goal_spec.interaction != Interaction::Grasp {
            return OpeningHint::default();
        }
        let a = &self.world.scene.articulation;
        let kind = match a.kind {
            ArticulationKind::Door => OpeningKind::Hinge,
            ArticulationKind::Drawer => OpeningKind::Slide,
            _ => return OpeningHint::default(),
        };
        // The oracle opens along the true axis (the robot's odom is the truth's at the start).
        let (anchor, axis) = if self.opts.method == Method::Oracle {
            (a.anchor, a.axis)
        } else {
            (a.estimated_anchor, a.estimated_axis)
        };
        OpeningHint {
            kind: kind.code(),
            _pad: 0,
            axis_point: anchor.coords.into(),
            axis: axis.into(),
        }
    }

    /// The oracle's 3D target for a frame (`Method::Oracle` only, once the goal is out): the
    /// true target, moved by the difference between where the robot believes its tool is
    /// (its reported joints through the URDF) and where the tool truly is, so that the servo
    /// driving its belief to the target brings the true tool there; with the true surface
    /// normal, the bar's true axis and the target's true size. Published through the
    /// primitive (the servo follows an oracle's targets to the end), until the opening moves
    /// the target away with its door.
    pub fn oracle_target(&self, header: &shm_types::FrameHeader) -> Option<PointTarget> {
        let done = matches!(
            self.last_phase,
            TaskPhase::Opening | TaskPhase::Done | TaskPhase::Failed
        );
        if self.opts.method != Method::Oracle || done {
            return None;
        }
        let (goal, _) = self.goal_sent?;
        let state = self.latest_state?;
        let poses = true_poses(&self.truth?);
        let kin = self.world.robot.kinematics();
        let joints = svm_state::joints(&state.position);
        let grasp = kin.odom_from_link(&joints, kin.links.grasp_center);
        let (believed, truly) = match self.goal_spec.interaction {
            Interaction::Push => (
                grasp * nalgebra::Point3::new(svm_sim::world::PUSH_TOOL_REACH_M, 0.0, 0.0),
                poses.push_tip(),
            ),
            Interaction::Grasp => (grasp * nalgebra::Point3::origin(), poses.grasp_center()),
        };
        let target = &self.world.scene.target;
        let point = target.point + (believed - truly);
        let (axis, size) = match target.rule {
            svm_sim::scene::SuccessRule::Knob { radius, .. } => ([0.0; 3], [2.0 * radius; 2]),
            svm_sim::scene::SuccessRule::Handle { bar_radius } => (
                target.region.u.into(),
                [2.0 * target.region.half_u, 2.0 * bar_radius],
            ),
            svm_sim::scene::SuccessRule::Push => ([0.0; 3], [0.0; 2]),
        };
        let camera = kin.odom_from_link(&joints, kin.links.camera);
        Some(PointTarget {
            frame_sequence: header.sequence,
            capture_ns: header.capture_ns,
            goal_id: goal.goal_id,
            point_camera: (camera.inverse() * point).coords.into(),
            point_odom: point.coords.into(),
            depth_source: shm_types::DepthSource::Current.code(),
            status: TargetStatus::Valid.code(),
            axis_odom: axis,
            size_m: size,
            normal_odom: target.normal.into(),
            trace: header.trace,
            ..PointTarget::default()
        })
    }

    fn snapshot(&mut self, frame: &RgbdFrame, poses: &TruePoses) {
        self.sheet.last = Instant::now();
        let h = frame.header;
        let n = h.pixels();
        let tool_point = self.true_tool_point(poses);
        let (inpainted, mask) = self.sheet.latest_inpainted.clone().unzip();
        self.sheet.snapshots.push(Snapshot {
            t_s: self.started.elapsed().as_secs_f64(),
            width: h.width,
            height: h.height,
            rgb: frame.rgb[..3 * n].to_vec(),
            inpainted,
            mask,
            tracked: self
                .latest_pixel
                .map(|p| ([p.u, p.v], p.status == TargetStatus::Valid.code())),
            true_target: self.true_target_pixel(poses),
            tool: poses.project(&self.world.intrinsics, &tool_point),
            phase: self.last_phase,
        });
    }

    /// The servo's newest status of this episode's goal: phase changes, the servo phase's
    /// start (faults count from it), the point committed to at the primitive, and the end.
    pub fn on_status(&mut self, s: &TaskStatus) {
        let Some((goal, sent)) = self.goal_sent else {
            return;
        };
        if s.goal_id != goal.goal_id {
            return;
        }
        let phase = TaskPhase::try_from(s.phase).unwrap_or(TaskPhase::Idle);
        if phase == TaskPhase::Servo {
            self.faults.servo_began();
        }
        if phase == TaskPhase::Opening && self.region_at_grasp.is_none() {
            self.region_at_grasp = self
                .true_history
                .at(s.stamp_ns)
                .map(|poses| self.world.judge_from_poses(&poses, None));
        }
        if phase == TaskPhase::Primitive && self.lifted_error_at_primitive.is_none() {
            self.lifted_error_at_primitive = self.lifted_error();
            self.tool_offset_at_primitive = self.tool_offset(s.stamp_ns);
        }
        if phase != self.last_phase {
            self.safety.phase_marks.push((s.stamp_ns, phase));
            self.phases.push(PhaseMark {
                phase: phase.to_string(),
                t_s: sent.elapsed().as_secs_f64(),
            });
            self.last_phase = phase;
        }
        if matches!(phase, TaskPhase::Done | TaskPhase::Failed) && self.terminal.is_none() {
            self.terminal = Some((
                phase,
                s.reason.as_str().to_string(),
                sent.elapsed().as_secs_f64(),
            ));
            self.done_at = Some(Instant::now());
            self.safety.end_stamp_ns = s.stamp_ns;
        }
    }

    /// The point the servo committed to, against the truth in the camera that captured it.
    fn lifted_error(&self) -> Option<[f64; 3]> {
        let p = self.latest_lifted?;
        let poses = self.true_history.at(p.capture_ns)?;
        let truth = poses.odom_from_camera.inverse() * self.world.scene.target.point;
        Some([
            p.point_camera[0] - truth.x,
            p.point_camera[1] - truth.y,
            p.point_camera[2] - truth.z,
        ])
    }

    /// Where the true tool point (push tip or grasp centre) was against the target when the
    /// servo settled: its offsets along the target region's (u, v, normal). The primitive's
    /// open-loop motion starts from here, so this against the final offset splits an
    /// execution error into the servo's settling and the primitive's own motion.
    fn tool_offset(&self, stamp_ns: u64) -> Option<[f64; 3]> {
        let poses = self.true_history.at(stamp_ns)?;
        Some(
            self.world
                .scene
                .target
                .region
                .local(&self.true_tool_point(&poses)),
        )
    }

    /// The goal's tool point (push tip or grasp centre) of the true robot at `joints`.
    fn true_tool_point(&self, poses: &TruePoses) -> nalgebra::Point3<f64> {
        match self.goal_spec.interaction {
            Interaction::Push => poses.push_tip(),
            Interaction::Grasp => poses.grasp_center(),
        }
    }

    /// Every 100 ms: the reset sent again until confirmed, and whether the episode is over —
    /// 0.4 s after the end (the robot settles and its truth arrives), or at the time limit.
    pub fn on_tick(&mut self) -> Result<TickAction> {
        let reset = self.scene.due(self.opts.task)?;
        let settled = self
            .done_at
            .is_some_and(|t| t.elapsed() > Duration::from_millis(400));
        let timed_out = self.started.elapsed().as_secs_f64() > self.opts.timeout_s;
        Ok(TickAction {
            reset,
            stop: settled || timed_out,
        })
    }

    /// A stage's last heartbeat, for the telemetry.
    pub fn on_final_health(&mut self, stage: &str, h: &StageHealth) {
        if let Some(t) = self.telemetry.as_mut() {
            t.health.push((stage.to_string(), *h));
        }
    }

    /// The telemetry's window and CPU times.
    fn finish_telemetry(&mut self) {
        let window_s = self.goal_sent.map_or(0.0, |(_, sent)| {
            self.done_at
                .unwrap_or_else(Instant::now)
                .duration_since(sent)
                .as_secs_f64()
        });
        let Some(t) = self.telemetry.as_mut() else {
            return;
        };
        t.window_s = window_s;
        t.cpu_s = self
            .cpu_at_goal
            .iter()
            .filter_map(|(n, before)| {
                let pid = self.pids.iter().find(|(m, _)| m == n)?.1;
                cpu_seconds(pid).map(|now| (n.clone(), now - before))
            })
            .collect();
    }

    /// The end: the safety report and the faults' records, the recording closed, the
    /// judgement from the last truth, and the picture.
    pub fn finish(mut self) -> Result<EpisodeResult> {
        if self.safety.end_stamp_ns == 0 {
            self.safety.end_stamp_ns = monotonic_ns();
        }
        let safety = self.safety.report(self.servo);
        let faults = self.faults.records(&self.safety, self.servo);
        self.finish_telemetry();
        if let Some(r) = self.recorder.take() {
            let frames = r.finish()?;
            if let Some(dir) = &self.opts.record {
                eprintln!("recorded {frames} frames into {}", dir.display());
            }
        }
        let Some(t) = self.truth else {
            bail!("no simulator truth was received from the robot process");
        };
        let (judgement, outcome) = self.judge(&t);
        let (phase, reason, duration) = self.terminal.take().unwrap_or((
            TaskPhase::Failed,
            "timeout: the servo reported no end".into(),
            self.started.elapsed().as_secs_f64(),
        ));
        let success = episode_success(judgement.success, outcome.is_some(), phase);
        let failure_reason = if success {
            None
        } else if phase == TaskPhase::Failed {
            Some(reason)
        } else {
            Some(format!("imprecise: {}", judgement.reason))
        };
        if let Some(s) = self.sheet.snapshots.last_mut() {
            s.phase = phase;
        }
        let picture = self.draw()?;
        let opts = self.opts;
        Ok(EpisodeResult {
            task: opts.task,
            seed: opts.seed,
            method: opts.method,
            success,
            final_error_m: judgement.error_m,
            duration_s: duration,
            phases: self.phases,
            failure_reason,
            judgement: judgement.reason,
            offset_m: judgement.offset_m,
            outcome,
            click_px: self.click,
            picture,
            frames_seen: self.frames_seen,
            inpainted_frames: self.inpainted_frames,
            detector: self.detector_hits,
            pixel_error: PixelErrors::of(&self.pixel_errors),
            lifted_error_at_primitive_m: self.lifted_error_at_primitive,
            tool_offset_at_primitive_m: self.tool_offset_at_primitive,
            stage_pids: self.pids,
            faults,
            safety,
            supervision: Vec::new(),
            telemetry: self.telemetry,
        })
    }

    /// The truth's judgement of the end: the region rule from the true poses and the last
    /// contact; where the world moves the target's part (its truth carries the
    /// articulation), what the part did decides instead, and the region rule's verdict is
    /// kept beside it (a grasp's from the poses when the opening began).
    fn judge(&self, t: &SimWorld) -> (svm_sim::Judgement, Option<PhysicalOutcome>) {
        let contact = (t.contacts > 0).then(|| Contact {
            point: nalgebra::Point3::from(t.last_contact_point),
            solid: t.last_contact_solid as usize,
            object: t.last_contact_object as usize,
            role: self
                .world
                .scene
                .solids
                .get(t.last_contact_solid as usize)
                .map(|s| s.role)
                .unwrap_or(svm_sim::geometry::Role::Static),
            time_s: 0.0,
        });
        let region = self
            .world
            .judge_from_poses(&true_poses(t), contact.as_ref());
        if !t.articulation.is_finite() {
            return (region, None);
        }
        // A grasp is judged where it pulled from: by the end the door has carried the
        // gripper (or the gripper has let go) wherever it went.
        let region = self.region_at_grasp.clone().unwrap_or(region);
        let a = &self.world.scene.articulation;
        let peak = self.articulation_peak.max(t.articulation);
        let judged = if a.kind.judged_at_peak() {
            peak
        } else {
            t.articulation
        };
        let unit = a.joint.unit();
        let shown = |v: f64| match a.joint {
            svm_sim::scene::JointKind::Hinge => format!("{:.1}°", v.to_degrees()),
            svm_sim::scene::JointKind::Slide => format!("{:.1} mm", 1000.0 * v),
        };
        let success = judged >= a.success_at;
        let reason = format!(
            "{} {} ({} needed){}",
            a.kind.what(),
            shown(judged),
            shown(a.success_at),
            if success { "" } else { ": not far enough" }
        );
        let outcome = PhysicalOutcome {
            kind: a.kind,
            position: t.articulation,
            peak,
            success_at: a.success_at,
            unit,
            region_success: region.success,
            region_judgement: region.reason.clone(),
        };
        (
            svm_sim::Judgement {
                success,
                reason,
                ..region
            },
            Some(outcome),
        )
    }

    /// The contact sheet, in the episode's output folder.
    fn draw(&self) -> Result<std::path::PathBuf> {
        let out = &self.opts.out;
        std::fs::create_dir_all(out)
            .map_err(|e| anyhow!("cannot create {}: {e}", out.display()))?;
        let picture = out.join(format!(
            "{}-{}-{}.png",
            self.opts.task.name(),
            self.opts.seed,
            self.opts.method.name()
        ));
        contact_sheet(&self.sheet.snapshots, 6)
            .save(&picture)
            .map_err(|e| anyhow!("cannot write {}: {e}", picture.display()))?;
        Ok(picture)
    }
}

/// What wakes the evaluator.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EpisodeInput {
    /// `camera/rgbd`.
    Frame,
    /// `task/status`.
    Status,
    /// `sim/world`.
    Truth,
    /// `perception/pixel`.
    Pixel,
    /// `inpainter/frame`.
    Inpainted,
}

/// The evaluator's 100 ms tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EpisodeTick;

/// [`EpisodeObserver`] on its ports: the evaluator's own node in the pipeline's domain.
struct EpisodePorts<'a> {
    observer: EpisodeObserver<'a>,
    pipeline: &'a Pipeline,
    frames: Input<RgbdFrame>,
    inpainted: Input<InpaintedFrame>,
    pixels: Input<PixelTarget>,
    statuses: Input<TaskStatus>,
    truths: Input<SimWorld>,
    states: Input<RobotState>,
    lifted: Input<PointTarget>,
    commands: Input<RobotCommand>,
    healths: Vec<(String, Input<StageHealth>)>,
    bridge_link: Input<BridgeLink>,
    /// While the pipeline's bridge has not heard its peer: when the wait began. A goal
    /// given before the other half hears it would be lost or stale (perception takes a
    /// click older than its first frame for a restart's), so none is given until then.
    link_wait: Option<Instant>,
    goals: Output<TaskGoal>,
    resets: Output<SimReset>,
    /// The oracle's 3D targets (`Method::Oracle` only), on `lifter/point`.
    oracle_points: Option<Output<PointTarget>>,
}

impl<'a> EpisodePorts<'a> {
    fn open(
        stage: &Stage,
        observer: EpisodeObserver<'a>,
        pipeline: &'a Pipeline,
    ) -> Result<(Self, Wakes<EpisodeInput, EpisodeTick>)> {
        let names = stage.names();
        let healths = svm_supervisor::STAGES
            .iter()
            .map(|s| stage.input(&names.health(s)).map(|i| (s.to_string(), i)))
            .collect::<Result<Vec<_>, _>>()?;
        let oracle = observer.opts.method == Method::Oracle;
        let this = Self {
            observer,
            pipeline,
            frames: stage.input(&names.camera_rgbd())?,
            inpainted: stage.input(&names.inpainter_frame())?,
            pixels: stage.input(&names.perception_pixel())?,
            statuses: stage.input(&names.task_status())?,
            truths: stage.input(&names.sim_world())?,
            states: stage.input(&names.robot_state())?,
            lifted: stage.input(&names.lifter_point())?,
            commands: stage.input(&names.robot_command())?,
            healths,
            bridge_link: stage.input(&names.bridge_link("bridge"))?,
            link_wait: pipeline
                .report()
                .iter()
                .any(|s| s.name == "bridge")
                .then(Instant::now),
            goals: stage.output(&names.task_goal())?,
            resets: stage.output(&names.sim_reset())?,
            oracle_points: oracle
                .then(|| stage.output(&names.lifter_point()))
                .transpose()?,
        };
        let wakes = Wakes::new()
            .on(&this.frames, EpisodeInput::Frame)
            .on(&this.statuses, EpisodeInput::Status)
            .on(&this.truths, EpisodeInput::Truth)
            .on(&this.pixels, EpisodeInput::Pixel)
            .on(&this.inpainted, EpisodeInput::Inpainted)
            .every(Duration::from_millis(100), EpisodeTick);
        Ok((this, wakes))
    }

    /// What every wake takes first: commands, states, due faults, truth (a target is judged
    /// against the truth at its capture stamp, which must have been taken in before), and
    /// 3D targets.
    fn take_common(&mut self) -> Result<()> {
        let o = &mut self.observer;
        self.commands.drain(|c| o.on_command(c))?;
        self.states.drain(|s| o.on_state(s))?;
        o.inject_faults(self.pipeline);
        self.truths.drain(|t| o.on_truth(t))?;
        self.lifted.drain(|p| o.on_lifted(p))?;
        Ok(())
    }

    /// Whether the episode still waits for the bridge's peer (frames before it are skipped);
    /// an error once it waited [`LINK_WAIT`].
    fn link_pending(&mut self) -> Result<bool> {
        let Some(since) = self.link_wait else {
            return Ok(false);
        };
        if let Some(link) = self.bridge_link.latest()? {
            if link.connected == 1 {
                tracing::info!(
                    waited_s = since.elapsed().as_secs_f64(),
                    rtt_ms = link.rtt_last_us * 1e-3,
                    "the bridge hears its peer: giving the goal"
                );
                self.link_wait = None;
                return Ok(false);
            }
        }
        if since.elapsed() > LINK_WAIT {
            bail!(
                "the pipeline's bridge heard no peer within {} s: is the other half running (e.g. `svm up --config config/remote-gpu.toml`), and do its --connect and this --listen name one endpoint?",
                LINK_WAIT.as_secs()
            );
        }
        Ok(true)
    }

    /// The result, after one last look at the truth and at every stage's heartbeat.
    fn finish(mut self) -> Result<EpisodeResult> {
        let o = &mut self.observer;
        self.truths.drain(|t| o.on_truth(t))?;
        for (name, input) in &self.healths {
            if let Some(h) = input.latest()? {
                o.on_final_health(name, &h);
            }
        }
        if let Some(link) = self.bridge_link.latest()? {
            if let Some(t) = o.telemetry.as_mut() {
                t.bridge = Some(*link);
            }
        }
        self.observer.finish()
    }
}

/// How long an episode waits for the bridge's peer before it gives up.
const LINK_WAIT: Duration = Duration::from_secs(30);

impl svm_stage::Node for EpisodePorts<'_> {
    type Input = EpisodeInput;
    type Tick = EpisodeTick;
    type Error = anyhow::Error;

    fn on_input(&mut self, input: EpisodeInput) -> Result<Handled> {
        self.take_common()?;
        let waiting_for_link = input == EpisodeInput::Frame && self.link_pending()?;
        let o = &mut self.observer;
        match input {
            EpisodeInput::Truth => {}
            EpisodeInput::Pixel => {
                self.pixels.drain(|p| o.on_pixel(p))?;
            }
            EpisodeInput::Inpainted => {
                if let Some(f) = self.inpainted.latest()? {
                    o.on_inpainted(&f);
                }
            }
            EpisodeInput::Frame if waiting_for_link => {}
            EpisodeInput::Frame => {
                if let Some(frame) = self.frames.latest()? {
                    if let Some(goal) = o.on_frame(&frame)? {
                        self.goals.send(&goal)?;
                    }
                    if let (Some(out), Some(p)) =
                        (self.oracle_points.as_mut(), o.oracle_target(&frame.header))
                    {
                        out.send(&p)?;
                    }
                }
            }
            EpisodeInput::Status => {
                let mut newest = None;
                self.statuses.drain(|s| newest = Some(*s))?;
                if let Some(s) = newest {
                    o.on_status(&s);
                }
            }
        }
        Ok(Handled::Idle)
    }

    fn on_tick(&mut self, EpisodeTick: EpisodeTick) -> Result<Handled> {
        self.take_common()?;
        let action = self.observer.on_tick()?;
        if let Some(r) = action.reset {
            self.resets.send(&r)?;
        }
        Ok(if action.stop {
            Handled::Stop
        } else {
            Handled::Idle
        })
    }
}

/// Runs one episode on the running `pipeline`: the evaluator's node joins the pipeline's
/// domain, sends the reset and the goal, and watches until the end.
pub(crate) fn drive(
    opts: &EpisodeOptions,
    endpoint: &Endpoint,
    world: &World,
    pipeline: &Pipeline,
    servo: ServoLimits,
    episode: EpisodeStart,
) -> Result<EpisodeResult> {
    let mut stage = Stage::start(endpoint.config("evaluator", "sim"))?;
    let pids = pipeline
        .report()
        .into_iter()
        .map(|s| (s.name, s.pid))
        .collect();
    let observer = EpisodeObserver::new(opts, world, pids, servo, episode)?;
    let (mut ports, wakes) = EpisodePorts::open(&stage, observer, pipeline)?;
    if let Some(r) = ports.observer.first_reset() {
        ports.resets.send(&r)?;
    }
    stage.run_node(&mut ports, &wakes)?;
    ports.finish()
}

/// Whether an episode succeeded, from the truth's judgement of its end and the servo's last
/// phase. Where physics judges (`physical`: the truth carries the articulation) what the part
/// did is the outcome, as in the paper: a drawer pulled past 24 cm is open even when the arm
/// then runs out of travel and the servo reports a stall. Elsewhere the region rule judges the
/// servo's end, and only a finished task has one.
fn episode_success(judged: bool, physical: bool, phase: TaskPhase) -> bool {
    judged && (physical || phase == TaskPhase::Done)
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;

    #[test]
    fn physics_judges_what_the_part_did_whatever_the_servo_reported() {
        // A drawer past its mark after the servo stalled: open, in a world with physics…
        assert!(episode_success(true, true, TaskPhase::Failed));
        // …but a region rule judges only a finished task.
        assert!(!episode_success(true, false, TaskPhase::Failed));
        assert!(episode_success(true, false, TaskPhase::Done));
        assert!(!episode_success(false, true, TaskPhase::Done));
    }
    use crate::Method;
    use shm_types::{Interaction, TaskFamily};
    use svm_kinematics::StretchKinematics;
    use svm_sim::{GripperModel, SceneSpec};
    use svm_supervisor::StageLogs;

    fn options() -> EpisodeOptions {
        EpisodeOptions {
            config: svm_supervisor::default_config(),
            backends: Vec::new(),
            scenes: None,
            task: TaskFamily::LightButton,
            seed: 3,
            method: Method::Svm,
            out: std::env::temp_dir().join(format!("svm-observer-{}", std::process::id())),
            timeout_s: 90.0,
            log_stages: StageLogs::Quiet,
            faults: Vec::new(),
            record: None,
            telemetry: false,
            viewer: None,
        }
    }

    fn world() -> World {
        world_of(TaskFamily::LightButton)
    }

    fn world_of(task: TaskFamily) -> World {
        let kinematics = Arc::new(StretchKinematics::load_default().expect("URDF"));
        let gripper = Arc::new(GripperModel::load(&kinematics).expect("meshes"));
        let spec = SceneSpec::default_spec().expect("scenes");
        World::new(&spec, task, 3, kinematics, gripper).expect("world")
    }

    fn truth(world: &World, episode: u64, stamp_ns: u64) -> SimWorld {
        let joints = world.robot.true_joints();
        let poses = world.true_poses_for_true_joints(&joints);
        SimWorld {
            stamp_ns,
            episode,
            scene_seed: 3,
            family: TaskFamily::LightButton.code(),
            true_position: svm_state::positions(&joints),
            odom_from_camera: svm_state::pose_of(&poses.odom_from_camera),
            odom_from_grasp: svm_state::pose_of(&poses.odom_from_grasp),
            odom_from_push_tool: svm_state::pose_of(&poses.odom_from_push_tool),
            fingertips: poses.fingertips.map(|p| p.coords.into()),
            ..SimWorld::default()
        }
    }

    fn frame(sequence: u64, capture_ns: u64) -> Box<RgbdFrame> {
        let mut f: Box<RgbdFrame> = bytemuck::zeroed_box();
        f.header.sequence = sequence;
        f.header.capture_ns = capture_ns;
        f.header.width = 640;
        f.header.height = 480;
        f
    }

    fn servo() -> ServoLimits {
        ServoLimits {
            period_ns: 10_000_000,
            max_target_age_s: 0.5,
        }
    }

    #[test]
    fn the_first_frame_gets_the_goal_a_noisy_click_on_the_true_target() {
        let (opts, world) = (options(), world());
        let start = EpisodeStart {
            goal_id: 7,
            reset: None,
        };
        let mut observer =
            EpisodeObserver::new(&opts, &world, Vec::new(), servo(), start).expect("observer");
        assert_eq!(
            observer.on_frame(&frame(1, 900)).expect("frame"),
            None,
            "no truth yet"
        );
        observer.on_truth(&truth(&world, 0, 1000));
        let Some(goal) = observer.on_frame(&frame(2, 1000)).expect("frame") else {
            panic!("the goal comes with the first frame that has a truth")
        };
        assert_eq!(goal.goal_id, 7);
        assert_eq!(goal.click_frame_sequence, 2);
        assert_eq!(goal.interaction, Interaction::Push.code());
        assert!(goal.label.as_str().is_empty(), "a clicked task");
        let joints = world.robot.true_joints();
        let Some([u, v]) = world.project_for_true_joints(&joints, &world.scene.target.point) else {
            panic!("the target is in view at the start")
        };
        let off = (goal.click_u - u).hypot(goal.click_v - v);
        assert!(off < 20.0, "3 px of click noise per axis, {off:.1} px off");
        assert_eq!(
            observer.on_frame(&frame(3, 1100)).expect("frame"),
            None,
            "one goal"
        );
    }

    #[test]
    fn a_grasp_in_a_world_with_physics_keeps_the_region_verdict_of_its_pull() {
        let opts = EpisodeOptions {
            task: TaskFamily::KnobCabinet,
            ..options()
        };
        let world = world_of(TaskFamily::KnobCabinet);
        let (mut observer, goal) = observer_with_goal(&opts, &world, 7);
        let mut end = truth(&world, 0, 5000);
        end.articulation = 0.2;
        // The robot at rest is nowhere near the knob: the end's region rule fails…
        let (_, outcome) = observer.judge(&end);
        assert!(outcome.is_some_and(|o| !o.region_success));
        // …but the verdict comes from the poses when the opening began.
        observer.on_status(&TaskStatus {
            goal_id: goal.goal_id,
            phase: TaskPhase::Opening.code(),
            stamp_ns: 1000,
            ..TaskStatus::default()
        });
        let Some(at_grasp) = observer.region_at_grasp.as_mut() else {
            panic!("the opening's start is judged from the truth at its stamp")
        };
        assert!(!at_grasp.success, "the same rest pose");
        at_grasp.success = true;
        at_grasp.reason = "grasped the knob".into();
        let (judgement, outcome) = observer.judge(&end);
        let Some(outcome) = outcome else {
            panic!("an articulated truth")
        };
        assert!(outcome.region_success);
        assert_eq!(outcome.region_judgement, "grasped the knob");
        assert!(
            !judgement.success,
            "the door opened 11°, not the 60° needed"
        );
    }

    /// An observer of goal `goal_id` that has seen a truth and made its goal on frame 2.
    fn observer_with_goal<'a>(
        opts: &'a EpisodeOptions,
        world: &'a World,
        goal_id: u64,
    ) -> (EpisodeObserver<'a>, TaskGoal) {
        let start = EpisodeStart {
            goal_id,
            reset: None,
        };
        let mut observer =
            EpisodeObserver::new(opts, world, Vec::new(), servo(), start).expect("observer");
        observer.on_truth(&truth(world, 0, 1000));
        let Some(goal) = observer.on_frame(&frame(2, 1000)).expect("frame") else {
            panic!("the goal")
        };
        (observer, goal)
    }

    #[test]
    fn only_the_goals_own_pixel_targets_are_judged() {
        let (opts, world) = (options(), world());
        let (mut observer, goal) = observer_with_goal(&opts, &world, 7);
        let pixel = |goal_id: u64, u: f64, v: f64| PixelTarget {
            goal_id,
            frame_sequence: 2,
            capture_ns: 1000,
            u,
            v,
            status: TargetStatus::Valid.code(),
            source: PixelSource::Tracker.code(),
            ..PixelTarget::default()
        };
        // The previous episode's goal, far from this scene's target: not judged.
        observer.on_pixel(&pixel(6, 10.0, 10.0));
        assert!(observer.pixel_errors.is_empty());
        observer.on_pixel(&pixel(goal.goal_id, goal.click_u, goal.click_v));
        assert_eq!(observer.pixel_errors.len(), 1);
        assert!(
            observer.pixel_errors[0] < 20.0,
            "{:?}",
            observer.pixel_errors
        );
    }

    #[test]
    fn pixel_targets_the_servo_does_not_act_on_are_not_judged() {
        let (opts, world) = (options(), world());
        let (mut observer, goal) = observer_with_goal(&opts, &world, 8);
        let pixel = |status: TargetStatus, inliers: u32| PixelTarget {
            goal_id: goal.goal_id,
            frame_sequence: 2,
            capture_ns: 1000,
            u: goal.click_u,
            v: goal.click_v,
            status: status.code(),
            inliers,
            source: PixelSource::Tracker.code(),
            ..PixelTarget::default()
        };
        observer.on_pixel(&pixel(TargetStatus::Valid, 41));
        // Hidden and moved by the tracker: the servo takes it.
        observer.on_pixel(&pixel(TargetStatus::Occluded, 12));
        assert_eq!(observer.pixel_errors.len(), 2);
        // Hidden and not moved: no position the servo takes.
        observer.on_pixel(&pixel(TargetStatus::Occluded, 0));
        assert_eq!(observer.pixel_errors.len(), 2);
        // From the primitive on the servo acts on its committed estimate.
        observer.on_status(&TaskStatus {
            goal_id: goal.goal_id,
            phase: TaskPhase::Primitive.code(),
            ..TaskStatus::default()
        });
        observer.on_pixel(&pixel(TargetStatus::Valid, 41));
        assert_eq!(observer.pixel_errors.len(), 2);
    }

    /// The reset to episode 4 and an observer of goal 9 that starts with it.
    fn observer_after_reset<'a>(
        opts: &'a EpisodeOptions,
        world: &'a World,
    ) -> (EpisodeObserver<'a>, SimReset) {
        let reset = SimReset {
            episode: 4,
            scene_seed: 3,
            family: TaskFamily::LightButton.code(),
            ..SimReset::default()
        };
        let start = EpisodeStart {
            goal_id: 9,
            reset: Some(reset),
        };
        let observer =
            EpisodeObserver::new(opts, world, Vec::new(), servo(), start).expect("observer");
        (observer, reset)
    }

    #[test]
    fn after_a_reset_no_frame_of_the_previous_scene_is_clicked() {
        let (opts, world) = (options(), world());
        let (mut observer, reset) = observer_after_reset(&opts, &world);
        assert_eq!(observer.first_reset(), Some(reset));
        // The previous episode's truth and frames are ignored.
        observer.on_truth(&truth(&world, 3, 1000));
        assert_eq!(observer.on_frame(&frame(1, 1000)).expect("frame"), None);
        assert_eq!(
            observer.on_tick().expect("tick").reset,
            Some(reset),
            "sent again"
        );
        // The new episode's truth confirms the reset; frames before it are still the old scene.
        observer.on_truth(&truth(&world, 4, 2000));
        assert_eq!(observer.on_tick().expect("tick").reset, None, "confirmed");
        assert_eq!(observer.on_frame(&frame(2, 1500)).expect("frame"), None);
        // A new-scene frame, but the inpainter has not passed one on yet.
        assert_eq!(observer.on_frame(&frame(3, 2000)).expect("frame"), None);
        let mut inpainted: Box<InpaintedFrame> = bytemuck::zeroed_box();
        inpainted.header = frame(3, 2000).header;
        observer.on_inpainted(&inpainted);
        let goal = observer.on_frame(&frame(4, 2100)).expect("frame");
        assert!(goal.is_some_and(|g| g.goal_id == 9 && g.click_frame_sequence == 4));
    }

    #[test]
    fn after_a_reset_the_oracle_moves_its_target_by_this_scenes_state_only() {
        let opts = EpisodeOptions {
            method: Method::Oracle,
            ..options()
        };
        let world = world();
        let (mut observer, _) = observer_after_reset(&opts, &world);
        let state_at = |stamp_ns: u64, base_x: f64| {
            let mut joints = world.robot.true_joints();
            joints.base_x += base_x;
            RobotState {
                stamp_ns,
                position: svm_state::positions(&joints),
                ..RobotState::default()
            }
        };
        // The previous episode's last state, queued behind the reset: the base 40 cm away.
        observer.on_state(&state_at(1500, 0.4));
        observer.on_truth(&truth(&world, 4, 2000));
        let mut inpainted: Box<InpaintedFrame> = bytemuck::zeroed_box();
        inpainted.header = frame(3, 2000).header;
        observer.on_inpainted(&inpainted);
        assert!(observer.on_frame(&frame(4, 2100)).expect("frame").is_some());
        let header = frame(5, 2100).header;
        assert!(
            observer.oracle_target(&header).is_none(),
            "no state of this scene yet"
        );
        observer.on_state(&state_at(2100, 0.0));
        let Some(target) = observer.oracle_target(&header) else {
            panic!("a state and a truth of this scene")
        };
        let point = nalgebra::Point3::from(nalgebra::Vector3::from(target.point_odom));
        let off = (point - world.scene.target.point).norm();
        // Moved by the robot's own errors (centimetres), not by the stale base's 40 cm.
        assert!(off < 0.05, "the oracle's target {off:.3} m off the truth");
    }
}
