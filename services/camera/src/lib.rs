//! The camera stage's library: the `sim` backend renders the wrist camera from the true robot
//! state that the robot process publishes in `sim/world`; the `replay` backend plays a
//! recorded episode (`svm-recording`).

pub mod node;

use std::sync::Arc;

use shm_types::{RgbdFrame, SimWorld, TaskFamily, UnknownCode, MAX_PIXELS};
use svm_kinematics::StretchKinematics;
use svm_sim::{Frame, GripperModel, SceneSpec, World, WorldError};

/// Why a frame could not be rendered.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the `#[error]` messages say what each variant means
pub enum CaptureError {
    /// The truth names no task family this build knows.
    #[error("sim/world: {0}")]
    Family(#[from] UnknownCode),
    /// The episode's scene could not be built.
    #[error(transparent)]
    World(#[from] WorldError),
}

/// Renders frames for the episode announced in `sim/world`.
pub struct SimCamera {
    spec: SceneSpec,
    kinematics: Arc<StretchKinematics>,
    gripper: Arc<GripperModel>,
    world: Option<(u64, u64, u32, World)>,
    frame: Frame,
    sequence: u64,
}

impl SimCamera {
    /// A camera for the scenes of `spec`, with the robot's kinematics and gripper meshes.
    pub fn new(
        spec: SceneSpec,
        kinematics: Arc<StretchKinematics>,
        gripper: Arc<GripperModel>,
    ) -> Self {
        let c = &spec.camera;
        let frame = Frame::new(c.width, c.height, c.depth_scale_m);
        Self {
            spec,
            kinematics,
            gripper,
            world: None,
            frame,
            sequence: 0,
        }
    }

    /// Renders the view of `truth` into `out` (a loaned sample), stamped with the capture
    /// time: the stamp of `truth`, the instant whose world the image shows (a real camera's
    /// exposure time). Downstream stages look the camera pose up at exactly a robot state, and
    /// a frame stamped after a `sim/reset`'s first truth shows the new episode. Rebuilds the
    /// scene when the episode changes.
    pub fn capture(&mut self, truth: &SimWorld, out: &mut RgbdFrame) -> Result<(), CaptureError> {
        let key = (truth.episode, truth.scene_seed, truth.family);
        let stale = self
            .world
            .as_ref()
            .is_none_or(|(e, s, f, _)| (*e, *s, *f) != key);
        if stale {
            let family = TaskFamily::try_from(truth.family)?;
            let world = World::new(
                &self.spec,
                family,
                truth.scene_seed,
                self.kinematics.clone(),
                self.gripper.clone(),
            )?;
            self.world = Some((key.0, key.1, key.2, world));
        }
        let Some((_, _, _, world)) = self.world.as_mut() else {
            return Ok(());
        };
        let capture_ns = truth.stamp_ns;
        world.render_true_joints(&svm_state::joints(&truth.true_position), &mut self.frame);
        self.sequence += 1;
        let k = world.intrinsics;
        let h = &mut out.header;
        h.sequence = self.sequence;
        h.capture_ns = capture_ns;
        h.width = k.width;
        h.height = k.height;
        h.intrinsics = k.intrinsics();
        h.depth_scale_m = self.frame.depth_scale_m;
        h.trace.capture_ns = capture_ns;
        let n = (k.width * k.height) as usize;
        let n = n.min(MAX_PIXELS);
        out.rgb[..3 * n].copy_from_slice(&self.frame.rgb[..3 * n]);
        out.depth[..n].copy_from_slice(&self.frame.depth[..n]);
        Ok(())
    }

    /// Numbers the next frame `last + 1` (or later): a restarted camera must not reuse its
    /// predecessor's numbers.
    pub fn continue_after(&mut self, last: u64) {
        self.sequence = self.sequence.max(last);
    }

    /// The newest frame's number.
    pub fn sequence(&self) -> u64 {
        self.sequence
    }
}
