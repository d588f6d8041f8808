//! Whole-body position-based visual servoing (Chaumette & Hutchinson): the tool point is
//! driven onto a 3D goal in odom by damped least squares over the commanded joints, with
//! joint weights, speed and joint limits, and a secondary task that keeps the camera's
//! optical axis on the target.

use nalgebra::{Point3, SMatrix, SVector, Vector3};
use svm_kinematics::{LinkId, StretchJoints, StretchKinematics, SERVO_DOFS};

/// Servo gains and limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PbvsParams {
    /// Proportional gain on the position error (1/s).
    pub gain: f64,
    /// Largest tool speed commanded (m/s).
    pub max_tool_speed: f64,
    /// Gain of the camera-pointing task (1/s).
    pub pointing_gain: f64,
    /// Weight of the pointing rows relative to the position rows.
    pub pointing_weight: f64,
    /// Damping of the least-squares solve.
    pub damping: f64,
    /// Weight of the rows of [`Orientation::LinkXAlong`] relative to the position rows.
    pub link_axis_weight: f64,
    /// Joint weights in [`svm_kinematics::Dof::ALL`] order: larger = used less.
    pub joint_weights: [f64; SERVO_DOFS],
    /// Fraction of each joint's speed limit the servo may use.
    pub speed_fraction: f64,
}

impl Default for PbvsParams {
    fn default() -> Self {
        Self {
            gain: 1.5,
            max_tool_speed: 0.06,
            pointing_gain: 1.0,
            pointing_weight: 0.3,
            // As much as the position rows: a gripper squared to a door stays squared.
            link_axis_weight: 1.0,
            damping: 0.01,
            // Prefer the Cartesian joints (base forward, lift, arm); turning the base and the
            // wrist moves the camera off the target.
            joint_weights: [1.0, 20.0, 1.0, 1.0, 5.0, 5.0, 50.0],
            speed_fraction: 0.8,
        }
    }
}

/// Where the gripper points (odom, unit): the x axis of `link_grasp_center`, from the wrist
/// out between the fingers.
pub fn gripper_pointing(kin: &StretchKinematics, joints: &StretchJoints) -> Vector3<f64> {
    kin.odom_from_link(joints, kin.links.grasp_center).rotation * Vector3::x()
}

/// A tool point: a point fixed in a link's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ToolPoint {
    /// The link it is attached to.
    pub link: LinkId,
    /// Its position in that link's frame.
    pub point: Point3<f64>,
}

/// One servo step: joint velocities for `joints` that move `tool` towards `goal` (odom) while
/// keeping the camera pointed at `look_at`. Returns the velocities ([`svm_kinematics::Dof`]
/// order) and the remaining position error (m).
pub fn servo_step(
    kin: &StretchKinematics,
    params: &PbvsParams,
    joints: &StretchJoints,
    tool: &ToolPoint,
    goal: &Point3<f64>,
    look_at: Option<&Point3<f64>>,
    dt: f64,
) -> ([f64; SERVO_DOFS], f64) {
    let orientation = Orientation::camera_on(look_at);
    servo_step_with(kin, params, joints, tool, goal, orientation, dt, &[])
}

/// A joint driven at a set velocity while the servo moves the tool: the other joints make up
/// for the motion it causes (the wrist rolling while the grasp centre holds still).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PresetJoint {
    /// Index in [`svm_kinematics::Dof::ALL`] order.
    pub dof: usize,
    /// Its velocity (rad/s or m/s), before the speed limits scale the whole command.
    pub velocity: f64,
}

/// What the servo's two orientation rows hold, besides the tool's position.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Orientation {
    /// Nothing: the position rows only.
    Free,
    /// The camera's optical axis on a point (odom), so that the target stays in view; weighted
    /// by [`PbvsParams::pointing_weight`].
    CameraOn(Point3<f64>),
    /// A link's x axis turned onto a direction (odom, unit) and kept there, weighted by
    /// [`PbvsParams::link_axis_weight`]: the gripper pointing into a door while the base turns
    /// and the wrist's yaw turns back by as much (the reach the arm lacks at its limit).
    LinkXAlong {
        /// The link whose x axis points.
        link: LinkId,
        /// Where it points.
        toward: Vector3<f64>,
        /// Proportional gain on the angle to `toward` (1/s).
        gain: f64,
    },
}

impl Orientation {
    /// The camera kept on `look_at` where there is one, free otherwise.
    pub fn camera_on(look_at: Option<&Point3<f64>>) -> Self {
        look_at.map_or(Self::Free, |p| Self::CameraOn(*p))
    }
}

/// [`servo_step`] with the orientation rows `orientation` and some joints' velocities set
/// beforehand (`presets`, each joint once).
#[allow(clippy::too_many_arguments)]
pub fn servo_step_with(
    kin: &StretchKinematics,
    params: &PbvsParams,
    joints: &StretchJoints,
    tool: &ToolPoint,
    goal: &Point3<f64>,
    orientation: Orientation,
    dt: f64,
    presets: &[PresetJoint],
) -> ([f64; SERVO_DOFS], f64) {
    let tool_pose = kin.odom_from_link(joints, tool.link);
    let p = tool_pose * tool.point;
    let error = goal - p;
    let distance = error.norm();
    let mut v = error * params.gain;
    if v.norm() > params.max_tool_speed {
        v *= params.max_tool_speed / v.norm();
    }
    let jac_tool = kin.jacobian(joints, tool.link, &tool.point);

    // Rows: 3 for the tool position; 2 for an orientation (angular velocity about two axes
    // across the pointing one).
    let mut a = SMatrix::<f64, 5, SERVO_DOFS>::zeros();
    let mut b = SVector::<f64, 5>::zeros();
    a.fixed_view_mut::<3, SERVO_DOFS>(0, 0)
        .copy_from(&jac_tool.fixed_rows::<3>(0));
    b.fixed_rows_mut::<3>(0).copy_from(&v);
    if let Some(rows) = orientation_rows(kin, params, joints, orientation) {
        let jac = kin.jacobian(joints, rows.link, &Point3::origin());
        let jw = jac.fixed_rows::<3>(3);
        let w = rows.weight;
        for (r, across) in rows.across.iter().enumerate() {
            for c in 0..SERVO_DOFS {
                let col: Vector3<f64> = jw.column(c).into();
                a[(3 + r, c)] = w * across.dot(&col);
            }
            b[3 + r] = w * across.dot(&rows.omega);
        }
    }

    // A preset joint is not solved for: its motion is taken out of the tool's rows.
    for &PresetJoint { dof, velocity } in presets {
        let column: SVector<f64, 5> = a.column(dof).into_owned();
        b -= column * velocity;
        a.column_mut(dof).fill(0.0);
    }

    // Weighted damped least squares: dq = W⁻¹Aᵀ (A W⁻¹ Aᵀ + λ² I)⁻¹ b. A joint the solution
    // would drive out of its limits is held (its column taken out) and the rest solved again,
    // so that the others make up for it: with the lift at its top, the wrist pitches the
    // tool up the last centimetre instead of the servo waiting on a lift that cannot move.
    let winv = SMatrix::<f64, SERVO_DOFS, SERVO_DOFS>::from_diagonal(&SVector::from_fn(|i, _| {
        1.0 / params.joint_weights[i]
    }));
    // Joints not solved for: the preset ones, and those held at their limits.
    let mut fixed = [false; SERVO_DOFS];
    for preset in presets {
        fixed[preset.dof] = true;
    }
    let mut dq = SVector::<f64, SERVO_DOFS>::zeros();
    for _ in 0..SERVO_DOFS {
        let aw =
            a * winv * a.transpose() + SMatrix::<f64, 5, 5>::identity() * params.damping.powi(2);
        let Some(inv) = aw.try_inverse() else {
            return ([0.0; SERVO_DOFS], distance);
        };
        dq = winv * a.transpose() * inv * b;
        for &PresetJoint { dof, velocity } in presets {
            dq[dof] = velocity;
        }
        let mut held = false;
        for i in 0..SERVO_DOFS {
            if !fixed[i] && leaves_limits(kin, joints, i, dq[i], dt) {
                a.column_mut(i).fill(0.0);
                fixed[i] = true;
                held = true;
            }
        }
        if !held {
            break;
        }
    }

    // Speed limits (scaling the whole vector keeps the direction), then joint limits.
    let limits = kin.limits();
    let mut scale: f64 = 1.0;
    for i in 0..SERVO_DOFS {
        let max = limits.speed[i] * params.speed_fraction;
        if dq[i].abs() > max {
            scale = scale.min(max / dq[i].abs());
        }
    }
    let mut out = [0.0; SERVO_DOFS];
    for i in 0..SERVO_DOFS {
        out[i] = dq[i] * scale;
        if !out[i].is_finite() {
            out[i] = 0.0;
        }
    }
    clamp_to_joint_limits(kin, joints, &mut out, dt);
    (out, distance)
}

/// The orientation rows of `orientation` at `joints`; `None` when it holds nothing.
fn orientation_rows(
    kin: &StretchKinematics,
    params: &PbvsParams,
    joints: &StretchJoints,
    orientation: Orientation,
) -> Option<PointingRows> {
    match orientation {
        Orientation::Free => None,
        Orientation::CameraOn(target) => {
            let camera = kin.odom_from_link(joints, kin.links.camera);
            let to_target = target.coords - camera.translation.vector;
            (to_target.norm() > 1e-6).then(|| PointingRows {
                link: kin.links.camera,
                across: [
                    camera.rotation * Vector3::x(),
                    camera.rotation * Vector3::y(),
                ],
                // Rotation that takes the optical axis onto the target direction.
                omega: (camera.rotation * Vector3::z()).cross(&to_target.normalize())
                    * params.pointing_gain,
                weight: params.pointing_weight,
            })
        }
        Orientation::LinkXAlong { link, toward, gain } => {
            let rotation = kin.odom_from_link(joints, link).rotation;
            Some(PointingRows {
                link,
                across: [rotation * Vector3::y(), rotation * Vector3::z()],
                omega: (rotation * Vector3::x()).cross(&toward) * gain,
                weight: params.link_axis_weight,
            })
        }
    }
}

/// Two orientation rows: a link's angular velocity about the axes `across` its pointing one,
/// wanted at `omega` (odom), weighted against the position rows.
struct PointingRows {
    link: LinkId,
    across: [Vector3<f64>; 2],
    omega: Vector3<f64>,
    weight: f64,
}

/// Whether joint `i` ([`svm_kinematics::Dof::ALL`] order) at `velocity` would leave its
/// limits within `dt` (the base has none).
fn leaves_limits(
    kin: &StretchKinematics,
    joints: &StretchJoints,
    i: usize,
    velocity: f64,
    dt: f64,
) -> bool {
    let positions = [
        f64::NAN,
        f64::NAN,
        joints.lift,
        joints.arm,
        joints.wrist_yaw,
        joints.wrist_pitch,
        joints.wrist_roll,
    ];
    let Some(range) = svm_kinematics::Dof::ALL
        .get(i)
        .and_then(|dof| kin.limits().position(*dof))
    else {
        return false;
    };
    let next = positions[i] + velocity * dt;
    next < range.min || next > range.max
}

/// Zeroes the velocity of any joint that would leave its limits within `dt`.
pub fn clamp_to_joint_limits(
    kin: &StretchKinematics,
    joints: &StretchJoints,
    velocity: &mut [f64; SERVO_DOFS],
    dt: f64,
) {
    for (i, v) in velocity.iter_mut().enumerate() {
        if leaves_limits(kin, joints, i, *v, dt) {
            *v = 0.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kin() -> StretchKinematics {
        match StretchKinematics::load_default() {
            Ok(k) => k,
            Err(e) => panic!("{e}"),
        }
    }

    fn grasp_centre(k: &StretchKinematics) -> ToolPoint {
        ToolPoint {
            link: k.links.grasp_center,
            point: Point3::origin(),
        }
    }

    fn start() -> StretchJoints {
        StretchJoints {
            lift: 0.6,
            arm: 0.2,
            wrist_pitch: -0.1,
            ..StretchJoints::default()
        }
    }

    #[test]
    fn a_step_reduces_the_error() {
        let k = kin();
        let tool = grasp_centre(&k);
        let mut j = start();
        let p0 = k.odom_from_link(&j, tool.link) * tool.point;
        let goal = p0 + Vector3::new(0.05, -0.08, 0.06);
        let params = PbvsParams::default();
        let mut last = f64::INFINITY;
        for _ in 0..600 {
            let (v, e) = servo_step(&k, &params, &j, &tool, &goal, Some(&goal), 0.01);
            assert!(e <= last + 1e-9, "error grew: {e} > {last}");
            last = e;
            let delta: [f64; SERVO_DOFS] = std::array::from_fn(|i| v[i] * 0.01);
            j = StretchKinematics::step(&j, &delta);
        }
        assert!(last < 0.002, "remaining error {last}");
    }

    #[test]
    fn speed_and_joint_limits_hold() {
        let k = kin();
        let tool = grasp_centre(&k);
        let j = start();
        let params = PbvsParams {
            gain: 100.0,
            max_tool_speed: 10.0,
            ..PbvsParams::default()
        };
        let far = Point3::new(3.0, -3.0, 3.0);
        let (v, _) = servo_step(&k, &params, &j, &tool, &far, None, 0.01);
        for (i, (v, max)) in v.iter().zip(k.limits().speed).enumerate() {
            assert!(
                v.abs() <= max * params.speed_fraction + 1e-12,
                "joint {i}: {v}"
            );
        }
        // At the top of the lift, a goal above gives no upward lift velocity.
        let top = StretchJoints {
            lift: 1.1,
            ..start()
        };
        let p = k.odom_from_link(&top, tool.link) * tool.point;
        let (v, _) = servo_step(
            &k,
            &PbvsParams::default(),
            &top,
            &tool,
            &(p + Vector3::new(0.0, 0.0, 0.2)),
            None,
            0.01,
        );
        assert!(v[2] <= 0.0, "lift {}", v[2]);
    }

    #[test]
    fn a_joint_at_its_limit_is_made_up_for_by_the_others() {
        // The lift at its top and the goal 12 mm above the tool: the lift cannot help, the
        // wrist can. (Before, the lift's share was zeroed and nothing moved the tool up.)
        let k = kin();
        let tool = grasp_centre(&k);
        let top = k
            .limits()
            .position(svm_kinematics::Dof::Lift)
            .map_or(1.1, |r| r.max);
        let mut j = StretchJoints {
            lift: top,
            ..start()
        };
        let goal = k.odom_from_link(&j, tool.link) * tool.point + Vector3::new(0.0, 0.0, 0.012);
        let params = PbvsParams::default();
        let mut error = f64::INFINITY;
        for _ in 0..400 {
            let (v, e) = servo_step(&k, &params, &j, &tool, &goal, None, 0.01);
            error = e;
            let delta: [f64; SERVO_DOFS] = std::array::from_fn(|i| v[i] * 0.01);
            j = StretchKinematics::step(&j, &delta);
        }
        assert!(error < 0.002, "remaining error {error}");
        assert!(j.lift <= top + 1e-9, "lift {}", j.lift);
    }

    #[test]
    fn a_link_axis_is_turned_onto_a_direction_while_the_tool_holds() {
        // The gripper turned 35° about the vertical and 10° down, its grasp centre held: the
        // orientation rows turn it (the wrist's yaw and pitch), the position rows hold it.
        let k = kin();
        let tool = grasp_centre(&k);
        let mut j = start();
        let rotation = |j: &StretchJoints| k.odom_from_link(j, tool.link).rotation;
        let held = k.odom_from_link(&j, tool.link) * tool.point;
        let turn = nalgebra::UnitQuaternion::from_scaled_axis(Vector3::z() * 35f64.to_radians())
            * nalgebra::UnitQuaternion::from_scaled_axis(Vector3::y() * 10f64.to_radians());
        let toward = turn * (rotation(&j) * Vector3::x());
        let orientation = Orientation::LinkXAlong {
            link: tool.link,
            toward,
            gain: 2.0,
        };
        let params = PbvsParams::default();
        let mut error = f64::INFINITY;
        for _ in 0..600 {
            let (v, e) = servo_step_with(&k, &params, &j, &tool, &held, orientation, 0.01, &[]);
            error = e;
            let delta: [f64; SERVO_DOFS] = std::array::from_fn(|i| v[i] * 0.01);
            j = StretchKinematics::step(&j, &delta);
        }
        let off = (rotation(&j) * Vector3::x()).angle(&toward);
        assert!(off < 0.01, "{}° off the direction", off.to_degrees());
        assert!(error < 0.003, "the tool moved {error} m");
        // Free, the same step leaves the gripper pointing where it pointed.
        let (v, _) = servo_step_with(
            &k,
            &params,
            &start(),
            &tool,
            &held,
            Orientation::Free,
            0.01,
            &[],
        );
        assert!(v.iter().all(|v| v.abs() < 1e-9), "{v:?}");
    }
}
