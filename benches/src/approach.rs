//! The scripted approach that `svm bench detector` and `svm bench models` share: from a
//! scene's start pose to 3 cm in front of the target (the gripper covering more of the scene
//! as it closes in), each view rendered with the robot (what the camera sees) and without it
//! from the same true camera (what an inpainter should produce), and the raw frame painted by
//! the `reproject` inpainter as the stage would paint it (reported robot state, hand-drawn
//! mask, the views before it as its history).

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result};
use svm_inpainter::mask::{GripperMask, MaskConfig};
use svm_inpainter::reproject::{FrameView, Reprojector};
use svm_kinematics::StretchKinematics;
use svm_sim::{Frame, GripperModel, SceneSpec, TaskFamily, World};

/// One view of an approach.
pub(crate) struct ApproachView<'a> {
    /// Its index in the approach.
    pub view: usize,
    /// The wrist frame, gripper in view.
    pub raw: &'a Frame,
    /// The same true camera rendered without the robot.
    pub clean: &'a Frame,
    /// The true target pixel, when it lies in the image.
    pub truth: Option<[f64; 2]>,
    /// The hand-drawn gripper mask for the reported opening.
    pub mask: &'a [u8],
    /// The raw frame after `reproject`.
    pub reprojected: &'a [u8],
    /// Its depth after `reproject`.
    pub reprojected_depth: &'a [u16],
    /// The true camera's intrinsics.
    pub camera: svm_camera_model::Pinhole,
    /// The masked pixels no earlier view saw (255), which `reproject` filled by push-pull.
    pub unseen: &'a [u8],
    /// What `reproject` took (ms).
    pub reproject_ms: f64,
}

/// The scenes and robot the approaches run in.
pub(crate) struct Approaches {
    spec: SceneSpec,
    kinematics: Arc<StretchKinematics>,
    gripper: Arc<GripperModel>,
    masks: GripperMask,
}

impl Approaches {
    /// The scene distribution of `scenes` (`None`: the shipped one) and the shipped robot.
    pub(crate) fn new(scenes: Option<&Path>) -> Result<Self> {
        let spec = SceneSpec::load_or_default(scenes)?;
        let (kinematics, gripper) = svm_sim::shipped_robot()?;
        let masks = GripperMask::new(
            &MaskConfig::default(),
            spec.camera.width as usize,
            spec.camera.height as usize,
        );
        Ok(Self {
            spec,
            kinematics,
            gripper,
            masks,
        })
    }

    /// The frames' width and height.
    pub(crate) fn size(&self) -> (usize, usize) {
        (
            self.spec.camera.width as usize,
            self.spec.camera.height as usize,
        )
    }

    /// Renders `views` views of the approach in scene `seed` of `task` and hands each to
    /// `each`, in order.
    pub(crate) fn run(
        &self,
        task: TaskFamily,
        seed: u64,
        views: usize,
        mut each: impl FnMut(&ApproachView<'_>) -> Result<()>,
    ) -> Result<()> {
        let camera = &self.spec.camera;
        let mut raw = Frame::new(camera.width, camera.height, camera.depth_scale_m);
        let mut clean = raw.clone();
        let mut world = World::new(
            &self.spec,
            task,
            seed,
            self.kinematics.clone(),
            self.gripper.clone(),
        )
        .with_context(|| format!("{task} seed {seed}"))?;
        let start = world.scene.start;
        let mut end = svm_sim::dataset::pregrasp(&world, &start, 0.03);
        end.gripper = start.gripper;
        let mut reprojector = Reprojector::new(10);
        let k = &self.kinematics;
        for view in 0..views {
            let t = view as f64 / (views.max(2) - 1) as f64 * 0.95;
            let reported = svm_sim::dataset::lerp_joints(&start, &end, t);
            world.set_joints(reported)?;
            world.render(&mut raw);
            world.render_without_robot(&mut clean);
            let truth = world
                .target_pixel()
                .filter(|uv| world.intrinsics.contains(*uv));
            // The inpainter sees what the pipeline's would: the reported camera pose.
            let mask = self.masks.for_gripper(reported.gripper);
            let kept = FrameView {
                sequence: view as u64,
                rgb: &raw.rgb,
                depth: &raw.depth,
                mask,
                depth_scale_m: raw.depth_scale_m,
                camera: world.intrinsics,
                odom_from_camera: k.odom_from_link(&reported, k.links.camera),
            };
            let (mut rgb, mut depth) = (raw.rgb.clone(), raw.depth.clone());
            let started = Instant::now();
            reprojector.inpaint(&kept, &mut rgb, &mut depth);
            let reproject_ms = started.elapsed().as_secs_f64() * 1e3;
            each(&ApproachView {
                view,
                raw: &raw,
                clean: &clean,
                truth,
                mask,
                reprojected: &rgb,
                reprojected_depth: &depth,
                camera: world.intrinsics,
                unseen: reprojector.unseen(),
                reproject_ms,
            })?;
        }
        Ok(())
    }
}
