//! The simulated Stretch: commanded velocities tracked under speed and acceleration limits, a
//! true state that suffers the per-episode imperfections of docs/simulation.md, and the reported
//! state that encoders and odometry would give.

use std::sync::Arc;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;
use svm_kinematics::{JointId, StretchJoints, StretchKinematics, SERVO_DOFS};

use crate::spec::ImperfectionSpec;

/// How far behind the wrist the arm's cantilever starts at zero extension (m): the telescoping
/// links' overlap inside the lift carriage. An estimate; it sets how fast the wrist tilt grows
/// with extension (a cantilever's end slope is 3/2 of its drop over its length).
pub const ARM_ROOT_M: f64 = 0.25;

/// One episode's draw of the imperfections (version 2 of the world; each field's key in the
/// scene file is named beside it).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Imperfections {
    /// `camera_rotation_deg`: `nominal_optical_from_true_optical` rotation (rad, xyz).
    pub camera_rotation_rad: [f64; 3],
    /// `camera_translation_m`: its translation (m, per axis).
    pub camera_translation_m: [f64; 3],
    /// `grasp_center_offset_m`: the true fingers and grasp centre minus the URDF's, in the
    /// gripper body frame (m).
    pub grasp_offset_m: [f64; 3],
    /// `push_tool_offset_m`: the true push tool minus the nominal, in the grasp frame (m).
    pub push_tool_offset_m: [f64; 3],
    /// `push_tool_tilt_deg`: its tilt about the grasp frame's y and z axes (rad).
    pub push_tool_tilt_rad: [f64; 2],
    /// The depth sensor of this episode.
    pub depth: DepthModel,
    /// `base_translation_scale`: true travel = odometry × (1 + scale).
    pub base_scale: f64,
    /// `base_translation_dead_band_m`: a base move shorter than this is not executed (m).
    pub base_dead_band_m: f64,
    /// `base_rotation_scale`: true turn = odometry × (1 + scale).
    pub rotation_scale: f64,
    /// `base_rotation_dead_band_deg`: a turn smaller than this is not executed (rad).
    pub rotation_dead_band_rad: f64,
    /// `base_turn_slip_m_per_10deg`: sideways slip per radian turned, signed (+ = left).
    pub turn_slip_per_rad: f64,
    /// `heading_drift_deg_per_10cm`: heading drift (rad per metre travelled).
    pub heading_drift_per_m: f64,
    /// `lift_backlash_m`: lift dead band width (m).
    pub lift_backlash_m: f64,
    /// `lift_scale`: true lift travel = encoder travel × (1 + scale).
    pub lift_scale: f64,
    /// `arm_backlash_m`: arm dead band width (m).
    pub arm_backlash_m: f64,
    /// `arm_scale`: true arm travel = encoder travel × (1 + scale).
    pub arm_scale: f64,
    /// `arm_sag_per_m`: wrist drop (m) per metre of extension; the wrist also pitches down
    /// by 3/2 of the drop over the cantilever's length ([`ARM_ROOT_M`] + extension).
    pub arm_sag_per_m: f64,
    /// `wrist_encoder_offset_deg`: true − reported wrist yaw, pitch, roll (rad).
    pub wrist_offsets_rad: [f64; 3],
    /// `wrist_backlash_deg`: dead band width of each wrist joint (rad).
    pub wrist_backlash_rad: f64,
    /// `click_noise_px`: click noise sigma (px) the goal source adds to a clicked target.
    pub click_noise_px: f64,
}

/// The depth sensor's imperfections for one episode.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct DepthModel {
    /// Noise sigma = base + quadratic · z² (m).
    pub noise_base_m: f64,
    /// The quadratic term (1/m).
    pub noise_quadratic: f64,
    /// Reported depth = true depth × scale (1 + this episode's bias).
    pub scale: f64,
    /// Dropout fraction on metal (the camera's own fraction if larger).
    pub metal_dropout: f64,
    /// Dropout fraction on dark surfaces (albedo under [`DARK_ALBEDO`]).
    pub dark_dropout: f64,
}

/// Albedo (mean of linear RGB) under which a surface counts as dark for depth dropout.
pub const DARK_ALBEDO: f32 = 0.1;

impl DepthModel {
    /// An ideal depth sensor (the camera's random and edge dropout aside).
    pub fn ideal() -> Self {
        Self {
            noise_base_m: 0.0,
            noise_quadratic: 0.0,
            scale: 1.0,
            metal_dropout: 0.0,
            dark_dropout: 0.0,
        }
    }
}

impl Imperfections {
    /// No imperfections: a perfectly calibrated robot.
    pub fn none() -> Self {
        Self {
            camera_rotation_rad: [0.0; 3],
            camera_translation_m: [0.0; 3],
            grasp_offset_m: [0.0; 3],
            push_tool_offset_m: [0.0; 3],
            push_tool_tilt_rad: [0.0; 2],
            depth: DepthModel::ideal(),
            base_scale: 0.0,
            base_dead_band_m: 0.0,
            rotation_scale: 0.0,
            rotation_dead_band_rad: 0.0,
            turn_slip_per_rad: 0.0,
            heading_drift_per_m: 0.0,
            lift_backlash_m: 0.0,
            lift_scale: 0.0,
            arm_backlash_m: 0.0,
            arm_scale: 0.0,
            arm_sag_per_m: 0.0,
            wrist_offsets_rad: [0.0; 3],
            wrist_backlash_rad: 0.0,
            click_noise_px: 0.0,
        }
    }

    /// Draws one episode's imperfections from `spec`, deterministically per seed.
    pub fn sample(spec: &ImperfectionSpec, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_1a9e_c7f0_0001);
        let mut gauss = |sigma: f64| match Normal::new(0.0, sigma) {
            Ok(d) if sigma > 0.0 => d.sample(&mut rng),
            _ => 0.0,
        };
        let rot = spec.camera_rotation_deg.to_radians();
        let camera_rotation_rad = [gauss(rot), gauss(rot), gauss(rot)];
        let t = spec.camera_translation_m;
        let camera_translation_m = [gauss(t), gauss(t), gauss(t)];
        let base_scale = gauss(spec.base_translation_scale);
        let heading_drift_per_m = gauss(spec.heading_drift_deg_per_10cm.to_radians() * 10.0);
        // Widths with a mean and a 25 % spread, never negative.
        let mut spread = |mean: f64| (mean + gauss(0.25 * mean)).max(0.0);
        let lift_backlash_m = spread(spec.lift_backlash_m);
        let arm_sag_per_m = spread(spec.arm_sag_per_m);
        let w = spec.wrist_encoder_offset_deg.to_radians();
        let wrist_offsets_rad = [gauss(w), gauss(w), gauss(w)];
        // Version 2's additions, drawn after version 1's so that those stay as they were.
        let g = spec.grasp_center_offset_m;
        let grasp_offset_m = [gauss(g), gauss(g), gauss(g)];
        let p = spec.push_tool_offset_m;
        let push_tool_offset_m = [gauss(p), gauss(p), gauss(p)];
        let tilt = spec.push_tool_tilt_deg.to_radians();
        let push_tool_tilt_rad = [gauss(tilt), gauss(tilt)];
        let depth = DepthModel {
            noise_base_m: spec.depth_noise_base_m,
            noise_quadratic: spec.depth_noise_quadratic,
            scale: 1.0 + gauss(spec.depth_scale_bias),
            metal_dropout: spec.metal_depth_dropout,
            dark_dropout: spec.dark_depth_dropout,
        };
        let rotation_scale = gauss(spec.base_rotation_scale);
        let slip = (spec.base_turn_slip_m_per_10deg
            + gauss(0.25 * spec.base_turn_slip_m_per_10deg))
        .max(0.0)
            / 10f64.to_radians();
        let turn_slip_per_rad = if gauss(1.0) < 0.0 { -slip } else { slip };
        let lift_scale = gauss(spec.lift_scale);
        let arm_backlash_m = (spec.arm_backlash_m + gauss(0.25 * spec.arm_backlash_m)).max(0.0);
        let arm_scale = gauss(spec.arm_scale);
        let wb = spec.wrist_backlash_deg.to_radians();
        let wrist_backlash_rad = (wb + gauss(0.25 * wb)).max(0.0);
        Self {
            camera_rotation_rad,
            camera_translation_m,
            grasp_offset_m,
            push_tool_offset_m,
            push_tool_tilt_rad,
            depth,
            base_scale,
            base_dead_band_m: spec.base_translation_dead_band_m,
            rotation_scale,
            rotation_dead_band_rad: spec.base_rotation_dead_band_deg.to_radians(),
            turn_slip_per_rad,
            heading_drift_per_m,
            lift_backlash_m,
            lift_scale,
            arm_backlash_m,
            arm_scale,
            arm_sag_per_m,
            wrist_offsets_rad,
            wrist_backlash_rad,
            click_noise_px: spec.click_noise_px,
        }
    }

    /// `nominal_optical_from_true_optical`.
    pub fn camera_error(&self) -> Isometry3<f64> {
        let [rx, ry, rz] = self.camera_rotation_rad;
        let [tx, ty, tz] = self.camera_translation_m;
        Isometry3::from_parts(
            Translation3::new(tx, ty, tz),
            UnitQuaternion::from_euler_angles(rx, ry, rz),
        )
    }

    /// `nominal_tool_from_true_tool` for the push tool, in the grasp frame: offset, and tilt
    /// about the tool's root at the grasp centre.
    pub fn push_tool_error(&self) -> Isometry3<f64> {
        let [tx, ty, tz] = self.push_tool_offset_m;
        let [ay, az] = self.push_tool_tilt_rad;
        Isometry3::from_parts(
            Translation3::new(tx, ty, tz),
            UnitQuaternion::from_euler_angles(0.0, ay, az),
        )
    }

    /// The wrist's drop (m) and downward tilt (rad) at arm extension `arm` (m).
    pub fn arm_sag(&self, arm: f64) -> (f64, f64) {
        let drop = self.arm_sag_per_m * arm.max(0.0);
        (drop, 1.5 * drop / (ARM_ROOT_M + arm.max(0.0)))
    }
}

/// A base motion in one direction: commanded travel is held back until it exceeds the dead
/// band, then executed in full (a move under the band never happens).
#[derive(Clone, Copy, Debug, Default)]
struct DeadBandMove {
    direction: f64,
    pending: f64,
    engaged: bool,
}

impl DeadBandMove {
    /// The part of `commanded` (this step's travel) the base executes.
    fn advance(&mut self, commanded: f64, band: f64) -> f64 {
        if commanded == 0.0 {
            *self = Self::default();
            return 0.0;
        }
        let direction = commanded.signum();
        if direction != self.direction {
            *self = Self {
                direction,
                ..Self::default()
            };
        }
        if self.engaged {
            return commanded;
        }
        self.pending += commanded;
        if self.pending.abs() >= band {
            self.engaged = true;
            std::mem::take(&mut self.pending)
        } else {
            0.0
        }
    }
}

/// Backlash: the driven side follows the motor only once the play is taken up; returns the
/// new play (true − reported) after the motor moved `moved`.
fn take_up_play(play: f64, moved: f64, width: f64) -> f64 {
    let half = 0.5 * width;
    (play - moved).clamp(-half, half)
}

/// Joint velocity command: [`svm_kinematics::Dof`] order, then the gripper.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct VelocityCommand {
    /// Joint velocities per servo degree of freedom (m/s, rad/s).
    pub joints: [f64; SERVO_DOFS],
    /// Gripper velocity (rad/s).
    pub gripper: f64,
}

/// The simulated robot's state.
#[derive(Clone, Debug)]
pub struct SimRobot {
    kinematics: Arc<StretchKinematics>,
    imperfections: Imperfections,
    /// Encoder positions and odometry.
    reported: StretchJoints,
    /// True planar base pose.
    true_base: [f64; 3],
    /// Where the scale errors of lift and arm count from (the start's encoder readings).
    scale_origin: [f64; 2],
    /// Backlash play (true − reported at the joint) of lift, arm, wrist yaw, pitch, roll.
    play: [f64; 5],
    /// The base's current translation and rotation moves (dead bands).
    base_moves: [DeadBandMove; 2],
    /// Current joint velocities (Dof order, then gripper).
    velocity: [f64; SERVO_DOFS + 1],
    camera_joint: JointId,
    wrist_yaw_joint: JointId,
    /// The links that move with the fingers (fingers, fingertips, grasp centre).
    finger_links: Vec<svm_kinematics::LinkId>,
}

/// Why a robot could not be built.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the `#[error]` messages say what each variant means
pub enum SimRobotError {
    #[error("the URDF lacks joint `{0}`, which the simulator needs")]
    MissingJoint(&'static str),
    #[error(transparent)]
    Limit(#[from] svm_kinematics::JointLimitError),
}

impl SimRobot {
    /// A robot at `start` (reported = true except for the imperfections).
    pub fn new(
        kinematics: Arc<StretchKinematics>,
        start: StretchJoints,
        imperfections: Imperfections,
    ) -> Result<Self, SimRobotError> {
        kinematics.limits().check(&start)?;
        let model = kinematics.model();
        let camera_joint = model.joint_id("gripper_camera_color_optical_joint").ok_or(
            SimRobotError::MissingJoint("gripper_camera_color_optical_joint"),
        )?;
        let wrist_yaw_joint = model
            .joint_id("joint_wrist_yaw")
            .ok_or(SimRobotError::MissingJoint("joint_wrist_yaw"))?;
        let mut finger_roots = Vec::new();
        for name in [
            "joint_gripper_finger_left",
            "joint_gripper_finger_right",
            "joint_grasp_center",
        ] {
            finger_roots.push(
                model
                    .joint_id(name)
                    .ok_or(SimRobotError::MissingJoint(name))?,
            );
        }
        let finger_links = (0..model.link_count())
            .map(svm_kinematics::LinkId)
            .filter(|&link| {
                model
                    .chain_to(link)
                    .iter()
                    .any(|joint| finger_roots.contains(joint))
            })
            .collect();
        Ok(Self {
            kinematics,
            imperfections,
            reported: start,
            true_base: [start.base_x, start.base_y, start.base_theta],
            scale_origin: [start.lift, start.arm],
            play: [0.0; 5],
            base_moves: [DeadBandMove::default(); 2],
            velocity: [0.0; SERVO_DOFS + 1],
            camera_joint,
            wrist_yaw_joint,
            finger_links,
        })
    }

    /// The robot's kinematics.
    pub fn kinematics(&self) -> &Arc<StretchKinematics> {
        &self.kinematics
    }

    /// This episode's draw of the imperfections.
    pub fn imperfections(&self) -> &Imperfections {
        &self.imperfections
    }

    /// What encoders and odometry report.
    pub fn reported(&self) -> StretchJoints {
        self.reported
    }

    /// Current joint velocities (Dof order, then gripper).
    pub fn velocity(&self) -> [f64; SERVO_DOFS + 1] {
        self.velocity
    }

    /// The true joint state: the true base; lift and arm with their scale errors and
    /// backlash play; the wrist with its encoder offsets and backlash play.
    pub fn true_joints(&self) -> StretchJoints {
        let r = &self.reported;
        let i = &self.imperfections;
        let [oy, op, or] = i.wrist_offsets_rad;
        let [lift0, arm0] = self.scale_origin;
        let [lift_play, arm_play, yaw_play, pitch_play, roll_play] = self.play;
        StretchJoints {
            base_x: self.true_base[0],
            base_y: self.true_base[1],
            base_theta: self.true_base[2],
            lift: lift0 + (r.lift - lift0) * (1.0 + i.lift_scale) + lift_play,
            arm: arm0 + (r.arm - arm0) * (1.0 + i.arm_scale) + arm_play,
            wrist_yaw: r.wrist_yaw + oy + yaw_play,
            wrist_pitch: r.wrist_pitch + op + pitch_play,
            wrist_roll: r.wrist_roll + or + roll_play,
            ..*r
        }
    }

    /// True `odom_from_link` for every link: true joints, arm sag, camera extrinsic error.
    pub fn true_link_poses(&self, out: &mut Vec<Isometry3<f64>>) {
        self.link_poses_for_true_joints(&self.true_joints(), out);
    }

    /// `odom_from_link` for every link of a given true joint state (e.g. one received from the
    /// robot process), with this robot's arm sag and camera extrinsic error.
    pub fn link_poses_for_true_joints(
        &self,
        joints: &StretchJoints,
        out: &mut Vec<Isometry3<f64>>,
    ) {
        let joints = *joints;
        let kin = &self.kinematics;
        kin.base_from_links(&joints, &[], out);

        // Arm sag: the wrist drops and pitches down about the base x axis (the arm extends
        // along base −y), pivoting at the wrist yaw joint. Expressed as an offset in the wrist
        // yaw child frame: offset = base_from_yaw⁻¹ · correction · base_from_yaw.
        let (drop, tilt) = self.imperfections.arm_sag(joints.arm);
        let yaw_child = kin.model().joint(self.wrist_yaw_joint).child;
        let base_from_yaw = out[yaw_child.0];
        let pivot = base_from_yaw.translation.vector;
        let correction =
            Isometry3::from_parts(
                Translation3::from(pivot + Vector3::new(0.0, 0.0, -drop)),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), tilt),
            ) * Isometry3::from_parts(Translation3::from(-pivot), UnitQuaternion::identity());
        let sag = base_from_yaw.inverse() * correction * base_from_yaw;
        let offsets = [
            (self.wrist_yaw_joint, sag),
            (self.camera_joint, self.imperfections.camera_error()),
        ];
        kin.base_from_links(&joints, &offsets, out);
        // The fingers and grasp centre sit off the URDF's, as the gripper body carries them.
        let body = out[kin.links.gripper_body.0];
        let shift =
            Translation3::from(body.rotation * Vector3::from(self.imperfections.grasp_offset_m));
        if shift.vector != Vector3::zeros() {
            for link in &self.finger_links {
                out[link.0] = shift * out[link.0];
            }
        }
        let odom_from_base = joints.odom_from_base();
        for pose in out.iter_mut() {
            *pose = odom_from_base * *pose;
        }
    }

    /// The true `odom_from_camera` (optical frame).
    pub fn true_odom_from_camera(&self) -> Isometry3<f64> {
        let mut poses = Vec::new();
        self.true_link_poses(&mut poses);
        poses[self.kinematics.links.camera.0]
    }

    /// What the robot believes `odom_from_camera` is (nominal URDF, reported joints).
    pub fn reported_odom_from_camera(&self) -> Isometry3<f64> {
        self.kinematics
            .odom_from_link(&self.reported, self.kinematics.links.camera)
    }

    /// Advances `dt` seconds under `command`: velocities ramp towards the command within the
    /// acceleration limits, are clamped to the speed limits, and stop at the joint limits.
    pub fn step(&mut self, command: &VelocityCommand, dt: f64) {
        let limits = *self.kinematics.limits();
        let mut target = [0.0; SERVO_DOFS + 1];
        target[..SERVO_DOFS].copy_from_slice(&command.joints);
        target[SERVO_DOFS] = command.gripper;
        for (i, (velocity, want)) in self.velocity.iter_mut().zip(target).enumerate() {
            let (vmax, amax) = if i < SERVO_DOFS {
                (limits.speed[i], limits.accel[i])
            } else {
                (limits.gripper_speed, limits.gripper_accel)
            };
            // A non-finite command is treated as stop.
            let want = if want.is_finite() {
                want.clamp(-vmax, vmax)
            } else {
                0.0
            };
            *velocity += (want - *velocity).clamp(-amax * dt, amax * dt);
        }
        let v = self.velocity;
        let before = self.reported;
        let delta: [f64; SERVO_DOFS] = std::array::from_fn(|i| v[i] * dt);
        let mut next = StretchKinematics::step(&before, &delta);
        next.gripper = before.gripper + v[SERVO_DOFS] * dt;
        let clamped = limits.clamp(&next);
        // A joint that hit its limit stops.
        let pairs = [
            (2, next.lift, clamped.lift),
            (3, next.arm, clamped.arm),
            (4, next.wrist_yaw, clamped.wrist_yaw),
            (5, next.wrist_pitch, clamped.wrist_pitch),
            (6, next.wrist_roll, clamped.wrist_roll),
            (SERVO_DOFS, next.gripper, clamped.gripper),
        ];
        for (i, a, b) in pairs {
            if a != b {
                self.velocity[i] = 0.0;
            }
        }
        self.reported = clamped;

        // True base: moves under the dead bands not executed, travel and turn scaled,
        // sideways slip while turning, heading drifting with distance travelled.
        let i = &self.imperfections;
        let ds = self.base_moves[0].advance(v[0] * dt, i.base_dead_band_m) * (1.0 + i.base_scale);
        let dtheta = self.base_moves[1].advance(v[1] * dt, i.rotation_dead_band_rad)
            * (1.0 + i.rotation_scale);
        let heading = self.true_base[2] + 0.5 * dtheta;
        let slip = i.turn_slip_per_rad * dtheta.abs();
        self.true_base[0] += ds * heading.cos() - slip * heading.sin();
        self.true_base[1] += ds * heading.sin() + slip * heading.cos();
        self.true_base[2] += dtheta + i.heading_drift_per_m * ds.abs();

        // Backlash: the driven side only follows once the motor takes up the play.
        let r = &self.reported;
        let moved = [
            r.lift - before.lift,
            r.arm - before.arm,
            r.wrist_yaw - before.wrist_yaw,
            r.wrist_pitch - before.wrist_pitch,
            r.wrist_roll - before.wrist_roll,
        ];
        let widths = [
            i.lift_backlash_m,
            i.arm_backlash_m,
            i.wrist_backlash_rad,
            i.wrist_backlash_rad,
            i.wrist_backlash_rad,
        ];
        for ((play, moved), width) in self.play.iter_mut().zip(moved).zip(widths) {
            *play = take_up_play(*play, moved, width);
        }
    }

    /// Undo the last step's motion (used when it would push the tool into a surface): the
    /// robot stops where it was.
    pub fn restore(&mut self, snapshot: &SimRobotSnapshot) {
        self.reported = snapshot.reported;
        self.true_base = snapshot.true_base;
        self.play = snapshot.play;
        self.base_moves = snapshot.base_moves;
        self.velocity = [0.0; SERVO_DOFS + 1];
    }

    /// The state to go back to if the next step is undone.
    pub fn snapshot(&self) -> SimRobotSnapshot {
        SimRobotSnapshot {
            reported: self.reported,
            true_base: self.true_base,
            play: self.play,
            base_moves: self.base_moves,
        }
    }

    /// Sets the gripper velocity to zero (it is blocked by an object).
    pub fn stop_gripper(&mut self) {
        self.velocity[SERVO_DOFS] = 0.0;
    }

    /// The true position of a point fixed on `link`.
    pub fn true_point(
        &self,
        poses: &[Isometry3<f64>],
        link: svm_kinematics::LinkId,
        p: &Point3<f64>,
    ) -> Point3<f64> {
        poses[link.0] * p
    }
}

/// Saved motion state for [`SimRobot::restore`].
#[derive(Clone, Copy, Debug)]
pub struct SimRobotSnapshot {
    reported: StretchJoints,
    true_base: [f64; 3],
    play: [f64; 5],
    base_moves: [DeadBandMove; 2],
}
