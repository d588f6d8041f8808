"""The fake `stretch_body.robot.Robot`: the classes and methods `svm_hw.stretch_robot` uses,
the real status layout, and motion integrated by status threads at the real threads' rates."""

from __future__ import annotations

import json
import math
import os
import signal
import threading
import time
from typing import Any, Optional

from . import hello_utils


def _log_event(event: dict[str, Any]) -> None:
    with open(os.path.join(hello_utils.fake_dir(), "events.jsonl"), "a") as f:
        f.write(json.dumps({"t": time.time(), "pid": os.getpid(), **event}) + "\n")


class Base:
    """Differential base: `set_velocity` is queued until `push_command`."""

    def __init__(self) -> None:
        self.status: dict[str, Any] = {
            "timestamp_pc": 0, "x": 0.0, "y": 0.0, "theta": 0.0, "x_vel": 0.0, "y_vel": 0.0,
            "theta_vel": 0.0, "pose_time_s": 0, "effort": (0, 0), "left_wheel": {},
            "right_wheel": {}, "translation_force": 0, "rotation_torque": 0,
        }
        self._pending: Optional[tuple[float, float]] = None
        self._velocity = (0.0, 0.0)
        self.set_velocity_calls = 0

    def set_velocity(self, v_m: float, w_r: float, a: Optional[float] = None, **_: Any) -> None:
        self._pending = (float(v_m), float(w_r))
        self.set_velocity_calls += 1

    def push_command(self) -> None:
        if self._pending is not None:
            self._velocity = self._pending
            self._pending = None

    def step(self, dt: float, now: float) -> None:
        v, w = self._velocity
        s = self.status
        s["theta"] += w * dt
        s["x"] += v * math.cos(s["theta"]) * dt
        s["y"] += v * math.sin(s["theta"]) * dt
        s["x_vel"], s["theta_vel"] = v, w
        s["timestamp_pc"] = now


class PrismaticJoint:
    """Lift or arm: `move_to` and `set_velocity` are queued until `push_command`."""

    def __init__(self, name: str, start: float, lower: float, upper: float) -> None:
        self.name = name
        self.status: dict[str, Any] = {"timestamp_pc": 0, "pos": start, "vel": 0.0,
                                       "force": 0.0, "motor": {}}
        self._lower, self._upper = lower, upper
        self._pending: Optional[tuple[str, float, float]] = None
        self._mode: tuple[str, float, float] = ("pos", start, 0.1)
        self.move_to_calls = 0

    def move_to(self, x_m: float, v_m: Optional[float] = None, a_m: Optional[float] = None,
                **_: Any) -> None:
        self._pending = ("pos", float(x_m), float(v_m) if v_m else 0.1)
        self.move_to_calls += 1

    def set_velocity(self, v_m: float, a_m: Optional[float] = None, **_: Any) -> None:
        self._pending = ("vel", 0.0, float(v_m))

    def push_command(self) -> None:
        if self._pending is not None:
            self._mode = self._pending
            self._pending = None

    def step(self, dt: float, now: float) -> None:
        kind, target, speed = self._mode
        x = self.status["pos"]
        if kind == "pos":
            delta = max(-speed * dt, min(speed * dt, target - x))
        else:
            delta = speed * dt
        new = min(max(x + delta, self._lower), self._upper)
        self.status["vel"] = (new - x) / dt
        self.status["pos"] = new
        self.status["timestamp_pc"] = now


class DynamixelJoint:
    """A wrist joint: `move_to` acts at once (Dynamixel writes are not queued)."""

    def __init__(self, name: str, start: float) -> None:
        self.name = name
        self.status: dict[str, Any] = {"timestamp_pc": 0, "pos": start, "vel": 0.0,
                                       "effort": 0.0, "temp": 30.0}
        self._target, self._speed = start, 1.0

    def move_to(self, x_r: float, v_r: Optional[float] = None, a_r: Optional[float] = None) -> None:
        self._target, self._speed = float(x_r), float(v_r) if v_r else 1.0

    def step(self, dt: float, now: float) -> None:
        x = self.status["pos"]
        delta = max(-self._speed * dt, min(self._speed * dt, self._target - x))
        self.status["pos"] = x + delta
        self.status["vel"] = delta / dt
        self.status["timestamp_pc"] = now


class StretchGripper(DynamixelJoint):
    """The gripper: positions in pct (`pos_pct`), as the real `StretchGripper.move_to`."""

    def __init__(self) -> None:
        super().__init__("stretch_gripper", 0.0)
        self.status["pos_pct"] = 0.0

    def move_to(self, pct: float, v_r: Optional[float] = None, a_r: Optional[float] = None) -> None:
        self._target, self._speed = float(pct), 60.0  # pct/s

    def step(self, dt: float, now: float) -> None:
        super().step(dt, now)
        self.status["pos_pct"] = self.status["pos"]


class EndOfArm:
    """The Dex Wrist 3 chain: `move_to(joint, x)` per motor, status per motor name."""

    def __init__(self) -> None:
        self.motors: dict[str, DynamixelJoint] = {
            "wrist_yaw": DynamixelJoint("wrist_yaw", 0.0),
            "wrist_pitch": DynamixelJoint("wrist_pitch", -0.5),
            "wrist_roll": DynamixelJoint("wrist_roll", 0.0),
            "stretch_gripper": StretchGripper(),
        }
        self.status: dict[str, Any] = {n: m.status for n, m in self.motors.items()}
        self.move_to_calls = 0
        # A Dynamixel write takes a few ms on the real bus; sleeping makes a fast caller pay.
        self.write_s = 0.004

    def get_joint(self, joint_name: str) -> Optional[DynamixelJoint]:
        return self.motors.get(joint_name)

    def move_to(self, joint: str, x_r: float, v_r: Optional[float] = None,
                a_r: Optional[float] = None) -> None:
        self.motors[joint].move_to(x_r, v_r, a_r)
        self.move_to_calls += 1
        time.sleep(self.write_s)


class _StatusThread(threading.Thread):
    def __init__(self, rate_hz: float, step: Any) -> None:
        super().__init__(daemon=True)
        self.rate_hz, self._step = rate_hz, step
        self.shutdown_flag = threading.Event()

    def run(self) -> None:
        period = 1.0 / self.rate_hz
        last = time.monotonic()
        while not self.shutdown_flag.wait(period):
            now = time.monotonic()
            self._step(now - last, time.time())
            last = now


class Robot:
    """`stretch_body.robot.Robot`, faked."""

    def __init__(self) -> None:
        self.lock = threading.RLock()
        self.base = Base()
        self.lift = PrismaticJoint("lift", 0.85, 0.0, 1.1)
        self.arm = PrismaticJoint("arm", 0.1, 0.0, 0.52)
        self.end_of_arm = EndOfArm()
        self.status: dict[str, Any] = {
            "pimu": {"runstop_event": False}, "base": self.base.status, "lift": self.lift.status,
            "arm": self.arm.status, "head": {}, "wacc": {}, "end_of_arm": self.end_of_arm.status,
        }
        self._threads: list[_StatusThread] = []
        self._file_lock: Optional[hello_utils.BodyLock] = None
        self.push_command_calls = 0
        self._started_at = 0.0

    def startup(self, start_non_dxl_thread: bool = True, start_dxl_thread: bool = True,
                start_sys_mon_thread: bool = True) -> bool:
        did_acquire, self._file_lock = hello_utils.acquire_body_filelock()
        if not did_acquire:
            print('Another process is already using Stretch. Try running '
                  '"stretch_free_robot_process.py"')
            _log_event({"event": "refused"})
            return False
        signal.signal(signal.SIGTERM, hello_utils.thread_service_shutdown)
        signal.signal(signal.SIGINT, hello_utils.thread_service_shutdown)
        now = time.time()
        for joint in (self.base, self.lift, self.arm):
            joint.status["timestamp_pc"] = now
        self._threads = [
            _StatusThread(25.0, self._step_non_dxl),
            _StatusThread(15.0, self._step_dxl),
        ]
        for t in self._threads:
            t.start()
        self._started_at = time.monotonic()
        _log_event({"event": "startup"})
        return True

    def _step_non_dxl(self, dt: float, now: float) -> None:
        # The runstop button is a file `runstop` in the fake's folder; while pressed the
        # motors do not move, as the firmware's runstop does.
        pressed = os.path.exists(os.path.join(hello_utils.fake_dir(), "runstop"))
        with self.lock:
            self.status["pimu"]["runstop_event"] = pressed
            if pressed:
                self.base._velocity = (0.0, 0.0)
                self.lift._mode = ("pos", self.lift.status["pos"], 0.1)
                self.arm._mode = ("pos", self.arm.status["pos"], 0.1)
            self.base.step(dt, now)
            self.lift.step(dt, now)
            self.arm.step(dt, now)

    def _step_dxl(self, dt: float, now: float) -> None:
        with self.lock:
            for m in self.end_of_arm.motors.values():
                m.step(dt, now)

    def is_homed(self) -> bool:
        return os.environ.get("SVM_FAKE_STRETCH_UNHOMED") != "1"

    def get_status(self) -> dict[str, Any]:
        with self.lock:
            return self.status.copy()

    def push_command(self) -> None:
        with self.lock:
            self.base.push_command()
            self.lift.push_command()
            self.arm.push_command()
            self.push_command_calls += 1

    def stop(self) -> None:
        for t in self._threads:
            t.shutdown_flag.set()
            t.join(1)
        self._threads = []
        if self._file_lock is not None:
            self._file_lock.release()
        elapsed = max(time.monotonic() - self._started_at, 1e-9) if self._started_at else 0.0
        _log_event({
            "event": "stop",
            "seconds": elapsed,
            "push_command_calls": self.push_command_calls,
            "base_set_velocity_calls": self.base.set_velocity_calls,
            "lift_move_to_calls": self.lift.move_to_calls,
            "arm_move_to_calls": self.arm.move_to_calls,
            "end_of_arm_move_to_calls": self.end_of_arm.move_to_calls,
            "base_velocity": list(self.base._velocity),
            "lift": self.lift.status["pos"],
            "arm": self.arm.status["pos"],
        })
