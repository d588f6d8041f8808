"""Forward kinematics of the shipped Stretch URDF, for the viewer's camera pose and tool point.

The Rust `svm-kinematics` is the reference; this is the same chain walk (each joint: its
origin, then its motion about or along its axis) over the same file, with the same mapping
from a `RobotState` to URDF joints (the arm's extension shared by its four segments, both
fingers at the gripper angle). `tests/tests/viewer.rs` checks it against `svm sim fk`.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

CAMERA_LINK = "gripper_camera_color_optical_frame"
GRASP_CENTER_LINK = "link_grasp_center"


def _rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch),
                              math.sin(pitch), math.cos(yaw), math.sin(yaw))
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    x, y, z = axis / np.linalg.norm(axis)
    c, s, t = math.cos(angle), math.sin(angle), 1.0 - math.cos(angle)
    return np.array([
        [t * x * x + c, t * x * y - s * z, t * x * z + s * y],
        [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
        [t * x * z - s * y, t * y * z + s * x, t * z * z + c],
    ])


def _homogeneous(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = translation
    return out


@dataclass(frozen=True)
class Joint:
    name: str
    kind: str
    parent: str
    child: str
    origin: np.ndarray  # 4×4, parent_from_joint at zero motion
    axis: np.ndarray


class UrdfChain:
    """Every link's pose in the URDF's root (`base_link`) for named joint positions."""

    def __init__(self, path: str) -> None:
        root = ET.parse(path).getroot()
        self.joints: dict[str, Joint] = {}
        self._parent_joint: dict[str, Joint] = {}
        for j in root.findall("joint"):
            origin = j.find("origin")
            xyz = [float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()]
            rpy = [float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()]
            axis_el = j.find("axis")
            axis = np.array([float(v) for v in (axis_el.get("xyz", "1 0 0") if axis_el is not None else "1 0 0").split()])
            parent, child = j.find("parent"), j.find("child")
            if parent is None or child is None:
                continue
            joint = Joint(j.get("name", ""), j.get("type", "fixed"), parent.get("link", ""),
                          child.get("link", ""), _homogeneous(_rpy(*rpy), np.array(xyz)), axis)
            self.joints[joint.name] = joint
            self._parent_joint[joint.child] = joint

    def base_from_link(self, link: str, positions: dict[str, float]) -> np.ndarray:
        """`base_from_link` (4×4); joints not named are at 0."""
        pose = np.eye(4)
        current = link
        while current in self._parent_joint:
            joint = self._parent_joint[current]
            q = positions.get(joint.name, 0.0)
            if joint.kind in ("revolute", "continuous"):
                motion = _homogeneous(_axis_angle(joint.axis, q), np.zeros(3))
            elif joint.kind == "prismatic":
                motion = _homogeneous(np.eye(3), joint.axis / np.linalg.norm(joint.axis) * q)
            else:
                motion = np.eye(4)
            pose = joint.origin @ motion @ pose
            current = joint.parent
        return pose


def stretch_positions(position: list[float]) -> dict[str, float]:
    """URDF joint positions of a `RobotState.position` (as svm-kinematics' `urdf_positions`)."""
    arm = position[4] / 4.0
    return {
        "joint_lift": position[3],
        "joint_arm_l0": arm, "joint_arm_l1": arm, "joint_arm_l2": arm, "joint_arm_l3": arm,
        "joint_wrist_yaw": position[5], "joint_wrist_pitch": position[6],
        "joint_wrist_roll": position[7],
        "joint_gripper_finger_left": position[8], "joint_gripper_finger_right": position[8],
    }


def odom_from_base(position: list[float]) -> np.ndarray:
    """The planar base pose (x, y, θ) as a 4×4 transform."""
    x, y, theta = position[0], position[1], position[2]
    return _homogeneous(_axis_angle(np.array([0.0, 0.0, 1.0]), theta), np.array([x, y, 0.0]))
