"""`svm-robot-mujoco`: the robot stage's `mujoco` backend, the Stretch in MuJoCo.

As the Rust world's `sim` backend (`services/robot`): `robot/command` sets the joint
velocities until the command's validity deadline, after which the robot stops by itself and
says so (`ROBOT_FLAG_DEADLINE_STOP`); every control period (`--rate-hz`, 100 by default) steps
the physics (svm_hw.mujoco_world) and publishes what the encoders and odometry report on
`robot/state`, and the truth on `sim/world` for the camera stage and the evaluator only: the
true poses, the target articulation's position, the tool's contact force and MuJoCo's own
state (`qpos`) for the camera to render. A `sim/reset` builds the next episode's scene.

With `SVM_MUJOCO_TRACE=DIR` in its environment the stage writes each episode's physics state
(time, `qpos`, `qvel`, the commanded velocities) every control period to
`DIR/<family>-<seed>-<episode>.npz` when the episode ends, for replaying it offline
(`mujoco.mj_forward` on a model that `svm_hw.mujoco_scene.build` made from the same scene).

Scenes come from `svm sim scene` (the Rust scene generator, so both worlds run one scene per
seed); `--svm PATH` names the binary, else the supervisor's `SVM_BIN_DIR` or PATH gives it.
"""

from __future__ import annotations

import argparse
import ctypes
import logging
import os
import sys
import time
from typing import Optional

import numpy as np

from .clock import monotonic_ns
from .messages import (
    COMMAND_JOINTS, MAX_SIM_QPOS, ROBOT_FLAG_CONTACT, ROBOT_FLAG_DEADLINE_STOP, TASK_FAMILIES,
    RobotCommand, RobotState, SimReset, SimWorld,
)
from .mujoco_scene import SceneError, build, describe, svm_binary
from .mujoco_world import MujocoRobot
from .stage import (
    Stage, StageArgs, check_backend, check_ranges, set_parent_death_signal, setup_logging,
)

log = logging.getLogger("svm_hw.mujoco_robot")
# With SVM_LOG=DEBUG, the physics' state every this many control periods.
DEBUG_EVERY = 25


class Episode:
    """The running episode: its number, its robot and the newest command."""

    def __init__(self, robot: MujocoRobot, number: int, family: str, seed: int) -> None:
        self.robot = robot
        self.number = number
        self.family = family
        self.seed = seed
        self.command: np.ndarray = np.zeros(COMMAND_JOINTS)
        self.valid_until_ns = 0
        self.deadline_stopped = True
        self.trace: list[np.ndarray] = []

    def record(self, command: np.ndarray) -> None:
        """One control period's state for the trace."""
        robot = self.robot
        self.trace.append(np.concatenate([[robot.time_s], robot.data.qpos, robot.data.qvel,
                                          command]))

    def write_trace(self, folder: str) -> None:
        """The episode's trace as `folder/<family>-<seed>-<episode>.npz`; a trace that cannot
        be written is logged, never raised (it is a debugging aid)."""
        if not self.trace:
            return
        path = os.path.join(folder, f"{self.family}-{self.seed}-{self.number}.npz")
        model = self.robot.model
        rows = np.array(self.trace)
        try:
            os.makedirs(folder, exist_ok=True)
            np.savez_compressed(path, time_s=rows[:, 0], qpos=rows[:, 1:1 + model.nq],
                                qvel=rows[:, 1 + model.nq:1 + model.nq + model.nv],
                                command=rows[:, 1 + model.nq + model.nv:])
            log.info("wrote the physics trace %s (%d periods)", path, len(rows))
        except OSError as e:
            log.error("SVM_MUJOCO_TRACE: cannot write %s: %s", path, e)
        self.trace = []


class MujocoRobotStage:
    """The robot stage over a MuJoCo world."""

    def __init__(self, stage: Stage, svm: str, scenes: Optional[str], rate_hz: float) -> None:
        self.stage = stage
        self.svm = svm
        self.scenes = scenes
        self.dt = 1.0 / rate_hz
        self.commands = stage.input(stage.name("robot/command"), RobotCommand)
        self.resets = stage.input(stage.name("sim/reset"), SimReset)
        self.state_out = stage.output(stage.name("robot/state"), RobotState)
        self.truth_out = stage.output(stage.name("sim/world"), SimWorld)
        self.sequence = 0
        self.episode: Optional[Episode] = None
        self.trace_dir = os.environ.get("SVM_MUJOCO_TRACE") or None

    def finish(self) -> None:
        """Ends the running episode: writes its trace when one is asked for."""
        if self.episode is not None and self.trace_dir is not None:
            self.episode.write_trace(self.trace_dir)

    def start(self, family: str, seed: int, number: int) -> None:
        # Blocking, between two heartbeats: config/mujoco.toml's heartbeat timeout allows it.
        started = time.perf_counter()
        description = describe(self.svm, family, seed, self.scenes)
        robot = MujocoRobot(build(description))
        if len(robot.qpos()) > MAX_SIM_QPOS:
            raise SceneError(f"{description['id']}: {len(robot.qpos())} state values, more than "
                             f"sim/world carries ({MAX_SIM_QPOS})")
        self.finish()
        self.episode = Episode(robot, number, family, seed)
        log.info("episode %d: %s in MuJoCo (its model made in %.2f s)", number, description["id"],
                 time.perf_counter() - started)

    def on_command(self) -> None:
        episode = self.episode
        for c in self.commands.drain():
            if episode is None:
                continue
            episode.command = np.array(c.velocity[:COMMAND_JOINTS], dtype=np.float64)
            episode.valid_until_ns = int(c.valid_until_ns)
            if episode.deadline_stopped and c.valid_until_ns > c.stamp_ns:
                episode.deadline_stopped = False

    def on_reset(self) -> None:
        for r in self.resets.drain():
            if self.episode is not None and r.episode == self.episode.number:
                continue
            if not 0 <= r.family < len(TASK_FAMILIES):
                log.error("sim/reset: unknown task family code %d; ignored", r.family)
                continue
            try:
                self.start(TASK_FAMILIES[r.family], int(r.scene_seed), int(r.episode))
            except SceneError as e:
                log.error("sim/reset to %s seed %d: %s; ignored", TASK_FAMILIES[r.family],
                          r.scene_seed, e)

    def on_tick(self) -> None:
        episode = self.episode
        if episode is None:
            return
        started = time.perf_counter()
        now = monotonic_ns()
        if now > episode.valid_until_ns and not episode.deadline_stopped:
            episode.deadline_stopped = True
            log.warning("command deadline passed: stopping")
        command = np.zeros(COMMAND_JOINTS) if episode.deadline_stopped else episode.command
        robot = episode.robot
        robot.step(command, self.dt)
        if self.trace_dir is not None:
            episode.record(command)
        self.sequence += 1
        if self.sequence % DEBUG_EVERY == 0 and log.isEnabledFor(logging.DEBUG):
            grasp, _ = robot.pose("link_grasp_center")
            log.debug("t %.2f s: articulation %.4f, contact %.1f N%s, gripper motor %.3f (finger %.3f), "
                      "command %s, grasp centre %s", robot.time_s, robot.articulation_position(),
                      robot.contact_force(), " (grasping)" if robot.grasping else "",
                      robot.reported[8], robot.encoders()[8],
                      np.round(command, 3).tolist(), np.round(grasp, 3).tolist())
        stamp = monotonic_ns()
        self.state_out.publish(lambda s: self._fill_state(s, episode, stamp))
        self.truth_out.publish(lambda t: self._fill_truth(t, episode, stamp))
        self.stage.record(started, self.sequence)

    def _fill_state(self, s: RobotState, episode: Episode, stamp: int) -> None:
        robot = episode.robot
        s.stamp_ns = stamp
        s.sequence = self.sequence
        s.position[:] = robot.encoders()
        s.velocity[:COMMAND_JOINTS] = [float(v) for v in robot.velocity]
        flags = 0
        if episode.deadline_stopped:
            flags |= ROBOT_FLAG_DEADLINE_STOP
        if robot.in_contact:
            flags |= ROBOT_FLAG_CONTACT
        s.flags = flags

    def _fill_truth(self, t: SimWorld, episode: Episode, stamp: int) -> None:
        robot = episode.robot
        t.stamp_ns = stamp
        t.episode = episode.number
        t.scene_seed = episode.seed
        t.family = TASK_FAMILIES.index(episode.family)
        t.contacts = robot.contacts
        t.true_position[:] = robot.true_position()
        contact = robot.last_contact
        if contact is None:
            t.last_contact_point[:] = [float("nan")] * 3
            t.last_contact_object = 2**64 - 1
            t.last_contact_solid = 2**32 - 1
        else:
            t.last_contact_point[:] = [float(v) for v in contact.point]
            t.last_contact_object = contact.object
            t.last_contact_solid = contact.solid
        for field, body in [(t.odom_from_camera, "true_camera"),
                            (t.odom_from_grasp, "link_grasp_center"),
                            (t.odom_from_push_tool, "push_tool")]:
            position, quat = robot.pose(body)
            field.translation[:] = [float(v) for v in position]
            field.rotation_wxyz[:] = [float(v) for v in quat]
        for k, body in enumerate(["link_gripper_fingertip_left", "link_gripper_fingertip_right"]):
            position, _ = robot.pose(body)
            t.fingertips[k][:] = [float(v) for v in position]
        t.articulation = robot.articulation_position()
        t.contact_force_n = robot.contact_force()
        qpos = robot.qpos()
        t.qpos_len = len(qpos)
        ctypes.memmove(ctypes.addressof(t.qpos), qpos.astype(np.float64).ctypes.data,
                       8 * len(qpos))


def main(argv: Optional[list[str]] = None) -> int:
    setup_logging()
    set_parent_death_signal()
    parser = argparse.ArgumentParser(prog="svm-robot-mujoco", description=__doc__.split("\n\n")[0])
    StageArgs.add_to(parser, default_backend="mujoco")
    parser.add_argument("--task", required=True, help="the scene's task family")
    parser.add_argument("--seed", type=int, default=0, help="the scene's seed")
    parser.add_argument("--scenes", default=None, help="scene-distribution spec (TOML)")
    parser.add_argument("--rate-hz", type=float, default=100.0, help="control rate (Hz)")
    parser.add_argument("--svm", default=None, help="the svm binary that describes scenes")
    ns = parser.parse_args(argv)
    args = StageArgs.from_namespace("robot", ns)
    if not check_backend(args.backend, "mujoco", "robot"):
        return 2
    if not check_ranges([("--rate-hz", ns.rate_hz, 100.0, 1000.0)]):
        return 2
    if ns.task not in TASK_FAMILIES:
        print(f"error: unknown task family `{ns.task}`; families: {', '.join(TASK_FAMILIES)}",
              file=sys.stderr)
        return 2
    try:
        svm = svm_binary(ns.svm)
        stage = Stage(args)
        robot = MujocoRobotStage(stage, svm, ns.scenes, ns.rate_hz)
        robot.start(ns.task, ns.seed, 0)
    except SceneError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    stage.install_signal_handlers()
    reason = stage.run([(robot.commands, robot.on_command), (robot.resets, robot.on_reset)],
                       [(robot.dt, robot.on_tick)])
    robot.finish()
    log.info("stopped (%s)", reason)
    return 0


def main_exit() -> None:
    sys.exit(main())


if __name__ == "__main__":
    main_exit()
