//! The opening after a grasp: the grasped knob or handle pulled along the door's arc about an
//! estimated hinge, or straight out along a drawer's estimated slide, as MOSART does after
//! its grasp in the paper (a quarter circle of waypoints about the hinge, the gripper turning
//! with the door; a straight pull for a drawer). The estimate comes with the goal
//! ([`shm_types::OpeningHint`]); the servo never sees the door's true axis, so an estimate's
//! error loads the grasp, which may slip, as on the real robot.

use nalgebra::{Point3, UnitQuaternion, Vector3};
use shm_types::{OpeningHint, OpeningKind};
use svm_kinematics::{Dof, StretchJoints, StretchKinematics, SERVO_DOFS};

use crate::pbvs::{gripper_pointing, servo_step_with, Orientation, PbvsParams, ToolPoint};

/// How far and how fast to open (part of [`crate::task::TaskParams`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OpeningParams {
    /// A door is turned this far (rad).
    pub door_angle_rad: f64,
    /// A drawer is pulled this far (m).
    pub drawer_distance_m: f64,
    /// The grasp point's speed along its path (m/s).
    pub speed_m_s: f64,
    /// The path's goal runs ahead of the grasp point only while the tool is within this of
    /// it (m): a tool held back by the door waits for the goal, instead of the goal running
    /// away.
    pub track_tolerance_m: f64,
    /// The opening is done once the goal is at the path's end and the tool this near it (m).
    pub finish_tolerance_m: f64,
    /// Gain of the orientation rows that turn the gripper with the door (1/s).
    pub turn_gain: f64,
    /// The servo's weight on the base's turn while opening (the rest keep their
    /// `PbvsParams::joint_weights`): the wrist yaw's, a quarter of the approach's, so that
    /// the two share the gripper's turn with the door from the start and the base's turn
    /// carries part of the reach. At 0.05 the base took all of the turn, the arm kept its
    /// pointing and ran out of travel first, and the base then swung round (MuJoCo, mosart
    /// seed 20002: a slip at 67°).
    pub base_turn_weight: f64,
    /// Within this of its retraction limit the arm's weight grows (as the square of this
    /// over what is left), so that the base turns and drives for it before the arm stops
    /// (m): a weighted least-norm joint-limit avoidance (Chan & Dubey 1995).
    pub arm_limit_margin_m: f64,
    /// The servo's weight (see `PbvsParams::joint_weights`) on the wrist's pitch and roll
    /// while opening: large, so that they all but hold.
    pub held_joint_weight: f64,
    /// The grasp has slipped off when the gripper, stopped by what it held more than twice
    /// this above its closed position, closes to within this of it (rad).
    pub slip_margin_rad: f64,
    /// A gripper stopped less than twice but more than once `slip_margin_rad` above closed
    /// has slipped when it reads more than this past its closed position (rad): its fingers
    /// met. The SG3's servo squeezes past the stop (MuJoCo: −0.019 rad with the fingers
    /// together, 0.025 on a knob held off-centre); a gripper that stops at its stop (the
    /// Rust world's) never reads past it. Fingers that never stopped on anything are not
    /// judged: closed round a knob's stem they still pull by its head.
    pub empty_past_closed_rad: f64,
    /// The opening has stalled when the tool has neither gone this much further along its
    /// path nor come this much nearer to its goal (m)…
    pub stall_progress_m: f64,
    /// …for this long (s): a joint at its limit, or a door that does not give.
    pub stall_timeout_s: f64,
}

impl Default for OpeningParams {
    fn default() -> Self {
        Self {
            // MOSART's plan: the paper judged 60°, and the door lags the gripper by the
            // grasp's give (a pull that ended at 70° left a door at 57-59.9°).
            door_angle_rad: 90f64.to_radians(),
            // Past the paper's 24 cm; MOSART pulled 35 cm.
            drawer_distance_m: 0.30,
            speed_m_s: 0.04,
            track_tolerance_m: 0.02,
            finish_tolerance_m: 0.005,
            turn_gain: 2.0,
            base_turn_weight: 5.0,
            arm_limit_margin_m: 0.20,
            held_joint_weight: 1.0e4,
            slip_margin_rad: 0.02,
            empty_past_closed_rad: 0.005,
            stall_progress_m: 0.01,
            stall_timeout_s: 2.0,
        }
    }
}

/// The gripper position below which a grasp that began with the gripper at `gripper` has
/// slipped (rad), if it stopped on anything: see [`OpeningParams::slip_margin_rad`] and
/// [`OpeningParams::empty_past_closed_rad`].
fn slip_threshold(gripper: f64, closed_rad: f64, params: &OpeningParams) -> Option<f64> {
    let above = gripper - closed_rad;
    if above > 2.0 * params.slip_margin_rad {
        Some(closed_rad + params.slip_margin_rad)
    } else if above > params.slip_margin_rad {
        Some(closed_rad - params.empty_past_closed_rad)
    } else {
        None
    }
}

/// The arm's weight near its retraction limit grows at most by the square of this: the
/// travel left is floored at the margin over it, so the arm at its very limit keeps a finite
/// weight.
const ARM_WEIGHT_RATIO_MAX: f64 = 100.0;

/// Where an opening is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Opening {
    kind: OpeningKind,
    /// A point on the hinge's axis (hinge) or unused (slide).
    anchor: Point3<f64>,
    /// The hinge's axis or the pull direction (unit).
    axis: Vector3<f64>,
    /// The grasp point when the opening began.
    start: Point3<f64>,
    /// The axis the gripper is turned about with the door: the hinge's, or the vertical for a
    /// slide (which keeps its start pointing).
    turn_axis: Vector3<f64>,
    /// Where the gripper pointed when the opening began (odom, unit).
    start_pointing: Vector3<f64>,
    /// How far along its path the goal is (rad for a hinge, m for a slide).
    progress: f64,
    /// Whether the tool still makes progress (the stall check).
    watch: StallWatch,
    /// The gripper position below which the grasp has slipped off (rad), when the gripper
    /// stopped on what it holds (a gripper that closed fully holds nothing it can tell).
    slipped_below: Option<f64>,
}

/// What one period of the opening did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum OpeningStep {
    /// Still opening: the joint velocities and the tool's distance to its goal on the path.
    Moving([f64; SERVO_DOFS], f64),
    /// Opened as far as the parameters ask.
    Opened,
    /// The tool could not follow its path (a joint limit, or the door does not give): see
    /// [`OpeningParams::stall_timeout_s`].
    Stalled,
    /// The gripper closed on nothing: what it held slipped out of the fingers.
    Slipped,
}

impl Opening {
    /// The opening a goal's hint asks for, from the grasp point and gripper pose at the start;
    /// `None` for no hint (or a degenerate one). `closed_rad` is the gripper's closed position.
    pub fn start(
        hint: &OpeningHint,
        params: &OpeningParams,
        kin: &StretchKinematics,
        joints: &StretchJoints,
        tool: &ToolPoint,
        closed_rad: f64,
        now_ns: u64,
    ) -> Option<Self> {
        let kind = OpeningKind::try_from(hint.kind).ok()?;
        let axis = Vector3::from(hint.axis).try_normalize(1e-6)?;
        if kind == OpeningKind::None {
            return None;
        }
        let start = kin.odom_from_link(joints, tool.link) * tool.point;
        let turn_axis = match kind {
            OpeningKind::Hinge => axis,
            _ => Vector3::z(),
        };
        Some(Self {
            kind,
            anchor: Point3::from(hint.axis_point),
            axis,
            start,
            turn_axis,
            start_pointing: gripper_pointing(kin, joints),
            progress: 0.0,
            watch: StallWatch::new(now_ns),
            slipped_below: slip_threshold(joints.gripper, closed_rad, params),
        })
    }

    /// The path's point at `progress`, and the turn of the gripper there about the hinge's
    /// axis (0 for a slide).
    fn along(&self, progress: f64) -> (Point3<f64>, f64) {
        match self.kind {
            OpeningKind::Hinge => {
                let turn = UnitQuaternion::from_scaled_axis(self.axis * progress);
                (self.anchor + turn * (self.start - self.anchor), progress)
            }
            _ => (self.start + self.axis * progress, 0.0),
        }
    }

    /// How far the tool has gone along the path from its start (m: along a slide, or round
    /// the hinge's arc at the start's radius).
    fn travelled(&self, tool: &Point3<f64>) -> f64 {
        match self.kind {
            OpeningKind::Hinge => {
                let across = |p: &Point3<f64>| {
                    let r = p - self.anchor;
                    r - self.axis * r.dot(&self.axis)
                };
                let (from, now) = (across(&self.start), across(tool));
                let angle = from.cross(&now).dot(&self.axis).atan2(from.dot(&now));
                angle * from.norm()
            }
            _ => (tool - self.start).dot(&self.axis),
        }
    }

    /// The path's length in its own unit, and the rate (unit/s) at the grasp speed.
    fn extent(&self, params: &OpeningParams) -> (f64, f64) {
        match self.kind {
            OpeningKind::Hinge => {
                let arm = self.start - self.anchor;
                let radius = (arm - self.axis * arm.dot(&self.axis)).norm().max(0.05);
                (params.door_angle_rad, params.speed_m_s / radius)
            }
            _ => (params.drawer_distance_m, params.speed_m_s),
        }
    }

    /// One control period: the goal moves on along the path while the tool keeps up, the
    /// servo drives the tool to it, and the wrist yaw turns the gripper with a door.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        params: &OpeningParams,
        pbvs: &PbvsParams,
        kin: &StretchKinematics,
        joints: &StretchJoints,
        tool: &ToolPoint,
        now_ns: u64,
        dt: f64,
    ) -> OpeningStep {
        if self
            .slipped_below
            .is_some_and(|below| joints.gripper < below)
        {
            return OpeningStep::Slipped;
        }
        let (length, rate) = self.extent(params);
        let tool_now = kin.odom_from_link(joints, tool.link) * tool.point;
        let (goal_now, _) = self.along(self.progress);
        let lag = (goal_now - tool_now).norm();
        let advancing = lag < params.track_tolerance_m && self.progress < length;
        if advancing {
            self.progress = (self.progress + rate * dt).min(length);
        }
        if self.progress >= length && lag < params.finish_tolerance_m {
            return OpeningStep::Opened;
        }
        // Progress is the tool's own, not the goal's: a tool creeping at a joint's limit (the
        // held joints barely helping) keeps coming back within the track tolerance, and the
        // goal stepping on each time is no opening.
        if self
            .watch
            .stalled(self.travelled(&tool_now), lag, now_ns, params)
        {
            return OpeningStep::Stalled;
        }
        let (goal, turn) = self.along(self.progress);
        // The gripper turns with the door under orientation rows, which the wrist's yaw and
        // the base's turn share (`following_weights`).
        let follow = PbvsParams {
            max_tool_speed: 1.5 * params.speed_m_s,
            joint_weights: following_weights(params, pbvs, kin, joints),
            ..*pbvs
        };
        let pointing =
            UnitQuaternion::from_scaled_axis(self.turn_axis * turn) * self.start_pointing;
        let (v, e) = servo_step_with(
            kin,
            &follow,
            joints,
            tool,
            &goal,
            Orientation::LinkXAlong {
                link: kin.links.grasp_center,
                toward: pointing,
                gain: params.turn_gain,
            },
            dt,
            &[],
        );
        OpeningStep::Moving(v, e)
    }
}

/// The servo's joint weights while opening. A grasp that is tilted on the way twists what it
/// holds out of the fingers: the wrist's pitch and roll are all but held. The base's turn is
/// about the hinge's own (vertical) axis, and it alone carries a knob that comes nearer than
/// the retracted arm reaches (MOSART's plan turns its base too); the arm grows dearer near its
/// retraction limit, so that the turn takes over before the arm stops.
fn following_weights(
    params: &OpeningParams,
    pbvs: &PbvsParams,
    kin: &StretchKinematics,
    joints: &StretchJoints,
) -> [f64; SERVO_DOFS] {
    let mut weights = pbvs.joint_weights;
    for dof in [Dof::WristPitch, Dof::WristRoll] {
        weights[dof as usize] = params.held_joint_weight;
    }
    weights[Dof::BaseRotation as usize] = params.base_turn_weight;
    let retraction_left = joints.arm - kin.limits().arm.min;
    let margin = params.arm_limit_margin_m;
    if retraction_left < margin {
        let ratio = margin / retraction_left.max(margin / ARM_WEIGHT_RATIO_MAX);
        weights[Dof::Arm as usize] *= ratio * ratio;
    }
    weights
}

/// The opening's stall check: the last time the tool went `stall_progress_m` further along
/// its path or came that much nearer to its goal.
#[derive(Clone, Copy, Debug, PartialEq)]
struct StallWatch {
    /// The furthest the tool had gone along the path at the last progress (m).
    travelled_m: f64,
    /// The tool's distance to its goal at the last progress (m).
    lag_m: f64,
    /// When the last progress was.
    since_ns: u64,
}

impl StallWatch {
    fn new(now_ns: u64) -> Self {
        Self {
            travelled_m: 0.0,
            lag_m: f64::INFINITY,
            since_ns: now_ns,
        }
    }

    /// Records this period's travel and lag; `true` once neither has improved by
    /// `stall_progress_m` for `stall_timeout_s`.
    fn stalled(
        &mut self,
        travelled_m: f64,
        lag_m: f64,
        now_ns: u64,
        params: &OpeningParams,
    ) -> bool {
        if travelled_m > self.travelled_m + params.stall_progress_m
            || lag_m < self.lag_m - params.stall_progress_m
        {
            *self = Self {
                travelled_m: travelled_m.max(self.travelled_m),
                lag_m,
                since_ns: now_ns,
            };
            return false;
        }
        now_ns.saturating_sub(self.since_ns) as f64 * 1e-9 > params.stall_timeout_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The gripper's pointing axis in the plane across `axis`, unit.
    fn heading(
        kin: &StretchKinematics,
        joints: &StretchJoints,
        axis: &Vector3<f64>,
    ) -> Option<Vector3<f64>> {
        let pointing = gripper_pointing(kin, joints);
        (pointing - axis * pointing.dot(axis)).try_normalize(1e-6)
    }

    fn kin() -> StretchKinematics {
        match StretchKinematics::load_default() {
            Ok(k) => k,
            Err(e) => panic!("URDF: {e}"),
        }
    }

    fn joints() -> StretchJoints {
        StretchJoints {
            lift: 0.8,
            arm: 0.3,
            gripper: -0.01,
            ..StretchJoints::default()
        }
    }

    /// Steps `joints` by the commanded velocities, as an ideal robot would.
    fn integrate(j: &StretchJoints, v: &[f64; SERVO_DOFS], dt: f64) -> StretchJoints {
        let delta: [f64; SERVO_DOFS] = std::array::from_fn(|i| v[i] * dt);
        StretchKinematics::step(j, &delta)
    }

    /// Runs an opening from `j` on an ideal robot for at most `steps` control periods: the
    /// joints at the end, and the step that ended it with its time (s), if one did.
    fn run_from(
        hint: &OpeningHint,
        params: &OpeningParams,
        mut j: StretchJoints,
        steps: u64,
    ) -> (StretchJoints, Option<(OpeningStep, f64)>) {
        let kin = kin();
        let tool = ToolPoint {
            link: kin.links.grasp_center,
            point: Point3::origin(),
        };
        let Some(mut opening) = Opening::start(hint, params, &kin, &j, &tool, -0.01, 0) else {
            panic!("a hint")
        };
        let dt = 0.01;
        for i in 0..steps {
            match opening.step(
                params,
                &PbvsParams::default(),
                &kin,
                &j,
                &tool,
                i * 10_000_000,
                dt,
            ) {
                OpeningStep::Moving(v, _) => j = integrate(&j, &v, dt),
                other => return (j, Some((other, i as f64 * dt))),
            }
        }
        (j, None)
    }

    /// A vertical hinge `hinge_from_grasp` away from the grasp point at `j0` (odom): the
    /// door's hint, and how far the grasp at some joints has swung round it (degrees).
    fn door_at(
        j0: &StretchJoints,
        hinge_from_grasp: Vector3<f64>,
    ) -> (OpeningHint, impl Fn(&StretchJoints) -> f64) {
        let kin = kin();
        let grasp = move |j: &StretchJoints| {
            kin.odom_from_link(j, kin.links.grasp_center) * Point3::origin()
        };
        let start = grasp(j0);
        let anchor = start + hinge_from_grasp;
        let hint = OpeningHint {
            kind: OpeningKind::Hinge.code(),
            axis_point: anchor.coords.into(),
            axis: [0.0, 0.0, 1.0],
            ..OpeningHint::default()
        };
        let swung = move |j: &StretchJoints| {
            let (from, to) = (start - anchor, grasp(j) - anchor);
            (from.x * to.y - from.y * to.x)
                .atan2(from.dot(&to))
                .to_degrees()
        };
        (hint, swung)
    }

    /// [`run_from`] from the test's joints: the joints at the end, and whether it opened.
    fn run(hint: &OpeningHint, params: &OpeningParams) -> (StretchJoints, bool) {
        let (j, outcome) = run_from(hint, params, joints(), 3000);
        (j, matches!(outcome, Some((OpeningStep::Opened, _))))
    }

    #[test]
    fn a_drawer_is_pulled_straight_out_along_its_slide() {
        let kin = kin();
        let start = kin.odom_from_link(&joints(), kin.links.grasp_center) * Point3::origin();
        // The drawer faces the robot: its pull direction is the base's +y (the arm is on -y).
        let hint = OpeningHint {
            kind: OpeningKind::Slide.code(),
            axis: [0.0, 1.0, 0.0],
            ..OpeningHint::default()
        };
        let params = OpeningParams {
            drawer_distance_m: 0.15,
            ..OpeningParams::default()
        };
        let (j, opened) = run(&hint, &params);
        assert!(opened, "the pull finishes");
        let end = kin.odom_from_link(&j, kin.links.grasp_center) * Point3::origin();
        let moved = end - start;
        assert!(
            (moved.y - 0.15).abs() < 0.025,
            "pulled 15 cm out: {moved:?}"
        );
        assert!(
            moved.x.abs() < 0.01 && moved.z.abs() < 0.01,
            "straight: {moved:?}"
        );
    }

    #[test]
    fn a_door_is_opened_along_its_arc_with_the_gripper_turning_with_it() {
        let kin = kin();
        let j0 = joints();
        let start = kin.odom_from_link(&j0, kin.links.grasp_center) * Point3::origin();
        // A door in the plane y = start.y, hinged 0.3 m to the robot's front (+x), opening
        // towards the robot: a positive turn about -z brings the knob to +y.
        let anchor = start + Vector3::new(0.3, 0.0, 0.0);
        let hint = OpeningHint {
            kind: OpeningKind::Hinge.code(),
            axis_point: anchor.coords.into(),
            axis: [0.0, 0.0, -1.0],
            ..OpeningHint::default()
        };
        let params = OpeningParams {
            door_angle_rad: 30f64.to_radians(),
            ..OpeningParams::default()
        };
        let heading0 = heading(&kin, &j0, &Vector3::z());
        let (j, opened) = run(&hint, &params);
        assert!(opened, "the door's arc is followed to its end");
        let end = kin.odom_from_link(&j, kin.links.grasp_center) * Point3::origin();
        let radius = (end - anchor).xy().norm();
        assert!(
            (radius - 0.3).abs() < 0.02,
            "on the arc: radius {radius:.3}"
        );
        let angle = (end - anchor).y.atan2(-(end - anchor).x);
        assert!(
            (angle - 30f64.to_radians()).abs() < 0.05,
            "30° round: {:.1}°",
            angle.to_degrees()
        );
        let (Some(h0), Some(h1)) = (heading0, heading(&kin, &j, &Vector3::z())) else {
            panic!("headings")
        };
        let turned = h0.cross(&h1).z.atan2(h0.dot(&h1));
        assert!(
            (turned + 30f64.to_radians()).abs() < 0.1,
            "the gripper turned with the door: {:.1}°",
            turned.to_degrees()
        );
    }

    #[test]
    fn a_pull_past_the_arms_retraction_is_carried_on_by_the_base_turning() {
        // The arm nearly retracted and the pull along its retraction: the base turns (the
        // wrist turning back) until its own travel is along the pull, and drives.
        let hint = OpeningHint {
            kind: OpeningKind::Slide.code(),
            axis: [0.0, 1.0, 0.0],
            ..OpeningHint::default()
        };
        let start = StretchJoints {
            arm: 0.05,
            ..joints()
        };
        let (j, outcome) = run_from(&hint, &OpeningParams::default(), start, 6000);
        let outcome = outcome.map(|(step, _)| step);
        assert_eq!(
            outcome,
            Some(OpeningStep::Opened),
            "arm {:.3}, base turned {:.2} rad",
            j.arm,
            j.base_theta
        );
        assert!(
            j.base_theta.abs() > 0.3,
            "the base turned {:.2} rad",
            j.base_theta
        );
    }

    #[test]
    fn a_pull_past_every_joints_reach_stalls_instead_of_creeping_on() {
        // Straight down with the lift near its bottom: the lift stops, and only the held
        // wrist pitch could go on.
        let hint = OpeningHint {
            kind: OpeningKind::Slide.code(),
            axis: [0.0, 0.0, -1.0],
            ..OpeningHint::default()
        };
        let start = StretchJoints {
            lift: 0.03,
            ..joints()
        };
        let (j, outcome) = run_from(&hint, &OpeningParams::default(), start, 3000);
        let Some((step, t)) = outcome else {
            panic!(
                "the pull went on for 30 s at the lift's limit (lift {:.3})",
                j.lift
            )
        };
        assert_eq!(step, OpeningStep::Stalled);
        assert!(j.lift < 0.01, "the lift went down first: {:.3}", j.lift);
        assert!(
            t < 10.0,
            "stalled within a few seconds of the limit: {t:.1} s"
        );
    }

    #[test]
    fn a_door_swung_toward_the_base_is_followed_by_driving_the_base() {
        // MOSART's stance at a right-hinged door: the grasp at a quarter of the arm, the hinge
        // 0.45 m along the door on the side the base backs toward. Swung 90°, the knob comes
        // nearer than the retracted arm reaches, so only the base's travel can follow it.
        let j0 = StretchJoints {
            arm: 0.25,
            ..joints()
        };
        let (hint, swung) = door_at(&j0, Vector3::new(-0.45, 0.0, 0.0));
        let (j, outcome) = run_from(&hint, &OpeningParams::default(), j0, 6000);
        let outcome = outcome.map(|(step, _)| step);
        assert_eq!(outcome, Some(OpeningStep::Opened), "arm {:.3}", j.arm);
        let swung = swung(&j);
        assert!(swung > 85.0, "swung {swung:.1}°");
        assert!(j.base_x < -0.4, "the base drove {:.3} m", j.base_x);
    }

    #[test]
    fn a_door_that_swings_into_the_bases_line_is_followed_by_turning_the_base() {
        // As MuJoCo's right-hinged knob door at mosart seed 20004: the grasp at 0.18 m of
        // arm, the hinge 0.50 m back along a door turned 16° from the base's heading. The
        // knob comes toward the base's line faster than the arm can retract: with the base's
        // turn held the pull stalls near 24°; turned, the base backs round the hinge.
        let j0 = StretchJoints {
            arm: 0.18,
            ..joints()
        };
        let (hint, swung) = door_at(&j0, Vector3::new(-0.484, 0.138, 0.0));
        let (j, outcome) = run_from(&hint, &OpeningParams::default(), j0, 8000);
        assert_eq!(
            outcome.map(|(step, _)| step),
            Some(OpeningStep::Opened),
            "swung {:.1}°",
            swung(&j)
        );
        assert!(swung(&j) > 85.0, "swung {:.1}°", swung(&j));
        let held = OpeningParams {
            base_turn_weight: OpeningParams::default().held_joint_weight,
            arm_limit_margin_m: 0.0,
            ..OpeningParams::default()
        };
        let (j, outcome) = run_from(&hint, &held, j0, 8000);
        assert_eq!(
            outcome.map(|(step, _)| step),
            Some(OpeningStep::Stalled),
            "swung {:.1}° with the base's turn held",
            swung(&j)
        );
        assert!(swung(&j) < 40.0, "swung {:.1}°", swung(&j));
    }

    #[test]
    fn a_tool_creeping_after_a_goal_that_steps_on_is_a_stall() {
        // As in MuJoCo at the arm's limit: the drawer stays at 229 mm, the wrist creeps the
        // tool 0.5 mm/s, and the goal's lag flickers about the track tolerance as it steps on.
        let params = OpeningParams::default();
        let mut watch = StallWatch::new(0);
        let stalled_at = (0..1000u64).find_map(|i| {
            let t = i as f64 * 0.01;
            let lag = if i % 2 == 0 { 0.0199 } else { 0.0201 };
            watch
                .stalled(0.229 + 0.0005 * t, lag, i * 10_000_000, &params)
                .then_some(t)
        });
        let Some(t) = stalled_at else {
            panic!("a tool creeping 0.5 mm/s never stalled")
        };
        assert!(t <= params.stall_timeout_s + 0.05, "stalled after {t:.2} s");
    }

    #[test]
    fn a_tool_that_follows_its_path_or_closes_on_its_goal_does_not_stall() {
        let params = OpeningParams::default();
        let mut following = StallWatch::new(0);
        let mut closing = StallWatch::new(0);
        for i in 0..1000u64 {
            let t = i as f64 * 0.01;
            let now = i * 10_000_000;
            assert!(
                !following.stalled(params.speed_m_s * t, 0.02, now, &params),
                "a tool at the opening's speed stalled at {t:.2} s"
            );
            assert!(
                !closing.stalled(0.1, 0.5 - 0.01 * t, now, &params),
                "a tool closing on its goal at 1 cm/s stalled at {t:.2} s"
            );
        }
    }

    #[test]
    fn a_gripper_that_closes_on_nothing_has_lost_its_grasp() {
        let kin = kin();
        let tool = ToolPoint {
            link: kin.links.grasp_center,
            point: Point3::origin(),
        };
        let hint = OpeningHint {
            kind: OpeningKind::Slide.code(),
            axis: [0.0, 1.0, 0.0],
            ..OpeningHint::default()
        };
        let params = OpeningParams::default();
        let pbvs = PbvsParams::default();
        // Stopped on a knob 8 cm wide.
        let holding = StretchJoints {
            gripper: 0.09,
            ..joints()
        };
        let Some(mut opening) = Opening::start(&hint, &params, &kin, &holding, &tool, -0.01, 0)
        else {
            panic!("a hint")
        };
        let step = opening.step(&params, &pbvs, &kin, &holding, &tool, 0, 0.01);
        assert!(matches!(step, OpeningStep::Moving(..)), "{step:?}");
        let closed = StretchJoints {
            gripper: -0.005,
            ..holding
        };
        let step = opening.step(&params, &pbvs, &kin, &closed, &tool, 10_000_000, 0.01);
        assert_eq!(step, OpeningStep::Slipped);
        // A gripper that closed fully at the start (the Rust world's, or a thin target) holds
        // nothing it could tell: the opening goes on.
        let Some(mut opening) = Opening::start(&hint, &params, &kin, &closed, &tool, -0.01, 0)
        else {
            panic!("a hint")
        };
        let step = opening.step(&params, &pbvs, &kin, &closed, &tool, 0, 0.01);
        assert!(matches!(step, OpeningStep::Moving(..)), "{step:?}");
        // Fingers that squeezed past their stop without having stopped on anything: a
        // mushroom knob's stem, or nothing…
        let met = StretchJoints {
            gripper: -0.019,
            ..closed
        };
        let step = opening.step(&params, &pbvs, &kin, &met, &tool, 10_000_000, 0.01);
        assert!(
            matches!(step, OpeningStep::Moving(..)),
            "not judged: {step:?}"
        );
        // …but a knob held off-centre, too near closed for the slip rule above, has slipped.
        let off_centre = StretchJoints {
            gripper: 0.025,
            ..holding
        };
        let Some(mut opening) = Opening::start(&hint, &params, &kin, &off_centre, &tool, -0.01, 0)
        else {
            panic!("a hint")
        };
        let step = opening.step(&params, &pbvs, &kin, &off_centre, &tool, 0, 0.01);
        assert!(matches!(step, OpeningStep::Moving(..)), "{step:?}");
        let step = opening.step(&params, &pbvs, &kin, &met, &tool, 10_000_000, 0.01);
        assert_eq!(step, OpeningStep::Slipped);
    }

    #[test]
    fn no_hint_no_opening() {
        let kin = kin();
        let tool = ToolPoint {
            link: kin.links.grasp_center,
            point: Point3::origin(),
        };
        let params = OpeningParams::default();
        let hint = OpeningHint::default();
        assert!(Opening::start(&hint, &params, &kin, &joints(), &tool, -0.01, 0).is_none());
    }
}
