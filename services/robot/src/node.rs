//! The robot stage's `sim` backend as a node: commands set the velocity until their
//! deadline, a `sim/reset` starts the next episode's scene, and every control period steps
//! the simulated Stretch and reports its state (and, for the sim camera, its truth).

use std::sync::Arc;
use std::time::Duration;

use shm_types::{monotonic_ns, RobotCommand, RobotState, SimReset, SimWorld, TaskFamily};
use svm_kinematics::StretchKinematics;
use svm_sim::{GripperModel, SceneSpec, World, WorldError};
use svm_stage::{Handled, Input, Output, Stage, StageError, Wakes};

use crate::SimDriver;

/// What one control period produced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobotTick {
    /// The reported state (encoders and odometry).
    pub state: RobotState,
    /// The truth the sim camera renders.
    pub truth: SimWorld,
    /// The last command's deadline passed in this period: the robot stopped by itself.
    pub deadline_passed: bool,
}

/// The simulated robot and what it needs to build the next episode's world.
pub struct SimRobotNode {
    driver: SimDriver,
    spec: SceneSpec,
    kinematics: Arc<StretchKinematics>,
    gripper: Arc<GripperModel>,
    /// The control period (s).
    dt: f64,
}

impl SimRobotNode {
    /// The robot in `family`'s scene of `seed` (episode 0), stepping at `rate_hz`.
    pub fn new(
        spec: SceneSpec,
        family: TaskFamily,
        seed: u64,
        rate_hz: f64,
    ) -> Result<Self, RobotStartError> {
        let (kinematics, gripper) = svm_sim::shipped_robot()?;
        let world = World::new(&spec, family, seed, kinematics.clone(), gripper.clone())?;
        tracing::info!(scene = %world.scene.id, pid = std::process::id(), "robot sim running");
        Ok(Self {
            // Episode 0: the scene this process started in; `sim/reset`s number theirs from 1.
            driver: SimDriver::new(world, 0),
            spec,
            kinematics,
            gripper,
            dt: 1.0 / rate_hz,
        })
    }

    /// The simulated robot.
    pub fn driver(&self) -> &SimDriver {
        &self.driver
    }

    /// Takes a command.
    pub fn on_command(&mut self, command: &RobotCommand) {
        self.driver.on_command(command);
    }

    /// Starts the episode of a `sim/reset`. A reset of the running episode is ignored; a bad
    /// one (no such family, a scene that fails to build) is logged and refused, and the
    /// current episode goes on — the evaluator waits for the new episode's truth and reports
    /// the timeout. True when a new episode started.
    pub fn on_reset(&mut self, reset: &SimReset) -> bool {
        if reset.episode == self.driver.episode() {
            return false;
        }
        let family = match TaskFamily::try_from(reset.family) {
            Ok(f) => f,
            Err(e) => {
                tracing::error!("sim/reset: {e}; ignored");
                return false;
            }
        };
        match World::new(
            &self.spec,
            family,
            reset.scene_seed,
            self.kinematics.clone(),
            self.gripper.clone(),
        ) {
            Ok(world) => {
                self.driver.reset(world, reset.episode);
                tracing::info!(
                    episode = reset.episode,
                    scene = %self.driver.world().scene.id,
                    "sim reset: new episode"
                );
                true
            }
            Err(e) => {
                tracing::error!(
                    "sim/reset to {family} seed {}: {e}; ignored",
                    reset.scene_seed
                );
                false
            }
        }
    }

    /// One control period at `now`.
    pub fn on_tick(&mut self, now: u64) -> RobotTick {
        let report = self.driver.tick(now, self.dt);
        if report.deadline_passed {
            tracing::warn!("command deadline passed: stopping");
        }
        RobotTick {
            state: self.driver.state(now),
            truth: self.driver.sim_world(now),
            deadline_passed: report.deadline_passed,
        }
    }
}

/// Why the simulated robot could not start.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the `#[error]` messages say what each variant means
pub enum RobotStartError {
    /// The URDF or the gripper meshes could not be loaded.
    #[error(transparent)]
    Robot(#[from] svm_sim::LoadRobotError),
    /// The start scene could not be built.
    #[error(transparent)]
    World(#[from] WorldError),
}

/// What wakes the robot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RobotInput {
    /// `robot/command`.
    Command,
    /// `sim/reset`.
    Reset,
}

/// The robot's one interval.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ControlPeriod;

/// [`SimRobotNode`] on its ports.
pub struct SimRobotStage {
    node: SimRobotNode,
    commands: Input<RobotCommand>,
    resets: Input<SimReset>,
    states: Output<RobotState>,
    truth: Output<SimWorld>,
}

impl SimRobotStage {
    /// Opens the robot's ports on `stage`: commands and resets wake it, and its control
    /// period of `period`.
    pub fn open(
        stage: &Stage,
        node: SimRobotNode,
        period: Duration,
    ) -> Result<(Self, Wakes<RobotInput, ControlPeriod>), StageError> {
        let names = stage.names();
        let this = Self {
            node,
            commands: stage.input(&names.robot_command())?,
            resets: stage.input(&names.sim_reset())?,
            states: stage.output(&names.robot_state())?,
            truth: stage.output(&names.sim_world())?,
        };
        let wakes = Wakes::new()
            .on(&this.commands, RobotInput::Command)
            .on(&this.resets, RobotInput::Reset)
            .every(period, ControlPeriod);
        Ok((this, wakes))
    }
}

impl svm_stage::Node for SimRobotStage {
    type Input = RobotInput;
    type Tick = ControlPeriod;
    type Error = StageError;

    fn on_input(&mut self, input: RobotInput) -> Result<Handled, StageError> {
        match input {
            RobotInput::Command => {
                self.commands.drain(|c| self.node.on_command(c))?;
            }
            RobotInput::Reset => {
                if let Some(reset) = self.resets.latest()? {
                    self.node.on_reset(&reset);
                }
            }
        }
        Ok(Handled::Idle)
    }

    fn on_tick(&mut self, ControlPeriod: ControlPeriod) -> Result<Handled, StageError> {
        // A restarted robot gets the evaluator's last reset from the topic's history, which
        // arrives without a wake-up: look for it here, so that it comes back in the running
        // episode's scene (a reset of the running episode is ignored).
        if let Some(reset) = self.resets.latest()? {
            self.node.on_reset(&reset);
        }
        let tick = self.node.on_tick(monotonic_ns());
        self.states.send(&tick.state)?;
        self.truth.send(&tick.truth)?;
        Ok(Handled::one(tick.state.sequence))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_types::ROBOT_FLAG_DEADLINE_STOP;

    fn robot() -> SimRobotNode {
        let spec = SceneSpec::default_spec().expect("the shipped scenes");
        SimRobotNode::new(spec, TaskFamily::LightButton, 3, 100.0).expect("robot")
    }

    #[test]
    fn a_command_moves_the_robot_until_its_deadline_then_it_stops_by_itself() {
        let mut node = robot();
        let mut command = RobotCommand {
            stamp_ns: 1_000_000,
            valid_until_ns: 1_000_000 + 250_000_000,
            ..RobotCommand::default()
        };
        command.velocity[2] = 0.05; // lift up
        node.on_command(&command);
        let before = node.on_tick(2_000_000).state.position[3];
        let mut t = 2_000_000;
        let mut stopped_at = None;
        for _ in 0..40 {
            t += 10_000_000;
            let tick = node.on_tick(t);
            if tick.deadline_passed {
                stopped_at = Some(t);
            }
        }
        let Some(stop) = stopped_at else {
            panic!("the deadline passed")
        };
        assert!(stop > command.valid_until_ns && stop <= command.valid_until_ns + 10_000_000);
        let tick = node.on_tick(t + 10_000_000);
        assert!(tick.state.position[3] > before, "the lift rose");
        assert_ne!(tick.state.flags & ROBOT_FLAG_DEADLINE_STOP, 0);
        assert!(
            tick.state.velocity.iter().all(|v| v.abs() < 1e-3),
            "{:?}",
            tick.state.velocity
        );
    }

    #[test]
    fn a_reset_starts_the_next_episode_and_a_bad_one_is_refused() {
        let mut node = robot();
        assert_eq!(node.on_tick(1).truth.episode, 0);
        let reset = SimReset {
            episode: 1,
            scene_seed: 8,
            family: TaskFamily::KnobCabinet.code(),
            ..SimReset::default()
        };
        assert!(node.on_reset(&reset));
        let truth = node.on_tick(2).truth;
        assert_eq!((truth.episode, truth.scene_seed, truth.family), (1, 8, 0));
        assert!(!node.on_reset(&reset), "the running episode");
        let bad = SimReset {
            episode: 2,
            family: 17,
            ..reset
        };
        assert!(!node.on_reset(&bad), "no family 17");
        assert_eq!(node.on_tick(3).truth.episode, 1, "the episode goes on");
    }
}
