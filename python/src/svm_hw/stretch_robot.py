"""`svm-robot-stretch`: the robot stage's `stretch` backend, a Hello Robot Stretch driven
through `stretch_body`.

* `robot/command` (100 Hz from the servo) is clipped on arrival (stretch_control) and kept as
  the newest command.
* A stepper loop (`--stepper-rate-hz`, 25 by default: the rate of stretch_body's stepper
  status thread) acts on the newest command: the base through `base.set_velocity` (the
  wheels have a firmware velocity watchdog), the lift and the arm through bounded position
  steps (`move_to` the position the command's velocity reaches in `--step-horizon-s`: they
  have no watchdog), then `robot.push_command()`.
* A wrist loop (`--wrist-rate-hz`, 15 by default: Dynamixel commands faster than the
  Dynamixel status thread can block) moves wrist yaw, pitch, roll and the gripper the same
  bounded way through `end_of_arm`.
* Once the newest command's validity deadline passes, both loops stop every joint and the
  state says so (`ROBOT_FLAG_DEADLINE_STOP`).
* `robot/state` is published from `robot.get_status()` whenever the stepper status is new,
  stamped on CLOCK_MONOTONIC (stretch_body stamps with wall-clock time).
* SIGTERM, SIGINT, the supervisor's death (PR_SET_PDEATHSIG) and any exception in any loop
  stop the robot (`robot.stop()`) and end the process; an exception exits non-zero.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable

from .clock import monotonic_from_wall_s, monotonic_ns
from .messages import ROBOT_FLAG_DEADLINE_STOP, RobotCommand, RobotState
from .stage import (
    Stage, StageArgs, check_backend, check_ranges, set_parent_death_signal, setup_logging,
)
from .stretch_control import (
    ARM, BASE_FORWARD, BASE_ROTATION, GRIPPER, LIFT, WRIST_PITCH, WRIST_ROLL, WRIST_YAW,
    ActiveCommand, CommandBox, GripperConversion, Limits, LimitsError, RobotGripperConversion,
    bounded_target, clip_velocity, gripper_conversion_of,
)

log = logging.getLogger("svm_hw.stretch")

WRIST_JOINTS = ((WRIST_YAW, "wrist_yaw"), (WRIST_PITCH, "wrist_pitch"), (WRIST_ROLL, "wrist_roll"))
GRIPPER_MOTOR = "stretch_gripper"


class RobotStartError(RuntimeError):
    """The robot could not be started; nothing was moved."""


@dataclass(frozen=True)
class MotionConfig:
    stepper_rate_hz: float
    wrist_rate_hz: float
    step_horizon_s: float
    state_rate_hz: float


def _status_positions(status: dict[str, Any],
                      gripper: GripperConversion | RobotGripperConversion) -> tuple[
        list[float], list[float], float]:
    """Positions and velocities in `RobotState` order, and the stepper status's wall-clock
    stamp, from `robot.get_status()`."""
    base, lift, arm = status["base"], status["lift"], status["arm"]
    eoa = status["end_of_arm"]
    grip = eoa[GRIPPER_MOTOR]
    position = [
        float(base["x"]), float(base["y"]), float(base["theta"]),
        float(lift["pos"]), float(arm["pos"]),
        float(eoa["wrist_yaw"]["pos"]), float(eoa["wrist_pitch"]["pos"]),
        float(eoa["wrist_roll"]["pos"]),
        gripper.finger_rad_from_pct(float(grip["pos_pct"])),
    ]
    # The finger rate is differenced from consecutive states (on_state_tick): the motor's
    # `vel` is in its own rad/s, not the finger's.
    velocity = [
        float(base["x_vel"]), float(base["theta_vel"]),
        float(lift["vel"]), float(arm["vel"]),
        float(eoa["wrist_yaw"]["vel"]), float(eoa["wrist_pitch"]["vel"]),
        float(eoa["wrist_roll"]["vel"]),
        0.0,
        0.0,
    ]
    stamp_wall = max(float(base.get("timestamp_pc", 0.0)), float(lift.get("timestamp_pc", 0.0)),
                     float(arm.get("timestamp_pc", 0.0)))
    return position, velocity, stamp_wall


def _command_order(position: list[float]) -> list[float]:
    """A state's positions in command order (base entries are not bounded: zero)."""
    return [0.0, 0.0, *position[3:9]]


class StretchStage:
    """The robot stage over a started `stretch_body` Robot."""

    def __init__(self, robot: Any, stage: Stage, limits: Limits, motion: MotionConfig,
                 gripper: GripperConversion | RobotGripperConversion) -> None:
        self.robot = robot
        self.stage = stage
        self.limits = limits
        self.motion = motion
        self.gripper = gripper
        self.commands = CommandBox()
        self.command_in = stage.input(stage.name("robot/command"), RobotCommand)
        self.state_out = stage.output(stage.name("robot/state"), RobotState)
        self.sequence = 0
        self.last_stamp_wall = -1.0
        self.failure: BaseException | None = None
        self.loop_counts = {"stepper": 0, "wrist": 0}
        # The newest reported positions in command order (base entries zero), for the limits
        # and the bounded steps.
        self._joint_positions = [0.0] * 8
        self._position_lock = threading.Lock()
        self._threads: list[threading.Thread] = []
        self.clipped = 0
        self._last_finger: tuple[int, float] | None = None
        self.runstopped = False

    # --- iceoryx2 side ---------------------------------------------------------------------

    def on_command(self) -> None:
        for command in self.command_in.drain():
            started = time.perf_counter()
            with self._position_lock:
                position = list(self._joint_positions)
            if self.runstopped:
                self.commands.hold(int(command.goal_id))
            clipped = clip_velocity(list(command.velocity), position, self.limits)
            if clipped.refused:
                log.error("command refused (%s): stopping", clipped.refused)
                self.stage.refused += 1
                self.commands.put(ActiveCommand((0.0,) * 8, 0, command.goal_id))
                continue
            if clipped.scaled_by < 1.0 or clipped.at_limit:
                self.clipped += 1
                if self.clipped == 1 or self.clipped % 100 == 0:
                    log.warning("command clipped (%d so far): scaled by %.3f, at limit: %s",
                                self.clipped, clipped.scaled_by,
                                ", ".join(clipped.at_limit) or "none")
            self.commands.put(ActiveCommand(clipped.velocity, int(command.valid_until_ns),
                                            int(command.goal_id)))
            self.stage.record(started, int(command.stamp_ns))

    def on_state_tick(self) -> None:
        started = time.perf_counter()
        status = self.robot.get_status()
        position, velocity, stamp_wall = _status_positions(status, self.gripper)
        with self._position_lock:
            self._joint_positions = _command_order(position)
        self._watch_runstop(bool(status.get("pimu", {}).get("runstop_event", False)))
        if stamp_wall == self.last_stamp_wall:
            return  # no new status since the last state
        self.last_stamp_wall = stamp_wall
        stamp_ns = monotonic_from_wall_s(stamp_wall) if stamp_wall > 0 else monotonic_ns()
        deadline = self.commands.deadline_stopped(monotonic_ns())
        self.sequence += 1
        if self._last_finger is not None and stamp_ns > self._last_finger[0]:
            velocity[7] = (position[8] - self._last_finger[1]) / ((stamp_ns - self._last_finger[0]) * 1e-9)
        self._last_finger = (stamp_ns, position[8])

        def fill(s: RobotState) -> None:
            s.stamp_ns = stamp_ns
            s.sequence = self.sequence
            for i in range(9):
                s.position[i] = position[i]
                s.velocity[i] = velocity[i]
            s.flags = ROBOT_FLAG_DEADLINE_STOP if deadline else 0

        self.state_out.publish(fill)
        self.stage.record(started, self.sequence)

    def _watch_runstop(self, pressed: bool) -> None:
        """The runstop stops the motors in firmware; on release, motion would resume with the
        next command. The stage holds the goal that was running (and any goal given while
        pressed): after a runstop only a goal given after its release moves the robot."""
        if pressed and not self.runstopped:
            self.commands.hold_current()
            log.warning("runstop pressed: the running goal is held; after release the robot "
                        "moves only for a new goal")
        elif self.runstopped and not pressed:
            log.warning("runstop released: waiting for a new goal")
        self.runstopped = pressed

    # --- motion loops ----------------------------------------------------------------------

    def _loop(self, name: str, rate_hz: float, joints: tuple[int, ...],
              move: Callable[[tuple[float, ...]], None], hold: Callable[[], None]) -> None:
        """Every period: `move` while the newest command moves one of `joints`; `hold` once
        when it stops moving them (zero, past its deadline, or a held goal)."""
        period = 1.0 / rate_hz
        next_at = time.monotonic()
        held = True
        try:
            while not self.stage.stopping:
                velocity, stopped = self.commands.current(monotonic_ns())
                if any(velocity[j] != 0.0 for j in joints):
                    move(velocity)
                    held = False
                elif not held:
                    hold()
                    held = True
                    if stopped:
                        log.warning("%s loop: command deadline passed or goal held: stopping",
                                    name)
                self.loop_counts[name] += 1
                next_at += period
                delay = next_at - time.monotonic()
                if delay < 0:
                    next_at = time.monotonic()  # late: no burst to catch up
                    delay = 0
                self.stage.wait_stop(delay)
        except BaseException as e:  # noqa: BLE001 - any failure must stop the robot
            self.failure = e
            self.stage.request_stop(f"{name} loop failed: {e!r}")

    def _position(self, joint: int) -> float:
        with self._position_lock:
            return self._joint_positions[joint]

    def move_steppers(self, velocity: tuple[float, ...]) -> None:
        self.robot.base.set_velocity(velocity[BASE_FORWARD], velocity[BASE_ROTATION])
        for joint, device in ((LIFT, self.robot.lift), (ARM, self.robot.arm)):
            v = velocity[joint]
            rng = self.limits.position(joint)
            assert rng is not None
            x = self._position(joint)
            if v == 0.0:
                device.move_to(rng.clamp(x))
            else:
                target = bounded_target(x, v, self.motion.step_horizon_s, rng)
                device.move_to(target, v_m=abs(v))
        self.robot.push_command()

    def hold_steppers(self) -> None:
        self.robot.base.set_velocity(0.0, 0.0)
        for joint, device in ((LIFT, self.robot.lift), (ARM, self.robot.arm)):
            rng = self.limits.position(joint)
            assert rng is not None
            device.move_to(rng.clamp(self._position(joint)))
        self.robot.push_command()

    def move_wrist(self, velocity: tuple[float, ...]) -> None:
        eoa = self.robot.end_of_arm
        for joint, motor in WRIST_JOINTS:
            v = velocity[joint]
            if v == 0.0:
                continue
            rng = self.limits.position(joint)
            assert rng is not None
            target = bounded_target(self._position(joint), v, self.motion.step_horizon_s, rng)
            eoa.move_to(motor, target, v_r=abs(v))
        v = velocity[GRIPPER]
        if v != 0.0:
            target = bounded_target(self._position(GRIPPER), v, self.motion.step_horizon_s,
                                    self.limits.gripper)
            eoa.move_to(GRIPPER_MOTOR, self.gripper.pct_from_finger_rad(target))

    def hold_wrist(self) -> None:
        eoa = self.robot.end_of_arm
        for joint, motor in WRIST_JOINTS:
            rng = self.limits.position(joint)
            assert rng is not None
            eoa.move_to(motor, rng.clamp(self._position(joint)))
        eoa.move_to(GRIPPER_MOTOR,
                    self.gripper.pct_from_finger_rad(self.limits.gripper.clamp(
                        self._position(GRIPPER))))

    def run(self) -> str:
        self.on_state_tick()  # the loops start from a real position
        loops = (
            ("stepper", self.motion.stepper_rate_hz, (BASE_FORWARD, BASE_ROTATION, LIFT, ARM),
             self.move_steppers, self.hold_steppers),
            ("wrist", self.motion.wrist_rate_hz, (WRIST_YAW, WRIST_PITCH, WRIST_ROLL, GRIPPER),
             self.move_wrist, self.hold_wrist),
        )
        for name, rate, joints, move, hold in loops:
            thread = threading.Thread(target=self._loop, args=(name, rate, joints, move, hold),
                                      name=f"svm-{name}", daemon=True)
            thread.start()
            self._threads.append(thread)
        started = time.monotonic()
        reason = self.stage.run([(self.command_in, self.on_command)],
                                [(1.0 / self.motion.state_rate_hz, self.on_state_tick)])
        for thread in self._threads:
            thread.join(timeout=2.0)
        elapsed = max(time.monotonic() - started, 1e-9)
        log.info("stopping (%s): stepper loop %.1f Hz, wrist loop %.1f Hz, %d states, "
                 "%d commands clipped", reason, self.loop_counts["stepper"] / elapsed,
                 self.loop_counts["wrist"] / elapsed, self.sequence, self.clipped)
        return reason


def start_robot(module: str) -> Any:
    """`stretch_body.robot.Robot()`, started and homed, or one clear error."""
    try:
        robot_module = importlib.import_module(module)
    except ImportError as e:
        raise RobotStartError(
            f"cannot import `{module}` ({e}); install stretch_body on the robot "
            "(pip install hello-robot-stretch-body)") from e
    robot = robot_module.Robot()
    if not robot.startup():
        try:
            robot.stop()
        except Exception:  # a half-started robot: release what it took
            pass
        raise RobotStartError(
            "robot.startup() failed: another process holds Stretch (stretch_body's lock; "
            "`stretch_free_robot_process.py` frees it) or a device did not start; nothing "
            "was moved")
    if hasattr(robot, "is_homed") and not robot.is_homed():
        robot.stop()
        raise RobotStartError("the robot is not homed: run `stretch_robot_home.py` first; "
                              "nothing was moved")
    return robot


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="svm-robot-stretch",
                                     description="SVM robot stage, backend `stretch`")
    StageArgs.add_to(parser, default_backend="stretch")
    parser.add_argument("--urdf", required=True, help="the Stretch URDF (joint limits)")
    parser.add_argument("--max-speed-scale", type=float, default=0.5,
                        help="every speed limit times this (0, 1]; 0.5 for a first run")
    parser.add_argument("--stepper-rate-hz", type=float, default=25.0)
    parser.add_argument("--wrist-rate-hz", type=float, default=15.0)
    parser.add_argument("--state-rate-hz", type=float, default=50.0)
    parser.add_argument("--step-horizon-s", type=float, default=0.25,
                        help="bounded steps: how far ahead a joint without a watchdog is sent")
    parser.add_argument("--stretch-body-module", default="stretch_body.robot",
                        help=argparse.SUPPRESS)
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    setup_logging()
    set_parent_death_signal()
    args = parse_args(argv)
    if not check_backend(args.backend, "stretch", "robot"):
        return 2
    if not check_ranges([("--stepper-rate-hz", args.stepper_rate_hz, 1.0, 100.0),
                         ("--wrist-rate-hz", args.wrist_rate_hz, 1.0, 15.0),
                         ("--state-rate-hz", args.state_rate_hz, 5.0, 200.0),
                         ("--step-horizon-s", args.step_horizon_s, 0.02, 0.5)]):
        return 2
    try:
        limits = Limits.from_urdf(args.urdf).scaled(args.max_speed_scale)
    except LimitsError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    motion = MotionConfig(args.stepper_rate_hz, args.wrist_rate_hz, args.step_horizon_s,
                          args.state_rate_hz)
    try:
        robot = start_robot(args.stretch_body_module)
    except RobotStartError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    # From here on the robot is started: every way out stops it.
    stage_node = None
    try:
        stage_node = Stage(StageArgs.from_namespace("robot", args))
        # After robot.startup(), which installs stretch_body's own handlers.
        stage_node.install_signal_handlers()
        gripper = gripper_conversion_of(robot.end_of_arm.get_joint(GRIPPER_MOTOR))
        stretch = StretchStage(robot, stage_node, limits, motion, gripper)
        log.info("stretch robot stage running (pid %d): speed scale %.2f, stepper %.0f Hz, "
                 "wrist %.0f Hz", os.getpid(), args.max_speed_scale, args.stepper_rate_hz,
                 args.wrist_rate_hz)
        stretch.run()
        if stretch.failure is not None:
            raise stretch.failure
        return 0
    except Exception as e:  # noqa: BLE001 - reported once, the robot stopped below
        print(f"error: {e}", file=sys.stderr)
        return 1
    finally:
        _stop_robot(robot)


def _stop_robot(robot: Any) -> None:
    try:
        robot.base.set_velocity(0.0, 0.0)
        robot.push_command()
    except Exception as e:  # noqa: BLE001
        log.error("zeroing the base failed: %s", e)
    try:
        robot.stop()
    except Exception as e:  # noqa: BLE001
        log.error("robot.stop() failed: %s", e)



def main_exit() -> None:
    """The console entry point: `main()` as the exit status."""
    sys.exit(main())


if __name__ == "__main__":
    sys.exit(main())
