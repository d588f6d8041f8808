//! The Stretch RE2 as the servo and the simulator see it.
//!
//! The URDF has eleven movable joints; the robot is commanded through fewer: the base
//! (planar x, y, θ from odometry, driven forward and in rotation as a differential drive), the
//! lift, the arm (one extension shared equally by the four telescoping prismatic joints
//! `joint_arm_l3` … `joint_arm_l0`), wrist yaw, pitch and roll, and the gripper (both finger
//! joints together).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, SMatrix, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::model::{JointId, JointKind, LinkId, LoadUrdfError, RobotModel};

/// Number of joints the servo commands: see [`Dof`].
pub const SERVO_DOFS: usize = 7;

/// The commanded degrees of freedom, in Jacobian column order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Dof {
    /// Differential-drive forward motion along base x (m).
    BaseForward,
    /// Rotation of the base about its z axis (rad).
    BaseRotation,
    /// Lift height (m).
    Lift,
    /// Total arm extension (m), the sum of the four telescoping joints.
    Arm,
    /// Wrist yaw (rad).
    WristYaw,
    /// Wrist pitch (rad).
    WristPitch,
    /// Wrist roll (rad).
    WristRoll,
}

impl Dof {
    /// Every degree of freedom, in Jacobian column order.
    pub const ALL: [Dof; SERVO_DOFS] = [
        Dof::BaseForward,
        Dof::BaseRotation,
        Dof::Lift,
        Dof::Arm,
        Dof::WristYaw,
        Dof::WristPitch,
        Dof::WristRoll,
    ];
}

/// The robot's joint state in SI units. `base_*` is the planar pose of `base_link` in `odom`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StretchJoints {
    /// Base position along odom x (m).
    pub base_x: f64,
    /// Base position along odom y (m).
    pub base_y: f64,
    /// Base heading about odom z (rad).
    pub base_theta: f64,
    /// Lift height (m).
    pub lift: f64,
    /// Total arm extension (m).
    pub arm: f64,
    /// Wrist yaw (rad).
    pub wrist_yaw: f64,
    /// Wrist pitch (rad).
    pub wrist_pitch: f64,
    /// Wrist roll (rad).
    pub wrist_roll: f64,
    /// Finger joint angle (rad); positive opens, 0 is fingers parallel.
    pub gripper: f64,
}

impl StretchJoints {
    /// `odom_from_base`: the planar base pose as a 3D transform.
    pub fn odom_from_base(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(self.base_x, self.base_y, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.base_theta),
        )
    }
}

/// A closed interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Range {
    /// Lowest value.
    pub min: f64,
    /// Highest value.
    pub max: f64,
}

impl Range {
    /// `[min, max]`.
    pub const fn new(min: f64, max: f64) -> Self {
        Self { min, max }
    }
    /// Whether `x` lies inside, bounds included.
    pub fn contains(&self, x: f64) -> bool {
        x >= self.min && x <= self.max
    }
    /// `x` clamped into the range.
    pub fn clamp(&self, x: f64) -> f64 {
        x.clamp(self.min, self.max)
    }
}

/// RE2 position, speed and acceleration limits.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StretchLimits {
    /// Lift travel (m).
    pub lift: Range,
    /// Arm extension (m).
    pub arm: Range,
    /// Wrist yaw (rad).
    pub wrist_yaw: Range,
    /// Wrist pitch (rad).
    pub wrist_pitch: Range,
    /// Wrist roll (rad).
    pub wrist_roll: Range,
    /// Gripper joint (rad): closed to open.
    pub gripper: Range,
    /// Speed limits per [`Dof`] (m/s or rad/s), then the gripper.
    pub speed: [f64; SERVO_DOFS],
    /// Gripper speed limit (rad/s).
    pub gripper_speed: f64,
    /// Acceleration limits per [`Dof`] (m/s² or rad/s²), then the gripper.
    pub accel: [f64; SERVO_DOFS],
    /// Gripper acceleration limit (rad/s²).
    pub gripper_accel: f64,
}

impl StretchLimits {
    /// Position limits of the joint behind `dof`; `None` for the base, which is unbounded.
    pub fn position(&self, dof: Dof) -> Option<Range> {
        match dof {
            Dof::BaseForward | Dof::BaseRotation => None,
            Dof::Lift => Some(self.lift),
            Dof::Arm => Some(self.arm),
            Dof::WristYaw => Some(self.wrist_yaw),
            Dof::WristPitch => Some(self.wrist_pitch),
            Dof::WristRoll => Some(self.wrist_roll),
        }
    }

    /// Checks every bounded joint of `j` against its limits.
    pub fn check(&self, j: &StretchJoints) -> Result<(), JointLimitError> {
        let checks = [
            ("lift", j.lift, self.lift),
            ("arm", j.arm, self.arm),
            ("wrist_yaw", j.wrist_yaw, self.wrist_yaw),
            ("wrist_pitch", j.wrist_pitch, self.wrist_pitch),
            ("wrist_roll", j.wrist_roll, self.wrist_roll),
            ("gripper", j.gripper, self.gripper),
        ];
        for (name, value, range) in checks {
            if !value.is_finite() || !range.contains(value) {
                return Err(JointLimitError {
                    joint: name.to_string(),
                    value,
                    min: range.min,
                    max: range.max,
                });
            }
        }
        Ok(())
    }

    /// `j` with every bounded joint clamped into its limits.
    pub fn clamp(&self, j: &StretchJoints) -> StretchJoints {
        StretchJoints {
            lift: self.lift.clamp(j.lift),
            arm: self.arm.clamp(j.arm),
            wrist_yaw: self.wrist_yaw.clamp(j.wrist_yaw),
            wrist_pitch: self.wrist_pitch.clamp(j.wrist_pitch),
            wrist_roll: self.wrist_roll.clamp(j.wrist_roll),
            gripper: self.gripper.clamp(j.gripper),
            ..*j
        }
    }
}

/// A joint value outside its limits.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("joint `{joint}` = {value} is outside its limits [{min}, {max}]")]
pub struct JointLimitError {
    /// The joint.
    pub joint: String,
    /// The value asked for.
    pub value: f64,
    /// Its lowest allowed value.
    pub min: f64,
    /// Its highest allowed value.
    pub max: f64,
}

/// Why a map of named joint values was refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[allow(missing_docs)] // the `#[error]` messages say what each variant means
pub enum JointInputError {
    #[error("unknown joint `{name}`; known joints: {known}")]
    UnknownJoint { name: String, known: String },
    #[error("joint `{name}` is fixed and takes no value")]
    FixedJoint { name: String },
    #[error(transparent)]
    Limit(#[from] JointLimitError),
}

/// Why the Stretch kinematics could not be built.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the `#[error]` messages say what each variant means
pub enum LoadStretchError {
    #[error(transparent)]
    Urdf(#[from] LoadUrdfError),
    #[error("URDF {path} has no joint `{name}`, which the Stretch kinematics need")]
    MissingJoint { path: PathBuf, name: String },
    #[error("URDF {path}: joint `{name}` has no <limit>, which the Stretch kinematics need")]
    MissingLimit { path: PathBuf, name: String },
    #[error("URDF {path} has no link `{name}`, which the Stretch kinematics need")]
    MissingLink { path: PathBuf, name: String },
}

/// Named links the project uses.
#[derive(Clone, Copy, Debug)]
pub struct StretchLinks {
    /// `base_link`.
    pub base: LinkId,
    /// `gripper_camera_color_optical_frame`: the D405 colour optical frame (z forward).
    pub camera: LinkId,
    /// `link_grasp_center`: between the fingertips, the grasp point.
    pub grasp_center: LinkId,
    /// The left fingertip.
    pub fingertip_left: LinkId,
    /// The right fingertip.
    pub fingertip_right: LinkId,
    /// The SG3's body.
    pub gripper_body: LinkId,
}

/// Extra names accepted in joint maps besides the URDF joint names.
pub const EXTRA_JOINT_NAMES: [&str; 4] = ["base_x", "base_y", "base_theta", "wrist_extension"];

/// Stretch RE2 kinematics over the real URDF.
#[derive(Clone, Debug)]
pub struct StretchKinematics {
    model: RobotModel,
    lift: JointId,
    arm: [JointId; 4],
    wrist_yaw: JointId,
    wrist_pitch: JointId,
    wrist_roll: JointId,
    finger_left: JointId,
    finger_right: JointId,
    /// The links the project uses, by id.
    pub links: StretchLinks,
    limits: StretchLimits,
}

impl StretchKinematics {
    /// Loads the URDF at `path` and checks it has the Stretch joints and links.
    pub fn load(path: &Path) -> Result<Self, LoadStretchError> {
        let model = RobotModel::load(path)?;
        let joint = |name: &str| {
            model
                .joint_id(name)
                .ok_or_else(|| LoadStretchError::MissingJoint {
                    path: path.to_path_buf(),
                    name: name.to_string(),
                })
        };
        let link = |name: &str| {
            model
                .link_id(name)
                .ok_or_else(|| LoadStretchError::MissingLink {
                    path: path.to_path_buf(),
                    name: name.to_string(),
                })
        };
        let lift = joint("joint_lift")?;
        let arm = [
            joint("joint_arm_l3")?,
            joint("joint_arm_l2")?,
            joint("joint_arm_l1")?,
            joint("joint_arm_l0")?,
        ];
        let wrist_yaw = joint("joint_wrist_yaw")?;
        let wrist_pitch = joint("joint_wrist_pitch")?;
        let wrist_roll = joint("joint_wrist_roll")?;
        let finger_left = joint("joint_gripper_finger_left")?;
        let finger_right = joint("joint_gripper_finger_right")?;
        let links = StretchLinks {
            base: link("base_link")?,
            camera: link("gripper_camera_color_optical_frame")?,
            grasp_center: link("link_grasp_center")?,
            fingertip_left: link("link_gripper_fingertip_left")?,
            fingertip_right: link("link_gripper_fingertip_right")?,
            gripper_body: link("link_gripper_s3_body")?,
        };
        let range = |id: JointId| {
            let joint = model.joint(id);
            joint
                .limit
                .map(|l| Range::new(l.lower, l.upper))
                .ok_or_else(|| LoadStretchError::MissingLimit {
                    path: path.to_path_buf(),
                    name: joint.name.clone(),
                })
        };
        let mut arm_max = 0.0;
        for &id in &arm {
            arm_max += range(id)?.max;
        }
        let limits = StretchLimits {
            lift: range(lift)?,
            arm: Range::new(0.0, arm_max),
            wrist_yaw: range(wrist_yaw)?,
            wrist_pitch: range(wrist_pitch)?,
            wrist_roll: range(wrist_roll)?,
            // The URDF pins both finger joints to [0, 0]. With the SG3 meshes the fingertip
            // pads touch at about 0 rad and stand 13 cm apart at 0.5 rad.
            gripper: Range::new(GRIPPER_CLOSED, GRIPPER_OPEN),
            // RE2 speed limits (base from stretch_body's default profile; lift and arm as in
            // docs/simulation.md; wrist from the URDF's 1 rad/s).
            speed: [0.3, 1.0, 0.15, 0.4, 1.0, 1.0, 1.0],
            gripper_speed: 1.0,
            accel: [0.5, 1.5, 0.5, 1.0, 4.0, 4.0, 4.0],
            gripper_accel: 4.0,
        };
        Ok(Self {
            model,
            lift,
            arm,
            wrist_yaw,
            wrist_pitch,
            wrist_roll,
            finger_left,
            finger_right,
            links,
            limits,
        })
    }

    /// Loads the shipped URDF ([`crate::default_urdf_path`]).
    pub fn load_default() -> Result<Self, LoadStretchError> {
        Self::load(&crate::default_urdf_path())
    }

    /// The URDF's tree.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// Position, speed and acceleration limits.
    pub fn limits(&self) -> &StretchLimits {
        &self.limits
    }

    /// URDF joint positions (indexed by [`JointId`]) for a Stretch joint state.
    pub fn urdf_positions(&self, j: &StretchJoints) -> Vec<f64> {
        let mut q = vec![0.0; self.model.joints.len()];
        q[self.lift.0] = j.lift;
        for id in self.arm {
            q[id.0] = j.arm / 4.0;
        }
        q[self.wrist_yaw.0] = j.wrist_yaw;
        q[self.wrist_pitch.0] = j.wrist_pitch;
        q[self.wrist_roll.0] = j.wrist_roll;
        q[self.finger_left.0] = j.gripper;
        q[self.finger_right.0] = j.gripper;
        q
    }

    /// `base_from_link` for every link of state `j`, with optional per-joint offsets (see
    /// [`RobotModel::forward_kinematics`]).
    pub fn base_from_links(
        &self,
        j: &StretchJoints,
        offsets: &[(JointId, Isometry3<f64>)],
        out: &mut Vec<Isometry3<f64>>,
    ) {
        self.model
            .forward_kinematics(&self.urdf_positions(j), offsets, out);
    }

    /// `odom_from_link` of one link for state `j`.
    pub fn odom_from_link(&self, j: &StretchJoints, link: LinkId) -> Isometry3<f64> {
        let mut poses = Vec::new();
        self.base_from_links(j, &[], &mut poses);
        j.odom_from_base() * poses[link.0]
    }

    /// The limits of a URDF joint as the Stretch is driven: the URDF's, except the finger
    /// joints, which take the gripper range.
    pub fn urdf_joint_range(&self, id: JointId) -> Option<Range> {
        if id == self.finger_left || id == self.finger_right {
            return Some(self.limits.gripper);
        }
        let joint = self.model.joint(id);
        match joint.kind {
            JointKind::Fixed | JointKind::Continuous => None,
            _ => joint.limit.map(|l| Range::new(l.lower, l.upper)),
        }
    }

    fn known_names(&self) -> String {
        let mut names: Vec<&str> = self
            .model
            .movable_joints()
            .map(|(_, j)| j.name.as_str())
            .collect();
        names.extend(EXTRA_JOINT_NAMES);
        names.join(", ")
    }

    /// URDF joint positions from a map of URDF joint names to values; missing joints are 0.
    /// Every value is checked against its limits.
    pub fn urdf_positions_from_names(
        &self,
        values: &BTreeMap<String, f64>,
    ) -> Result<Vec<f64>, JointInputError> {
        let mut q = vec![0.0; self.model.joints.len()];
        for (name, &value) in values {
            let id = self
                .model
                .joint_id(name)
                .ok_or_else(|| JointInputError::UnknownJoint {
                    name: name.clone(),
                    known: self.known_names(),
                })?;
            if self.model.joint(id).kind == JointKind::Fixed {
                return Err(JointInputError::FixedJoint { name: name.clone() });
            }
            if let Some(range) = self.urdf_joint_range(id) {
                if !value.is_finite() || !range.contains(value) {
                    return Err(JointLimitError {
                        joint: name.clone(),
                        value,
                        min: range.min,
                        max: range.max,
                    }
                    .into());
                }
            }
            q[id.0] = value;
        }
        Ok(q)
    }

    /// A Stretch joint state from `start` with the named joints replaced. Names are URDF joint
    /// names (the four arm segments add up to the extension; either finger sets the gripper) or
    /// `base_x`, `base_y`, `base_theta`, `wrist_extension`. The result is checked against limits.
    pub fn joints_from_names(
        &self,
        values: &BTreeMap<String, f64>,
        start: StretchJoints,
    ) -> Result<StretchJoints, JointInputError> {
        let mut j = start;
        let mut arm_segments: Option<f64> = None;
        let l = &self.limits;
        let checked = |name: &str, value: f64, range: Range| {
            if value.is_finite() && range.contains(value) {
                Ok(value)
            } else {
                Err(JointInputError::Limit(JointLimitError {
                    joint: name.to_string(),
                    value,
                    min: range.min,
                    max: range.max,
                }))
            }
        };
        let any = Range::new(f64::MIN, f64::MAX);
        for (name, &value) in values {
            match name.as_str() {
                "base_x" => j.base_x = checked(name, value, any)?,
                "base_y" => j.base_y = checked(name, value, any)?,
                "base_theta" => j.base_theta = checked(name, value, any)?,
                "wrist_extension" => j.arm = checked(name, value, l.arm)?,
                "joint_lift" => j.lift = checked(name, value, l.lift)?,
                "joint_wrist_yaw" => j.wrist_yaw = checked(name, value, l.wrist_yaw)?,
                "joint_wrist_pitch" => j.wrist_pitch = checked(name, value, l.wrist_pitch)?,
                "joint_wrist_roll" => j.wrist_roll = checked(name, value, l.wrist_roll)?,
                "joint_gripper_finger_left" | "joint_gripper_finger_right" => {
                    j.gripper = checked(name, value, l.gripper)?
                }
                "joint_arm_l0" | "joint_arm_l1" | "joint_arm_l2" | "joint_arm_l3" => {
                    let segment = checked(name, value, Range::new(0.0, l.arm.max / 4.0))?;
                    *arm_segments.get_or_insert(0.0) += segment;
                }
                _ => {
                    return Err(match self.model.joint_id(name) {
                        Some(_) => JointInputError::FixedJoint { name: name.clone() },
                        None => JointInputError::UnknownJoint {
                            name: name.clone(),
                            known: self.known_names(),
                        },
                    })
                }
            }
        }
        if let Some(arm) = arm_segments {
            j.arm = arm;
        }
        self.limits.check(&j)?;
        Ok(j)
    }

    /// The geometric Jacobian of a point fixed on `link` (given in the link's frame) with
    /// respect to the commanded joints ([`Dof::ALL`] column order), in the `odom` frame.
    ///
    /// Rows 0–2: linear velocity of the point; rows 3–5: angular velocity of the link.
    pub fn jacobian(
        &self,
        j: &StretchJoints,
        link: LinkId,
        point_in_link: &Point3<f64>,
    ) -> SMatrix<f64, 6, SERVO_DOFS> {
        let mut poses = Vec::new();
        self.base_from_links(j, &[], &mut poses);
        let point_base = poses[link.0] * point_in_link;
        let mut jac_base = SMatrix::<f64, 6, SERVO_DOFS>::zeros();

        // Base forward: translation along base x. Base rotation: about base z through the
        // origin of base_link, the midpoint of the drive wheels.
        jac_base[(0, 0)] = 1.0;
        let z = Vector3::z();
        let v_rot = z.cross(&point_base.coords);
        jac_base.fixed_view_mut::<3, 1>(0, 1).copy_from(&v_rot);
        jac_base[(5, 1)] = 1.0;

        let chain = self.model.chain_to(link);
        for joint_id in chain {
            let joint = self.model.joint(joint_id);
            let (column, scale) = if joint_id == self.lift {
                (2, 1.0)
            } else if self.arm.contains(&joint_id) {
                (3, 0.25)
            } else if joint_id == self.wrist_yaw {
                (4, 1.0)
            } else if joint_id == self.wrist_pitch {
                (5, 1.0)
            } else if joint_id == self.wrist_roll {
                (6, 1.0)
            } else {
                continue;
            };
            let base_from_joint = poses[joint.parent.0] * joint.parent_from_joint;
            let axis = base_from_joint.rotation * joint.axis.into_inner();
            match joint.kind {
                JointKind::Prismatic => {
                    let mut col = jac_base.fixed_view_mut::<3, 1>(0, column);
                    col += axis * scale;
                }
                JointKind::Revolute | JointKind::Continuous => {
                    let origin = base_from_joint.translation.vector;
                    let v = axis.cross(&(point_base.coords - origin)) * scale;
                    let mut col = jac_base.fixed_view_mut::<3, 1>(0, column);
                    col += v;
                    let mut col = jac_base.fixed_view_mut::<3, 1>(3, column);
                    col += axis * scale;
                }
                JointKind::Fixed => {}
            }
        }

        // Express both halves in odom.
        let rotation = j.odom_from_base().rotation.to_rotation_matrix();
        let mut jac = SMatrix::<f64, 6, SERVO_DOFS>::zeros();
        for c in 0..SERVO_DOFS {
            let v: Vector3<f64> = jac_base.fixed_view::<3, 1>(0, c).into();
            let w: Vector3<f64> = jac_base.fixed_view::<3, 1>(3, c).into();
            jac.fixed_view_mut::<3, 1>(0, c).copy_from(&(rotation * v));
            jac.fixed_view_mut::<3, 1>(3, c).copy_from(&(rotation * w));
        }
        jac
    }

    /// `j` moved by a small step `delta` of the commanded joints (same order as the Jacobian
    /// columns): the base drives forward along its heading and turns in place.
    pub fn step(j: &StretchJoints, delta: &[f64; SERVO_DOFS]) -> StretchJoints {
        // Integrate the differential drive at the midpoint heading.
        let heading = j.base_theta + 0.5 * delta[1];
        StretchJoints {
            base_x: j.base_x + delta[0] * heading.cos(),
            base_y: j.base_y + delta[0] * heading.sin(),
            base_theta: j.base_theta + delta[1],
            lift: j.lift + delta[2],
            arm: j.arm + delta[3],
            wrist_yaw: j.wrist_yaw + delta[4],
            wrist_pitch: j.wrist_pitch + delta[5],
            wrist_roll: j.wrist_roll + delta[6],
            gripper: j.gripper,
        }
    }
}

/// Finger angle of the closed SG3 (rad): the fingertip pads (from the URDF meshes) stand 1 mm
/// apart at 0 rad and meet just below it.
pub const GRIPPER_CLOSED: f64 = -0.01;

/// Finger angle of the fully open SG3 (rad).
pub const GRIPPER_OPEN: f64 = 0.5;

/// Why a position IK did not converge.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("position IK did not converge: {residual_m:.4} m left after {iterations} iterations")]
pub struct IkError {
    /// Distance still to go (m).
    pub residual_m: f64,
    /// Iterations run.
    pub iterations: usize,
}

impl StretchKinematics {
    /// Moves a point fixed on `link` onto `target` (odom) by damped least squares over the
    /// joints whose `use_dof` entry is true, clamping to joint limits at every iteration.
    pub fn solve_point(
        &self,
        start: StretchJoints,
        link: LinkId,
        point_in_link: &Point3<f64>,
        target: &Point3<f64>,
        use_dof: [bool; SERVO_DOFS],
        tolerance_m: f64,
    ) -> Result<StretchJoints, IkError> {
        let mut j = start;
        let damping = 1e-3;
        let max_iterations = 200;
        let mut residual = f64::INFINITY;
        for _ in 0..max_iterations {
            let p = self.odom_from_link(&j, link) * point_in_link;
            let error = target - p;
            residual = error.norm();
            if residual < tolerance_m {
                return Ok(j);
            }
            let mut jac = self
                .jacobian(&j, link, point_in_link)
                .fixed_rows::<3>(0)
                .into_owned();
            for (c, used) in use_dof.iter().enumerate() {
                if !used {
                    jac.column_mut(c).fill(0.0);
                }
            }
            let jjt = jac * jac.transpose() + nalgebra::Matrix3::identity() * damping;
            let Some(inv) = jjt.try_inverse() else {
                break;
            };
            // Limit the step so the linearisation holds.
            let step_error = if residual > 0.05 {
                error * (0.05 / residual)
            } else {
                error
            };
            let dq = jac.transpose() * inv * step_error;
            let delta: [f64; SERVO_DOFS] = std::array::from_fn(|i| dq[i]);
            j = self.limits.clamp(&Self::step(&j, &delta));
        }
        Err(IkError {
            residual_m: residual,
            iterations: max_iterations,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    fn kin() -> StretchKinematics {
        match StretchKinematics::load_default() {
            Ok(k) => k,
            Err(e) => panic!("load URDF: {e}"),
        }
    }

    fn pose_of(k: &StretchKinematics, values: &[(&str, f64)], link: &str) -> Isometry3<f64> {
        let map: BTreeMap<String, f64> = values.iter().map(|(n, v)| (n.to_string(), *v)).collect();
        let q = k.urdf_positions_from_names(&map).unwrap_or_default();
        let mut poses = Vec::new();
        k.model().forward_kinematics(&q, &[], &mut poses);
        poses[k.model().link_id(link).map(|l| l.0).unwrap_or(0)]
    }

    fn assert_pose(t: &Isometry3<f64>, xyz: [f64; 3], rot: [f64; 9]) {
        let p = t.translation.vector;
        for i in 0..3 {
            assert!((p[i] - xyz[i]).abs() < 1e-6, "translation {p:?} vs {xyz:?}");
        }
        let r = t.rotation.to_rotation_matrix();
        let expected = Matrix3::from_row_slice(&rot);
        assert!(
            (r.matrix() - expected).abs().max() < 1e-5,
            "rotation {r} vs {expected}"
        );
    }

    /// Reference poses come from an independent pure-Python FK over the same URDF XML
    /// (URDF rpy as Rz·Ry·Rx, axis-angle joints), and the first one also by hand: link_mast
    /// sits at (−0.067, 0.135, 0.0284) rotated +90° about x, so joint_lift's origin
    /// (−0.037385, 0.1666, 0) lands at (−0.104385, 0.135, 0.195) in base_link.
    #[test]
    fn fk_matches_reference_at_zero_pose() {
        let k = kin();
        assert_pose(
            &pose_of(&k, &[], "link_lift"),
            [-0.104385, 0.134999388, 0.195],
            [
                -3.673e-06, -1.0, -3.673e-06, 1.0, -3.673e-06, -3.673e-06, 3.673e-06, -3.673e-06,
                1.0,
            ],
        );
        assert_pose(
            &pose_of(&k, &[], "link_grasp_center"),
            [-0.021285935, -0.414808642, 0.109747983],
            [
                1.102e-05, 1.0, -0.0, -1.0, 1.102e-05, -3.673e-06, -3.673e-06, 0.0, 1.0,
            ],
        );
        assert_pose(
            &pose_of(&k, &[], "gripper_camera_color_optical_frame"),
            [-0.012287779, -0.241206862, 0.172687992],
            [
                -1.0,
                -5.53e-06,
                1.0215e-05,
                -1.102e-05,
                0.173615753,
                -0.98481347,
                3.673e-06,
                -0.98481347,
                -0.173615753,
            ],
        );
        assert_pose(
            &pose_of(&k, &[], "link_gripper_fingertip_left"),
            [-0.000869647, -0.400057009, 0.109748037],
            [
                -0.177954389,
                0.0,
                -0.984038737,
                0.984038737,
                3.673e-06,
                -0.177954389,
                3.615e-06,
                -1.0,
                -6.54e-07,
            ],
        );
    }

    #[test]
    fn fk_matches_reference_at_a_general_pose() {
        let k = kin();
        let q = [
            ("joint_lift", 0.6),
            ("joint_arm_l0", 0.05),
            ("joint_arm_l1", 0.05),
            ("joint_arm_l2", 0.05),
            ("joint_arm_l3", 0.05),
            ("joint_wrist_yaw", 0.4),
            ("joint_wrist_pitch", -0.3),
            ("joint_wrist_roll", 0.2),
        ];
        assert_pose(
            &pose_of(&k, &q, "link_arm_l0"),
            [-0.104386268, -0.344952816, 0.79499741],
            [
                1.0, -3.673e-06, 0.0, -0.0, -7.346e-06, -1.0, 3.673e-06, 1.0, -7.346e-06,
            ],
        );
        assert_pose(
            &pose_of(&k, &q, "link_grasp_center"),
            [0.076336689, -0.575836145, 0.631070356],
            [
                0.372036331,
                0.925559816,
                -0.070199691,
                -0.879918179,
                0.327589104,
                -0.344135697,
                -0.295521518,
                0.189800966,
                0.936291955,
            ],
        );
        assert_pose(
            &pose_of(&k, &q, "gripper_camera_color_optical_frame"),
            [0.015662248, -0.441792027, 0.743011305],
            [
                -0.925560073,
                0.004540276,
                0.378573555,
                -0.327590368,
                0.491672978,
                -0.806809912,
                -0.189797527,
                -0.870768091,
                -0.453585527,
            ],
        );
        // The same pose through the Stretch abstraction (arm split equally) agrees.
        let j = StretchJoints {
            lift: 0.6,
            arm: 0.2,
            wrist_yaw: 0.4,
            wrist_pitch: -0.3,
            wrist_roll: 0.2,
            ..StretchJoints::default()
        };
        let t = k.odom_from_link(&j, k.links.grasp_center);
        assert!(
            (t.translation.vector - pose_of(&k, &q, "link_grasp_center").translation.vector).norm()
                < 1e-9
        );
    }

    #[test]
    fn lift_raises_and_arm_extends_sideways() {
        let k = kin();
        let at = |lift: f64, arm: f64| {
            let j = StretchJoints {
                lift,
                arm,
                ..StretchJoints::default()
            };
            k.odom_from_link(&j, k.links.grasp_center)
                .translation
                .vector
        };
        let d_lift = at(0.7, 0.1) - at(0.2, 0.1);
        assert!(
            (d_lift - Vector3::new(0.0, 0.0, 0.5)).norm() < 1e-4,
            "{d_lift:?}"
        );
        // The arm extends along base −y (the robot's right), by exactly the extension.
        let d_arm = at(0.5, 0.4) - at(0.5, 0.1);
        assert!(
            (d_arm - Vector3::new(0.0, -0.3, 0.0)).norm() < 1e-4,
            "{d_arm:?}"
        );
        // The base pose moves everything rigidly.
        let j = StretchJoints {
            base_x: 1.0,
            base_theta: std::f64::consts::FRAC_PI_2,
            lift: 0.5,
            arm: 0.1,
            ..StretchJoints::default()
        };
        let p = k
            .odom_from_link(&j, k.links.grasp_center)
            .translation
            .vector;
        let q = at(0.5, 0.1);
        assert!((p - Vector3::new(1.0 - q.y, q.x, q.z)).norm() < 1e-9);
    }

    #[test]
    fn limits_are_those_of_the_re2() {
        let k = kin();
        let l = k.limits();
        assert_eq!(l.lift, Range::new(0.0, 1.1));
        assert!((l.arm.max - 0.52).abs() < 1e-12);
        assert_eq!(l.wrist_yaw, Range::new(-1.75, 4.0));
        assert_eq!(l.wrist_pitch, Range::new(-1.57, 0.56));
        // The URDF's own roll limits, ±3.14 (not exactly π).
        assert_eq!(l.wrist_roll, Range::new(-314.0 / 100.0, 314.0 / 100.0));
        assert_eq!(l.speed[Dof::Lift as usize], 0.15);
        assert_eq!(l.speed[Dof::Arm as usize], 0.4);
        let bad = StretchJoints {
            lift: 1.2,
            ..StretchJoints::default()
        };
        assert_eq!(
            l.check(&bad).err().map(|e| e.joint),
            Some("lift".to_string())
        );
        let clamped = l.clamp(&StretchJoints {
            arm: 0.9,
            wrist_pitch: -3.0,
            ..StretchJoints::default()
        });
        assert!((clamped.arm - 0.52).abs() < 1e-12 && clamped.wrist_pitch == -1.57);
    }

    #[test]
    fn named_joint_input_is_checked() {
        let k = kin();
        let map = |pairs: &[(&str, f64)]| -> BTreeMap<String, f64> {
            pairs.iter().map(|(n, v)| (n.to_string(), *v)).collect()
        };
        let start = StretchJoints::default();
        let j = k.joints_from_names(
            &map(&[
                ("joint_lift", 0.5),
                ("joint_arm_l0", 0.05),
                ("joint_arm_l1", 0.1),
            ]),
            start,
        );
        assert_eq!(
            j.map(|j| (j.lift, (j.arm * 1e9).round() / 1e9)),
            Ok((0.5, 0.15))
        );
        assert!(matches!(
            k.joints_from_names(&map(&[("joint_lift", 1.3)]), start),
            Err(JointInputError::Limit(_))
        ));
        assert!(matches!(
            k.joints_from_names(&map(&[("joint_arm_l2", 0.2)]), start),
            Err(JointInputError::Limit(_))
        ));
        assert!(matches!(
            k.joints_from_names(&map(&[("joint_elbow", 0.2)]), start),
            Err(JointInputError::UnknownJoint { .. })
        ));
        assert!(matches!(
            k.joints_from_names(&map(&[("joint_mast", 0.0)]), start),
            Err(JointInputError::FixedJoint { .. })
        ));
        assert!(matches!(
            k.urdf_positions_from_names(&map(&[("joint_wrist_pitch", 1.0)])),
            Err(JointInputError::Limit(_))
        ));
        assert!(k
            .urdf_positions_from_names(&map(&[("joint_head_pan", 1.0)]))
            .is_ok());
    }

    /// The analytic Jacobian against central finite differences of the FK, at several poses,
    /// for the camera frame and for the grasp centre.
    #[test]
    fn jacobian_matches_finite_differences() {
        let k = kin();
        let poses = [
            StretchJoints {
                lift: 0.5,
                arm: 0.2,
                ..StretchJoints::default()
            },
            StretchJoints {
                base_x: 0.3,
                base_y: -0.2,
                base_theta: 0.7,
                lift: 0.9,
                arm: 0.35,
                wrist_yaw: 0.6,
                wrist_pitch: -0.4,
                wrist_roll: 0.3,
                gripper: 0.2,
            },
            StretchJoints {
                base_theta: -2.0,
                lift: 0.2,
                arm: 0.05,
                wrist_yaw: -1.2,
                wrist_pitch: 0.3,
                wrist_roll: -2.0,
                ..StretchJoints::default()
            },
        ];
        let h = 1e-6;
        for j in poses {
            for (link, point) in [
                (k.links.camera, Point3::new(0.01, -0.02, 0.3)),
                (k.links.grasp_center, Point3::origin()),
            ] {
                let jac = k.jacobian(&j, link, &point);
                for c in 0..SERVO_DOFS {
                    let mut d = [0.0; SERVO_DOFS];
                    d[c] = h;
                    let plus = StretchKinematics::step(&j, &d);
                    d[c] = -h;
                    let minus = StretchKinematics::step(&j, &d);
                    let tp = k.odom_from_link(&plus, link);
                    let tm = k.odom_from_link(&minus, link);
                    let v = ((tp * point) - (tm * point)) / (2.0 * h);
                    let w = (tp.rotation * tm.rotation.inverse()).scaled_axis() / (2.0 * h);
                    let jv: Vector3<f64> = jac.fixed_view::<3, 1>(0, c).into();
                    let jw: Vector3<f64> = jac.fixed_view::<3, 1>(3, c).into();
                    assert!((v - jv).norm() < 1e-5, "column {c} linear {v:?} vs {jv:?}");
                    assert!((w - jw).norm() < 1e-5, "column {c} angular {w:?} vs {jw:?}");
                }
            }
        }
    }

    #[test]
    fn position_ik_reaches_a_point() {
        let k = kin();
        let start = StretchJoints {
            lift: 0.5,
            arm: 0.1,
            ..StretchJoints::default()
        };
        let p0 = k.odom_from_link(&start, k.links.grasp_center) * Point3::origin();
        let target = p0 + Vector3::new(0.05, -0.1, 0.2);
        let use_dof = [true, false, true, true, false, false, false];
        let j = k.solve_point(
            start,
            k.links.grasp_center,
            &Point3::origin(),
            &target,
            use_dof,
            1e-5,
        );
        let reached = j.map(|j| {
            (k.odom_from_link(&j, k.links.grasp_center) * Point3::origin() - target).norm()
        });
        assert!(matches!(reached, Ok(e) if e < 1e-5), "{reached:?}");
    }
}
