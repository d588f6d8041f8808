"""The MuJoCo world's model, physics and camera, on fixtures the Rust side made
(scripts/make_mujoco_fixtures.sh): the URDF's link poses from svm-kinematics and two scene
descriptions from `svm sim scene`."""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np
import pytest

from svm_hw import mujoco_scene as ms
from svm_hw.mujoco_render import DepthSensor, WristRenderer, use_egl
from svm_hw.mujoco_world import MujocoRobot, set_state

mujoco = pytest.importorskip("mujoco")

FIXTURES = os.path.join(os.path.dirname(__file__), "fixtures")
MODEL = os.path.join(os.path.dirname(__file__), "..", "..", "assets", "stretch_mujoco",
                     "stretch.xml")


def fixture(name: str) -> Any:
    with open(os.path.join(FIXTURES, name), encoding="utf-8") as f:
        return json.load(f)


def robot_model() -> Any:
    return mujoco.MjModel.from_xml_path(MODEL)


def test_the_model_has_the_joints_and_actuators_the_stages_drive() -> None:
    model = robot_model()
    for joint in ms.ROBOT_JOINTS:
        model.joint(joint)  # raises KeyError when absent
    actuators = {model.actuator(i).name for i in range(model.nu)}
    assert actuators == {"base_x", "base_y", "base_yaw", "lift", "arm", "wrist_yaw",
                         "wrist_pitch", "wrist_roll", "gripper"}
    left = model.joint("joint_gripper_finger_left")
    assert tuple(np.round(left.range, 3)) == (-0.01, 0.5), "the URDF's [0, 0] is opened"
    assert model.opt.timestep == pytest.approx(0.002)
    # Meshes decimated to at most 4,000 faces each.
    assert max(model.mesh_facenum) <= 4000


def test_every_link_sits_where_the_urdf_kinematics_put_it() -> None:
    """MuJoCo's bodies against svm-kinematics' forward kinematics of the same URDF."""
    model = robot_model()
    data = mujoco.MjData(model)
    for case in fixture("urdf-fk.json"):
        data.qpos[:] = model.qpos0
        for name, value in case["joints"].items():
            data.qpos[model.joint(name).qposadr[0]] = value
        mujoco.mj_kinematics(model, data)
        link = case["fk"]["frame"]
        want = np.array(case["fk"]["base_from_frame"])
        body = model.body(link).id
        assert np.allclose(data.xpos[body], want[:3, 3], atol=2e-5), link
        assert np.allclose(data.xmat[body].reshape(3, 3), want[:3, :3], atol=2e-5), link


def scene(name: str) -> ms.SceneModel:
    return ms.build(fixture(name), model_path=MODEL)


def test_the_scene_is_the_rust_worlds_with_its_target_on_a_joint() -> None:
    description = fixture("knob-cabinet-3.json")
    s = scene("knob-cabinet-3.json")
    art = description["articulation"]
    assert art["kind"] == "door" and art["joint"] == "hinge"
    # Every solid is a geom, the door's and its knob's on the articulated body.
    moving = {i for g, (i, _) in s.solid_of_geom.items()
              if s.model.geom_bodyid[g] == s.bodies["target_part"]}
    assert moving == set(art["solids"])
    assert len(s.solid_of_geom) == len(description["solids"])
    joint = s.model.joint(ms.ARTICULATION_JOINT)
    assert np.allclose(joint.range, art["range"])


def test_the_camera_sees_the_target_where_the_truth_projects_it() -> None:
    """The D405 at the optical frame with the scene's intrinsics: the target's geom lies
    under the pixel the camera model projects the true target to."""
    use_egl()
    description = fixture("knob-cabinet-3.json")
    s = scene("knob-cabinet-3.json")
    data = mujoco.MjData(s.model)
    set_state(s.model, data, ms.start_qpos(s))
    renderer = WristRenderer(s)
    try:
        geoms = renderer.geoms(data)
        rgb, depth = renderer.render(data)
    finally:
        renderer.close()
    cam = description["camera"]
    body = s.bodies["true_camera"]
    rotation = data.xmat[body].reshape(3, 3)
    point = rotation.T @ (np.array(description["target"]["point"]) - data.xpos[body])
    u = cam["fx"] * point[0] / point[2] + cam["cx"]
    v = cam["fy"] * point[1] / point[2] + cam["cy"]
    # The knob's face is the target: a few pixels inside it, its geom (half resolution).
    hit = int(geoms[int(v) // 2, int(u) // 2])
    assert hit in s.solid_of_geom, f"background at ({u:.0f}, {v:.0f})"
    solid, obj = s.solid_of_geom[hit]
    assert obj == description["target"]["object"], f"solid {solid} of object {obj}"
    # Depth there is the target's distance along the optical axis.
    assert depth[int(v), int(u)] == pytest.approx(point[2], abs=0.004)
    assert rgb.shape == (cam["height"], cam["width"], 3)


def test_the_robot_stays_still_without_commands_and_reports_its_encoders() -> None:
    s = scene("light-button-1.json")
    robot = MujocoRobot(s)
    before = robot.reported.copy()
    start, _ = robot.pose("link_grasp_center")
    for _ in range(100):
        robot.step(np.zeros(8), 0.01)
    assert np.array_equal(robot.reported, before), "encoders do not move on their own"
    end, _ = robot.pose("link_grasp_center")
    # The arm settles into its sag: millimetres, not centimetres.
    assert np.linalg.norm(end - start) < 0.02


def test_a_command_moves_the_joint_within_its_speed_and_limit() -> None:
    s = scene("light-button-1.json")
    robot = MujocoRobot(s)
    lift0 = robot.reported[3]
    command = np.zeros(8)
    command[2] = 1.0  # far past the lift's 0.15 m/s
    for _ in range(100):
        robot.step(command, 0.01)
    moved = robot.reported[3] - lift0
    assert 0.1 < moved < 0.15 + 1e-6, "ramped within the acceleration limit, then capped"
    assert abs(robot.true_position()[3] - robot.reported[3]) < 0.01, "the lift follows"
    command[2] = 0.0
    command[3] = -1.0  # retracting: away from the wall ahead
    for _ in range(300):
        robot.step(command, 0.01)
    assert robot.reported[4] == pytest.approx(0.0), "the arm stops at its limit"
    assert robot.velocity[3] == 0.0


def test_a_pushed_button_springs_back() -> None:
    s = scene("light-button-1.json")
    robot = MujocoRobot(s)
    art = s.description["articulation"]
    body = s.bodies["target_part"]
    push = np.array(art["axis"])  # the pressing direction
    data = robot.data
    for _ in range(30):
        data.xfrc_applied[body, :3] = push * 20.0
        robot.step(np.zeros(8), 0.01)
    pressed = robot.articulation_position()
    assert pressed >= art["success_at"], f"pressed {pressed * 1000:.1f} mm"
    data.xfrc_applied[body, :] = 0.0
    for _ in range(30):
        robot.step(np.zeros(8), 0.01)
    assert robot.articulation_position() < 0.3 * art["success_at"], "its spring returns it"


def test_the_depth_sensor_drops_and_quantises_as_the_scene_file_says() -> None:
    description = fixture("light-button-1.json")
    sensor = DepthSensor(description, seed=1)
    depth = np.full((480, 640), 0.5, dtype=np.float32)
    depth[:, :10] = 0.02  # nearer than the D405 sees
    rgb = np.full((480, 640, 3), 128, dtype=np.uint8)
    noisy_rgb, units = sensor.apply(rgb, depth, None, None)
    scale = description["camera"]["depth_scale_m"]
    assert (units[:, :10] == 0).all(), "out of range: no depth"
    valid = units[:, 10:] > 0
    dropped = 1.0 - valid.mean()
    assert 0.001 < dropped < 0.02, f"{dropped:.4f} of the pixels dropped"
    metres = units[:, 10:][valid] * scale
    bias = description["imperfections"]["depth"]["scale"]
    assert np.median(metres) == pytest.approx(0.5 * bias, abs=0.001)
    assert 0.001 < np.std(metres) < 0.01, "noise of sigma 0.5 mm + 0.012 z^2"
    assert abs(float(noisy_rgb.mean()) - 128.0) < 1.0 and noisy_rgb.std() > 1.0


def test_a_trace_replays_the_episode_exactly(tmp_path: Any) -> None:
    """SVM_MUJOCO_TRACE's file: the commands it recorded, fed to a fresh robot of the same
    scene, give the state it recorded."""
    from svm_hw.mujoco_robot import Episode

    rng = np.random.default_rng(7)
    episode = Episode(MujocoRobot(scene("light-button-1.json")), 4, "light-button", 1)
    for _ in range(60):
        command = rng.uniform(-0.05, 0.05, 8)
        episode.robot.step(command, 0.01)
        episode.record(command)
    episode.write_trace(str(tmp_path))
    trace = np.load(tmp_path / "light-button-1-4.npz")
    assert trace["qpos"].shape == (60, episode.robot.model.nq)
    replayed = MujocoRobot(scene("light-button-1.json"))
    for command in trace["command"]:
        replayed.step(command, 0.01)
    assert np.array_equal(replayed.data.qpos, trace["qpos"][-1])
    assert trace["time_s"][-1] == pytest.approx(0.6)


def test_a_detector_training_view_boxes_the_target_without_the_robot() -> None:
    """`svm sim dataset --world mujoco`'s view: the robot is not rendered, the distance
    ahead is the camera's, and the target's box holds the pixel the camera projects it to."""
    from svm_hw import mujoco_dataset as md

    use_egl()
    description = fixture("knob-cabinet-3.json")
    s = scene("knob-cabinet-3.json")
    data = mujoco.MjData(s.model)
    set_state(s.model, data, ms.start_qpos(s))
    renderer = WristRenderer(s, show_robot=False)
    try:
        geoms = renderer.geoms(data)
    finally:
        renderer.close()
    shown = {int(g) for g in np.unique(geoms) if g >= 0}
    assert shown and shown <= set(s.solid_of_geom), "only scene solids are rendered"
    body = s.bodies["true_camera"]
    point = data.xmat[body].reshape(3, 3).T @ (
        np.array(description["target"]["point"]) - data.xpos[body])
    assert md.target_ahead(s, data) == pytest.approx(point[2], abs=1e-6)

    rgb, boxes, joints = md.render_view(description, ["knob", "handle"], 30)
    assert rgb.shape == (480, 640, 3)
    # The drawn viewpoint stays inside the joint limits and near the start.
    limits = description["limits"]
    assert limits["arm"]["min"] <= joints["arm"] <= limits["arm"]["max"]
    assert abs(joints["base_theta"] - description["start"]["base_theta"]) <= 0.18
    target = [b for b in boxes if b.object == description["target"]["object"]]
    assert len(target) == 1 and target[0].cls == 0, f"the target knob is not boxed: {boxes}"
    # From that viewpoint the camera projects the target inside its box.
    set_state(s.model, data, ms.qpos_at(s, joints))
    cam = description["camera"]
    point = data.xmat[body].reshape(3, 3).T @ (
        np.array(description["target"]["point"]) - data.xpos[body])
    u = cam["fx"] * point[0] / point[2] + cam["cx"]
    v = cam["fy"] * point[1] / point[2] + cam["cy"]
    x0, y0, x1, y1 = target[0].bbox
    assert x0 - 2 <= u <= x1 + 2 and y0 - 2 <= v <= y1 + 2, (u, v, target[0].bbox)
    line = md.yolo_line(target[0], 640, 480).split()
    assert line[0] == "0" and float(line[1]) == pytest.approx((x0 + x1) / 1280, abs=1e-6)
