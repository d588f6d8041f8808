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

/// One episode's draw of the imperfections.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Imperfections {
    /// Camera extrinsic error: `nominal_optical_from_true_optical`, rotation (rad, per axis xyz)
    /// and translation (m).
    pub camera_rotation_rad: [f64; 3],
    /// Camera translation error (m, per axis).
    pub camera_translation_m: [f64; 3],
    /// True base motion = odometry × (1 + scale).
    pub base_scale: f64,
    /// Heading drift (rad per metre travelled).
    pub heading_drift_per_m: f64,
    /// Lift dead band width (m).
    pub lift_backlash_m: f64,
    /// Wrist drop (m) per metre of arm extension; the wrist also pitches down by 4/3 of it
    /// (rad), as a cantilever does.
    pub arm_sag_per_m: f64,
    /// True − reported wrist yaw, pitch, roll (rad).
    pub wrist_offsets_rad: [f64; 3],
    /// Click noise sigma (px) the goal source adds to a clicked target.
    pub click_noise_px: f64,
}

impl Imperfections {
    /// No imperfections: a perfectly calibrated robot.
    pub fn none() -> Self {
        Self {
            camera_rotation_rad: [0.0; 3],
            camera_translation_m: [0.0; 3],
            base_scale: 0.0,
            heading_drift_per_m: 0.0,
            lift_backlash_m: 0.0,
            arm_sag_per_m: 0.0,
            wrist_offsets_rad: [0.0; 3],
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
        let lift_backlash_m = (spec.lift_backlash_m + gauss(0.25 * spec.lift_backlash_m)).max(0.0);
        let arm_sag_per_m = (spec.arm_sag_per_m + gauss(0.25 * spec.arm_sag_per_m)).max(0.0);
        let w = spec.wrist_encoder_offset_deg.to_radians();
        let wrist_offsets_rad = [gauss(w), gauss(w), gauss(w)];
        Self {
            camera_rotation_rad,
            camera_translation_m,
            base_scale,
            heading_drift_per_m,
            lift_backlash_m,
            arm_sag_per_m,
            wrist_offsets_rad,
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
    /// True lift minus reported lift, inside the backlash dead band.
    lift_play: f64,
    /// Current joint velocities (Dof order, then gripper).
    velocity: [f64; SERVO_DOFS + 1],
    camera_joint: JointId,
    wrist_yaw_joint: JointId,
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
        Ok(Self {
            kinematics,
            imperfections,
            reported: start,
            true_base: [start.base_x, start.base_y, start.base_theta],
            lift_play: 0.0,
            velocity: [0.0; SERVO_DOFS + 1],
            camera_joint,
            wrist_yaw_joint,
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

    /// The true joint state: true base, lift with backlash play, wrist with encoder offsets.
    pub fn true_joints(&self) -> StretchJoints {
        let r = &self.reported;
        let [oy, op, or] = self.imperfections.wrist_offsets_rad;
        StretchJoints {
            base_x: self.true_base[0],
            base_y: self.true_base[1],
            base_theta: self.true_base[2],
            lift: r.lift + self.lift_play,
            wrist_yaw: r.wrist_yaw + oy,
            wrist_pitch: r.wrist_pitch + op,
            wrist_roll: r.wrist_roll + or,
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
        let drop = self.imperfections.arm_sag_per_m * joints.arm;
        let tilt = 4.0 / 3.0 * self.imperfections.arm_sag_per_m;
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

        // True base: wheel travel scaled, heading drifting with distance travelled.
        let ds = v[0] * dt;
        let dtheta = v[1] * dt;
        let scale = 1.0 + self.imperfections.base_scale;
        let heading = self.true_base[2] + 0.5 * dtheta * scale;
        self.true_base[0] += ds * scale * heading.cos();
        self.true_base[1] += ds * scale * heading.sin();
        self.true_base[2] +=
            dtheta * scale + self.imperfections.heading_drift_per_m * ds.abs() * scale;

        // Lift backlash: the carriage only follows once the motor takes up the play.
        let half = 0.5 * self.imperfections.lift_backlash_m;
        let moved = self.reported.lift - before.lift;
        self.lift_play = (self.lift_play - moved).clamp(-half, half);
    }

    /// Undo the last step's motion (used when it would push the tool into a surface): the
    /// robot stops where it was.
    pub fn restore(&mut self, snapshot: &SimRobotSnapshot) {
        self.reported = snapshot.reported;
        self.true_base = snapshot.true_base;
        self.lift_play = snapshot.lift_play;
        self.velocity = [0.0; SERVO_DOFS + 1];
    }

    /// The state to go back to if the next step is undone.
    pub fn snapshot(&self) -> SimRobotSnapshot {
        SimRobotSnapshot {
            reported: self.reported,
            true_base: self.true_base,
            lift_play: self.lift_play,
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
    lift_play: f64,
}
