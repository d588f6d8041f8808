//! The task state machine: idle → look-around → servo → primitive → done, or failed with a
//! reason. It holds the latest target in odom and re-expresses it through the current
//! kinematics every control period, so the loop closes at the servo rate while perception is
//! slower; with the open-loop method it keeps the first estimate only.

use nalgebra::{Point3, Vector3};
use shm_types::{Interaction, PointTarget, TargetStatus, TaskGoal, TaskPhase, GOAL_FLAG_OPEN_LOOP};
use svm_kinematics::{StretchJoints, StretchKinematics, SERVO_DOFS};

use crate::pbvs::{clamp_to_joint_limits, servo_step, PbvsParams, ToolPoint};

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
    /// Push: speed (m/s) and how far past the observed surface to go before giving up (m).
    pub push_speed: f64,
    /// How far past the observed surface a push goes before giving up (m).
    pub push_beyond_m: f64,
    /// Retreat after the push (m).
    pub retract_m: f64,
    /// Grasp: how far behind the observed front face the grasp centre goes (m), unless a
    /// contact stops it first (then the gripper closes there). Deep enough that the
    /// fingertips close behind a mushroom knob's cap, not on its face.
    pub grasp_depth_m: f64,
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
            push_speed: 0.02,
            push_beyond_m: 0.03,
            retract_m: 0.03,
            grasp_depth_m: 0.025,
            close_speed: 0.6,
            gripper_closed_rad: -0.01,
            timeout_s: 60.0,
            command_validity_s: shm_types::control::COMMAND_VALIDITY_S,
            // The rigid push tool held by the closed SG3 reaches 6 cm past link_grasp_center.
            push_tip_in_grasp: [0.06, 0.0, 0.0],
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
    Grasp {
        closing_since: Option<u64>,
    },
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
    last_valid_ns: u64,
    /// Capture stamp of the newest target of this goal, valid or not.
    last_any_ns: u64,
    approach: Vector3<f64>,
    settled_since: Option<u64>,
    reason: String,
    /// The target is behind the gripper, or the primitive started: the last estimate is used
    /// until the end.
    committed: bool,
    /// The primitive's best distance to its goal so far and when it was reached: a primitive
    /// that stops making progress (a joint limit, a collision) fails instead of timing out.
    progress: (f64, u64),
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
            last_valid_ns: 0,
            last_any_ns: 0,
            approach: Vector3::zeros(),
            settled_since: None,
            reason: String::new(),
            committed: false,
            progress: (f64::INFINITY, 0),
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
        self.goal = Some(*goal);
        self.step = Step::LookAround {
            waypoint: 0,
            origin,
        };
        self.started_ns = now_ns;
        self.target = None;
        self.last_valid_ns = now_ns;
        self.last_any_ns = now_ns;
        self.settled_since = None;
        self.reason.clear();
        self.committed = false;
        self.progress = (f64::INFINITY, now_ns);
    }

    /// Takes a 3D target from the lifter.
    pub fn on_target(&mut self, t: &PointTarget) {
        if self.goal.is_none() || t.goal_id != self.goal_id() {
            return;
        }
        self.last_any_ns = self.last_any_ns.max(t.capture_ns);
        // The target went behind the gripper and could not be followed there: that is expected
        // at the end of an approach, so commit to the last estimate (the object is static in
        // odom) instead of holding; a lost or invalid target still holds the robot.
        if TargetStatus::try_from(t.status).ok() == Some(TargetStatus::Occluded)
            && t.point_odom == [0.0; 3]
        {
            if let Some((_, stamp)) = self.target.as_mut() {
                *stamp = t.capture_ns;
                self.last_valid_ns = t.capture_ns;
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
        if (self.open_loop() || self.committed) && self.target.is_some() {
            // Open loop: the first estimate only; keep it fresh so it is never stale.
            if let Some((_, stamp)) = self.target.as_mut() {
                *stamp = t.capture_ns;
            }
            self.last_valid_ns = t.capture_ns;
            return;
        }
        self.target = Some((Point3::from(t.point_odom), t.capture_ns));
        self.last_valid_ns = t.capture_ns;
    }

    fn tool(&self, kin: &StretchKinematics) -> ToolPoint {
        if self.push_task() {
            let [x, y, z] = self.params.push_tip_in_grasp;
            ToolPoint {
                link: kin.links.grasp_center,
                point: Point3::new(x, y, z),
            }
        } else {
            ToolPoint {
                link: kin.links.grasp_center,
                point: Point3::origin(),
            }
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
            Step::LookAround { .. } | Step::Servo | Step::Push { .. } | Step::Grasp { .. }
        ) && elapsed > self.params.timeout_s
        {
            self.fail("timeout");
        }
        let tool = self.tool(kin);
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

        match self.step {
            Step::Idle => {}
            Step::Done => out.phase = TaskPhase::Done,
            Step::Failed => out.phase = TaskPhase::Failed,
            Step::LookAround { waypoint, origin } => {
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
                    if e < 0.004 {
                        self.step = Step::LookAround {
                            waypoint: waypoint + 1,
                            origin,
                        };
                    }
                }
            }
            Step::Servo => {
                out.phase = TaskPhase::Servo;
                match fresh_target {
                    None => {
                        out.holding = true;
                        out.reason = "holding: target stale".into();
                        self.settled_since = None;
                    }
                    Some((p, _)) => {
                        if self.approach == Vector3::zeros() {
                            let camera = kin.odom_from_link(joints, kin.links.camera);
                            let back = camera.translation.vector - p.coords;
                            self.approach = Vector3::new(back.x, back.y, 0.0)
                                .try_normalize(1e-9)
                                .unwrap_or(Vector3::x());
                        }
                        let standoff = if self.push_task() {
                            self.params.push_standoff_m
                        } else {
                            self.params.grasp_standoff_m
                        };
                        let goal = p + self.approach * standoff;
                        let (v, e) =
                            servo_step(kin, &self.pbvs, joints, &tool, &goal, Some(&p), dt);
                        out.velocity[..SERVO_DOFS].copy_from_slice(&v);
                        out.error_m = e;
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
                                    Step::Grasp {
                                        closing_since: None,
                                    }
                                };
                            }
                        } else {
                            self.settled_since = None;
                        }
                    }
                }
            }
            Step::Push { contact_at } => {
                out.phase = TaskPhase::Primitive;
                let Some((p, _)) = target else {
                    self.fail("no target for the push");
                    return self.finish(out);
                };
                let slow = PbvsParams {
                    max_tool_speed: self.params.push_speed,
                    ..self.pbvs
                };
                match contact_at {
                    None if contact => {
                        self.step = Step::Push {
                            contact_at: Some(tool_now),
                        };
                    }
                    None => {
                        // Along the approach axis, through the surface, until contact.
                        let goal = p - self.approach * self.params.push_beyond_m;
                        let (v, e) = servo_step(kin, &slow, joints, &tool, &goal, None, dt);
                        out.velocity[..SERVO_DOFS].copy_from_slice(&v);
                        out.error_m = e;
                        if e < 0.002 {
                            self.fail("push found no contact");
                        } else if self.stalled(e, now_ns) {
                            self.fail("push blocked: no progress for 2 s (joint limit?)");
                        }
                    }
                    Some(at) => {
                        let goal = at + self.approach * self.params.retract_m;
                        let (v, e) = servo_step(kin, &slow, joints, &tool, &goal, None, dt);
                        out.velocity[..SERVO_DOFS].copy_from_slice(&v);
                        out.error_m = e;
                        if e < 0.003 {
                            self.step = Step::Done;
                            self.reason = "pushed and retracted".into();
                        }
                    }
                }
            }
            Step::Grasp { closing_since } => {
                out.phase = TaskPhase::Primitive;
                let Some((p, _)) = target else {
                    self.fail("no target for the grasp");
                    return self.finish(out);
                };
                match closing_since {
                    None => {
                        let goal = p - self.approach * self.params.grasp_depth_m;
                        let slow = PbvsParams {
                            max_tool_speed: 0.03,
                            ..self.pbvs
                        };
                        let (v, e) = servo_step(kin, &slow, joints, &tool, &goal, None, dt);
                        out.velocity[..SERVO_DOFS].copy_from_slice(&v);
                        out.error_m = e;
                        if e < 0.003 || contact {
                            self.step = Step::Grasp {
                                closing_since: Some(now_ns),
                            };
                        } else if self.stalled(e, now_ns) {
                            self.fail("grasp approach blocked: no progress for 2 s (joint limit?)");
                        }
                    }
                    Some(since) => {
                        out.velocity[SERVO_DOFS] = -self.params.close_speed;
                        let closing_for = (now_ns - since) as f64 * 1e-9;
                        // Closed, or blocked by the object (the gripper stops moving).
                        if joints.gripper <= self.params.gripper_closed_rad + 0.02
                            || (closing_for > 0.5 && contact)
                            || closing_for > 2.0
                        {
                            self.step = Step::Done;
                            self.reason = "gripper closed".into();
                        }
                    }
                }
            }
        }
        self.finish(out)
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

    fn kin() -> StretchKinematics {
        match StretchKinematics::load_default() {
            Ok(k) => k,
            Err(e) => panic!("{e}"),
        }
    }

    #[test]
    fn a_stale_target_gives_a_zero_command() {
        let k = kin();
        let mut task = Task::new(
            TaskParams {
                look_around_m: 0.0,
                ..TaskParams::default()
            },
            PbvsParams::default(),
        );
        let j = StretchJoints {
            lift: 0.6,
            arm: 0.2,
            ..StretchJoints::default()
        };
        let goal = TaskGoal {
            goal_id: 1,
            interaction: Interaction::Grasp.code(),
            ..TaskGoal::default()
        };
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
    fn a_silent_perception_holds_longer_than_a_lost_track() {
        let k = kin();
        let params = TaskParams {
            look_around_m: 0.0,
            ..TaskParams::default()
        };
        let j = StretchJoints {
            lift: 0.6,
            arm: 0.2,
            ..StretchJoints::default()
        };
        let goal = TaskGoal {
            goal_id: 1,
            interaction: Interaction::Grasp.code(),
            ..TaskGoal::default()
        };
        let p = k.odom_from_link(&j, k.links.camera) * Point3::new(0.0, 0.0, 0.3);
        let valid = PointTarget {
            goal_id: 1,
            capture_ns: 1_000_000,
            status: TargetStatus::Valid.code(),
            point_odom: p.coords.into(),
            ..PointTarget::default()
        };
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
    fn open_loop_keeps_the_first_estimate() {
        let k = kin();
        let mut task = Task::new(TaskParams::default(), PbvsParams::default());
        let j = StretchJoints {
            lift: 0.6,
            arm: 0.2,
            ..StretchJoints::default()
        };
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
}
