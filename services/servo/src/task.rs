//! The task state machine: idle → look-around → servo → primitive → done, or failed with a
//! reason. A grasp's primitive first opens the gripper to the target's width plus a margin
//! (no wider: a wide-open SG3 spans 17 cm and catches the neighbouring knob) and rolls the
//! wrist so that the fingers close across the target's long axis when the lifter found one
//! (a handle bar), holding the grasp centre still, then approaches and closes. It holds the latest target in odom and re-expresses it through the current
//! kinematics every control period, so the loop closes at the servo rate while perception is
//! slower; with the open-loop method it keeps the first estimate only.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use shm_types::{
    Interaction, PointTarget, TargetStatus, TaskGoal, TaskPhase, GOAL_FLAG_OPEN_LOOP,
    GOAL_FLAG_ORACLE,
};
use svm_kinematics::{StretchJoints, StretchKinematics, SERVO_DOFS};

use crate::opening::{Opening, OpeningParams, OpeningStep};
use crate::pbvs::{
    clamp_to_joint_limits, gripper_pointing, servo_step, servo_step_with, Orientation, PbvsParams,
    PresetJoint, ToolPoint,
};

/// Task parameters (`[servo]` in the pipeline config).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TaskParams {
    /// Zero velocity while the target is older than this (s).
    pub max_target_age_s: f64,
    /// Fail when targets keep arriving but none was valid for this long (s): the track is lost.
    pub lost_timeout_s: f64,
    /// Fail when no target at all arrived for this long (s). Shorter gaps are a perception
    /// stage being restarted or swapped by the supervisor: the servo holds the robot still
    /// (stale target) and resumes when targets return.
    pub stall_timeout_s: f64,
    /// Look-around: amplitude (m) of the vertical and lateral tool motion.
    pub look_around_m: f64,
    /// Standoff in front of the target where the servo phase ends (m).
    pub push_standoff_m: f64,
    /// Standoff for a grasp (m).
    pub grasp_standoff_m: f64,
    /// Servo phase ends when within this distance (m) for `settle_s`.
    pub arrive_tolerance_m: f64,
    /// How long the tool must stay within the tolerance (s).
    pub settle_s: f64,
    /// A target that goes behind the gripper untracked commits the servo to its last
    /// estimate only once the tool is within this of its standoff goal (m): the end of an
    /// approach. Earlier (a target that starts behind the fingers, or one the fingers sweep
    /// over on the way) the servo goes on towards the estimate it holds and takes the next
    /// one when the target is seen again.
    pub commit_hidden_within_m: f64,
    /// The servo keeps the camera pointed at the target while the tool is further than this
    /// from its standoff goal (m), and drives the position alone from there.
    pub point_camera_beyond_m: f64,
    /// Push: speed (m/s) and how far past the observed surface to go before giving up (m).
    pub push_speed: f64,
    /// How far past the observed surface a push goes before giving up (m): past the
    /// furthest a book sticks out of its row, so that a push that moves its target (a book
    /// sliding in, a button going down) goes on until the robot feels the contact.
    pub push_beyond_m: f64,
    /// Retreat after the push (m).
    pub retract_m: f64,
    /// Grasp: how far behind the observed front face the grasp centre goes (m), unless a
    /// contact stops it first (then the gripper closes there). Deep enough that the
    /// fingertips close behind a mushroom knob's cap, not on its face.
    pub grasp_depth_m: f64,
    /// A round target's grasp centre goes at least this past its radius behind its front
    /// (m), so the fingertips close behind a mushroom cap's equator.
    pub grasp_past_radius_m: f64,
    /// A grasp approach stopped by a contact (a fingertip pad on the door, felt only past the
    /// robot's contact threshold) backs off this far along the approach before the gripper
    /// closes (m): closing with a pad pressed on the door drags the gripper sideways off the
    /// knob.
    pub grasp_backoff_m: f64,
    /// A grasp approach held back past the target's front without a contact felt (the
    /// fingertips pressed on the door, under the robot's contact threshold) backs off this
    /// far before it centres on the target's axis and closes (m): enough to lift the pads off
    /// the door, not so far that they come out from behind a mushroom cap.
    pub grasp_release_m: f64,
    /// Gripper closing speed (rad/s).
    pub close_speed: f64,
    /// Gripper position that counts as closed (rad).
    pub gripper_closed_rad: f64,
    /// The whole task's time limit (s).
    pub timeout_s: f64,
    /// Validity of each command (s): the robot stops by itself after it.
    pub command_validity_s: f64,
    /// Push-tool tip in the `link_grasp_center` frame (m).
    pub push_tip_in_grasp: [f64; 3],
    /// A grasp rolls the wrist across the target's long axis only when the fingers are
    /// further than this from closing across it (rad).
    pub roll_min_rad: f64,
    /// A round target is rolled to close along its mounting surface only when the closing
    /// direction's component along the surface normal exceeds this (the fingertips' depths
    /// then differ by that times the opening).
    pub roll_min_lead: f64,
    /// Wrist roll gain (1/s).
    pub roll_gain: f64,
    /// A knob or a bar on a surface of known normal is grasped square to it: when the
    /// gripper points further than this off the surface's normal (rad), the wrist's yaw and
    /// pitch turn it into the surface before the grasp, and the grasp goes in along the
    /// normal. Coming in obliquely (the camera's view from above or beside a knob), the
    /// fingertip pads meet the door or the knob's front rim before they reach its sides.
    pub square_min_rad: f64,
    /// Gain of the gripper's turn while squaring (1/s).
    pub square_gain: f64,
    /// The arm's extension a squared grasp leaves free at its deepest (m): turned into the
    /// surface, the gripper reaches less far along the arm, and where the whole turn would
    /// take the arm past its limit less this, the gripper turns part of the way.
    pub square_arm_margin_m: f64,
    /// The wrist's roll before a grasp, and a squared gripper's pointing, are turned once
    /// this near their goals (rad).
    pub turned_tolerance_rad: f64,
    /// Squaring is over when the grasp centre is this near its hold point again (m).
    pub square_hold_tolerance_m: f64,
    /// The time limit (s) of opening and rolling before a grasp: after it the grasp goes on
    /// (a squared grasp once its grasp centre is on the normal's line, or stopped gaining on
    /// it for 2 s).
    pub prepare_timeout_s: f64,
    /// The gap between the fingertips before a grasp: the target's width across them plus
    /// this on each side (m)…
    pub grasp_margin_m: f64,
    /// …and at least this (m). A target of unknown width gets the widest opening.
    pub grasp_min_gap_m: f64,
    /// The tool's top speed in a grasp's approach and back-off (m/s).
    pub grasp_speed_m_s: f64,
    /// After a grasp whose goal carries an opening hint: how the door or drawer is opened.
    pub opening: OpeningParams,
}

impl Default for TaskParams {
    fn default() -> Self {
        Self {
            max_target_age_s: shm_types::control::MAX_TARGET_AGE_S,
            lost_timeout_s: 3.0,
            stall_timeout_s: 12.0,
            look_around_m: 0.015,
            push_standoff_m: 0.04,
            grasp_standoff_m: 0.05,
            arrive_tolerance_m: 0.004,
            settle_s: 0.3,
            commit_hidden_within_m: 0.03,
            point_camera_beyond_m: 0.02,
            push_speed: 0.02,
            push_beyond_m: 0.10,
            retract_m: 0.03,
            grasp_depth_m: 0.025,
            grasp_past_radius_m: 0.008,
            grasp_backoff_m: 0.005,
            grasp_release_m: 0.002,
            close_speed: 0.6,
            gripper_closed_rad: -0.01,
            timeout_s: 60.0,
            command_validity_s: shm_types::control::COMMAND_VALIDITY_S,
            // The rigid push tool held by the closed SG3 reaches 6 cm past link_grasp_center.
            push_tip_in_grasp: [0.06, 0.0, 0.0],
            roll_min_rad: 0.15,
            roll_min_lead: 0.1,
            roll_gain: 3.0,
            square_min_rad: 20f64.to_radians(),
            square_gain: 2.0,
            square_arm_margin_m: 0.01,
            turned_tolerance_rad: 0.03,
            square_hold_tolerance_m: 0.005,
            prepare_timeout_s: 4.0,
            grasp_margin_m: 0.02,
            grasp_min_gap_m: 0.06,
            grasp_speed_m_s: 0.03,
            opening: OpeningParams::default(),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Step {
    Idle,
    LookAround {
        waypoint: usize,
        origin: Point3<f64>,
    },
    Servo,
    Push {
        contact_at: Option<Point3<f64>>,
    },
    /// Before a grasp the gripper opens wide and the wrist rolls to `roll` (rad) when the
    /// target has a long axis, the grasp centre held still; a grasp on a surface of known
    /// normal is first squared to it (to [`Task::square_pointing`]).
    Prepare {
        roll: Option<f64>,
        gripper: f64,
        since: u64,
    },
    /// The approach and the squeeze.
    Grasp {
        closing_since: Option<u64>,
    },
    /// The approach was held back (a contact, or fingertips pressed on the door): the grasp
    /// centre backs off to `depth` behind the target's front, onto its axis, before the
    /// squeeze.
    BackOff {
        depth: f64,
    },
    /// After the grasp: the door or drawer pulled open along the goal's estimate.
    Open(Opening),
    Done,
    Failed,
}

/// What one control period produced.
#[derive(Clone, Debug, PartialEq)]
pub struct StepOutput {
    /// Joint velocities ([`svm_kinematics::Dof`] order) then the gripper.
    pub velocity: [f64; SERVO_DOFS + 1],
    /// The task's phase after the step.
    pub phase: TaskPhase,
    /// The tool's distance to its goal (m).
    pub error_m: f64,
    /// Why the phase changed, or why it failed.
    pub reason: String,
    /// The velocity is zero because the target is stale.
    pub holding: bool,
}

/// The task of one goal.
pub struct Task {
    params: TaskParams,
    pbvs: PbvsParams,
    goal: Option<TaskGoal>,
    step: Step,
    started_ns: u64,
    target: Option<(Point3<f64>, u64)>,
    /// The target's long axis in odom and its box size (m; zero: unknown), from the estimate
    /// the target came with.
    axis: Option<Vector3<f64>>,
    /// The normal of the surface the target is mounted on (odom), when the lifter fitted one.
    normal: Option<Vector3<f64>>,
    size_m: [f64; 2],
    /// Capture stamp of the newest valid target of this goal (the goal's start before one).
    last_valid_ns: u64,
    /// Capture stamp of the newest target of this goal, valid or not.
    last_any_ns: u64,
    approach: Vector3<f64>,
    settled_since: Option<u64>,
    reason: String,
    /// The target is behind the gripper, or the primitive started: the last estimate is used
    /// until the end.
    committed: bool,
    /// The servo phase's newest distance to its standoff goal (m; infinite before it).
    servo_error_m: f64,
    /// The direction (odom) the grasp was squared to: from then on the servo's orientation
    /// rows keep the gripper pointing along it and the wrist's roll is held.
    square_pointing: Option<Vector3<f64>>,
    /// The primitive's best distance to its goal so far and when it was reached: a primitive
    /// that stops making progress (a joint limit, a collision) fails instead of timing out.
    progress: (f64, u64),
    /// Where the camera sees the fingers against the URDF (`observed_from_nominal`, camera
    /// frame), from the targets of an `svm+tool` goal: the tool is driven where it really is.
    gripper_correction: Option<Isometry3<f64>>,
}

impl Task {
    /// A task with no goal.
    pub fn new(params: TaskParams, pbvs: PbvsParams) -> Self {
        Self {
            params,
            pbvs,
            goal: None,
            step: Step::Idle,
            started_ns: 0,
            target: None,
            axis: None,
            normal: None,
            size_m: [0.0; 2],
            last_valid_ns: 0,
            last_any_ns: 0,
            approach: Vector3::zeros(),
            settled_since: None,
            reason: String::new(),
            committed: false,
            servo_error_m: f64::INFINITY,
            square_pointing: None,
            progress: (f64::INFINITY, 0),
            gripper_correction: None,
        }
    }

    /// The running goal (0: none).
    pub fn goal_id(&self) -> u64 {
        self.goal.map(|g| g.goal_id).unwrap_or(0)
    }

    fn push_task(&self) -> bool {
        self.goal
            .is_some_and(|g| g.interaction == Interaction::Push.code())
    }

    fn follows_truth(&self) -> bool {
        self.goal.is_some_and(|g| g.flags & GOAL_FLAG_ORACLE != 0)
    }

    fn open_loop(&self) -> bool {
        self.goal
            .is_some_and(|g| g.flags & GOAL_FLAG_OPEN_LOOP != 0)
    }

    /// Starts a new goal (goal id 0 cancels).
    pub fn set_goal(
        &mut self,
        goal: &TaskGoal,
        now_ns: u64,
        kin: &StretchKinematics,
        joints: &StretchJoints,
    ) {
        if goal.goal_id == 0 {
            *self = Self::new(self.params, self.pbvs);
            return;
        }
        let origin = kin.odom_from_link(joints, kin.links.grasp_center) * Point3::origin();
        // Everything else starts afresh: a field the previous goal left behind leaks into
        // this one (its approach direction did, and a push or a grasp of the next episode
        // went in along the previous scene's approach).
        *self = Self {
            goal: Some(*goal),
            step: Step::LookAround {
                waypoint: 0,
                origin,
            },
            started_ns: now_ns,
            last_valid_ns: now_ns,
            last_any_ns: now_ns,
            progress: (f64::INFINITY, now_ns),
            ..Self::new(self.params, self.pbvs)
        };
    }

    /// A valid target captured at `capture_ns`. The newest stamp is kept: a target of the
    /// click's own frame, captured before the goal reached the servo (seconds before, with
    /// the machine loaded), is not a track lost for that long.
    fn saw_valid(&mut self, capture_ns: u64) {
        self.last_valid_ns = self.last_valid_ns.max(capture_ns);
    }

    /// Takes a 3D target from the lifter.
    pub fn on_target(&mut self, t: &PointTarget) {
        if self.goal.is_none() || t.goal_id != self.goal_id() {
            return;
        }
        self.last_any_ns = self.last_any_ns.max(t.capture_ns);
        let c = &t.gripper_correction;
        if c.is_measured() {
            self.gripper_correction = Some(Isometry3::from_parts(
                Translation3::from(Vector3::from(c.translation_m)),
                UnitQuaternion::from_scaled_axis(Vector3::from(c.rotation_rad)),
            ));
        }
        // The target went behind the gripper and could not be followed there. The object is
        // static in odom, so the estimate held stays good (kept fresh) instead of holding the
        // robot; at the end of an approach that is expected and the servo commits to it. A
        // lost or invalid target still holds the robot.
        if TargetStatus::try_from(t.status).ok() == Some(TargetStatus::Occluded)
            && t.point_odom == [0.0; 3]
        {
            let Some((_, stamp)) = self.target.as_mut() else {
                return;
            };
            *stamp = t.capture_ns;
            self.saw_valid(t.capture_ns);
            if self.servo_error_m < self.params.commit_hidden_within_m {
                self.committed = true;
            }
            return;
        }
        // Occluded targets with a point: the tracker moved them with the scene around them and
        // the lifter took a prior frame's depth.
        if !matches!(
            TargetStatus::try_from(t.status).ok(),
            Some(TargetStatus::Valid | TargetStatus::Occluded)
        ) {
            return;
        }
        // An oracle's target is the truth, never hidden by the tool: it is followed to the
        // end, so what a primitive does (the arm's sag growing as it reaches, the wrist's
        // roll) does not leave the tool off it.
        let holds_estimate = self.open_loop() || self.committed && !self.follows_truth();
        if holds_estimate && self.target.is_some() {
            // Open loop: the first estimate only; keep it fresh so it is never stale.
            if let Some((_, stamp)) = self.target.as_mut() {
                *stamp = t.capture_ns;
            }
            self.saw_valid(t.capture_ns);
            return;
        }
        self.target = Some((Point3::from(t.point_odom), t.capture_ns));
        self.axis = Vector3::from(t.axis_odom).try_normalize(1e-6);
        self.normal = Vector3::from(t.normal_odom).try_normalize(1e-6);
        self.size_m = t.size_m;
        self.saw_valid(t.capture_ns);
    }

    /// The gripper position for the grasp: the fingertips' gap (from the URDF, by bisection)
    /// is the target's width across them plus the margins. Across them is the box's width
    /// (the camera's x is the closing direction), or for a long target — which the wrist
    /// rolls across — its smaller side.
    fn grasp_opening(&self, kin: &StretchKinematics, joints: &StretchJoints) -> f64 {
        let range = kin.limits().gripper;
        let [w, h] = self.size_m;
        if !(w > 0.0 && h > 0.0) {
            return range.max;
        }
        let across = if self.axis.is_some() { w.min(h) } else { w };
        let wanted = (across + 2.0 * self.params.grasp_margin_m).max(self.params.grasp_min_gap_m);
        let separation =
            |gripper: f64| fingertip_span(kin, &StretchJoints { gripper, ..*joints }).norm();
        // Closed, the pads touch: the gap is the separation beyond the closed one.
        let closed = separation(range.min);
        let (mut lo, mut hi) = (range.min, range.max);
        for _ in 0..30 {
            let mid = 0.5 * (lo + hi);
            if separation(mid) - closed < wanted {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        hi
    }

    /// How far behind the target's front the grasp centre goes, across the mounting
    /// surface: [`TaskParams::grasp_depth_m`], and for a round target past its radius (a
    /// mushroom cap's equator is a radius behind its face).
    fn grasp_depth(&self) -> f64 {
        let round = self.axis.is_none() && self.size_m[0] > 0.0 && self.size_m[1] > 0.0;
        if round {
            let radius = 0.5 * self.size_m[0].min(self.size_m[1]);
            self.params
                .grasp_depth_m
                .max(radius + self.params.grasp_past_radius_m)
        } else {
            self.params.grasp_depth_m
        }
    }

    /// Where the grasp centre closes on a target whose front is at `p`, approached along
    /// `approach` (odom, unit, from the target back towards the gripper):
    /// [`Task::grasp_depth`] behind the front on the target's own axis, the surface's
    /// normal through its front, whichever way the gripper comes in. Gone that depth along
    /// an oblique approach instead (the arm too far out to square the gripper to the door),
    /// the grasp centre ended beside the knob: MuJoCo oracle seed 24018 came in 58° off
    /// the normal and closed 3.9 cm off the knob's axis, on nothing. With no surface known
    /// the grasp goes in along the approach.
    fn grasp_goal_along(&self, p: &Point3<f64>, approach: Vector3<f64>) -> Point3<f64> {
        p - self.out_of_surface(approach) * self.grasp_depth()
    }

    /// How deep behind the target's front `p` a grasp held back (a contact, or fingertips
    /// pressed on the door) closes: `backoff_m` less deep than the grasp centre at
    /// `tool_now` reached, on the target's axis (the goal of [`Task::back_off`]).
    /// Backed off along the approach instead, the gripper kept the sideways error it had
    /// when it stopped: MuJoCo oracle seeds 24012 and 24017 stalled with the fingertips on
    /// the door 4–7 mm off a 1.7 cm knob's axis, one finger met the knob first, the
    /// compliant wrist gave and the door slipped out.
    fn backoff_depth(&self, p: &Point3<f64>, tool_now: &Point3<f64>, backoff_m: f64) -> f64 {
        (p - tool_now).dot(&self.out_of_surface(self.approach)) - backoff_m
    }

    /// The target's axis out of its surface: the fitted normal, or `approach` when no
    /// surface is known.
    fn out_of_surface(&self, approach: Vector3<f64>) -> Vector3<f64> {
        self.normal.unwrap_or(approach)
    }

    /// A held-back grasp backs off `backoff_m` onto the target's axis before it closes
    /// ([`Step::BackOff`]), or closes where it is when `backoff_m` is zero.
    fn hold_back(&mut self, at: &Period, p: &Point3<f64>, backoff_m: f64) {
        self.progress = (f64::INFINITY, at.now_ns);
        self.step = if backoff_m > 0.0 {
            Step::BackOff {
                depth: self.backoff_depth(p, &at.tool_now, backoff_m),
            }
        } else {
            Step::Grasp {
                closing_since: Some(at.now_ns),
            }
        };
    }

    /// The wrist yaw and pitch (rad) that point the gripper into the surface a grasped
    /// target stands on (along the negative normal), when it points further than
    /// [`TaskParams::square_min_rad`] off it; the nearest reachable when the joints' limits
    /// do not allow the whole turn. `None` for a push, a target with neither a long axis (a
    /// bar) nor a known size (a knob), or an unknown surface.
    fn square_goal(&self, kin: &StretchKinematics, joints: &StretchJoints) -> Option<[f64; 2]> {
        let sized = self.size_m[0] > 0.0 && self.size_m[1] > 0.0;
        if self.push_task() || !(sized || self.axis.is_some()) {
            return None;
        }
        let into = -self.normal?;
        if gripper_pointing(kin, joints).angle(&into) < self.params.square_min_rad {
            return None;
        }
        let full = wrist_pointing_along(kin, joints, into)?;
        if self.arm_reaches(kin, joints, full) {
            return Some(full);
        }
        // The largest part of the turn the arm reaches, by bisection on the direction (to
        // 1/256 of the turn).
        const BISECTIONS: usize = 8;
        let now = nalgebra::Unit::new_normalize(gripper_pointing(kin, joints));
        let into = nalgebra::Unit::new_normalize(into);
        let (mut lo, mut hi, mut best) = (0.0, 1.0, None);
        for _ in 0..BISECTIONS {
            let part = 0.5 * (lo + hi);
            let wanted = now.slerp(&into, part).into_inner();
            let turned = wrist_pointing_along(kin, joints, wanted)?;
            if self.arm_reaches(kin, joints, turned) {
                (lo, best) = (part, Some(turned));
            } else {
                hi = part;
            }
        }
        best
    }

    /// Whether the arm reaches the squared grasp with the wrist at `[yaw, pitch]`: at the
    /// standoff and at the grasp's depth along the normal, with
    /// [`TaskParams::square_arm_margin_m`] to spare. The base's travel and the lift make the
    /// rest of the way; along the arm only the arm does.
    fn arm_reaches(
        &self,
        kin: &StretchKinematics,
        joints: &StretchJoints,
        wrist: [f64; 2],
    ) -> bool {
        let Some((p, _)) = self.target else {
            return true;
        };
        let [wrist_yaw, wrist_pitch] = wrist;
        let aimed = StretchJoints {
            wrist_yaw,
            wrist_pitch,
            ..*joints
        };
        let grasp = kin.odom_from_link(&aimed, kin.links.grasp_center);
        let centre = grasp.translation.vector;
        let jacobian = kin.jacobian(&aimed, kin.links.grasp_center, &Point3::origin());
        let arm_column: Vector3<f64> = jacobian
            .fixed_rows::<3>(0)
            .column(svm_kinematics::Dof::Arm as usize)
            .into();
        let Some(along_arm) = arm_column.try_normalize(1e-9) else {
            return true;
        };
        let approach = -(grasp.rotation * Vector3::x());
        let deepest = self.grasp_goal_along(&p, approach).coords;
        let standoff = self.standoff_goal_along(kin, &aimed, &p, approach).coords;
        let most = [deepest, standoff]
            .iter()
            .map(|goal| (goal - centre).dot(&along_arm))
            .fold(f64::NEG_INFINITY, f64::max);
        joints.arm + most <= kin.limits().arm.max - self.params.square_arm_margin_m
    }

    /// The servo's gains and orientation rows from the squaring on, at `max_tool_speed`:
    /// once squared, with the gripper kept pointing where it was squared to and the roll
    /// held; otherwise the servo's own.
    fn squared_servo(
        &self,
        kin: &StretchKinematics,
        max_tool_speed: f64,
    ) -> (PbvsParams, Orientation) {
        match self.square_pointing {
            Some(toward) => (
                self.holding_roll(max_tool_speed),
                self.pointing_along(kin, toward),
            ),
            None => (
                PbvsParams {
                    max_tool_speed,
                    ..self.pbvs
                },
                Orientation::Free,
            ),
        }
    }

    /// One servo step of the grasp's approach or back-off towards `goal`: slow, and squared
    /// once the grasp was.
    fn grasp_step(&self, at: &Period, goal: &Point3<f64>) -> ([f64; SERVO_DOFS], f64) {
        let (slow, orientation) = self.squared_servo(at.kin, self.params.grasp_speed_m_s);
        servo_step_with(
            at.kin,
            &slow,
            at.joints,
            &at.tool,
            goal,
            orientation,
            at.dt,
            &[],
        )
    }

    /// The orientation rows that turn the gripper onto `toward` (odom) and keep it there. The
    /// base's turn and the wrist's yaw and pitch are all free under them: with the arm at its
    /// limit (a squared gripper reaches less far along the arm) the base turns for the reach
    /// and the wrist turns back by as much. Held by joint weights instead, a free yaw
    /// carried the sideways part of the approach and turned the open fingers into the door
    /// (16° in 6 cm at a left-hinged door), and a held one left the grasp short.
    fn pointing_along(&self, kin: &StretchKinematics, toward: Vector3<f64>) -> Orientation {
        Orientation::LinkXAlong {
            link: kin.links.grasp_center,
            toward,
            gain: self.params.square_gain,
        }
    }

    /// The servo's gains with the wrist's roll all but held (the opening's weight on it),
    /// so that the fingers keep closing across what they were rolled to (the roll's
    /// preset still turns it).
    fn holding_roll(&self, max_tool_speed: f64) -> PbvsParams {
        let mut joint_weights = self.pbvs.joint_weights;
        joint_weights[svm_kinematics::Dof::WristRoll as usize] =
            self.params.opening.held_joint_weight;
        PbvsParams {
            max_tool_speed,
            joint_weights,
            ..self.pbvs
        }
    }

    /// Where the servo brings the tool before the primitive: the standoff along the approach,
    /// and for a grasp on a surface of known normal further out by as much as a fingertip
    /// leads the grasp centre towards the surface (open fingers closing along the normal,
    /// seen from a stance far off it, would put a fingertip on the door first).
    fn standoff_goal(
        &self,
        kin: &StretchKinematics,
        joints: &StretchJoints,
        p: &Point3<f64>,
    ) -> Point3<f64> {
        self.standoff_goal_along(kin, joints, p, self.approach)
    }

    /// [`Task::standoff_goal`] for an approach along `approach` (odom, unit).
    fn standoff_goal_along(
        &self,
        kin: &StretchKinematics,
        joints: &StretchJoints,
        p: &Point3<f64>,
        approach: Vector3<f64>,
    ) -> Point3<f64> {
        if self.push_task() {
            return p + approach * self.params.push_standoff_m;
        }
        let Some(normal) = self.normal else {
            return p + approach * self.params.grasp_standoff_m;
        };
        let centre = kin
            .odom_from_link(joints, kin.links.grasp_center)
            .translation
            .vector;
        let lead = [kin.links.fingertip_left, kin.links.fingertip_right]
            .into_iter()
            .map(|tip| (centre - kin.odom_from_link(joints, tip).translation.vector).dot(&normal))
            .fold(0.0, f64::max);
        let across = approach.dot(&normal).abs().max(0.3);
        p + approach * (self.params.grasp_standoff_m + lead / across)
    }

    /// The wrist roll (rad) at which the fingers close across the target's long axis, when
    /// they do not already (within [`TaskParams::roll_min_rad`]) and the roll is reachable.
    ///
    /// A target without a long axis (a round knob) on a surface of known normal is rolled to
    /// close along the surface instead (the closing direction across the normal): open fingers
    /// closing across it on an oblique approach put one fingertip ahead of the other, and that
    /// one meets the door before the grasp centre is deep enough. Only where it matters: when
    /// the fingers' closing direction leads by more than [`TaskParams::roll_min_lead`].
    fn roll_goal(&self, kin: &StretchKinematics, joints: &StretchJoints) -> Option<f64> {
        let (axis, min_lead) = match (self.axis, self.normal) {
            (Some(axis), _) => (axis, 0.0),
            (None, Some(normal)) => (normal, self.params.roll_min_lead),
            (None, None) => return None,
        };
        let closing_at = |roll: f64| {
            let j = StretchJoints {
                wrist_roll: roll,
                ..*joints
            };
            fingertip_span(kin, &j).try_normalize(1e-9)
        };
        // Rolling by δ turns the closing direction c0 towards c1 (a quarter turn on):
        // c(δ) = cos δ·c0 + sin δ·c1, across the axis where cos δ·(c0·a) + sin δ·(c1·a) = 0.
        let roll = joints.wrist_roll;
        let c0 = closing_at(roll)?;
        let c1 = closing_at(roll + std::f64::consts::FRAC_PI_2)?;
        let (a0, a1) = (c0.dot(&axis), c1.dot(&axis));
        if a0.abs() < min_lead {
            return None;
        }
        if min_lead == 0.0 && a0.hypot(a1) < 0.5 {
            // The axis runs along the fingers' pointing direction: no roll helps.
            return None;
        }
        let delta = (-a0).atan2(a1);
        let range = kin.limits().wrist_roll;
        let mut candidates = [
            delta,
            delta - std::f64::consts::PI,
            delta + std::f64::consts::PI,
        ];
        candidates.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
        let delta = candidates
            .into_iter()
            .find(|d| (range.min..=range.max).contains(&(roll + d)))?;
        (delta.abs() > self.params.roll_min_rad).then_some(roll + delta)
    }

    /// The tool point: the push-tool tip or the grasp centre, moved to where the camera sees
    /// it when the goal measured the fingers (the camera rides on the gripper body with them,
    /// so the correction is a fixed motion in the camera frame).
    fn tool(&self, kin: &StretchKinematics, joints: &StretchJoints) -> ToolPoint {
        let link = kin.links.grasp_center;
        let point = if self.push_task() {
            let [x, y, z] = self.params.push_tip_in_grasp;
            Point3::new(x, y, z)
        } else {
            Point3::origin()
        };
        let Some(observed_from_nominal) = self.gripper_correction else {
            return ToolPoint { link, point };
        };
        let odom_from_camera = kin.odom_from_link(joints, kin.links.camera);
        let camera_from_link = odom_from_camera.inverse() * kin.odom_from_link(joints, link);
        ToolPoint {
            link,
            point: camera_from_link.inverse()
                * (observed_from_nominal * (camera_from_link * point)),
        }
    }

    /// Records the primitive's distance `e` to its goal; true when it has not come 1 mm
    /// closer for 2 s.
    fn stalled(&mut self, e: f64, now_ns: u64) -> bool {
        let (best, since) = self.progress;
        if e < best - 0.001 {
            self.progress = (e, now_ns);
            return false;
        }
        now_ns.saturating_sub(since) as f64 * 1e-9 > 2.0
    }

    fn fail(&mut self, reason: &str) {
        self.step = Step::Failed;
        self.reason = reason.to_string();
    }

    /// One control period at `now_ns` with the reported `joints`; `contact` from the robot.
    pub fn step(
        &mut self,
        now_ns: u64,
        kin: &StretchKinematics,
        joints: &StretchJoints,
        contact: bool,
        dt: f64,
    ) -> StepOutput {
        let mut out = StepOutput {
            velocity: [0.0; SERVO_DOFS + 1],
            phase: TaskPhase::Idle,
            error_m: f64::NAN,
            reason: String::new(),
            holding: false,
        };
        let elapsed = now_ns.saturating_sub(self.started_ns) as f64 * 1e-9;
        if matches!(
            self.step,
            Step::LookAround { .. }
                | Step::Servo
                | Step::Push { .. }
                | Step::Prepare { .. }
                | Step::Grasp { .. }
                | Step::BackOff { .. }
                | Step::Open(_)
        ) && elapsed > self.params.timeout_s
        {
            self.fail("timeout");
        }
        let tool = self.tool(kin, joints);
        let tool_now = kin.odom_from_link(joints, tool.link) * tool.point;
        let age = |stamp: u64| now_ns.saturating_sub(stamp) as f64 * 1e-9;
        let target = self.target;
        let fresh_target = target
            .filter(|(_, stamp)| self.open_loop() || age(*stamp) <= self.params.max_target_age_s);
        // Open loop acts on its first estimate only, so it never waits for the tracker.
        if !self.open_loop() && matches!(self.step, Step::Servo | Step::LookAround { .. }) {
            let flowing = age(self.last_any_ns) <= self.params.max_target_age_s;
            if flowing && age(self.last_valid_ns) > self.params.lost_timeout_s {
                self.fail("track lost: no valid target");
            } else if age(self.last_any_ns) > self.params.stall_timeout_s {
                self.fail("perception stalled: no target arrived");
            }
        }

        let at = Period {
            now_ns,
            kin,
            joints,
            contact,
            dt,
            tool,
            tool_now,
            target,
            fresh_target,
        };
        match self.step {
            Step::Idle => {}
            Step::Done => out.phase = TaskPhase::Done,
            Step::Failed => out.phase = TaskPhase::Failed,
            Step::LookAround { waypoint, origin } => {
                self.look_around(&at, waypoint, origin, &mut out)
            }
            Step::Servo => self.servo(&at, &mut out),
            Step::Push { contact_at } => self.push(&at, contact_at, &mut out),
            Step::Prepare {
                roll,
                gripper,
                since,
            } => self.prepare(&at, roll, gripper, since, &mut out),
            Step::Open(opening) => self.open(opening, kin, joints, &tool, now_ns, dt, &mut out),
            Step::BackOff { depth } => self.back_off(&at, depth, &mut out),
            Step::Grasp { closing_since } => self.grasp(&at, closing_since, &mut out),
        }
        self.finish(out)
    }

    /// The `look_around` step of [`Task::step`]: one control period.
    fn look_around(
        &mut self,
        at: &Period,
        waypoint: usize,
        origin: Point3<f64>,
        out: &mut StepOutput,
    ) {
        let Period {
            now_ns,
            kin,
            joints,
            dt,
            tool,
            target,
            ..
        } = *at;
        out.phase = TaskPhase::LookAround;
        let camera = kin.odom_from_link(joints, kin.links.camera);
        let right = camera.rotation * Vector3::x();
        let lateral = Vector3::new(right.x, right.y, 0.0)
            .try_normalize(1e-9)
            .unwrap_or(Vector3::x());
        let a = self.params.look_around_m;
        let offsets = [
            Vector3::z() * a,
            lateral * a,
            -Vector3::z() * a,
            -lateral * a,
            Vector3::zeros(),
        ];
        if waypoint >= offsets.len() {
            self.step = Step::Servo;
        } else {
            let goal = origin + offsets[waypoint];
            let look = target.map(|(p, _)| p);
            let quick = PbvsParams {
                gain: 4.0,
                ..self.pbvs
            };
            let (v, e) = servo_step(kin, &quick, joints, &tool, &goal, look.as_ref(), dt);
            out.velocity[..SERVO_DOFS].copy_from_slice(&v);
            out.error_m = e;
            // A waypoint beyond a joint limit (the lift at its top) is given up after
            // 2 s without progress: the look-around only needs the views it can get.
            if e < 0.004 || self.stalled(e, now_ns) {
                self.progress = (f64::INFINITY, now_ns);
                self.step = Step::LookAround {
                    waypoint: waypoint + 1,
                    origin,
                };
            }
        }
    }

    /// The `servo` step of [`Task::step`]: one control period.
    fn servo(&mut self, at: &Period, out: &mut StepOutput) {
        let Period {
            now_ns,
            kin,
            joints,
            dt,
            tool,
            fresh_target,
            ..
        } = *at;
        out.phase = TaskPhase::Servo;
        match fresh_target {
            None => {
                // Held still, the tool keeps the error it had against the last
                // target, so a settle under way goes on: with the capture-to-target
                // latency near the age limit (a loaded machine) every target is fresh
                // for a few periods only, and a settle the holds restarted never ended.
                out.holding = true;
                out.reason = "holding: target stale".into();
            }
            Some((p, _)) => {
                if self.approach == Vector3::zeros() {
                    let camera = kin.odom_from_link(joints, kin.links.camera);
                    let back = camera.translation.vector - p.coords;
                    self.approach = Vector3::new(back.x, back.y, 0.0)
                        .try_normalize(1e-9)
                        .unwrap_or(Vector3::x());
                    tracing::debug!(
                        camera = ?camera.translation.vector.as_slice(),
                        target = ?p.coords.as_slice(),
                        approach = ?self.approach.as_slice(),
                        "approach from the first target"
                    );
                }
                let goal = self.standoff_goal(kin, joints, &p);
                // The camera is kept on the target on the way only: near the goal the
                // target is in view anyway, and the pointing rows, traded against the
                // position ones, would leave the tool short of the goal wherever a
                // joint is at its limit (a high button with the lift at its top needs
                // the wrist to pitch the tool up, against the pointing).
                let look_at =
                    (self.servo_error_m > self.params.point_camera_beyond_m).then_some(&p);
                let (v, e) = servo_step(kin, &self.pbvs, joints, &tool, &goal, look_at, dt);
                out.velocity[..SERVO_DOFS].copy_from_slice(&v);
                out.error_m = e;
                self.servo_error_m = e;
                if e < self.params.arrive_tolerance_m {
                    let since = *self.settled_since.get_or_insert(now_ns);
                    if (now_ns - since) as f64 * 1e-9 >= self.params.settle_s {
                        // From here on the target is at arm's length, behind the tool
                        // and the fingers: its estimates get worse, not better, so the
                        // primitive acts on the one the servo settled on.
                        self.committed = true;
                        self.progress = (f64::INFINITY, now_ns);
                        self.step = if self.push_task() {
                            Step::Push { contact_at: None }
                        } else {
                            self.prepare_grasp(kin, joints, now_ns)
                        };
                    }
                } else {
                    self.settled_since = None;
                }
            }
        }
    }

    /// The grasp's `Prepare` step, from the pose the servo settled in: squared to the surface
    /// where the gripper points far off its normal, rolled across a long axis, opened.
    fn prepare_grasp(
        &mut self,
        kin: &StretchKinematics,
        joints: &StretchJoints,
        now_ns: u64,
    ) -> Step {
        let square = self.square_goal(kin, joints);
        // The roll for the pose the wrist turns to. Pointing into the surface, the fingers
        // close along it at any roll, so only a long axis asks for one; turned part of the
        // way (the arm short of the whole turn), a round target is rolled too.
        let aimed = square.map_or(*joints, |[yaw, pitch]| StretchJoints {
            wrist_yaw: yaw,
            wrist_pitch: pitch,
            ..*joints
        });
        let roll = self.roll_goal(kin, &aimed);
        if square.is_some() {
            // In along the gripper: the normal, or part of the way to it where the arm
            // does not reach the whole turn.
            let pointing = gripper_pointing(kin, &aimed);
            self.approach = -pointing;
            self.square_pointing = Some(pointing);
        }
        Step::Prepare {
            roll,
            gripper: self.grasp_opening(kin, joints),
            since: now_ns,
        }
    }

    /// A primitive's period: the target it acts on, or, with none, the task fails
    /// with `missing`.
    fn primitive_target(
        &mut self,
        at: &Period,
        missing: &str,
        out: &mut StepOutput,
    ) -> Option<Point3<f64>> {
        out.phase = TaskPhase::Primitive;
        let target = at.target.map(|(p, _)| p);
        if target.is_none() {
            self.fail(missing);
        }
        target
    }

    /// The `push` step of [`Task::step`]: one control period.
    fn push(&mut self, at: &Period, contact_at: Option<Point3<f64>>, out: &mut StepOutput) {
        let Some(p) = self.primitive_target(at, "no target for the push", out) else {
            return;
        };
        let slow = PbvsParams {
            max_tool_speed: self.params.push_speed,
            ..self.pbvs
        };
        match contact_at {
            None if at.contact => {
                self.progress = (f64::INFINITY, at.now_ns);
                self.step = Step::Push {
                    contact_at: Some(at.tool_now),
                };
            }
            None => {
                // Along the approach axis, through the surface, until contact.
                let goal = p - self.approach * self.params.push_beyond_m;
                let (v, e) = servo_step(at.kin, &slow, at.joints, &at.tool, &goal, None, at.dt);
                out.velocity[..SERVO_DOFS].copy_from_slice(&v);
                out.error_m = e;
                if e < 0.002 {
                    // The whole stroke without a contact the robot felt (a button's
                    // travel, a sliding book, a tool sliding along a surface): the
                    // push is over all the same, and what it did is for the truth to
                    // judge.
                    self.progress = (f64::INFINITY, at.now_ns);
                    self.reason = "pushed the whole stroke: no contact felt".into();
                    self.step = Step::Push {
                        contact_at: Some(at.tool_now),
                    };
                } else if self.stalled(e, at.now_ns) {
                    if (at.tool_now - p).dot(&self.approach) < 0.0 {
                        // Held back past the target's front, under the contact
                        // threshold (a book at the back of its shelf, a rocker at
                        // its stop): the push went as far as it goes.
                        self.progress = (f64::INFINITY, at.now_ns);
                        self.reason = "pushed until held back".into();
                        self.step = Step::Push {
                            contact_at: Some(at.tool_now),
                        };
                    } else {
                        self.fail("push blocked short of the target: no progress for 2 s");
                    }
                }
            }
            Some(contact_point) => {
                let goal = contact_point + self.approach * self.params.retract_m;
                let (v, e) = servo_step(at.kin, &slow, at.joints, &at.tool, &goal, None, at.dt);
                out.velocity[..SERVO_DOFS].copy_from_slice(&v);
                out.error_m = e;
                if e < 0.003 {
                    self.step = Step::Done;
                    if self.reason.is_empty() {
                        self.reason = "pushed and retracted".into();
                    }
                } else if self.stalled(e, at.now_ns) {
                    // The push is over; a retract that stops short (the last
                    // millimetres inside the base's dead band) ends it too.
                    self.step = Step::Done;
                    self.reason = "pushed; the retract stopped short".into();
                }
            }
        }
    }

    /// The `prepare` step of [`Task::step`]: one control period.
    fn prepare(
        &mut self,
        at: &Period,
        roll: Option<f64>,
        gripper: f64,
        since: u64,
        out: &mut StepOutput,
    ) {
        let Some(p) = self.primitive_target(at, "no target for the grasp", out) else {
            return;
        };
        let roll_error = roll.map(|goal| goal - at.joints.wrist_roll);
        let presets: Vec<PresetJoint> = roll_error
            .map(|error| {
                let dof = svm_kinematics::Dof::WristRoll as usize;
                let max = at.kin.limits().speed[dof] * self.pbvs.speed_fraction;
                PresetJoint {
                    dof,
                    velocity: (self.params.roll_gain * error).clamp(-max, max),
                }
            })
            .into_iter()
            .collect();
        // The grasp centre holds where the servo settled, or, squaring, moves to the
        // standoff along the surface's normal.
        let hold = self.standoff_goal(at.kin, at.joints, &p);
        let (pbvs, orientation) = self.squared_servo(at.kin, self.pbvs.max_tool_speed);
        let (v, e) = servo_step_with(
            at.kin,
            &pbvs,
            at.joints,
            &at.tool,
            &hold,
            orientation,
            at.dt,
            &presets,
        );
        let opening = gripper - at.joints.gripper;
        let opened = opening.abs() < 0.02;
        let tolerance = self.params.turned_tolerance_rad;
        let pointing = gripper_pointing(at.kin, at.joints);
        let turned = roll_error.is_none_or(|error| error.abs() < tolerance)
            && self
                .square_pointing
                .is_none_or(|toward| pointing.angle(&toward) < tolerance);
        let held = self.square_pointing.is_none() || e < self.params.square_hold_tolerance_m;
        // The timeout does not cut short a squared grasp's move onto the normal's line while
        // it still gains on it: from there the approach went in diagonally, and the open
        // fingers swept into the knob from its side (from a stance 60-75° off a left-hinged
        // door the settled standoff lies 10-30 cm aside).
        let lining_up = !held && !self.stalled(e, at.now_ns);
        let preparing_for = at.now_ns.saturating_sub(since) as f64 * 1e-9;
        if (turned && opened && held)
            || (preparing_for > self.params.prepare_timeout_s && !lining_up)
        {
            tracing::debug!(
                turned,
                opened,
                held,
                e,
                preparing_for,
                arm = at.joints.arm,
                "prepared"
            );
            self.progress = (f64::INFINITY, at.now_ns);
            self.step = Step::Grasp {
                closing_since: None,
            };
        } else {
            out.velocity[..SERVO_DOFS].copy_from_slice(&v);
            if !opened {
                out.velocity[SERVO_DOFS] = self.params.close_speed * opening.signum();
            }
            out.error_m = e;
        }
    }

    /// The `back_off` step of [`Task::step`]: one control period.
    fn back_off(&mut self, at: &Period, depth: f64, out: &mut StepOutput) {
        let Some(p) = self.primitive_target(at, "no target for the grasp", out) else {
            return;
        };
        // Read from each period's target, not fixed when the grasp stopped: a wrist that gave
        // under the press springs back when released, and the target (seen from the wrist's
        // camera, or the oracle's) moves by as much in the servo's belief.
        let goal = p - self.out_of_surface(self.approach) * depth;
        let (v, e) = self.grasp_step(at, &goal);
        // Backed off, or as far as it goes (the last millimetre inside a dead band).
        if e < 0.002 || self.stalled(e, at.now_ns) {
            tracing::debug!(e, arm = at.joints.arm, "grasp backed off");
            self.step = Step::Grasp {
                closing_since: Some(at.now_ns),
            };
        } else {
            out.velocity[..SERVO_DOFS].copy_from_slice(&v);
            out.error_m = e;
        }
    }

    /// The `grasp` step of [`Task::step`]: one control period.
    fn grasp(&mut self, at: &Period, closing_since: Option<u64>, out: &mut StepOutput) {
        let Some(p) = self.primitive_target(at, "no target for the grasp", out) else {
            return;
        };
        match closing_since {
            None => {
                let goal = self.grasp_goal_along(&p, self.approach);
                let depth = self.grasp_depth();
                let (v, e) = self.grasp_step(at, &goal);
                out.velocity[..SERVO_DOFS].copy_from_slice(&v);
                out.error_m = e;
                if at.contact {
                    tracing::debug!(e, depth, arm = at.joints.arm, "grasp felt a contact");
                    self.hold_back(at, &p, self.params.grasp_backoff_m);
                } else if e < 0.003 {
                    tracing::debug!(e, depth, arm = at.joints.arm, "grasp in");
                    self.step = Step::Grasp {
                        closing_since: Some(at.now_ns),
                    };
                } else if self.stalled(e, at.now_ns) {
                    tracing::debug!(e, depth, arm = at.joints.arm, "grasp approach stalled");
                    // Held back past the target's front (a fingertip on the door, too
                    // light for the contact threshold): the fingers are as deep as
                    // they go. Pressed on the door they cannot slide onto the axis, so
                    // they back off, centre and close there. Short of the front,
                    // nothing is between them.
                    if e < depth {
                        self.hold_back(at, &p, self.params.grasp_release_m);
                    } else {
                        self.fail("grasp approach blocked: no progress for 2 s");
                    }
                }
            }
            Some(since) => {
                out.velocity[SERVO_DOFS] = -self.params.close_speed;
                let closing_for = (at.now_ns - since) as f64 * 1e-9;
                // Closed, or blocked by the object (the gripper stops moving).
                if at.joints.gripper <= self.params.gripper_closed_rad + 0.02
                    || (closing_for > 0.5 && at.contact)
                    || closing_for > 2.0
                {
                    let opening = self.goal.and_then(|g| {
                        Opening::start(
                            &g.opening,
                            &self.params.opening,
                            at.kin,
                            at.joints,
                            &at.tool,
                            self.params.gripper_closed_rad,
                            at.now_ns,
                        )
                    });
                    tracing::debug!(gripper = at.joints.gripper, ?opening, "grasp closed");
                    self.step = match opening {
                        Some(o) => Step::Open(o),
                        None => Step::Done,
                    };
                    self.reason = "gripper closed".into();
                }
            }
        }
    }
    /// The opening after a grasp, the gripper kept squeezing.
    #[allow(clippy::too_many_arguments)]
    fn open(
        &mut self,
        mut opening: Opening,
        kin: &StretchKinematics,
        joints: &StretchJoints,
        tool: &ToolPoint,
        now_ns: u64,
        dt: f64,
        out: &mut StepOutput,
    ) {
        out.phase = TaskPhase::Opening;
        out.velocity[SERVO_DOFS] = -self.params.close_speed;
        match opening.step(
            &self.params.opening,
            &self.pbvs,
            kin,
            joints,
            tool,
            now_ns,
            dt,
        ) {
            OpeningStep::Moving(v, e) => {
                out.velocity[..SERVO_DOFS].copy_from_slice(&v);
                out.error_m = e;
                self.step = Step::Open(opening);
            }
            OpeningStep::Opened => {
                self.step = Step::Done;
                self.reason = "grasped and opened".into();
            }
            // Reasons travel in a `Text64`: each stays under 64 bytes.
            OpeningStep::Stalled => {
                // The arm or the lift at the end of its travel (a drawer pulled along the arm
                // from a near start runs out of arm), or something that does not give.
                let limits = kin.limits();
                let at_end =
                    |x: f64, r: svm_kinematics::Range| x <= r.min + 0.005 || x >= r.max - 0.005;
                if at_end(joints.arm, limits.arm) || at_end(joints.lift, limits.lift) {
                    self.fail("opening stalled at the arm's or the lift's joint limit");
                } else {
                    self.fail(&format!(
                        "opening stalled: the grasp could not follow its path for {} s",
                        self.params.opening.stall_timeout_s
                    ));
                }
            }
            OpeningStep::Slipped => {
                self.fail("opening lost the grasp: the gripper closed on nothing")
            }
        }
    }

    fn finish(&self, mut out: StepOutput) -> StepOutput {
        if matches!(self.step, Step::Done | Step::Failed) {
            out.velocity = [0.0; SERVO_DOFS + 1];
            out.phase = if self.step == Step::Done {
                TaskPhase::Done
            } else {
                TaskPhase::Failed
            };
            out.reason = self.reason.clone();
        }
        out
    }
}

/// What one control period of [`Task::step`] knows, handed to each step's method.
#[derive(Clone, Copy)]
struct Period<'a> {
    now_ns: u64,
    kin: &'a StretchKinematics,
    joints: &'a StretchJoints,
    /// The robot felt a contact this period.
    contact: bool,
    dt: f64,
    tool: ToolPoint,
    /// The tool point in odom.
    tool_now: Point3<f64>,
    /// The newest target and its capture stamp…
    target: Option<(Point3<f64>, u64)>,
    /// …and the same while it is fresh enough to act on (always, open loop).
    fresh_target: Option<(Point3<f64>, u64)>,
}

/// The vector from the right fingertip to the left one (odom): the closing direction, and
/// The wrist's yaw and pitch (rad) nearest to pointing the grasp centre's x axis along `into`
/// (odom, unit) from `joints`, within their limits.
fn wrist_pointing_along(
    kin: &StretchKinematics,
    joints: &StretchJoints,
    into: Vector3<f64>,
) -> Option<[f64; 2]> {
    // Gauss-Newton steps, the finite difference (rad) and the pseudo-inverse's tolerance.
    const STEPS: usize = 12;
    const H: f64 = 1e-5;
    const PINV_EPS: f64 = 1e-9;
    let pointing = |j: &StretchJoints| gripper_pointing(kin, j);
    let limits = kin.limits();
    let (yaw_range, pitch_range) = (limits.wrist_yaw, limits.wrist_pitch);
    // Gauss-Newton on the pointing axis over the two joints (a few steps converge: the
    // pointing is smooth in both, and the clamp keeps each step reachable).
    let mut j = *joints;
    for _ in 0..STEPS {
        let now = pointing(&j);
        let by_yaw = (pointing(&StretchJoints {
            wrist_yaw: j.wrist_yaw + H,
            ..j
        }) - now)
            / H;
        let by_pitch = (pointing(&StretchJoints {
            wrist_pitch: j.wrist_pitch + H,
            ..j
        }) - now)
            / H;
        let jacobian = nalgebra::Matrix3x2::from_columns(&[by_yaw, by_pitch]);
        let step = jacobian.pseudo_inverse(PINV_EPS).ok()? * (into - now);
        j.wrist_yaw = yaw_range.clamp(j.wrist_yaw + step[0]);
        j.wrist_pitch = pitch_range.clamp(j.wrist_pitch + step[1]);
    }
    Some([j.wrist_yaw, j.wrist_pitch])
}

/// (beyond its closed length) how wide the gripper is open.
fn fingertip_span(kin: &StretchKinematics, joints: &StretchJoints) -> Vector3<f64> {
    let at = |link| kin.odom_from_link(joints, link).translation.vector;
    at(kin.links.fingertip_left) - at(kin.links.fingertip_right)
}

/// Zeroes joints that would leave their limits (the robot clamps again).
pub fn limit_command(
    kin: &StretchKinematics,
    joints: &StretchJoints,
    velocity: &mut [f64; SERVO_DOFS + 1],
    dt: f64,
) {
    let mut v: [f64; SERVO_DOFS] = std::array::from_fn(|i| velocity[i]);
    clamp_to_joint_limits(kin, joints, &mut v, dt);
    velocity[..SERVO_DOFS].copy_from_slice(&v);
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_types::Interaction;

    /// Lift and arm part-way out: every joint free to move either way.
    fn within_reach() -> StretchJoints {
        StretchJoints {
            lift: 0.6,
            arm: 0.2,
            ..StretchJoints::default()
        }
    }

    /// Goal 1: a grasp.
    fn grasp_goal() -> TaskGoal {
        TaskGoal {
            goal_id: 1,
            interaction: Interaction::Grasp.code(),
            ..TaskGoal::default()
        }
    }

    /// A task with a grasp goal that has seen one valid target at (1, 0, 0.8) with `seen`'s
    /// normal, axis and size.
    fn grasping_seen(k: &StretchKinematics, j: &StretchJoints, seen: PointTarget) -> Task {
        let mut task = without_look_around();
        task.set_goal(&grasp_goal(), 0, k, j);
        task.on_target(&PointTarget {
            goal_id: 1,
            capture_ns: 1,
            status: TargetStatus::Valid.code(),
            point_odom: [1.0, 0.0, 0.8],
            ..seen
        });
        task
    }

    /// A valid target of goal 1 ([`grasp_goal`]) at `p`, captured at `now`.
    fn goal_1_target(now: u64, p: &Point3<f64>) -> PointTarget {
        PointTarget {
            goal_id: 1,
            ..goal_4_target(now, p, PointTarget::default())
        }
    }

    /// Goal 4's valid target at `p`, captured at `now`, with `seen`'s normal, axis and size.
    fn goal_4_target(now: u64, p: &Point3<f64>, seen: PointTarget) -> PointTarget {
        PointTarget {
            goal_id: 4,
            capture_ns: now,
            status: TargetStatus::Valid.code(),
            point_odom: p.coords.into(),
            ..seen
        }
    }

    /// The joints of an ideal robot after `dt` seconds of the task's command.
    fn moved_by(j: &StretchJoints, out: &StepOutput, dt: f64) -> StretchJoints {
        let delta: [f64; SERVO_DOFS] = std::array::from_fn(|d| out.velocity[d] * dt);
        let mut moved = StretchKinematics::step(j, &delta);
        moved.gripper += out.velocity[SERVO_DOFS] * dt;
        moved
    }

    /// A task whose look-around has zero amplitude (it ends after one period per waypoint).
    fn without_look_around() -> Task {
        Task::new(
            TaskParams {
                look_around_m: 0.0,
                ..TaskParams::default()
            },
            PbvsParams::default(),
        )
    }

    fn kin() -> StretchKinematics {
        match StretchKinematics::load_default() {
            Ok(k) => k,
            Err(e) => panic!("{e}"),
        }
    }

    #[test]
    fn a_measured_gripper_correction_moves_the_tool_where_the_camera_sees_it() {
        let k = kin();
        let j = within_reach();
        let t = Vector3::new(0.004, -0.003, 0.002);
        let corrected = PointTarget {
            goal_id: 1,
            capture_ns: 1_000_000,
            status: TargetStatus::Valid.code(),
            point_odom: [1.0, 0.0, 0.8],
            gripper_correction: shm_types::GripperCorrection {
                translation_m: t.into(),
                frames: 7,
                ..shm_types::GripperCorrection::default()
            },
            ..PointTarget::default()
        };
        let camera = k.odom_from_link(&j, k.links.camera);
        for interaction in [Interaction::Grasp, Interaction::Push] {
            let mut task = without_look_around();
            let goal = TaskGoal {
                interaction: interaction.code(),
                ..grasp_goal()
            };
            task.set_goal(&goal, 0, &k, &j);
            let at = |task: &Task| {
                let tool = task.tool(&k, &j);
                k.odom_from_link(&j, tool.link) * tool.point
            };
            let nominal = at(&task);
            task.on_target(&PointTarget {
                goal_id: 2,
                ..corrected
            });
            assert_eq!(at(&task), nominal, "another goal's correction is ignored");
            task.on_target(&corrected);
            let moved = at(&task) - nominal;
            assert!(
                (moved - camera.rotation * t).norm() < 1e-9,
                "{interaction:?}: moved {moved:?}"
            );
            task.set_goal(&TaskGoal { goal_id: 3, ..goal }, 0, &k, &j);
            assert_eq!(at(&task), nominal, "a new goal starts from the URDF's tool");
        }
    }

    #[test]
    fn an_oblique_grasp_closes_on_the_targets_axis() {
        let k = kin();
        let j = within_reach();
        // A knob 2.6 cm across on a door facing +x, approached 58° off its normal (MuJoCo
        // oracle seed 24018's, the arm too far out to square the gripper).
        let normal = Vector3::x();
        let task = grasping_seen(
            &k,
            &j,
            PointTarget {
                normal_odom: normal.into(),
                size_m: [0.026, 0.026],
                ..PointTarget::default()
            },
        );
        let front = Point3::new(1.0, 0.0, 0.8);
        let oblique = Vector3::new(58f64.to_radians().cos(), 58f64.to_radians().sin(), 0.0);
        let goal = task.grasp_goal_along(&front, oblique);
        let behind = (front - goal).dot(&normal);
        let off_axis = ((goal - front) + normal * behind).norm();
        assert!(
            off_axis < 1e-9,
            "the grasp centre {off_axis:.4} m off the knob's axis"
        );
        let depth = task
            .params
            .grasp_depth_m
            .max(0.013 + task.params.grasp_past_radius_m);
        assert!(
            (behind - depth).abs() < 1e-9,
            "{behind:.4} m behind the front"
        );
        // With no surface known, the grasp goes in along the approach.
        let unknown = grasping_seen(&k, &j, PointTarget::default());
        let along = unknown.grasp_goal_along(&front, oblique);
        let expected = front - oblique * unknown.params.grasp_depth_m;
        assert!((along - expected).norm() < 1e-9, "{along:?}");
    }

    #[test]
    fn a_round_knob_on_an_oblique_door_is_rolled_to_close_along_the_door() {
        let k = kin();
        let j = StretchJoints {
            gripper: 0.3,
            ..within_reach()
        };
        let closing = fingertip_span(&k, &j).normalize();
        let pointing = k.odom_from_link(&j, k.links.grasp_center).rotation * Vector3::x();
        let with_normal = |normal: Vector3<f64>| {
            let task = grasping_seen(
                &k,
                &j,
                PointTarget {
                    normal_odom: normal.normalize().into(),
                    ..PointTarget::default()
                },
            );
            task.roll_goal(&k, &j)
        };
        // The door turned towards the closing direction: one fingertip would lead by
        // 0.3 / √1.09 of the opening. Rolled, the fingers close along the door.
        let roll = with_normal(-pointing + 0.3 * closing).expect("a roll");
        let rolled = fingertip_span(
            &k,
            &StretchJoints {
                wrist_roll: roll,
                ..j
            },
        )
        .normalize();
        let n = (-pointing + 0.3 * closing).normalize();
        assert!(
            rolled.dot(&n).abs() < 1e-3,
            "closing · normal = {}",
            rolled.dot(&n)
        );
        // Facing the door, or nearly: no roll.
        assert_eq!(with_normal(-pointing), None);
        assert_eq!(with_normal(-pointing + 0.05 * closing), None);
    }

    #[test]
    fn a_round_knob_seen_obliquely_is_squared_to_its_door() {
        let k = kin();
        let j = StretchJoints {
            wrist_pitch: -0.6,
            wrist_yaw: 0.4,
            ..within_reach()
        };
        let pointing = k.odom_from_link(&j, k.links.grasp_center).rotation * Vector3::x();
        // The door faces the gripper 40° and 20° off its pointing: the knob is seen from
        // above and beside, as from a start that looks down at it.
        let turned = UnitQuaternion::from_scaled_axis(Vector3::z() * 40f64.to_radians())
            * UnitQuaternion::from_scaled_axis(Vector3::x() * 20f64.to_radians());
        let square_for = |normal: Vector3<f64>, axis: [f64; 3], size_m: [f64; 2]| {
            let task = grasping_seen(
                &k,
                &j,
                PointTarget {
                    normal_odom: normal.normalize().into(),
                    axis_odom: axis,
                    size_m,
                    ..PointTarget::default()
                },
            );
            task.square_goal(&k, &j)
        };
        let knob = [0.04, 0.04];
        let normal = -(turned * pointing);
        let Some([yaw, pitch]) = square_for(normal, [0.0; 3], knob) else {
            panic!("no squaring for a knob 40° off")
        };
        let squared = StretchJoints {
            wrist_yaw: yaw,
            wrist_pitch: pitch,
            ..j
        };
        let now = k.odom_from_link(&squared, k.links.grasp_center).rotation * Vector3::x();
        assert!(
            now.angle(&-normal) < 1e-3,
            "{}° off the normal",
            now.angle(&-normal).to_degrees()
        );
        // A bar is squared too (then rolled across its axis); nearly facing the door, or a
        // target of unknown size and no axis (a tracked point): not.
        assert!(square_for(normal, [0.0, 0.0, 1.0], [0.0; 2]).is_some());
        let near = UnitQuaternion::from_scaled_axis(Vector3::z() * 10f64.to_radians());
        assert_eq!(square_for(-(near * pointing), [0.0; 3], knob), None);
        assert_eq!(square_for(normal, [0.0; 3], [0.0; 2]), None);
    }

    #[test]
    fn a_new_goal_takes_nothing_from_the_previous_one() {
        // The previous episode's grasp went in along a door 50° off; the next goal's approach
        // comes from its own first target, not from that one.
        let k = kin();
        let j = within_reach();
        let mut task = grasping_seen(&k, &j, PointTarget::default());
        let turned = UnitQuaternion::from_scaled_axis(Vector3::z() * 50f64.to_radians());
        task.approach = turned * Vector3::x();
        task.square_pointing = Some(-task.approach);
        task.committed = true;
        let next = TaskGoal {
            goal_id: 2,
            ..grasp_goal()
        };
        task.set_goal(&next, 5, &k, &j);
        assert_eq!(task.goal_id(), 2);
        assert_eq!(
            task.approach,
            Vector3::zeros(),
            "the approach is drawn afresh"
        );
        assert_eq!(task.square_pointing, None);
        assert!(!task.committed);
        assert_eq!(task.started_ns, 5);
    }

    #[test]
    fn a_squaring_the_arm_cannot_reach_turns_part_of_the_way() {
        // A knob 6 cm ahead of the grasp centre on a door 50° off the gripper's pointing:
        // turned into the door, the gripper reaches less far along the arm. With the arm
        // retracted the whole turn is made; 14 cm short of its limit, part of it (the knob
        // is 6 cm and the grasp's depth ahead).
        let k = kin();
        let turn = UnitQuaternion::from_scaled_axis(Vector3::z() * 50f64.to_radians());
        let pointing_at =
            |j: &StretchJoints| k.odom_from_link(j, k.links.grasp_center).rotation * Vector3::x();
        let squared_off_normal = |arm: f64| {
            let j = StretchJoints {
                arm,
                ..within_reach()
            };
            let pointing = pointing_at(&j);
            let centre = k.odom_from_link(&j, k.links.grasp_center) * Point3::origin();
            let normal = -(turn * pointing);
            let mut task = without_look_around();
            task.set_goal(&grasp_goal(), 0, &k, &j);
            task.on_target(&PointTarget {
                goal_id: 1,
                capture_ns: 1,
                status: TargetStatus::Valid.code(),
                point_odom: (centre + pointing * 0.06).coords.into(),
                normal_odom: normal.into(),
                size_m: [0.04, 0.04],
                ..PointTarget::default()
            });
            let Some([wrist_yaw, wrist_pitch]) = task.square_goal(&k, &j) else {
                panic!("no squaring with the arm at {arm} m")
            };
            let squared = StretchJoints {
                wrist_yaw,
                wrist_pitch,
                ..j
            };
            assert!(task.arm_reaches(&k, &j, [wrist_yaw, wrist_pitch]));
            pointing_at(&squared).angle(&-normal).to_degrees()
        };
        let retracted = squared_off_normal(0.1);
        assert!(retracted < 0.1, "{retracted}° off the normal");
        let short = squared_off_normal(k.limits().arm.max - 0.14);
        assert!((5.0..45.0).contains(&short), "{short}° off the normal");
    }

    #[test]
    fn a_squared_grasp_lines_up_on_the_normal_before_it_goes_in() {
        // A knob on a door 70° off the camera's line (a stance beside a left-hinged door):
        // the standoff the servo settles at lies on the camera's line, far aside of the
        // normal's. The move onto the normal's line outlasts the preparation's time limit,
        // and the approach waits for it instead of going in diagonally.
        let k = kin();
        let (mut task, mut j, p) = grasp_from_rest(&k);
        task.params.prepare_timeout_s = 0.3;
        let camera = k.odom_from_link(&j, k.links.camera).translation.vector;
        let towards_camera = Vector3::new(camera.x - p.x, camera.y - p.y, 0.0).normalize();
        let normal =
            UnitQuaternion::from_scaled_axis(Vector3::z() * 70f64.to_radians()) * towards_camera;
        let seen = PointTarget {
            normal_odom: normal.into(),
            size_m: [0.03, 0.03],
            ..PointTarget::default()
        };
        let mut squared = false;
        for i in 1..3000u64 {
            let now = i * 10_000_000;
            task.on_target(&goal_4_target(now, &p, seen));
            let out = task.step(now, &k, &j, false, 0.01);
            squared |= task.square_pointing.is_some();
            if matches!(task.step, Step::Grasp { .. }) {
                let centre = k.odom_from_link(&j, k.links.grasp_center) * Point3::origin();
                let off = centre - p;
                let aside = (off - task.approach * off.dot(&task.approach)).norm();
                assert!(squared, "the grasp was not squared");
                assert!(aside < 0.01, "the approach begins {aside} m off its line");
                return;
            }
            assert!(out.phase != TaskPhase::Failed, "{out:?}");
            j = moved_by(&j, &out, 0.01);
        }
        panic!("the grasp never began: {:?}", task.step);
    }

    #[test]
    fn a_grasp_stopped_by_a_contact_backs_off_before_it_closes() {
        let k = kin();
        let (mut task, mut j, p) = grasp_from_rest(&k);
        let mut touched_at = None;
        for i in 1..3000u64 {
            let now = i * 10_000_000;
            task.on_target(&goal_4_target(now, &p, PointTarget::default()));
            let centre = k.odom_from_link(&j, k.links.grasp_center) * Point3::origin();
            // A door 1 cm short of the grasp's depth: felt once the grasp centre is there.
            let approaching = approaching(&task);
            let contact = approaching && (centre - p).dot(&task.approach) < -0.01;
            if contact {
                touched_at.get_or_insert(centre);
            }
            let out = task.step(now, &k, &j, contact, 0.01);
            if let Step::Grasp {
                closing_since: Some(_),
            } = task.step
            {
                let Some(touched) = touched_at else {
                    panic!("closed without the contact")
                };
                let back = (centre - touched).dot(&task.approach);
                assert!(
                    (back - task.params.grasp_backoff_m).abs() < 0.003,
                    "closed {back} m back from the contact"
                );
                return;
            }
            assert!(out.phase != TaskPhase::Failed, "{out:?}");
            j = moved_by(&j, &out, 0.01);
        }
        panic!("the grasp never began to close: {:?}", task.step);
    }

    #[test]
    fn a_grasp_held_back_off_the_axis_centres_before_it_closes() {
        let k = kin();
        let (mut task, mut j, mut p) = grasp_from_rest(&k);
        // Followed to the end, as the oracle's truth is (a committed estimate holds).
        if let Some(goal) = task.goal.as_mut() {
            goal.flags |= GOAL_FLAG_ORACLE;
        }
        let aside_of = |task: &Task, j: &StretchJoints, p: &Point3<f64>| {
            let off = k.odom_from_link(j, k.links.grasp_center) * Point3::origin() - p;
            (off - task.approach * off.dot(&task.approach)).norm()
        };
        let mut held_aside = None;
        let mut sprung_back = false;
        for i in 1..3000u64 {
            let now = i * 10_000_000;
            task.on_target(&goal_4_target(now, &p, PointTarget::default()));
            let centre = k.odom_from_link(&j, k.links.grasp_center) * Point3::origin();
            let approaching = approaching(&task);
            // Fingertips on a door 1 cm behind the front, too light to be felt: the grasp
            // centre stops there, pushed 6 mm off the axis, and goes no further.
            if approaching && held_aside.is_none() && (centre - p).dot(&task.approach) < -0.01 {
                j.lift += 0.006;
                held_aside = Some(aside_of(&task, &j, &p));
            }
            // Released, the wrist springs back: the target moves 4 mm in the servo's belief.
            if matches!(task.step, Step::BackOff { .. }) && !sprung_back {
                sprung_back = true;
                p += task.approach.cross(&Vector3::z()).normalize() * 0.004;
            }
            let out = task.step(now, &k, &j, false, 0.01);
            assert!(out.phase != TaskPhase::Failed, "{out:?}");
            match task.step {
                Step::Grasp {
                    closing_since: Some(_),
                } => {
                    let Some(before) = held_aside else {
                        panic!("closed before it was held back")
                    };
                    let after = aside_of(&task, &j, &p);
                    assert!(sprung_back, "closed without backing off");
                    assert!(before > 0.004, "held only {before} m off the axis");
                    assert!(
                        after < 0.002,
                        "closed {after} m off the axis ({before} m held)"
                    );
                    return;
                }
                Step::Grasp {
                    closing_since: None,
                } if held_aside.is_some() => {}
                _ => j = moved_by(&j, &out, 0.01),
            }
        }
        panic!("the grasp never began to close: {:?}", task.step);
    }

    #[test]
    fn a_stale_target_gives_a_zero_command() {
        let k = kin();
        let mut task = without_look_around();
        let j = within_reach();
        let goal = grasp_goal();
        task.set_goal(&goal, 0, &k, &j);
        let p = k.odom_from_link(&j, k.links.camera) * Point3::new(0.0, 0.0, 0.3);
        let target = PointTarget {
            goal_id: 1,
            capture_ns: 1_000_000,
            status: TargetStatus::Valid.code(),
            point_odom: p.coords.into(),
            ..PointTarget::default()
        };
        task.on_target(&target);
        // Finish the (zero-amplitude) look-around, then servo with a fresh target: it moves.
        let mut out = task.step(10_000_000, &k, &j, false, 0.01);
        for i in 0..6 {
            out = task.step(20_000_000 + i * 10_000_000, &k, &j, false, 0.01);
        }
        assert_eq!(out.phase, TaskPhase::Servo);
        assert!(out.velocity.iter().any(|v| v.abs() > 1e-4), "{out:?}");
        // 0.6 s later without a new target: hold with zero velocity.
        let out = task.step(700_000_000, &k, &j, false, 0.01);
        assert!(
            out.holding && out.velocity.iter().all(|&v| v == 0.0),
            "{out:?}"
        );
        // A fresh target resumes the motion.
        task.on_target(&PointTarget {
            capture_ns: 690_000_000,
            ..target
        });
        let out = task.step(700_000_000, &k, &j, false, 0.01);
        assert!(!out.holding && out.velocity.iter().any(|v| v.abs() > 1e-4));
    }

    #[test]
    fn a_settle_goes_on_through_holds_on_a_stale_target() {
        // A loaded machine: every target arrives close to the age limit, so the servo holds
        // between targets. The tool at the standoff from the target settles all the same.
        let k = kin();
        let mut task = without_look_around();
        let j = within_reach();
        let goal = grasp_goal();
        task.set_goal(&goal, 0, &k, &j);
        let tool = task.tool(&k, &j);
        let tool_now = k.odom_from_link(&j, tool.link) * tool.point;
        let camera = k.odom_from_link(&j, k.links.camera).translation.vector;
        let back = camera - tool_now.coords;
        let approach = Vector3::new(back.x, back.y, 0.0).normalize();
        // The target one standoff in front of the tool, along the approach the servo takes.
        let p = tool_now - approach * task.params.grasp_standoff_m;
        let ms = 1_000_000u64;
        let target = |capture_ns| goal_1_target(capture_ns, &p);
        // Through the (zero-amplitude) look-around; the settle starts on a fresh target.
        task.on_target(&target(ms));
        for i in 1..=8 {
            task.step(i * 10 * ms, &k, &j, false, 0.01);
        }
        let out = task.step(100 * ms, &k, &j, false, 0.01);
        assert!(
            out.phase == TaskPhase::Servo && out.error_m < 0.004,
            "{out:?}"
        );
        // Stale: the robot is held.
        let out = task.step(650 * ms, &k, &j, false, 0.01);
        assert!(out.holding, "{out:?}");
        // The next target, fresh for a moment, finds the settle over: the grasp begins.
        task.on_target(&target(300 * ms));
        task.step(700 * ms, &k, &j, false, 0.01);
        let out = task.step(710 * ms, &k, &j, false, 0.01);
        assert_eq!(out.phase, TaskPhase::Primitive, "{out:?}");
    }

    #[test]
    fn a_silent_perception_holds_longer_than_a_lost_track() {
        let k = kin();
        let params = TaskParams {
            look_around_m: 0.0,
            ..TaskParams::default()
        };
        let j = within_reach();
        let goal = grasp_goal();
        let p = k.odom_from_link(&j, k.links.camera) * Point3::new(0.0, 0.0, 0.3);
        let valid = goal_1_target(1_000_000, &p);
        let s = 1_000_000_000u64;
        // No target at all for 5 s (a stage being restarted): holding, not failed.
        // Through the (zero-amplitude) look-around into the servo phase.
        let into_servo = |task: &mut Task| {
            task.set_goal(&goal, 0, &k, &j);
            task.on_target(&valid);
            for i in 0..8 {
                task.step(10_000_000 + i * 10_000_000, &k, &j, false, 0.01);
            }
        };
        let mut silent = Task::new(params, PbvsParams::default());
        into_servo(&mut silent);
        let out = silent.step(5 * s, &k, &j, false, 0.01);
        assert!(out.holding && out.phase == TaskPhase::Servo, "{out:?}");
        // ... until the stall timeout.
        let out = silent.step(13 * s, &k, &j, false, 0.01);
        assert_eq!(out.phase, TaskPhase::Failed, "{out:?}");
        assert!(out.reason.contains("stalled"), "{out:?}");
        // Targets arriving, but lost, for over 3 s: the track is lost.
        let mut lost = Task::new(params, PbvsParams::default());
        into_servo(&mut lost);
        lost.on_target(&PointTarget {
            capture_ns: 4 * s,
            status: TargetStatus::Lost.code(),
            ..valid
        });
        let out = lost.step(4 * s + 1000, &k, &j, false, 0.01);
        assert_eq!(out.phase, TaskPhase::Failed, "{out:?}");
        assert!(out.reason.contains("track lost"), "{out:?}");
    }

    #[test]
    fn a_target_of_the_click_frame_older_than_the_goal_is_no_lost_track() {
        let k = kin();
        let j = within_reach();
        let s = 1_000_000_000u64;
        let mut task = Task::new(TaskParams::default(), PbvsParams::default());
        // The goal reaches the servo 10 s in; the tracker's first target is of the click's
        // frame, captured 4 s before that (a loaded machine), then the newer frames follow.
        task.set_goal(&grasp_goal(), 10 * s, &k, &j);
        let p = k.odom_from_link(&j, k.links.camera) * Point3::new(0.0, 0.0, 0.3);
        let valid = |capture_ns| goal_1_target(capture_ns, &p);
        task.on_target(&valid(6 * s));
        task.on_target(&PointTarget {
            capture_ns: 10 * s,
            status: TargetStatus::Lost.code(),
            ..valid(0)
        });
        let out = task.step(10 * s + 200_000_000, &k, &j, false, 0.01);
        assert_eq!(out.phase, TaskPhase::LookAround, "{out:?}");
        // Lost for longer than the lost timeout after the goal began: now it is lost.
        task.on_target(&PointTarget {
            capture_ns: 13 * s + 500_000_000,
            status: TargetStatus::Lost.code(),
            ..valid(0)
        });
        let out = task.step(13 * s + 600_000_000, &k, &j, false, 0.01);
        assert!(out.reason.contains("track lost"), "{out:?}");
    }

    #[test]
    fn open_loop_keeps_the_first_estimate() {
        let k = kin();
        let mut task = Task::new(TaskParams::default(), PbvsParams::default());
        let j = within_reach();
        let goal = TaskGoal {
            goal_id: 3,
            interaction: Interaction::Push.code(),
            flags: GOAL_FLAG_OPEN_LOOP,
            ..TaskGoal::default()
        };
        task.set_goal(&goal, 0, &k, &j);
        let first = PointTarget {
            goal_id: 3,
            capture_ns: 1,
            status: TargetStatus::Valid.code(),
            point_odom: [1.0, 2.0, 3.0],
            ..PointTarget::default()
        };
        task.on_target(&first);
        task.on_target(&PointTarget {
            point_odom: [9.0, 9.0, 9.0],
            capture_ns: 2,
            ..first
        });
        assert_eq!(
            task.target.map(|(p, _)| p),
            Some(Point3::new(1.0, 2.0, 3.0))
        );
    }

    #[test]
    fn a_committed_task_keeps_its_estimate_but_an_oracle_follows_the_truth() {
        let k = kin();
        let j = within_reach();
        for (flags, follows) in [(0, false), (GOAL_FLAG_ORACLE, true)] {
            let mut task = Task::new(TaskParams::default(), PbvsParams::default());
            let goal = TaskGoal {
                goal_id: 4,
                interaction: Interaction::Grasp.code(),
                flags,
                ..TaskGoal::default()
            };
            task.set_goal(&goal, 0, &k, &j);
            let first = PointTarget {
                goal_id: 4,
                capture_ns: 1,
                status: TargetStatus::Valid.code(),
                point_odom: [1.0, 2.0, 3.0],
                ..PointTarget::default()
            };
            task.on_target(&first);
            // The primitive began.
            task.committed = true;
            task.on_target(&PointTarget {
                point_odom: [1.0, 2.0, 3.01],
                capture_ns: 2,
                ..first
            });
            let want = if follows { 3.01 } else { 3.0 };
            assert_eq!(task.target.map(|(p, _)| p.z), Some(want), "flags {flags}");
        }
    }

    #[test]
    fn a_target_hidden_far_from_the_goal_is_taken_again_once_seen_but_one_hidden_near_it_commits() {
        let k = kin();
        let j = within_reach();
        let goal = TaskGoal {
            goal_id: 5,
            interaction: Interaction::Push.code(),
            ..TaskGoal::default()
        };
        let seen = |capture_ns: u64, x: f64| PointTarget {
            goal_id: 5,
            capture_ns,
            status: TargetStatus::Valid.code(),
            point_odom: [x, 2.0, 3.0],
            ..PointTarget::default()
        };
        let hidden = |capture_ns: u64| PointTarget {
            goal_id: 5,
            capture_ns,
            status: TargetStatus::Occluded.code(),
            ..PointTarget::default()
        };
        for (servo_error_m, committed) in [(0.2, false), (0.01, true)] {
            let mut task = Task::new(TaskParams::default(), PbvsParams::default());
            task.set_goal(&goal, 0, &k, &j);
            task.on_target(&seen(1, 1.0));
            task.servo_error_m = servo_error_m;
            task.on_target(&hidden(2));
            assert_eq!(task.committed, committed, "{servo_error_m} m from the goal");
            // Kept fresh while hidden: the object is static in odom.
            assert_eq!(task.target.map(|(_, stamp)| stamp), Some(2));
            task.on_target(&seen(3, 1.5));
            let want = if committed { 1.0 } else { 1.5 };
            assert_eq!(task.target.map(|(p, _)| p.x), Some(want));
        }
    }

    /// The grasp's approach is under way: not yet closing.
    fn approaching(task: &Task) -> bool {
        matches!(
            task.step,
            Step::Grasp {
                closing_since: None
            }
        )
    }

    /// Goal 4, a grasp, set on a task at rest with the arm out and the lift up; returns the
    /// task, the joints and a target 25 cm ahead of the camera.
    fn grasp_from_rest(k: &StretchKinematics) -> (Task, StretchJoints, Point3<f64>) {
        let mut task = without_look_around();
        let j = StretchJoints {
            lift: 0.7,
            arm: 0.15,
            ..StretchJoints::default()
        };
        let goal = TaskGoal {
            goal_id: 4,
            interaction: Interaction::Grasp.code(),
            ..TaskGoal::default()
        };
        task.set_goal(&goal, 0, k, &j);
        let p = k.odom_from_link(&j, k.links.camera) * Point3::new(0.02, 0.01, 0.25);
        (task, j, p)
    }

    /// Runs a grasp on an ideal robot (the commanded velocities integrated) until the gripper
    /// starts closing; returns the joints then and the grasp centre's largest distance from
    /// where the servo settled, while the wrist rolled.
    fn grasp_until_closing(axis: [f64; 3]) -> (StretchJoints, f64) {
        let k = kin();
        let (mut task, mut j, p) = grasp_from_rest(&k);
        let mut settled_at = None;
        let mut drift: f64 = 0.0;
        let seen = PointTarget {
            axis_odom: axis,
            ..PointTarget::default()
        };
        for i in 1..3000u64 {
            let now = i * 10_000_000;
            task.on_target(&goal_4_target(now, &p, seen));
            let out = task.step(now, &k, &j, false, 0.01);
            let centre = k.odom_from_link(&j, k.links.grasp_center) * Point3::origin();
            if let Step::Prepare { .. } = task.step {
                let at = *settled_at.get_or_insert(centre);
                drift = drift.max((centre - at).norm());
            }
            if matches!(
                task.step,
                Step::Grasp {
                    closing_since: Some(_)
                }
            ) {
                return (j, drift);
            }
            assert!(out.phase != TaskPhase::Failed, "{out:?}");
            j = moved_by(&j, &out, 0.01);
        }
        panic!("the grasp never began to close: {:?}", task.step);
    }

    /// Servoes a push on an ideal robot towards a button 3 cm above what the push tip
    /// reaches with the lift at its top; true when the servo settled (the push began).
    fn settles_above_the_lifts_reach(params: TaskParams) -> bool {
        let k = kin();
        let mut task = Task::new(params, PbvsParams::default());
        let mut j = StretchJoints {
            lift: 1.09,
            arm: 0.2,
            ..StretchJoints::default()
        };
        let goal = TaskGoal {
            goal_id: 7,
            interaction: Interaction::Push.code(),
            ..TaskGoal::default()
        };
        task.set_goal(&goal, 0, &k, &j);
        let top = StretchJoints { lift: 1.1, ..j };
        let [x, y, z] = task.params.push_tip_in_grasp;
        let tip_at_top = k.odom_from_link(&top, k.links.grasp_center) * Point3::new(x, y, z);
        // The arm reaches along -y: the button is in front of the tip, above it.
        let p = tip_at_top + Vector3::new(0.0, -task.params.push_standoff_m, 0.03);
        for i in 1..3000u64 {
            let now = i * 10_000_000;
            task.on_target(&PointTarget {
                goal_id: 7,
                capture_ns: now,
                status: TargetStatus::Valid.code(),
                point_odom: p.coords.into(),
                ..PointTarget::default()
            });
            let out = task.step(now, &k, &j, false, 0.01);
            if matches!(task.step, Step::Push { .. }) {
                return true;
            }
            assert!(out.phase != TaskPhase::Failed, "{out:?}");
            let delta: [f64; SERVO_DOFS] = std::array::from_fn(|d| out.velocity[d] * 0.01);
            j = StretchKinematics::step(&j, &delta);
        }
        false
    }

    #[test]
    fn a_button_above_the_lifts_reach_is_reached_by_pitching_the_wrist() {
        // The lift is held at its top, so only the wrist (and the pointing rows' absence near
        // the goal) can take the tool the last 3 cm. (In this start the pointing rows alone do
        // not hold the wrist back; on light-button seed 10002 they left the tool 9 mm short
        // and the servo never settled.)
        assert!(settles_above_the_lifts_reach(TaskParams::default()));
    }

    #[test]
    fn a_push_whose_retract_stops_short_still_ends() {
        let k = kin();
        let mut task = Task::new(TaskParams::default(), PbvsParams::default());
        let j = within_reach();
        task.goal = Some(TaskGoal {
            goal_id: 6,
            interaction: Interaction::Push.code(),
            ..TaskGoal::default()
        });
        task.target = Some((Point3::new(0.0, -0.6, 0.7), 0));
        task.approach = Vector3::y();
        task.committed = true;
        task.step = Step::Push { contact_at: None };
        // Contact, then a robot that does not move: the retract never gets within 3 mm.
        task.step(10_000_000, &k, &j, true, 0.01);
        assert!(matches!(
            task.step,
            Step::Push {
                contact_at: Some(_)
            }
        ));
        for i in 2..400u64 {
            task.step(i * 10_000_000, &k, &j, false, 0.01);
        }
        assert_eq!(task.step, Step::Done, "{}", task.reason);
    }

    #[test]
    fn a_look_around_waypoint_beyond_the_lift_is_given_up() {
        let k = kin();
        let mut task = Task::new(TaskParams::default(), PbvsParams::default());
        // The lift at its top and a robot that does not move (every joint that could reach
        // the first waypoint, 1.5 cm up, is held): the waypoint cannot be reached.
        let j = StretchJoints {
            lift: k.limits().lift.max,
            arm: 0.2,
            ..StretchJoints::default()
        };
        let goal = TaskGoal {
            goal_id: 5,
            interaction: Interaction::Push.code(),
            ..TaskGoal::default()
        };
        task.set_goal(&goal, 0, &k, &j);
        for i in 1..400u64 {
            task.step(i * 10_000_000, &k, &j, false, 0.01);
        }
        assert!(
            matches!(task.step, Step::LookAround { waypoint, .. } if waypoint >= 1),
            "still at the first waypoint after 4 s: {:?}",
            task.step
        );
    }

    #[test]
    fn the_gripper_opens_to_the_targets_width_plus_the_margins() {
        let k = kin();
        let j = StretchJoints::default();
        let gap = |task: &Task| {
            let j = StretchJoints {
                gripper: task.grasp_opening(&k, &j),
                ..j
            };
            let closed = StretchJoints {
                gripper: k.limits().gripper.min,
                ..j
            };
            fingertip_span(&k, &j).norm() - fingertip_span(&k, &closed).norm()
        };
        let mut task = Task::new(TaskParams::default(), PbvsParams::default());
        assert_eq!(
            task.grasp_opening(&k, &j),
            k.limits().gripper.max,
            "width unknown"
        );
        // A 4 cm knob: 4 + 2 · 2 cm.
        task.size_m = [0.04, 0.05];
        assert!((gap(&task) - 0.08).abs() < 1e-3, "{}", gap(&task));
        // A bar 1.6 cm thick (the wrist rolls across it): at least the 6 cm minimum.
        task.size_m = [0.15, 0.016];
        task.axis = Some(Vector3::x());
        assert!((gap(&task) - 0.06).abs() < 1e-3, "{}", gap(&task));
    }

    #[test]
    fn a_grasp_rolls_the_fingers_across_a_horizontal_bar() {
        let k = kin();
        let closing = |j: &StretchJoints| fingertip_span(&k, j).normalize();
        // The arm reaches along odom −y, so a horizontal bar facing it runs along odom x, the
        // direction the start's fingers close along.
        let (start, _) = grasp_until_closing([0.0; 3]);
        let bar = Vector3::new(1.0, 0.0, 0.0);
        assert!(closing(&start).dot(&bar).abs() > 0.9, "{}", closing(&start));
        let (j, drift) = grasp_until_closing(bar.into());
        assert!(
            closing(&j).dot(&bar).abs() < 0.1,
            "the fingers close along the bar: {}",
            closing(&j)
        );
        assert!((j.wrist_roll.abs() - std::f64::consts::FRAC_PI_2).abs() < 0.1);
        assert!(
            drift < 0.005,
            "the grasp centre moved {drift} m while rolling"
        );
        assert!(
            j.gripper >= k.limits().gripper.max - 0.03,
            "opened wide: {}",
            j.gripper
        );
        // A vertical bar needs no roll.
        let (j, _) = grasp_until_closing([0.0, 0.0, 1.0]);
        assert!(j.wrist_roll.abs() < 0.05, "{}", j.wrist_roll);
    }
}
