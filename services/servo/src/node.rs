//! The servo stage as a node: every control period it takes the newest robot state, goal
//! and 3D targets, steps the task state machine and whole-body PBVS, and sends one command
//! (valid for a short time, so the robot stops by itself if the servo does) and, every fifth
//! period or on a phase change, the task status.

use shm_types::{
    monotonic_ns, LatencyTrace, PointTarget, RobotCommand, RobotState, TaskGoal, TaskPhase,
    TaskStatus, Text64, ROBOT_FLAG_CONTACT,
};
use svm_kinematics::StretchKinematics;
use svm_stage::{Handled, Input, Never, Output, Stage, StageError, Wakes};

use crate::pbvs::PbvsParams;
use crate::task::{limit_command, Task, TaskParams};

/// The reason a restarted servo gives for the goal it will not resume.
pub const ABANDONED: &str = "servo restarted: goal abandoned, send it again";

/// What one control period sends.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ServoOutput {
    /// The command for the robot, if any.
    pub command: Option<RobotCommand>,
    /// The task status, if due.
    pub status: Option<TaskStatus>,
    /// The task state machine was stepped (a goal runs and a robot state is known).
    pub stepped: bool,
}

/// Targets kept while no robot state is known (the topic's own buffer holds as many).
const PENDING_POINTS: usize = 16;

/// The servo's state between control periods.
pub struct ServoNode {
    task: Task,
    params: TaskParams,
    kinematics: StretchKinematics,
    /// The control period (s).
    dt: f64,
    latest_state: Option<RobotState>,
    pending_goal: Option<TaskGoal>,
    pending_points: Vec<PointTarget>,
    last_phase: TaskPhase,
    holding: bool,
    ticks: u64,
    /// The trace of the newest target: each command carries the stamps of the frame it acts on.
    target_trace: LatencyTrace,
    /// When this servo started: a goal sent before belongs to a servo that died mid-task.
    started_ns: u64,
    abandoned_goal: u64,
}

impl ServoNode {
    /// A servo at `rate_hz` that started at `started_ns`.
    pub fn new(
        kinematics: StretchKinematics,
        params: TaskParams,
        pbvs: PbvsParams,
        rate_hz: f64,
        started_ns: u64,
    ) -> Self {
        Self {
            task: Task::new(params, pbvs),
            params,
            kinematics,
            dt: 1.0 / rate_hz,
            latest_state: None,
            pending_goal: None,
            pending_points: Vec::with_capacity(PENDING_POINTS),
            last_phase: TaskPhase::Idle,
            holding: false,
            ticks: 0,
            target_trace: LatencyTrace::default(),
            started_ns,
            abandoned_goal: 0,
        }
    }

    /// The newest robot state.
    pub fn on_state(&mut self, state: &RobotState) {
        self.latest_state = Some(*state);
    }

    /// A goal; it starts at the next control period that has a robot state.
    pub fn on_goal(&mut self, goal: &TaskGoal) {
        self.pending_goal = Some(*goal);
    }

    /// A 3D target from the lifter, taken at the next control period, after a goal that
    /// arrived with it (targets of another goal are ignored).
    pub fn on_point(&mut self, point: &PointTarget) {
        if self.pending_points.len() == PENDING_POINTS {
            self.pending_points.remove(0);
        }
        self.pending_points.push(*point);
    }

    /// The running goal (0: none).
    pub fn goal_id(&self) -> u64 {
        self.task.goal_id()
    }

    /// Control periods so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    fn command(&self, now: u64, goal_id: u64) -> RobotCommand {
        RobotCommand {
            stamp_ns: now,
            valid_until_ns: now + (self.params.command_validity_s * 1e9) as u64,
            goal_id,
            ..RobotCommand::default()
        }
    }

    /// Starts the pending goal, or abandons it: a goal sent before this process started
    /// belongs to a servo that died mid-task, and moving the robot again on it, from a fresh
    /// look-around and without anyone asking, is not safe — it is reported failed, with a
    /// zero command, and the robot stays still until a new goal comes.
    fn take_goal(&mut self, now: u64, state: &RobotState) -> Option<ServoOutput> {
        let goal = self.pending_goal.take()?;
        if goal.goal_id == self.task.goal_id() || goal.goal_id == self.abandoned_goal {
            return None;
        }
        if goal.goal_id != 0 && goal.stamp_ns < self.started_ns {
            self.abandoned_goal = goal.goal_id;
            tracing::warn!(
                goal = goal.goal_id,
                "the goal predates this servo (restarted): abandoned, holding the robot still"
            );
            return Some(ServoOutput {
                command: Some(self.command(now, goal.goal_id)),
                status: Some(TaskStatus {
                    goal_id: goal.goal_id,
                    stamp_ns: now,
                    phase: TaskPhase::Failed.code(),
                    remaining_error_m: f64::NAN,
                    reason: Text64::new(ABANDONED),
                    ..TaskStatus::default()
                }),
                stepped: false,
            });
        }
        tracing::info!(goal = goal.goal_id, "new goal");
        let joints = svm_state::joints(&state.position);
        self.task.set_goal(&goal, now, &self.kinematics, &joints);
        self.target_trace = LatencyTrace::default();
        None
    }

    /// One control period at `now`: the pending goal, then the pending targets, then one
    /// step of the task; what to send.
    pub fn on_tick(&mut self, now: u64) -> ServoOutput {
        self.ticks += 1;
        let Some(state) = self.latest_state else {
            return ServoOutput::default();
        };
        if let Some(abandoned) = self.take_goal(now, &state) {
            return abandoned;
        }
        for point in std::mem::take(&mut self.pending_points) {
            if point.goal_id == self.task.goal_id() {
                self.target_trace = point.trace;
            }
            self.task.on_target(&point);
        }
        if self.task.goal_id() == 0 {
            return ServoOutput::default();
        }
        let joints = svm_state::joints(&state.position);
        let contact = state.flags & ROBOT_FLAG_CONTACT != 0;
        let mut out = self
            .task
            .step(now, &self.kinematics, &joints, contact, self.dt);
        limit_command(&self.kinematics, &joints, &mut out.velocity, self.dt);
        if out.holding != self.holding {
            self.holding = out.holding;
            if self.holding {
                tracing::warn!("target stale: holding the robot still");
            } else {
                tracing::info!("fresh target: resuming");
            }
        }
        let mut sent = ServoOutput {
            stepped: true,
            ..ServoOutput::default()
        };
        let terminal = matches!(out.phase, TaskPhase::Done | TaskPhase::Failed);
        // A finished task sends one last command, then lets the deadline stop the robot.
        if !terminal || self.last_phase != out.phase {
            let mut command = self.command(now, self.task.goal_id());
            command.velocity = out.velocity;
            command.trace = self.target_trace;
            command.trace.commanded_ns = now;
            sent.command = Some(command);
        }
        if out.phase != self.last_phase || self.ticks.is_multiple_of(5) {
            if out.phase != self.last_phase {
                tracing::info!(phase = %out.phase, reason = %out.reason, "phase");
            }
            self.last_phase = out.phase;
            sent.status = Some(TaskStatus {
                goal_id: self.task.goal_id(),
                stamp_ns: now,
                phase: out.phase.code(),
                remaining_error_m: out.error_m,
                reason: Text64::new(&out.reason),
                ..TaskStatus::default()
            });
        }
        sent
    }
}

/// The servo's one interval.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ControlPeriod;

/// [`ServoNode`] on its ports: woken by its control period only, it reads its inputs then.
pub struct ServoStage {
    node: ServoNode,
    points: Input<PointTarget>,
    states: Input<RobotState>,
    goals: Input<TaskGoal>,
    commands: Output<RobotCommand>,
    status: Output<TaskStatus>,
}

impl ServoStage {
    /// Opens the servo's ports on `stage`; the control period of `period` wakes it.
    pub fn open(
        stage: &Stage,
        node: ServoNode,
        period: std::time::Duration,
    ) -> Result<(Self, Wakes<Never, ControlPeriod>), StageError> {
        let names = stage.names();
        let this = Self {
            node,
            points: stage.input(&names.lifter_point())?,
            states: stage.input(&names.robot_state())?,
            goals: stage.input(&names.task_goal())?,
            commands: stage.output(&names.robot_command())?,
            status: stage.output(&names.task_status())?,
        };
        Ok((this, Wakes::new().every(period, ControlPeriod)))
    }
}

impl svm_stage::Node for ServoStage {
    type Input = Never;
    type Tick = ControlPeriod;
    type Error = StageError;

    fn on_tick(&mut self, ControlPeriod: ControlPeriod) -> Result<Handled, StageError> {
        let now = monotonic_ns();
        if let Some(s) = self.states.latest()? {
            self.node.on_state(&s);
        }
        // The goal is read on every period, not on its own notification: a restarted servo
        // gets the current one from the topic's history, which comes without a notification.
        if let Some(g) = self.goals.latest()? {
            self.node.on_goal(&g);
        }
        self.points.drain(|p| self.node.on_point(p))?;
        let out = self.node.on_tick(now);
        if let Some(c) = &out.command {
            self.commands.send(c)?;
        }
        if let Some(s) = &out.status {
            self.status.send(s)?;
        }
        Ok(if out.stepped {
            Handled::one(self.node.ticks())
        } else {
            Handled::Idle
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_types::{Interaction, TargetStatus};

    const STARTED: u64 = 1_000_000_000;

    /// A servo that started at `STARTED` and has no robot state yet.
    fn servo_without_state() -> ServoNode {
        let kinematics = StretchKinematics::load_default().expect("the shipped URDF");
        ServoNode::new(
            kinematics,
            TaskParams::default(),
            PbvsParams::default(),
            100.0,
            STARTED,
        )
    }

    fn servo() -> ServoNode {
        let mut node = servo_without_state();
        let mut state = RobotState {
            stamp_ns: STARTED,
            ..RobotState::default()
        };
        state.position[3] = 0.8; // lift
        state.position[4] = 0.2; // arm
        node.on_state(&state);
        node
    }

    fn goal(goal_id: u64, stamp_ns: u64) -> TaskGoal {
        TaskGoal {
            goal_id,
            stamp_ns,
            interaction: Interaction::Push.code(),
            ..TaskGoal::default()
        }
    }

    fn phase(out: &ServoOutput) -> Option<TaskPhase> {
        out.status.and_then(|s| TaskPhase::try_from(s.phase).ok())
    }

    #[test]
    fn a_goal_from_before_the_servo_started_is_abandoned_and_the_robot_held() {
        let mut node = servo();
        node.on_goal(&goal(4, STARTED - 1));
        let out = node.on_tick(STARTED + 10_000_000);
        assert_eq!(phase(&out), Some(TaskPhase::Failed));
        assert_eq!(out.status.map(|s| s.reason), Some(Text64::new(ABANDONED)));
        let Some(command) = out.command else {
            panic!("a zero command holds the robot")
        };
        assert_eq!(command.velocity, [0.0; shm_types::COMMAND_JOINTS]);
        assert!(command.valid_until_ns > command.stamp_ns);
        assert_eq!(node.goal_id(), 0, "the abandoned goal does not run");
        // The same goal again (the topic's history) changes nothing.
        node.on_goal(&goal(4, STARTED - 1));
        assert_eq!(node.on_tick(STARTED + 20_000_000), ServoOutput::default());
    }

    #[test]
    fn a_new_goal_starts_the_look_around() {
        let mut node = servo();
        node.on_goal(&goal(5, STARTED + 1));
        let out = node.on_tick(STARTED + 10_000_000);
        assert!(out.stepped);
        assert_eq!(phase(&out), Some(TaskPhase::LookAround));
        assert_eq!(node.goal_id(), 5);
        assert!(out.command.is_some_and(|c| c.goal_id == 5));
    }

    #[test]
    fn targets_that_arrive_with_their_goal_are_taken() {
        let mut node = servo();
        node.on_goal(&goal(6, STARTED + 1));
        let trace = LatencyTrace {
            capture_ns: STARTED + 2,
            ..LatencyTrace::default()
        };
        node.on_point(&PointTarget {
            goal_id: 6,
            capture_ns: STARTED + 2,
            status: TargetStatus::Valid.code(),
            point_odom: [0.5, 0.0, 0.8],
            trace,
            ..PointTarget::default()
        });
        let out = node.on_tick(STARTED + 10_000_000);
        let Some(command) = out.command else {
            panic!("the goal runs")
        };
        assert_eq!(
            command.trace.capture_ns, trace.capture_ns,
            "the target's trace"
        );
    }

    #[test]
    fn without_a_robot_state_nothing_is_sent() {
        let mut node = servo_without_state();
        node.on_goal(&goal(7, STARTED + 1));
        assert_eq!(node.on_tick(STARTED + 10_000_000), ServoOutput::default());
        node.on_state(&RobotState {
            stamp_ns: STARTED + 5,
            ..RobotState::default()
        });
        assert_eq!(
            phase(&node.on_tick(STARTED + 20_000_000)),
            Some(TaskPhase::LookAround)
        );
    }
}
