//! The perception stage as a node. A goal with a label is searched for on every frame by the
//! detector (`detector:onnx`); a clicked goal is tracked, by the KLT tracker or a learned
//! point-tracking model (`tracker:onnx`, see [`crate::onnx_tracker`]). A tracker that starts
//! after its goal — restarted or swapped in — re-acquires the target from the lifter's last
//! 3D point (see [`crate::reacquire`]).

use nalgebra::Point3;
use shm_types::{
    monotonic_ns, FrameHeader, InpaintedFrame, PixelSource, PixelTarget, PointTarget, RgbdFrame,
    RobotState, TargetStatus, TaskGoal, GOAL_FLAG_REFINE_CLICK,
};
use svm_camera_model::Pinhole;
use svm_kinematics::StretchKinematics;
use svm_stage::{Handled, Input, Never, Output, Stage, StageError, Wakes};
use svm_state::StateHistory;

use crate::click::{ClickRefineParams, ClickRefiner, ClickView, Retry};
use crate::detector::{Association, DetectError, Detection, Detector, FrameSource, Prior, Wanted};
use crate::klt::Gray;
use crate::onnx_tracker::{OnnxPointTracker, TrackError};
use crate::reacquire::{self, RunawayGuard, RUNAWAY_GATE_M};
use crate::tracker::{pixel_in_mask, Depth, PointTracker, TrackUpdate, TrackerParams};

/// How far (px) from where the target was last seen a detection may be to be the target again.
/// Targets move a few pixels per frame at servo speeds; neighbouring knobs and handles are
/// ≥ 100 px apart at arm's length.
const ASSOCIATION_GATE_PX: f32 = 60.0;

/// How long (s) the detector's target is waited for, when missed, before another detection
/// may become the target.
const ASSOCIATION_PATIENCE_S: f64 = 1.0;

/// The perception stage's state between frames.
pub struct PerceptionNode {
    detector: Option<Detector>,
    params: TrackerParams,
    kinematics: StretchKinematics,
    states: StateHistory,
    /// The lifter's newest 3D point of the running goal, for re-acquiring it.
    last_estimate: Option<PointTarget>,
    waiting_logged: bool,
    goal: Option<TaskGoal>,
    /// How clicked goals are tracked, and the running goal's track.
    tracker: ClickTracker,
    /// The running goal's click refinement (`GOAL_FLAG_REFINE_CLICK`).
    click_refiner: ClickRefiner,
    /// A label goal's classes, resolved once per goal.
    wanted: Option<Wanted>,
    /// The detector's target held over frames.
    association: Association,
    /// A clicked target's 3D estimates against its first one (see [`RunawayGuard`]).
    runaway: RunawayGuard,
    /// The anchor to start the tracker again from, on the next frame, after a runaway.
    reseat_at: Option<Point3<f64>>,
}

impl PerceptionNode {
    /// Perception with the KLT tracker of `params` and, for `detector:onnx`, a detector.
    pub fn new(
        detector: Option<Detector>,
        params: TrackerParams,
        kinematics: StretchKinematics,
    ) -> Self {
        Self {
            detector,
            tracker: ClickTracker::Klt(None),
            params,
            kinematics,
            states: StateHistory::new(100),
            last_estimate: None,
            waiting_logged: false,
            goal: None,
            click_refiner: ClickRefiner::new(ClickRefineParams::default()),
            wanted: None,
            association: Association::new(ASSOCIATION_PATIENCE_S),
            runaway: RunawayGuard::new(RUNAWAY_GATE_M),
            reseat_at: None,
        }
    }

    /// Clicked goals tracked by `learned` instead of the KLT tracker (`tracker:onnx`).
    pub fn with_learned_tracker(mut self, learned: OnnxPointTracker) -> Self {
        self.tracker = ClickTracker::Learned {
            model: Box::new(learned),
            running: false,
        };
        self
    }

    /// Which frame the detector reads (the inpainted one without a detector).
    pub fn detector_source(&self) -> FrameSource {
        self.detector
            .as_ref()
            .map_or(FrameSource::Inpainted, |d| d.file.source)
    }

    /// The running goal.
    pub fn goal(&self) -> Option<&TaskGoal> {
        self.goal.as_ref()
    }

    /// The newest goal. A new one drops the tracker; a label is resolved to the detector's
    /// classes here, once — a label the detector cannot serve, or any label without a
    /// detector, is refused (logged, the goal ignored) and the stage keeps running.
    pub fn on_goal(&mut self, g: &TaskGoal) {
        if self.goal.is_some_and(|old| old.goal_id == g.goal_id) {
            return;
        }
        tracing::info!(goal = g.goal_id, u = g.click_u, v = g.click_v, "new goal");
        self.goal = (g.goal_id != 0).then_some(*g);
        self.tracker.stop();
        self.click_refiner = ClickRefiner::new(ClickRefineParams::default());
        self.wanted = None;
        self.association = Association::new(ASSOCIATION_PATIENCE_S);
        self.runaway = RunawayGuard::new(RUNAWAY_GATE_M);
        self.reseat_at = None;
        let label = g.label.as_str();
        if self.goal.is_none() || label.is_empty() {
            return;
        }
        match self
            .detector
            .as_ref()
            .map(|d| d.file.wanted(&d.path, label))
        {
            Some(Ok(w)) => self.wanted = Some(w),
            Some(Err(e)) => {
                tracing::error!("{e}; goal {} ignored", g.goal_id);
                self.goal = None;
            }
            None => {
                tracing::error!(
                    label,
                    "a semantic goal needs backend detector:onnx; ignored"
                );
                self.goal = None;
            }
        }
    }

    /// A robot state, for the camera pose at a frame's capture.
    pub fn on_state(&mut self, state: &RobotState) {
        self.states.push(state);
    }

    /// A 3D target from the lifter: kept when it is an estimate of the running goal's target.
    pub fn on_lifted(&mut self, point: &PointTarget) {
        let Some(estimate) = self.goal.and_then(|g| reacquire::odom_estimate(point, &g)) else {
            return;
        };
        self.last_estimate = Some(*point);
        // Only a track can run away; a detector finds the target anew on every frame.
        if self.tracker.is_running() {
            if let Some(anchor) = self.runaway.check(&estimate, point.capture_ns) {
                self.reseat_at = Some(anchor);
            }
        }
    }

    /// The inpainter's frame: detected on (a label goal whose detector reads it) or tracked
    /// (a clicked goal). The 2D target to publish, if any.
    pub fn on_frame(&mut self, frame: &InpaintedFrame) -> Result<Option<PixelTarget>, FrameError> {
        let Some(goal) = self.goal else {
            return Ok(None);
        };
        if !reacquire::frame_serves_goal(&goal, &frame.header) {
            return Ok(None);
        }
        let n = frame.header.pixels();
        if self.wanted.is_some() {
            if self.detector_source() != FrameSource::Inpainted {
                return Ok(None);
            }
            return Ok(self.detect(&goal, &frame.header, &frame.rgb, Some(&frame.mask[..n]))?);
        }
        Ok(self.track(&goal, frame)?)
    }

    /// The camera's frame: detected on when the detector's file says `source = "raw"`.
    pub fn on_raw_frame(&mut self, frame: &RgbdFrame) -> Result<Option<PixelTarget>, DetectError> {
        let Some(goal) = self.goal else {
            return Ok(None);
        };
        if self.wanted.is_none()
            || self.detector_source() != FrameSource::Raw
            || !reacquire::frame_serves_goal(&goal, &frame.header)
        {
            return Ok(None);
        }
        self.detect(&goal, &frame.header, &frame.rgb, None)
    }

    /// The target among the detections of the wanted classes: boxes mostly on the gripper
    /// mask dropped, then the one nearest where the lifter last put the target, or else the
    /// one nearest the image centre (the paper's rule, which picks the target at the start).
    fn detect(
        &mut self,
        goal: &TaskGoal,
        header: &FrameHeader,
        rgb: &[u8],
        mask: Option<&[u8]>,
    ) -> Result<Option<PixelTarget>, DetectError> {
        // The lifter's last point of this goal, where this frame's camera sees it.
        let prior = self
            .last_estimate
            .and_then(|p| reacquire::odom_estimate(&p, goal))
            .and_then(|p| self.pixel_in_frame(&p, header))
            .map(|pixel| Prior {
                pixel,
                gate_px: ASSOCIATION_GATE_PX,
            });
        let (Some(detector), Some(wanted)) = (self.detector.as_mut(), self.wanted.as_ref()) else {
            return Ok(None);
        };
        let (w, h) = (header.width as usize, header.height as usize);
        let detections = detector.detect_wanted(&rgb[..3 * w * h], w, h, wanted)?;
        let target = self.association.choose(
            &detections,
            mask,
            w,
            h,
            detector.file.max_box_on_mask,
            prior,
            header.capture_ns,
        );
        tracing::debug!(
            seq = header.sequence,
            detections = detections.len(),
            chosen = target.is_some(),
            "detect"
        );
        Ok(Some(detection_target(
            header,
            goal,
            target,
            detections.len(),
        )))
    }

    /// Where a tracker for `goal` starts on a frame captured at `capture_ns`: the click while
    /// it is fresh; after that (this instance joined after the goal), the lifter's last 3D
    /// point projected through the camera pose at capture — or nowhere yet.
    fn start_point(&mut self, goal: &TaskGoal, header: &FrameHeader) -> Option<[f32; 2]> {
        if reacquire::click_is_fresh(goal, header.capture_ns) {
            return Some([goal.click_u as f32, goal.click_v as f32]);
        }
        let pixel = self
            .last_estimate
            .and_then(|p| reacquire::odom_estimate(&p, goal))
            .and_then(|p| self.pixel_in_frame(&p, header));
        match pixel {
            Some(px) => tracing::info!(
                goal = goal.goal_id,
                u = px[0],
                v = px[1],
                "re-acquired the target from the lifter's last 3D point"
            ),
            None if !self.waiting_logged => {
                self.waiting_logged = true;
                tracing::warn!(
                    goal = goal.goal_id,
                    "the goal is older than this instance: waiting for the lifter's last 3D point to re-acquire the target"
                );
            }
            None => {}
        }
        pixel
    }

    /// The click moved to the centre of the part it landed on, or as given while that part
    /// cannot be trusted (see [`crate::click`]).
    fn refined_click(
        &mut self,
        goal: &TaskGoal,
        view: &ClickView<'_>,
        click: [f32; 2],
    ) -> [f32; 2] {
        match self.click_refiner.start(view, click) {
            Ok(r) => {
                tracing::info!(
                    goal = goal.goal_id,
                    u = r.pixel[0],
                    v = r.pixel[1],
                    shift_px = r.shift_px,
                    area_px = r.area_px,
                    compact = r.compact,
                    "click refined to the centre of its part"
                );
                r.pixel
            }
            Err(why) => {
                tracing::info!(
                    goal = goal.goal_id,
                    "click kept as given for now: {why}; tried again while it is tracked"
                );
                click
            }
        }
    }

    /// The tracked target, moved once to its part's centre when a click refused at first is
    /// refined on this frame.
    fn refined_later(
        &mut self,
        goal: &TaskGoal,
        view: &ClickView<'_>,
        target: [f32; 2],
    ) -> [f32; 2] {
        match self.click_refiner.retry(view, target) {
            Retry::Refined(r) => {
                tracing::info!(
                    goal = goal.goal_id,
                    u = r.pixel[0],
                    v = r.pixel[1],
                    shift_px = r.shift_px,
                    "tracked click refined to the centre of its part, now seen whole"
                );
                self.tracker.move_target(r.pixel, view.depth);
                r.pixel
            }
            Retry::GaveUp => {
                tracing::info!(
                    goal = goal.goal_id,
                    "click never refined: its part was never seen whole"
                );
                target
            }
            Retry::Idle | Retry::Waiting => target,
        }
    }

    /// Where an odom point lies in the frame of `header`, through the camera pose at its
    /// capture; `None` without a robot state for it, behind the camera or off the image.
    fn pixel_in_frame(&self, point_odom: &Point3<f64>, header: &FrameHeader) -> Option<[f32; 2]> {
        let pose = self
            .states
            .odom_from_camera_at(&self.kinematics, header.capture_ns)?;
        let (w, h) = (header.width as usize, header.height as usize);
        reacquire::project_into_frame(point_odom, &pose, &Pinhole::from_header(header), w, h)
    }

    /// After a runaway (see [`RunawayGuard`]): where the goal's first 3D estimate lies in this
    /// frame, to start the tracker again from; `None` when there was no runaway, or the anchor
    /// is off this frame (then the next frame is tried).
    fn reseat_pixel(&mut self, goal: &TaskGoal, h: &FrameHeader) -> Option<[f32; 2]> {
        let px = self.pixel_in_frame(&self.reseat_at?, h)?;
        let ran_to = self.tracker.target().unwrap_or([f32::NAN; 2]);
        tracing::warn!(
            goal = goal.goal_id,
            from_u = ran_to[0],
            from_v = ran_to[1],
            u = px[0],
            v = px[1],
            "the track ran away from the target's first 3D estimate (caught on something that moves with the camera): tracking again from there"
        );
        self.reseat_at = None;
        self.runaway.reseated(h.capture_ns);
        Some(px)
    }

    /// The clicked target in `frame`: a new tracker at its start point (or where a runaway
    /// re-seats it), or the running one moved on. Nothing while there is nothing to start
    /// from (the servo holds), nor on a frame a windowed model skips.
    fn track(
        &mut self,
        goal: &TaskGoal,
        frame: &InpaintedFrame,
    ) -> Result<Option<PixelTarget>, TrackError> {
        let h = frame.header;
        let mut scene = (0, false);
        let reseat = self.reseat_pixel(goal, &h);
        let started = self.params.points as u32 + 1;
        let (target, inliers, lost, occluded) = match (reseat, self.tracker.is_running()) {
            (Some(px), _) => {
                self.tracker.start(frame, px, self.params, goal.goal_id)?;
                // Hidden, the pixel still says where the target is: the lifter carries its
                // depth over (`inliers` > 0), and the servo takes it.
                let hidden = in_frame_mask(frame, px);
                (px, started, false, hidden)
            }
            (None, false) => {
                let Some(mut click) = self.start_point(goal, &h) else {
                    return Ok(None);
                };
                if goal.flags & GOAL_FLAG_REFINE_CLICK != 0
                    && reacquire::click_is_fresh(goal, h.capture_ns)
                {
                    click = self.refined_click(goal, &click_view(frame), click);
                }
                self.tracker
                    .start(frame, click, self.params, goal.goal_id)?;
                (click, started, false, false)
            }
            (None, true) => {
                let Some(u) = self.tracker.update(frame)? else {
                    return Ok(None);
                };
                scene = (u.scene_inliers, u.from_scene_motion);
                (u.target, u.inliers as u32, u.lost, u.occluded)
            }
        };
        let view = click_view(frame);
        let target = if lost || occluded {
            target
        } else {
            self.refined_later(goal, &view, target)
        };
        tracing::debug!(
            seq = h.sequence,
            u = target[0],
            v = target[1],
            inliers,
            lost,
            occluded,
            scene_inliers = scene.0,
            from_scene_motion = scene.1,
            "track"
        );
        let status = if lost {
            TargetStatus::Lost
        } else if occluded {
            TargetStatus::Occluded
        } else {
            TargetStatus::Valid
        };
        let mut trace = h.trace;
        trace.localized_ns = monotonic_ns();
        Ok(Some(PixelTarget {
            frame_sequence: h.sequence,
            capture_ns: h.capture_ns,
            goal_id: goal.goal_id,
            u: target[0] as f64,
            v: target[1] as f64,
            score: 1.0,
            source: PixelSource::Tracker.code(),
            status: status.code(),
            inliers,
            trace,
            ..PixelTarget::default()
        }))
    }
}

/// An inpainted frame's mask and depth as the tracker and the click refinement read them.
fn click_view(frame: &InpaintedFrame) -> ClickView<'_> {
    let h = &frame.header;
    let n = h.pixels();
    ClickView {
        rgb: &frame.rgb[..3 * n],
        mask: &frame.mask[..n],
        depth: Depth {
            depth: &frame.depth[..n],
            scale_m: h.depth_scale_m,
            camera: Pinhole::from_header(h),
        },
    }
}

/// How clicked goals are tracked, and the running goal's track.
enum ClickTracker {
    /// KLT (`tracker:klt`, `detector:onnx`): the running track, if any (boxed: it is large).
    Klt(Option<Box<PointTracker>>),
    /// The learned tracker of `tracker:onnx`, loaded once: each track restarts it.
    Learned {
        model: Box<OnnxPointTracker>,
        running: bool,
    },
}

impl ClickTracker {
    fn is_running(&self) -> bool {
        match self {
            ClickTracker::Klt(track) => track.is_some(),
            ClickTracker::Learned { running, .. } => *running,
        }
    }

    /// Ends the running track (a new goal).
    fn stop(&mut self) {
        match self {
            ClickTracker::Klt(track) => *track = None,
            ClickTracker::Learned { running, .. } => *running = false,
        }
    }

    /// The running track's target pixel.
    fn target(&self) -> Option<[f32; 2]> {
        match self {
            ClickTracker::Klt(track) => track.as_ref().map(|t| t.target()),
            ClickTracker::Learned { model, running } => running.then(|| model.target()),
        }
    }

    /// Moves the running track's target (a refined click).
    fn move_target(&mut self, to: [f32; 2], depth: Depth<'_>) {
        match self {
            ClickTracker::Klt(Some(t)) => t.move_target(to, Some(depth)),
            ClickTracker::Learned {
                model,
                running: true,
            } => model.move_target(to),
            _ => {}
        }
    }

    /// Starts a track at `px` on `frame`.
    fn start(
        &mut self,
        frame: &InpaintedFrame,
        px: [f32; 2],
        params: TrackerParams,
        goal_id: u64,
    ) -> Result<(), TrackError> {
        let (w, h) = (frame.header.width as usize, frame.header.height as usize);
        let view = click_view(frame);
        match self {
            ClickTracker::Klt(track) => {
                let gray = Gray::from_rgb(&frame.rgb, w, h);
                *track = Some(Box::new(PointTracker::new(
                    gray,
                    px,
                    params,
                    goal_id,
                    Some(view.mask),
                    Some(view.depth),
                )));
            }
            ClickTracker::Learned { model, running } => {
                *running = false;
                model.start(view.rgb, w, h, px, Some(view.mask), Some(view.depth))?;
                *running = true;
            }
        }
        Ok(())
    }

    /// The running track moved on to `frame`; `None` without one, or on a frame a windowed
    /// model skips.
    fn update(&mut self, frame: &InpaintedFrame) -> Result<Option<TrackUpdate>, TrackError> {
        let (w, h) = (frame.header.width as usize, frame.header.height as usize);
        let view = click_view(frame);
        match self {
            ClickTracker::Klt(Some(t)) => {
                let gray = Gray::from_rgb(&frame.rgb, w, h);
                Ok(Some(t.update(gray, Some(view.mask), Some(view.depth))))
            }
            ClickTracker::Learned {
                model,
                running: true,
            } => model.update(view.rgb, w, h, Some(view.mask)),
            _ => Ok(None),
        }
    }
}

/// Pixel `p` lies in the frame's gripper mask.
fn in_frame_mask(frame: &InpaintedFrame, p: [f32; 2]) -> bool {
    let h = &frame.header;
    pixel_in_mask(
        &frame.mask[..h.pixels()],
        h.width as usize,
        h.height as usize,
        p,
    )
}

/// A detector's answer for one frame: the chosen detection, or lost.
fn detection_target(
    header: &FrameHeader,
    goal: &TaskGoal,
    target: Option<Detection>,
    count: usize,
) -> PixelTarget {
    let mut trace = header.trace;
    trace.localized_ns = monotonic_ns();
    let mut p = PixelTarget {
        frame_sequence: header.sequence,
        capture_ns: header.capture_ns,
        goal_id: goal.goal_id,
        source: PixelSource::Detector.code(),
        inliers: count as u32,
        trace,
        ..PixelTarget::default()
    };
    match target {
        Some(d) => {
            p.u = d.point[0] as f64;
            p.v = d.point[1] as f64;
            p.score = d.score;
            p.bbox = d.bbox;
            p.status = TargetStatus::Valid.code();
        }
        None => {
            p.u = f64::NAN;
            p.v = f64::NAN;
            p.status = TargetStatus::Lost.code();
        }
    }
    p
}

/// Why a frame could not be served.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the `#[error]` messages say what each variant means
pub enum FrameError {
    /// The detector failed on it.
    #[error(transparent)]
    Detect(#[from] DetectError),
    /// The learned tracker failed on it.
    #[error(transparent)]
    Track(#[from] TrackError),
}

/// Why the perception stage stopped.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the `#[error]` messages say what each variant means
pub enum PerceptionError {
    /// The stage runtime failed.
    #[error(transparent)]
    Stage(#[from] StageError),
    /// The detector failed on a frame.
    #[error(transparent)]
    Detect(#[from] DetectError),
    /// The detector or the learned tracker failed on a frame.
    #[error(transparent)]
    Frame(#[from] FrameError),
}

/// What wakes perception.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PerceptionInput {
    /// `inpainter/frame`.
    Frame,
    /// `task/goal`.
    Goal,
    /// `camera/rgbd`, for a detector that reads the raw frame.
    RawFrame,
}

/// [`PerceptionNode`] on its ports.
pub struct PerceptionStage {
    node: PerceptionNode,
    frames: Input<InpaintedFrame>,
    raw_frames: Option<Input<RgbdFrame>>,
    goals: Input<TaskGoal>,
    lifted: Input<PointTarget>,
    states: Input<RobotState>,
    pixels: Output<PixelTarget>,
    dropped: u64,
}

impl PerceptionStage {
    /// Opens perception's ports on `stage`: the inpainter's frames and goals wake it, and the
    /// camera's frames when the detector reads them.
    pub fn open(
        stage: &Stage,
        node: PerceptionNode,
    ) -> Result<(Self, Wakes<PerceptionInput, Never>), StageError> {
        let names = stage.names();
        let raw_frames = match node.detector_source() {
            FrameSource::Raw => Some(stage.input(&names.camera_rgbd())?),
            FrameSource::Inpainted => None,
        };
        let this = Self {
            node,
            frames: stage.input(&names.inpainter_frame())?,
            raw_frames,
            goals: stage.input(&names.task_goal())?,
            lifted: stage.input(&names.lifter_point())?,
            states: stage.input(&names.robot_state())?,
            pixels: stage.output(&names.perception_pixel())?,
            dropped: 0,
        };
        let mut wakes = Wakes::new()
            .on(&this.frames, PerceptionInput::Frame)
            .on(&this.goals, PerceptionInput::Goal);
        if let Some(raw) = &this.raw_frames {
            wakes = wakes.on(raw, PerceptionInput::RawFrame);
        }
        Ok((this, wakes))
    }

    fn publish(&mut self, target: Option<PixelTarget>) -> Result<Handled, StageError> {
        Ok(match target {
            Some(p) => {
                self.pixels.send(&p)?;
                Handled::one(p.frame_sequence)
            }
            None => Handled::Idle,
        })
    }
}

impl svm_stage::Node for PerceptionStage {
    type Input = PerceptionInput;
    type Tick = Never;
    type Error = PerceptionError;

    fn on_input(&mut self, input: PerceptionInput) -> Result<Handled, PerceptionError> {
        // Goals are read on every wake, not only on their own notification: a restarted or
        // swapped-in instance gets the current goal from the topic's history, which iceoryx2
        // delivers without a notification.
        if let Some(g) = self.goals.latest()? {
            self.node.on_goal(&g);
        }
        // Without a goal nothing is read: frames, states and the lifter's points stay queued
        // until one comes. A restarted tracker may see its first frames before the goal's
        // history arrives, and the lifter's last point — the one it re-acquires from, sent
        // once, as history — must still be there then.
        if self.node.goal().is_none() {
            return Ok(Handled::Idle);
        }
        match input {
            PerceptionInput::Goal => Ok(Handled::Idle),
            PerceptionInput::Frame => {
                let Some(frame) = self.frames.latest()? else {
                    return Ok(Handled::Idle);
                };
                self.states.drain(|s| self.node.on_state(s))?;
                self.lifted.drain(|p| self.node.on_lifted(p))?;
                let target = self.node.on_frame(&frame)?;
                if target.is_some() {
                    self.dropped = self.frames.skipped();
                }
                Ok(self.publish(target)?)
            }
            PerceptionInput::RawFrame => {
                let Some(raw) = &self.raw_frames else {
                    return Ok(Handled::Idle);
                };
                let Some(frame) = raw.latest()? else {
                    return Ok(Handled::Idle);
                };
                let target = self.node.on_raw_frame(&frame)?;
                if target.is_some() {
                    self.dropped = raw.skipped();
                }
                Ok(self.publish(target)?)
            }
        }
    }

    fn dropped(&self) -> u64 {
        self.dropped
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;
    use shm_types::Text64;

    const W: u32 = 320;
    const H: u32 = 240;
    const SECOND: u64 = 1_000_000_000;

    fn node() -> PerceptionNode {
        let kinematics = StretchKinematics::load_default().expect("the shipped URDF");
        PerceptionNode::new(None, TrackerParams::default(), kinematics)
    }

    fn frame(sequence: u64, capture_ns: u64) -> Box<InpaintedFrame> {
        let mut f: Box<InpaintedFrame> = bytemuck::zeroed_box();
        f.header.sequence = sequence;
        f.header.capture_ns = capture_ns;
        f.header.width = W;
        f.header.height = H;
        f.header.depth_scale_m = 1e-4;
        f.header.intrinsics = shm_types::Intrinsics {
            fx: 190.0,
            fy: 190.0,
            cx: 159.5,
            cy: 119.5,
        };
        let n = (W * H) as usize;
        for i in 0..n {
            let (x, y) = (i % W as usize, i / W as usize);
            let c = ((x * 7 + y * 13) % 97 * 2 + (x / 9 + y / 7) % 2 * 50) as u8;
            f.rgb[3 * i..3 * i + 3].copy_from_slice(&[c, c, c]);
        }
        f.depth[..n].fill(4000);
        f
    }

    fn click_goal(goal_id: u64, stamp_ns: u64, click: [f64; 2], on_frame: u64) -> TaskGoal {
        TaskGoal {
            goal_id,
            stamp_ns,
            click_u: click[0],
            click_v: click[1],
            click_frame_sequence: on_frame,
            ..TaskGoal::default()
        }
    }

    #[test]
    fn a_fresh_click_starts_the_tracker_at_the_click() {
        let mut node = node();
        node.on_goal(&click_goal(1, SECOND, [150.0, 100.0], 10));
        assert!(
            node.on_frame(&frame(9, SECOND))
                .expect("no detector")
                .is_none(),
            "a frame before the clicked one is not tracked"
        );
        let Some(p) = node.on_frame(&frame(10, SECOND + 1)).expect("no detector") else {
            panic!("the click starts the track")
        };
        assert_eq!((p.u, p.v), (150.0, 100.0));
        assert_eq!(p.status, TargetStatus::Valid.code());
        assert_eq!(p.source, PixelSource::Tracker.code());
        assert_eq!((p.goal_id, p.frame_sequence), (1, 10));
        assert!(p.trace.localized_ns > 0);
    }

    /// `tracker:onnx` on `models/test/tapir_tiny.onnx`: every point moves one input pixel
    /// (5 frame pixels at 320 across 64) right per frame, counted by the carried state.
    #[test]
    fn a_clicked_goal_is_tracked_by_the_learned_tracker_and_a_new_goal_restarts_it() {
        let models = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/test");
        let dir = std::env::temp_dir().join(format!("svm-node-tapir-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let file = dir.join("tapir.toml");
        std::fs::write(
            &file,
            format!(
                "layout = \"tapir\"\nmodel = \"{}\"\n[encoder]\nmodel = \"{}\"\n\
                 from_step = {{ feature_grid = \"feature_grid\", hires_feats_grid = \"hires_feats_grid\" }}\n\
                 to_step = {{ query_feats = \"query_feats\", hires_query_feats = \"hires_query_feats\" }}\n\
                 [state]\nnew_causal_state = \"causal_state\"\n",
                models.join("tapir_tiny.onnx").display(),
                models.join("tapir_tiny_encoder.onnx").display()
            ),
        )
        .expect("write");
        let learned =
            OnnxPointTracker::load(&file, TrackerParams::default()).expect("tiny TAPIR loads");
        let mut node = node().with_learned_tracker(learned);
        for goal in [1, 2] {
            node.on_goal(&click_goal(goal, goal * SECOND, [150.0, 100.0], 10 * goal));
            let first = node
                .on_frame(&frame(10 * goal, goal * SECOND))
                .expect("model runs")
                .expect("the click starts the track");
            assert_eq!((first.u, first.v), (150.0, 100.0));
            for k in 1..=2u64 {
                let p = node
                    .on_frame(&frame(10 * goal + k, goal * SECOND + k))
                    .expect("model runs")
                    .expect("tracked");
                assert_eq!(
                    p.status,
                    TargetStatus::Valid.code(),
                    "goal {goal} frame {k}"
                );
                assert_eq!(p.source, PixelSource::Tracker.code());
                assert!(
                    (p.u - (150.0 + 5.0 * k as f64)).abs() < 0.01 && (p.v - 100.0).abs() < 0.01,
                    "goal {goal} frame {k}: ({}, {})",
                    p.u,
                    p.v
                );
            }
        }
    }

    /// A frame with a red 20×20 px button (centre 150.5, 100.5) standing 6 mm off the
    /// textured wall, and the gripper mask over the columns from `mask_from_x` on.
    fn button_frame(
        sequence: u64,
        capture_ns: u64,
        mask_from_x: Option<u32>,
    ) -> Box<InpaintedFrame> {
        let mut f = frame(sequence, capture_ns);
        for y in 91..111usize {
            for x in 141..161usize {
                let i = y * W as usize + x;
                f.rgb[3 * i..3 * i + 3].copy_from_slice(&[210, 40, 40]);
                f.depth[i] = 3940;
            }
        }
        if let Some(x0) = mask_from_x {
            for y in 0..H as usize {
                for x in x0 as usize..W as usize {
                    f.mask[y * W as usize + x] = 255;
                }
            }
        }
        f
    }

    #[test]
    fn a_refined_click_is_tracked_from_the_centre_of_its_part() {
        let mut node = node();
        let mut goal = click_goal(4, SECOND, [155.0, 95.0], 1);
        goal.flags = GOAL_FLAG_REFINE_CLICK;
        node.on_goal(&goal);
        let Some(p) = node
            .on_frame(&button_frame(1, SECOND + 1, None))
            .expect("no detector")
        else {
            panic!("the click starts the track")
        };
        assert!(
            (p.u - 150.5).abs() < 0.3 && (p.v - 100.5).abs() < 0.3,
            "the button's centre: {p:?}"
        );
        // The paper's method tracks the click as given.
        let mut paper = self::node();
        paper.on_goal(&click_goal(5, SECOND, [155.0, 95.0], 1));
        let Some(p) = paper
            .on_frame(&button_frame(1, SECOND + 1, None))
            .expect("no detector")
        else {
            panic!("the click starts the track")
        };
        assert_eq!((p.u, p.v), (155.0, 95.0));
    }

    #[test]
    fn a_click_on_a_part_under_the_gripper_is_refined_once_the_part_is_seen_whole() {
        let mut node = node();
        let mut goal = click_goal(6, SECOND, [147.0, 104.0], 1);
        goal.flags = GOAL_FLAG_REFINE_CLICK;
        node.on_goal(&goal);
        // The gripper covers the button's right part: the centre of what is seen would be off.
        let Some(p) = node
            .on_frame(&button_frame(1, SECOND + 1, Some(155)))
            .expect("no detector")
        else {
            panic!("the click starts the track")
        };
        assert_eq!((p.u, p.v), (147.0, 104.0), "kept while the part is cut");
        let Some(p) = node
            .on_frame(&button_frame(2, SECOND + 70_000_000, None))
            .expect("no detector")
        else {
            panic!("tracked")
        };
        assert!(
            (p.u - 150.5).abs() < 0.5 && (p.v - 100.5).abs() < 0.5,
            "refined once seen whole: {p:?}"
        );
    }

    #[test]
    fn a_late_tracker_waits_then_reacquires_from_the_lifters_point() {
        let mut node = node();
        // The goal was sent long before this instance's first frame: the click is stale.
        let goal = click_goal(2, SECOND, [150.0, 100.0], 1);
        node.on_goal(&goal);
        let late = 10 * SECOND;
        assert!(
            node.on_frame(&frame(50, late))
                .expect("no detector")
                .is_none(),
            "nothing to start from: publish nothing, the servo holds"
        );
        // The robot's state at the capture, and the lifter's last point ahead of the camera.
        let mut state = RobotState {
            stamp_ns: late - 5_000_000,
            ..RobotState::default()
        };
        state.position[3] = 0.8;
        node.on_state(&state);
        state.stamp_ns = late + 5_000_000;
        node.on_state(&state);
        let joints = svm_state::joints(&state.position);
        let odom_from_camera = node
            .kinematics
            .odom_from_link(&joints, node.kinematics.links.camera);
        let in_camera = Point3::new(0.02, -0.01, 0.4);
        let target = odom_from_camera * in_camera;
        node.on_lifted(&PointTarget {
            goal_id: 2,
            status: TargetStatus::Valid.code(),
            point_odom: target.coords.into(),
            ..PointTarget::default()
        });
        let f = frame(51, late);
        let Some(p) = node.on_frame(&f).expect("no detector") else {
            panic!("re-acquired")
        };
        assert_at_projection(&p, &f, &in_camera);
    }

    /// The pixel target lies where `in_camera` (camera frame) projects in `f`.
    fn assert_at_projection(p: &PixelTarget, f: &InpaintedFrame, in_camera: &Point3<f64>) {
        let Some([u, v]) = Pinhole::from_header(&f.header).project(in_camera) else {
            panic!("in front of the camera")
        };
        assert!(
            (p.u - u).abs() < 1e-3 && (p.v - v).abs() < 1e-3,
            "{p:?} vs ({u}, {v})"
        );
    }

    #[test]
    fn a_track_whose_3d_estimate_runs_away_is_started_again_at_the_first_estimate() {
        let mut node = node();
        let goal = click_goal(8, SECOND, [150.0, 100.0], 1);
        node.on_goal(&goal);
        let mut state = RobotState {
            stamp_ns: SECOND - 5_000_000,
            ..RobotState::default()
        };
        state.position[3] = 0.8;
        node.on_state(&state);
        state.stamp_ns = 3 * SECOND;
        node.on_state(&state);
        let joints = svm_state::joints(&state.position);
        let odom_from_camera = node
            .kinematics
            .odom_from_link(&joints, node.kinematics.links.camera);
        let estimate = |goal_id: u64, capture_ns: u64, in_camera: Point3<f64>| PointTarget {
            goal_id,
            capture_ns,
            status: TargetStatus::Valid.code(),
            point_odom: (odom_from_camera * in_camera).coords.into(),
            ..PointTarget::default()
        };
        assert!(node
            .on_frame(&frame(1, SECOND))
            .expect("no detector")
            .is_some());
        let first = Point3::new(0.02, -0.01, 0.4);
        node.on_lifted(&estimate(8, SECOND, first));
        // 2 cm off the first: honest drift, the track goes on from where it is.
        node.on_lifted(&estimate(
            8,
            SECOND + 30_000_000,
            Point3::new(0.04, -0.01, 0.4),
        ));
        let f = frame(2, SECOND + 60_000_000);
        let Some(p) = node.on_frame(&f).expect("no detector") else {
            panic!("tracked")
        };
        assert!((p.u - 150.0).abs() < 1.0, "{p:?}");
        // 8 cm off: the track rides on something that moves with the camera.
        node.on_lifted(&estimate(
            8,
            SECOND + 60_000_000,
            Point3::new(0.1, -0.01, 0.4),
        ));
        let f = frame(3, SECOND + 90_000_000);
        let Some(p) = node.on_frame(&f).expect("no detector") else {
            panic!("tracked")
        };
        assert_at_projection(&p, &f, &first);
        assert_eq!(p.status, TargetStatus::Valid.code());
        // The old track's estimates, still on their way, do not start it again.
        node.on_lifted(&estimate(
            8,
            SECOND + 80_000_000,
            Point3::new(0.1, -0.01, 0.4),
        ));
        assert!(node.reseat_at.is_none());
    }

    #[test]
    fn a_lifted_point_of_another_goal_is_not_used() {
        let mut node = node();
        node.on_goal(&click_goal(3, SECOND, [150.0, 100.0], 1));
        node.on_lifted(&PointTarget {
            goal_id: 99,
            status: TargetStatus::Valid.code(),
            point_odom: [1.0, 0.0, 0.8],
            ..PointTarget::default()
        });
        assert!(node.last_estimate.is_none());
    }

    #[test]
    fn a_label_goal_without_a_detector_is_refused() {
        let mut node = node();
        node.on_goal(&TaskGoal {
            goal_id: 4,
            stamp_ns: SECOND,
            label: Text64::new("knob"),
            ..TaskGoal::default()
        });
        assert!(node.goal().is_none(), "refused, the stage keeps running");
        assert!(node
            .on_frame(&frame(1, 2 * SECOND))
            .expect("no detector")
            .is_none());
    }
}
