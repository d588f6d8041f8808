"""What the `stretch` robot backend does to a command before the robot sees it: joint and speed
limits, the validity deadline, and the bounded position steps that drive the lift, arm and
wrist. Pure functions and small classes without `stretch_body`, unit-tested in
`tests/test_stretch_control.py`.
"""

from __future__ import annotations

import math
import threading
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace

# Command order of `RobotCommand.velocity` (shm_types::COMMAND_JOINTS).
COMMAND_NAMES = (
    "base_forward", "base_rotation", "lift", "arm", "wrist_yaw", "wrist_pitch", "wrist_roll",
    "gripper",
)
BASE_FORWARD, BASE_ROTATION, LIFT, ARM, WRIST_YAW, WRIST_PITCH, WRIST_ROLL, GRIPPER = range(8)

# The RE2's speed limits the simulated robot uses (svm-kinematics' StretchLimits::speed, then
# the gripper): m/s for the base, lift and arm, rad/s for rotation, the wrist and the fingers.
RE2_SPEED = (0.3, 1.0, 0.15, 0.4, 1.0, 1.0, 1.0, 1.0)
# Finger joint range (rad): svm-kinematics' GRIPPER_CLOSED and GRIPPER_OPEN.
GRIPPER_RANGE = (-0.01, 0.5)


class LimitsError(ValueError):
    """A limits file or flag that cannot be used; the message names it."""


@dataclass(frozen=True)
class JointRange:
    lower: float
    upper: float

    def clamp(self, x: float) -> float:
        return min(max(x, self.lower), self.upper)

    def shrunk(self, margin: float) -> "JointRange":
        return JointRange(self.lower + margin, self.upper - margin)


@dataclass(frozen=True)
class Limits:
    """Position ranges of the bounded joints and speed limits of every commanded joint."""

    lift: JointRange
    arm: JointRange
    wrist_yaw: JointRange
    wrist_pitch: JointRange
    wrist_roll: JointRange
    gripper: JointRange
    speed: tuple[float, ...] = RE2_SPEED

    def position(self, joint: int) -> JointRange | None:
        return {
            LIFT: self.lift, ARM: self.arm, WRIST_YAW: self.wrist_yaw,
            WRIST_PITCH: self.wrist_pitch, WRIST_ROLL: self.wrist_roll, GRIPPER: self.gripper,
        }.get(joint)

    def scaled(self, speed_scale: float) -> "Limits":
        """The same ranges, every speed limit times `speed_scale` (0 < scale ≤ 1)."""
        if not (0.0 < speed_scale <= 1.0):
            raise LimitsError(f"--max-speed-scale {speed_scale} must lie in (0, 1]")
        return replace(self, speed=tuple(s * speed_scale for s in self.speed))

    @staticmethod
    def from_urdf(path: str, margin_m: float = 0.01, margin_rad: float = 0.05) -> "Limits":
        """The URDF's joint limits (the same file svm-kinematics loads), each shrunk by a
        margin so that the stage stops short of the hardware's own stops."""
        try:
            root = ET.parse(path).getroot()
        except (OSError, ET.ParseError) as e:
            raise LimitsError(f"URDF `{path}`: {e}") from e
        limits: dict[str, JointRange] = {}
        for joint in root.findall("joint"):
            limit = joint.find("limit")
            name = joint.get("name", "")
            if limit is None:
                continue
            try:
                limits[name] = JointRange(float(limit.get("lower", "nan")),
                                          float(limit.get("upper", "nan")))
            except ValueError as e:
                raise LimitsError(f"URDF `{path}`: joint `{name}`: {e}") from e

        def get(name: str) -> JointRange:
            if name not in limits:
                raise LimitsError(f"URDF `{path}`: no limits for joint `{name}`")
            return limits[name]

        arm_segments = [get(f"joint_arm_l{i}") for i in range(4)]
        arm = JointRange(0.0, sum(s.upper for s in arm_segments))
        return Limits(
            lift=get("joint_lift").shrunk(margin_m),
            arm=arm.shrunk(margin_m),
            wrist_yaw=get("joint_wrist_yaw").shrunk(margin_rad),
            wrist_pitch=get("joint_wrist_pitch").shrunk(margin_rad),
            wrist_roll=get("joint_wrist_roll").shrunk(margin_rad),
            gripper=JointRange(*GRIPPER_RANGE),
        )


@dataclass(frozen=True)
class Clipped:
    """A command after the limits: the velocities to execute and what was changed."""

    velocity: tuple[float, ...]
    scaled_by: float = 1.0
    refused: str = ""
    at_limit: tuple[str, ...] = field(default_factory=tuple)


def clip_velocity(velocity: list[float] | tuple[float, ...], position: list[float],
                  limits: Limits) -> Clipped:
    """The velocities the robot may execute: a non-finite entry refuses the whole command
    (all zero); a joint at a position limit may not move further out; then the whole vector is
    scaled by one factor so that every joint keeps to its speed limit (the direction of a
    servo command is what matters, so no joint is clipped alone). `position` is in command
    order: index 0 and 1 (base) are ignored."""
    if len(velocity) != len(COMMAND_NAMES):
        return Clipped(velocity=(0.0,) * len(COMMAND_NAMES),
                       refused=f"{len(velocity)} velocities, expected {len(COMMAND_NAMES)}")
    for name, value in zip(COMMAND_NAMES, velocity):
        if not math.isfinite(value):
            return Clipped(velocity=(0.0,) * len(COMMAND_NAMES), refused=f"{name} = {value}")
    v = list(velocity)
    at_limit: list[str] = []
    for joint in range(len(v)):
        rng = limits.position(joint)
        if rng is None:
            continue
        x = position[joint]
        if (x >= rng.upper and v[joint] > 0.0) or (x <= rng.lower and v[joint] < 0.0):
            v[joint] = 0.0
            at_limit.append(COMMAND_NAMES[joint])
    scale = 1.0
    for joint, (vj, limit) in enumerate(zip(v, limits.speed)):
        if abs(vj) > limit:
            scale = min(scale, limit / abs(vj))
    return Clipped(velocity=tuple(x * scale for x in v), scaled_by=scale,
                   at_limit=tuple(at_limit))


def bounded_target(position: float, velocity: float, horizon_s: float,
                   rng: JointRange) -> float:
    """Where a joint without a velocity watchdog is sent: the position its velocity reaches
    within `horizon_s`, inside its range. If the stage dies, the joint travels at most this
    far and stops by itself."""
    return rng.clamp(position + velocity * horizon_s)


class GripperConversion:
    """The SG3's `pos_pct` to the finger joint angle and back, as Hello Robot's driver converts
    it (stretch_body `gripper_conversion.py`, moved from stretch_ros2's hello_helpers): a
    linear map from pct to the fingertip aperture, and aperture / 2 over the finger length
    as the angle."""

    def __init__(self, finger_length_m: float = 0.171, open_aperture_m: float = 0.09,
                 closed_aperture_m: float = 0.0, open_robotis: float = 70.0,
                 closed_robotis: float = 0.0) -> None:
        self.finger_length_m = finger_length_m
        self.closed_aperture_m = closed_aperture_m
        self.closed_robotis = closed_robotis
        self.slope = (open_aperture_m - closed_aperture_m) / (open_robotis - closed_robotis)

    def finger_rad_from_pct(self, pct: float) -> float:
        aperture = self.slope * (pct - self.closed_robotis) + self.closed_aperture_m
        return (aperture / 2.0) / self.finger_length_m

    def pct_from_finger_rad(self, finger_rad: float) -> float:
        aperture = 2.0 * finger_rad * self.finger_length_m
        return (aperture - self.closed_aperture_m) / self.slope + self.closed_robotis


class RobotGripperConversion:
    """The robot's own conversion, where its stretch_body has one
    (`StretchGripper.gripper_conversion`, calibrated per robot in its params); the same
    interface as GripperConversion, whose defaults serve older stretch_body releases."""

    def __init__(self, conversion: object) -> None:
        self._conversion = conversion

    def finger_rad_from_pct(self, pct: float) -> float:
        return float(self._conversion.robotis_to_finger(pct))  # type: ignore[attr-defined]

    def pct_from_finger_rad(self, finger_rad: float) -> float:
        return float(self._conversion.finger_to_robotis(finger_rad))  # type: ignore[attr-defined]


def gripper_conversion_of(motor: object) -> "GripperConversion | RobotGripperConversion":
    """The gripper motor's own conversion if it has one, else Hello Robot's defaults."""
    own = getattr(motor, "gripper_conversion", None)
    if own is not None and hasattr(own, "robotis_to_finger") and hasattr(own, "finger_to_robotis"):
        return RobotGripperConversion(own)
    return GripperConversion()


@dataclass
class ActiveCommand:
    """The newest command as the motion loops see it."""

    velocity: tuple[float, ...]
    valid_until_ns: int
    goal_id: int


class CommandBox:
    """The newest clipped command, shared by the iceoryx2 loop (writer) and the stepper and
    wrist loops (readers). After its deadline a reader gets zero velocities. Commands of a
    held goal (the one running when the runstop was pressed) are zero too: after a runstop the
    robot moves only for a goal given after it."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._command: ActiveCommand | None = None
        self._held_goals: set[int] = set()

    def put(self, command: ActiveCommand) -> None:
        with self._lock:
            self._command = command

    def hold(self, goal_id: int) -> None:
        """Commands of `goal_id` no longer move the robot."""
        with self._lock:
            self._held_goals.add(goal_id)

    def hold_current(self) -> None:
        with self._lock:
            if self._command is not None:
                self._held_goals.add(self._command.goal_id)

    def current(self, now_ns: int) -> tuple[tuple[float, ...], bool]:
        """The velocities to act on at `now_ns` and whether they are a stop (the deadline
        passed, or the goal is held)."""
        with self._lock:
            c = self._command
            if c is None or now_ns > c.valid_until_ns or c.goal_id in self._held_goals:
                return (0.0,) * len(COMMAND_NAMES), True
            return c.velocity, False

    def deadline_stopped(self, now_ns: int) -> bool:
        with self._lock:
            c = self._command
            return c is None or now_ns > c.valid_until_ns
