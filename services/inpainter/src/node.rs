//! The inpainter stage as a node: every camera frame gets the coarse gripper mask and —
//! with the `reproject` backend, unless the goal asks for no inpainting — the masked pixels
//! painted from recent keyframes; robot states give each frame's camera pose and the
//! gripper opening, and a new goal drops the frame history.

use shm_types::{
    monotonic_ns, InpaintedFrame, RgbdFrame, RobotState, TaskGoal, MAX_INPAINT_SOURCES,
};
use svm_camera_model::Pinhole;
use svm_kinematics::StretchKinematics;
use svm_stage::{Handled, Input, Never, Output, Stage, StageError, Wakes};
use svm_state::StateHistory;

use crate::fingers::FingerObserver;
use crate::learned::OnnxInpainter;
use crate::mask::{GripperMask, MaskConfig};
use crate::reproject::{FrameView, Reprojector};
use crate::GoalWatch;

/// How the masked pixels are filled (the stage's `--backend`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InpainterBackend {
    /// Not at all: the frame passes through with its mask attached.
    Passthrough,
    /// From recent keyframes, warped by depth and kinematics; then a push-pull fill.
    Reproject,
    /// By an inpainting model (`--model FILE`) over the whole mask; no frame history.
    Onnx,
    /// From recent keyframes, then the model over what none of them saw.
    ReprojectOnnx,
}

impl InpainterBackend {
    /// Every backend, as `--backend` spells it.
    pub const NAMES: [&'static str; 4] = ["passthrough", "reproject", "onnx", "reproject+onnx"];

    /// Whether the backend runs an inpainting model.
    pub fn needs_model(self) -> bool {
        matches!(self, Self::Onnx | Self::ReprojectOnnx)
    }
}

impl std::str::FromStr for InpainterBackend {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "passthrough" => Ok(Self::Passthrough),
            "reproject" => Ok(Self::Reproject),
            "onnx" => Ok(Self::Onnx),
            "reproject+onnx" => Ok(Self::ReprojectOnnx),
            other => Err(format!(
                "unknown inpainter backend `{other}`; available: {}",
                Self::NAMES.join(", ")
            )),
        }
    }
}

/// A backend with the model it runs, where it runs one.
pub enum Painter {
    /// [`InpainterBackend::Passthrough`].
    Passthrough,
    /// [`InpainterBackend::Reproject`].
    Reproject,
    /// [`InpainterBackend::Onnx`].
    Model(Box<OnnxInpainter>),
    /// [`InpainterBackend::ReprojectOnnx`].
    ReprojectThenModel(Box<OnnxInpainter>),
}

impl Painter {
    /// Which backend this is.
    pub fn backend(&self) -> InpainterBackend {
        match self {
            Painter::Passthrough => InpainterBackend::Passthrough,
            Painter::Reproject => InpainterBackend::Reproject,
            Painter::Model(_) => InpainterBackend::Onnx,
            Painter::ReprojectThenModel(_) => InpainterBackend::ReprojectOnnx,
        }
    }
}

/// Why a model run failed and the frame kept the push-pull fill: logged for the first
/// failure and then every this many.
const MODEL_FAILURE_LOG_EVERY: u64 = 100;

/// The inpainter's state between frames.
pub struct InpainterNode {
    painter: Painter,
    /// Model runs that failed (the frame kept the push-pull fill).
    model_failures: u64,
    kinematics: StretchKinematics,
    reprojector: Reprojector,
    history: StateHistory,
    goal_watch: GoalWatch,
    mask_config: MaskConfig,
    /// The masks rasterized for the frame size they were made for.
    masks: Option<(u32, u32, GripperMask)>,
    /// The newest reported gripper opening (rad), for frames older than the state history.
    gripper: f64,
    /// Measures the fingers in the raw frames of an `svm+tool` goal.
    fingers: FingerObserver,
}

impl InpainterNode {
    /// An inpainter whose `reproject` backends paint from `reprojector`'s kept frames.
    pub fn new(
        painter: Painter,
        reprojector: Reprojector,
        kinematics: StretchKinematics,
        fingers: FingerObserver,
    ) -> Self {
        Self {
            painter,
            model_failures: 0,
            kinematics,
            reprojector,
            history: StateHistory::new(300),
            goal_watch: GoalWatch::default(),
            mask_config: MaskConfig::default(),
            masks: None,
            gripper: 0.0,
            fingers,
        }
    }

    /// A robot state: the camera pose history and the gripper opening.
    pub fn on_state(&mut self, state: &RobotState) {
        self.gripper = state.position[8];
        self.history.push(state);
    }

    /// The newest goal; a new one drops the frame history (see [`GoalWatch`]).
    pub fn on_goal(&mut self, goal: &TaskGoal) {
        if self.goal_watch.on_goal(goal) {
            self.reprojector.clear();
            self.fingers.reset();
            if let Painter::Model(model) | Painter::ReprojectThenModel(model) = &mut self.painter {
                model.forget();
            }
            tracing::info!(
                goal = goal.goal_id,
                inpaint = self.painting(),
                "new goal: frame history dropped"
            );
        }
    }

    /// Whether frames are painted now (the backend, and the goal's no-inpaint flag).
    pub fn painting(&self) -> bool {
        !matches!(self.painter, Painter::Passthrough) && self.goal_watch.inpaint()
    }

    /// Writes `frame` into `out` (a zeroed, loaned sample) with the gripper mask, painted
    /// where [`InpainterNode::painting`] says so and the camera pose at capture is known.
    pub fn on_frame(&mut self, frame: &RgbdFrame, out: &mut InpaintedFrame) {
        let observe_tool = self.goal_watch.observe_tool();
        if observe_tool {
            self.observe_fingers(frame);
        }
        let h = frame.header;
        let n = h.pixels();
        if self
            .masks
            .as_ref()
            .is_none_or(|(w, hh, _)| (*w, *hh) != (h.width, h.height))
        {
            let mask = GripperMask::new(&self.mask_config, h.width as usize, h.height as usize);
            self.masks = Some((h.width, h.height, mask));
        }
        let Some((_, _, masks)) = self.masks.as_ref() else {
            return;
        };
        // The gripper as it was when the frame was exposed (a frame captured just before the
        // fingers closed shows them open), the newest opening where the history has no state.
        let gripper = self
            .history
            .at(h.capture_ns)
            .map_or(self.gripper, |joints| joints.gripper);
        let mask = masks.for_gripper(gripper);
        let reprojecting = matches!(
            self.painter,
            Painter::Reproject | Painter::ReprojectThenModel(_)
        );
        let kept = if self.painting() && reprojecting {
            match self
                .history
                .odom_from_camera_at(&self.kinematics, h.capture_ns)
            {
                Some(odom_from_camera) => Some(FrameView {
                    sequence: h.sequence,
                    rgb: &frame.rgb[..3 * n],
                    depth: &frame.depth[..n],
                    mask: &mask[..n],
                    depth_scale_m: h.depth_scale_m,
                    camera: Pinhole::from_header(&h),
                    odom_from_camera,
                }),
                None => {
                    tracing::debug!(
                        seq = h.sequence,
                        "no robot state at the capture stamp: frame not inpainted"
                    );
                    None
                }
            }
        } else {
            None
        };
        let sources = self.reprojector.sources();
        out.header = h;
        out.rgb[..3 * n].copy_from_slice(&frame.rgb[..3 * n]);
        out.depth[..n].copy_from_slice(&frame.depth[..n]);
        out.mask[..n].copy_from_slice(&mask[..n]);
        if let Some(kept) = &kept {
            let report = self
                .reprojector
                .inpaint(kept, &mut out.rgb[..3 * n], &mut out.depth[..n]);
            out.inpainted = 1;
            out.filled_from_sources = report.from_sources;
            out.filled_by_fallback = report.by_fallback;
            out.source_count = sources.len().min(MAX_INPAINT_SOURCES) as u32;
            for (slot, seq) in out.source_sequences.iter_mut().zip(&sources) {
                *slot = *seq;
            }
            if let Painter::ReprojectThenModel(model) = &mut self.painter {
                let unseen = self.reprojector.unseen();
                if report.by_fallback > 0 && unseen.len() == n {
                    let (w, hh) = (h.width as usize, h.height as usize);
                    match model.inpaint(&mut out.rgb[..3 * n], unseen, w, hh) {
                        Ok(_) => out.inpainted = 2,
                        Err(e) => log_model_failure(&mut self.model_failures, &e),
                    }
                }
            }
        } else if self.painting() {
            if let Painter::Model(model) = &mut self.painter {
                // The model paints the colour; depth gets the push-pull fill.
                out.filled_by_fallback = self.reprojector.fill_holes(
                    &mask[..n],
                    h.width as usize,
                    &mut out.rgb[..3 * n],
                    &mut out.depth[..n],
                );
                out.inpainted = 1;
                let (w, hh) = (h.width as usize, h.height as usize);
                match model.inpaint(&mut out.rgb[..3 * n], &mask[..n], w, hh) {
                    Ok(_) => out.inpainted = 2,
                    Err(e) => log_model_failure(&mut self.model_failures, &e),
                }
            }
        }
        // A video model gets this raw frame among the earlier ones of the frames after it.
        if self.painting() {
            if let Painter::Model(model) | Painter::ReprojectThenModel(model) = &mut self.painter {
                model.remember(&frame.rgb[..3 * n], &mask[..n]);
            }
        }
        out.gripper_correction = if observe_tool {
            self.fingers.correction()
        } else {
            shm_types::GripperCorrection::default()
        };
        out.header.trace.inpainted_ns = monotonic_ns();
    }

    /// Fits the fingers in the raw frame (until the estimate is fixed), with the reported
    /// joints at its capture.
    fn observe_fingers(&mut self, frame: &RgbdFrame) {
        let h = frame.header;
        let Ok(joints) = self.history.at(h.capture_ns) else {
            return;
        };
        let n = h.pixels();
        let started = std::time::Instant::now();
        let part = self.goal_watch.tool_part();
        let Some(observation) = self.fingers.observe(
            &self.kinematics,
            &joints,
            &frame.depth[..n],
            h.depth_scale_m,
            &Pinhole::from_header(&h),
            part,
        ) else {
            return;
        };
        let ms = started.elapsed().as_secs_f64() * 1e3;
        for (name, result) in [
            ("fingers", observation.fingers),
            ("push tool", observation.rod),
        ] {
            match result {
                Some(Ok(fit)) => tracing::debug!(
                    seq = h.sequence,
                    ms,
                    rms_mm = 1e3 * fit.residual_m,
                    points = fit.inliers,
                    "{name} fitted"
                ),
                Some(Err(e)) => tracing::debug!(seq = h.sequence, ms, "no {name} fit: {e}"),
                None => {}
            }
        }
        if self.fingers.settled(part) {
            let c = self.fingers.correction();
            tracing::info!(
                t_mm = ?c.translation_m.map(|t| (1e4 * t).round() / 10.0),
                rot_mrad = ?c.rotation_rad.map(|r| (1e4 * r).round() / 10.0),
                rms_mm = c.residual_mm,
                push_tool_measured = self.fingers.rod_measured(),
                "gripper correction fixed"
            );
        }
    }
}

fn log_model_failure(failures: &mut u64, error: &crate::learned::InpaintModelError) {
    if failures.is_multiple_of(MODEL_FAILURE_LOG_EVERY) {
        tracing::warn!(
            failures = *failures + 1,
            "{error}; the frame keeps the push-pull fill"
        );
    }
    *failures += 1;
}

/// What wakes the inpainter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InpainterInput {
    /// `camera/rgbd`.
    Frame,
}

/// [`InpainterNode`] on its ports. Woken by frames only: the robot states (100 Hz, buffered
/// 16 deep, more than arrive between two frames) are taken when a frame needs its capture
/// pose, the goal (which resets the history and may ask for no inpainting) before each frame.
pub struct InpainterStage {
    node: InpainterNode,
    frames: Input<RgbdFrame>,
    states: Input<RobotState>,
    goals: Input<TaskGoal>,
    out: Output<InpaintedFrame>,
}

impl InpainterStage {
    /// Opens the inpainter's ports on `stage`.
    pub fn open(
        stage: &Stage,
        node: InpainterNode,
    ) -> Result<(Self, Wakes<InpainterInput, Never>), StageError> {
        let names = stage.names();
        let this = Self {
            node,
            frames: stage.input(&names.camera_rgbd())?,
            states: stage.input(&names.robot_state())?,
            goals: stage.input(&names.task_goal())?,
            out: stage.output(&names.inpainter_frame())?,
        };
        let wakes = Wakes::new().on(&this.frames, InpainterInput::Frame);
        Ok((this, wakes))
    }
}

impl svm_stage::Node for InpainterStage {
    type Input = InpainterInput;
    type Tick = Never;
    type Error = StageError;

    fn on_input(&mut self, InpainterInput::Frame: InpainterInput) -> Result<Handled, StageError> {
        self.states.drain(|s| self.node.on_state(s))?;
        if let Some(goal) = self.goals.latest()? {
            self.node.on_goal(&goal);
        }
        let Some(frame) = self.frames.latest()? else {
            return Ok(Handled::Idle);
        };
        let node = &mut self.node;
        self.out.publish(|out| node.on_frame(&frame, out))?;
        Ok(Handled::one(frame.header.sequence))
    }

    fn dropped(&self) -> u64 {
        self.frames.skipped()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_types::GOAL_FLAG_NO_INPAINT;
    use std::path::Path;

    const W: u32 = 640;
    const H: u32 = 480;

    fn node(painter: Painter) -> InpainterNode {
        let kinematics = StretchKinematics::load_default().expect("the shipped URDF");
        let model = crate::fingers::FingerModel::load(&kinematics, 0.003).expect("finger meshes");
        let fingers = FingerObserver::new(model, crate::fingers::FitParams::default())
            .with_push_tool(
                crate::fingers::PushToolModel::rod(
                    &kinematics,
                    crate::fingers::RodShape::SHIPPED,
                    0.001,
                ),
                crate::fingers::RodFitParams::default(),
            );
        InpainterNode::new(painter, Reprojector::new(10), kinematics, fingers)
    }

    fn frame(sequence: u64, capture_ns: u64) -> Box<RgbdFrame> {
        let mut f: Box<RgbdFrame> = bytemuck::zeroed_box();
        f.header.sequence = sequence;
        f.header.capture_ns = capture_ns;
        f.header.width = W;
        f.header.height = H;
        f.header.depth_scale_m = 1e-4;
        f.header.intrinsics = shm_types::Intrinsics {
            fx: 383.0,
            fy: 383.0,
            cx: 319.5,
            cy: 239.5,
        };
        let n = (W * H) as usize;
        for (i, px) in f.rgb[..3 * n].chunks_mut(3).enumerate() {
            px.copy_from_slice(&[(i % 251) as u8, (i % 127) as u8, 90]);
        }
        f.depth[..n].fill(4000);
        f
    }

    fn state(stamp_ns: u64) -> RobotState {
        let mut s = RobotState {
            stamp_ns,
            ..RobotState::default()
        };
        s.position[3] = 0.8;
        s.position[8] = 0.5; // the gripper open
        s
    }

    fn run(node: &mut InpainterNode, frame: &RgbdFrame) -> Box<InpaintedFrame> {
        let mut out: Box<InpaintedFrame> = bytemuck::zeroed_box();
        node.on_frame(frame, &mut out);
        out
    }

    const LEFT: [u8; 3] = [200, 40, 30];
    const RIGHT: [u8; 3] = [20, 60, 220];

    fn left_half(i: usize) -> bool {
        i % W as usize * 2 < W as usize
    }

    /// `frame` with its left half red and its right half blue: the open gripper's fingers lie
    /// one in each half, so the test model paints each in its half's colour.
    fn two_colour_frame(sequence: u64, capture_ns: u64) -> Box<RgbdFrame> {
        let mut f = frame(sequence, capture_ns);
        for (i, px) in f.rgb[..3 * (W * H) as usize].chunks_mut(3).enumerate() {
            px.copy_from_slice(if left_half(i) { &LEFT } else { &RIGHT });
        }
        f
    }

    /// `models/test/migan_tiny.onnx` (each hole in the mean colour of its crop's known pixels).
    fn migan_tiny() -> Box<OnnxInpainter> {
        let dir = std::env::temp_dir().join(format!("svm-inpainter-node-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/test/migan_tiny.onnx");
        let file = dir.join("migan_tiny.toml");
        std::fs::write(
            &file,
            format!(
                "model = {:?}\nlayout = \"migan\"\n",
                model.display().to_string()
            ),
        )
        .expect("write inpainter file");
        Box::new(OnnxInpainter::load(&file).expect("migan_tiny"))
    }

    fn open_mask() -> Vec<u8> {
        let (w, h) = (W as usize, H as usize);
        GripperMask::new(&MaskConfig::default(), w, h).for_gripper(0.5)[..w * h].to_vec()
    }

    #[test]
    fn the_onnx_backend_paints_the_whole_mask_with_the_model() {
        let mut node = node(Painter::Model(migan_tiny()));
        node.on_state(&state(900));
        node.on_state(&state(1200));
        let f = two_colour_frame(1, 1000);
        let out = run(&mut node, &f);
        assert_eq!(out.inpainted, 2, "painted by the model");
        let (mut differs, mut masked) = (0, 0);
        for (i, &m) in open_mask().iter().enumerate() {
            if m == 0 {
                assert_eq!(out.rgb[3 * i..3 * i + 3], f.rgb[3 * i..3 * i + 3]);
            } else {
                masked += 1;
                // The finger regions lie in the red left and the blue right: the mean of
                // their crops' known pixels is that half's colour.
                let want = if left_half(i) { LEFT } else { RIGHT };
                let px = &out.rgb[3 * i..3 * i + 3];
                differs += usize::from(px.iter().zip(want).any(|(&a, b)| a.abs_diff(b) > 2));
            }
        }
        assert!(masked > 0);
        assert_eq!(differs, 0, "hole pixels off their half's colour");
        let n = (W * H) as usize;
        assert!(
            out.depth[..n].iter().all(|&d| d > 0),
            "depth filled under the mask"
        );
    }

    #[test]
    fn reproject_then_model_paints_with_the_model_only_what_no_frame_saw() {
        let mut node = node(Painter::ReprojectThenModel(migan_tiny()));
        node.on_state(&state(900));
        node.on_state(&state(1200));
        let first = run(&mut node, &two_colour_frame(1, 1000));
        assert_eq!(first.source_count, 0);
        assert_eq!(
            first.inpainted, 2,
            "nothing seen before: the model paints it all"
        );
        assert!(first.filled_by_fallback > 0);
        // The same view again: the first frame's (unmasked) pixels do not cover its own mask,
        // so what is left unseen goes to the model again; the counts must add up.
        let second = run(&mut node, &two_colour_frame(2, 1100));
        assert_eq!(second.source_count, 1);
        let masked = open_mask().iter().filter(|&&m| m > 0).count() as u32;
        assert_eq!(
            second.filled_from_sources + second.filled_by_fallback,
            masked
        );
        assert!(second.inpainted >= 1);
    }

    #[test]
    fn passthrough_attaches_the_mask_and_leaves_the_pixels() {
        let mut node = node(Painter::Passthrough);
        let f = frame(1, 1000);
        let out = run(&mut node, &f);
        let n = (W * H) as usize;
        assert_eq!(out.inpainted, 0);
        assert_eq!(out.header.sequence, 1);
        assert!(out.header.trace.inpainted_ns > 0);
        assert_eq!(out.rgb[..3 * n], f.rgb[..3 * n]);
        let masked = out.mask[..n].iter().filter(|&&m| m > 0).count();
        assert!(
            masked > n / 20,
            "the gripper mask covers the fingers: {masked}"
        );
    }

    #[test]
    fn reproject_paints_the_mask_and_a_new_goal_drops_the_history() {
        let mut node = node(Painter::Reproject);
        node.on_state(&state(900));
        node.on_state(&state(1200));
        let first = run(&mut node, &frame(1, 1000));
        assert_eq!(first.inpainted, 1, "the pose at capture is known");
        assert_eq!(first.source_count, 0, "nothing kept yet");
        let second = run(&mut node, &frame(2, 1100));
        assert_eq!(second.source_count, 1);
        assert_eq!(second.source_sequences[0], 1);
        assert!(second.filled_from_sources > 0);
        node.on_goal(&TaskGoal {
            goal_id: 3,
            ..TaskGoal::default()
        });
        let third = run(&mut node, &frame(3, 1150));
        assert_eq!(
            third.source_count, 0,
            "the history belonged to the old task"
        );
    }

    #[test]
    fn the_mask_follows_the_gripper_at_capture_not_the_newest_state() {
        let mut node = node(Painter::Passthrough);
        node.on_state(&state(900));
        node.on_state(&state(1000));
        let mut closed = state(2000);
        closed.position[8] = 0.0;
        node.on_state(&closed);
        let n = (W * H) as usize;
        let masks = GripperMask::new(&MaskConfig::default(), W as usize, H as usize);
        let open_mask = masks.for_gripper(0.5)[..n].to_vec();
        let closed_mask = masks.for_gripper(0.0)[..n].to_vec();
        assert_ne!(open_mask, closed_mask);
        let before = run(&mut node, &frame(1, 950));
        assert_eq!(before.mask[..n], open_mask[..], "captured while open");
        let after = run(&mut node, &frame(2, 2000));
        assert_eq!(after.mask[..n], closed_mask[..], "captured once closed");
    }

    #[test]
    fn a_no_inpaint_goal_passes_frames_through_and_so_does_a_frame_without_a_pose() {
        let mut node = node(Painter::Reproject);
        let no_pose = run(&mut node, &frame(1, 1000));
        assert_eq!(no_pose.inpainted, 0, "no robot state at the capture stamp");
        node.on_state(&state(900));
        node.on_state(&state(1300));
        node.on_goal(&TaskGoal {
            goal_id: 1,
            flags: GOAL_FLAG_NO_INPAINT,
            ..TaskGoal::default()
        });
        assert!(!node.painting());
        assert_eq!(run(&mut node, &frame(2, 1100)).inpainted, 0);
    }
}
