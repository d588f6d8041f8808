"""The MuJoCo world's model of one episode: the Stretch of `assets/stretch_mujoco` (built from
the URDF by `scripts/build_mujoco_model.py`) in the scene that `svm sim scene` describes.

The Rust world and MuJoCo build the same scene from one description (the solids, the target
and its articulation, the start pose and the episode's imperfections, all drawn by the Rust
scene generator), so an episode of either world is the same task. What MuJoCo adds is its own:
the target's part moves on a joint with the physics the scene file's `[mujoco]` table draws
(hinges, slides, springs, a detent, friction), the gripper squeezes with a force limit, the
arm droops under load, and the images come from MuJoCo's renderer with materials, textures
and lights of this module, not the Rust renderer's.

Both MuJoCo stages build the model here: the robot stage steps it, the camera stage renders the
robot stage's state.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np


def use_egl() -> None:
    """Headless rendering: MuJoCo's EGL backend (Mesa's llvmpipe without a GPU). MuJoCo reads
    `MUJOCO_GL` when it is first imported, so this runs before any module here imports it."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])


use_egl()

SCENE_FORMAT = 1

# Geom collision classes (scripts/build_mujoco_model.py): the robot's are contype 2,
# conaffinity 1; the scene's contype 1, conaffinity 2, so the robot touches the scene and
# nothing touches itself.
SCENE_CONTYPE, SCENE_CONAFFINITY = 1, 2
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 2, 1

# MuJoCo's contact time constant (s) for the scene's surfaces, as the robot's
# (scripts/build_mujoco_model.py): stiff wood, metal and plastic.
CONTACT_TIMECONST_S = 0.005

# Armature of the target's joint (kg, or kg m² for a hinge).
ARTICULATION_ARMATURE = 0.01
# A slide's end stops (N/m, N s/m): a plastic or wooden stop gives a fraction of a millimetre
# under the guarded push's 70 N (0.8 mm measured on a button); stiffer is unstable at the 2 ms
# step with a few grams moving.
SLIDE_STOP_STIFFNESS_N_M = 3.0e5
SLIDE_STOP_DAMPING_N_S_M = 400.0

# The push tool (as the Rust world's `PUSH_TOOL_*`): a 5 mm rod from 1 cm behind the grasp
# centre to 6 cm in front of it, held by the closed fingertips.
PUSH_TOOL_RADIUS_M = 0.005
PUSH_TOOL_START_M = -0.01
PUSH_TOOL_REACH_M = 0.06

# MuJoCo cameras look along their -z with y up; the optical frame looks along +z with y
# down: a half turn about x between the two.
MUJOCO_FROM_OPTICAL_WXYZ = (0.0, 1.0, 0.0, 0.0)


class SceneError(RuntimeError):
    """The scene description or the robot model cannot be had; the message says which."""


def default_model_path() -> str:
    """`assets/stretch_mujoco/stretch.xml` of the checkout this package runs from (or of
    `$SVM_HOME`)."""
    home = os.environ.get("SVM_HOME")
    roots = [home] if home else []
    here = os.path.dirname(os.path.abspath(__file__))
    roots += [os.path.join(here, "..", "..", ".."), os.getcwd()]
    for root in roots:
        path = os.path.normpath(os.path.join(root, "assets", "stretch_mujoco", "stretch.xml"))
        if os.path.isfile(path):
            return path
    raise SceneError("cannot find assets/stretch_mujoco/stretch.xml (run from the checkout, or "
                     "set SVM_HOME to it)")


def svm_binary(given: Optional[str]) -> str:
    """The `svm` CLI that describes scenes: `given`, else the one next to the stage binaries
    the supervisor runs (`SVM_BIN_DIR`), else `svm` on PATH."""
    if given:
        return given
    bin_dir = os.environ.get("SVM_BIN_DIR")
    if bin_dir and os.path.isfile(os.path.join(bin_dir, "svm")):
        return os.path.join(bin_dir, "svm")
    found = shutil.which("svm")
    if found:
        return found
    raise SceneError("cannot find the `svm` binary that describes scenes: pass --svm PATH, or "
                     "run under the supervisor (it sets SVM_BIN_DIR)")


def describe(svm: str, family: str, seed: int, scenes: Optional[str]) -> dict[str, Any]:
    """`svm sim scene --task FAMILY --seed SEED [--scenes FILE]`, parsed."""
    command = [svm, "sim", "scene", "--task", family, "--seed", str(seed)]
    if scenes:
        command += ["--scenes", scenes]
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=60, check=False)
    except (OSError, subprocess.TimeoutExpired) as e:
        raise SceneError(f"`{' '.join(command)}` failed: {e}") from e
    if done.returncode != 0:
        raise SceneError(f"`{' '.join(command)}`: {done.stderr.strip() or done.returncode}")
    try:
        description: dict[str, Any] = json.loads(done.stdout)
    except json.JSONDecodeError as e:
        raise SceneError(f"`{' '.join(command)}` printed no JSON: {e}") from e
    if description.get("format") != SCENE_FORMAT:
        raise SceneError(f"`{svm}` describes scenes in format {description.get('format')}; "
                         f"this stage reads format {SCENE_FORMAT} (rebuild both from one "
                         "checkout)")
    return description


# --- small geometry ---------------------------------------------------------------------------

def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of two (w, x, y, z) quaternions."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


def quat_from_euler_xyz(rx: float, ry: float, rz: float) -> np.ndarray:
    """nalgebra's `UnitQuaternion::from_euler_angles(roll, pitch, yaw)`: R = Rz · Ry · Rx."""
    def about(axis: int, angle: float) -> np.ndarray:
        q = np.zeros(4)
        q[0] = math.cos(0.5 * angle)
        q[1 + axis] = math.sin(0.5 * angle)
        return q
    return quat_mul(quat_mul(about(2, rz), about(1, ry)), about(0, rx))


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    u = np.array([x, y, z])
    return 2.0 * np.dot(u, v) * u + (w * w - np.dot(u, u)) * v + 2.0 * w * np.cross(u, v)


def quat_from_matrix(m: np.ndarray) -> np.ndarray:
    import mujoco  # noqa: PLC0415

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(m, dtype=np.float64).reshape(9))
    return q


# --- materials and light -------------------------------------------------------------------------

def srgb(linear: list[float]) -> list[float]:
    """A linear colour as the display colour MuJoCo's renderer takes."""
    return [float(min(1.0, max(0.0, c)) ** (1 / 2.2)) for c in linear]


def wood_texture(base: list[float], accent: list[float], seed: int, size: int) -> bytes:
    """A wood-grain texture: rings along one axis, warped by low-frequency noise."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:size, 0:size] / size
    warp = sum(rng.uniform(0.004, 0.015) * np.sin(2 * np.pi * (rng.integers(1, 4) * y
                                                              + rng.uniform(0, 1)))
               for _ in range(3))
    rings = 0.5 + 0.5 * np.sin(2 * np.pi * rng.integers(3, 8) * (x + warp))
    grain = rings ** 3 + 0.12 * rng.standard_normal((size, size))
    t = np.clip(grain, 0, 1)[..., None]
    colour = np.array(srgb(base)) * (1 - t) + np.array(srgb(accent)) * t
    return (np.clip(colour, 0, 1) * 255).astype(np.uint8).tobytes()


def paint_texture(base: list[float], seed: int, size: int) -> bytes:
    """Paint: the colour with a faint, fine roller stipple."""
    rng = np.random.default_rng(seed)
    stipple = 1.0 + 0.03 * rng.standard_normal((size, size, 1))
    colour = np.array(srgb(base)) * stipple
    return (np.clip(colour, 0, 1) * 255).astype(np.uint8).tobytes()


def add_material(spec: Any, index: int, material: dict[str, Any], rng: np.random.Generator) -> str:
    """The MuJoCo material of the Rust world's material `index`: its kind and colour, with this
    world's own shading and textures."""
    import mujoco  # noqa: PLC0415

    kind = material["kind"]
    jitter = rng.uniform(0.92, 1.08, 3)
    base = [min(1.0, c * j) for c, j in zip(material["base"], jitter)]
    name = f"scene_material_{index}"
    m = spec.add_material(name=name, rgba=srgb(base) + [1.0])
    # Texture tiles per metre: wood grain rings a centimetre or two apart, paint stipple fine.
    textured = {"wood": 12.0, "paint": 6.0}
    if kind in textured:
        size = 128
        tex = spec.add_texture(name=f"{name}_{kind}", type=mujoco.mjtTexture.mjTEXTURE_2D,
                               width=size, height=size, nchannel=3)
        seed = int(material["seed"])
        tex.data = (wood_texture(base, material["accent"], seed, size) if kind == "wood"
                    else paint_texture(base, seed, size))
        m.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
        m.rgba = [1.0, 1.0, 1.0, 1.0]
        m.texuniform = True
        m.texrepeat = [textured[kind]] * 2
    if kind == "wood":
        m.specular, m.shininess = float(rng.uniform(0.1, 0.35)), float(rng.uniform(0.1, 0.4))
    elif kind == "paint":
        m.specular, m.shininess = float(rng.uniform(0.2, 0.5)), float(rng.uniform(0.3, 0.7))
    elif kind == "metal":
        m.specular, m.shininess = float(rng.uniform(0.7, 1.0)), float(rng.uniform(0.7, 0.95))
        m.reflectance = float(rng.uniform(0.1, 0.3))
    else:  # plastic
        m.specular, m.shininess = float(rng.uniform(0.3, 0.6)), float(rng.uniform(0.4, 0.8))
    return name


def add_lights(spec: Any, description: dict[str, Any], rng: np.random.Generator) -> None:
    """A ceiling light over the target and one or two lamps around it, each drawn per seed."""
    import mujoco  # noqa: PLC0415

    target = np.array(description["target"]["point"])
    normal = np.array(description["target"]["normal"])
    ceiling = target + np.array([0.0, 0.0, rng.uniform(1.0, 1.8)]) + normal * rng.uniform(0.3, 1.5)
    spec.worldbody.add_light(name="ceiling", pos=ceiling.tolist(), dir=[0.0, 0.0, -1.0],
                             type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                             diffuse=[float(rng.uniform(0.35, 0.7))] * 3, specular=[0.2] * 3,
                             ambient=[float(rng.uniform(0.12, 0.3))] * 3, castshadow=False)
    for k in range(int(rng.integers(1, 3))):
        side = np.cross(normal, [0.0, 0.0, 1.0])
        side /= max(float(np.linalg.norm(side)), 1e-9)
        pos = (target + normal * rng.uniform(0.4, 1.5) + side * rng.uniform(-1.2, 1.2)
               + np.array([0.0, 0.0, rng.uniform(-0.3, 1.0)]))
        to_target = target - pos
        warm = rng.uniform(0.85, 1.0)
        level = rng.uniform(0.2, 0.55)
        spec.worldbody.add_light(name=f"lamp_{k}", pos=pos.tolist(),
                                 dir=(to_target / np.linalg.norm(to_target)).tolist(),
                                 type=mujoco.mjtLightType.mjLIGHT_SPOT, cutoff=70.0, exponent=2.0,
                                 diffuse=[level, level * warm, level * warm ** 2],
                                 specular=[0.1] * 3, castshadow=False)


# --- the model --------------------------------------------------------------------------------

@dataclass
class SceneModel:
    """An episode's compiled model and where its parts are."""

    model: Any
    description: dict[str, Any]
    # qpos and dof addresses of the robot's joints (base x, y, yaw, lift, arm segments,
    # wrist yaw, pitch, roll, fingers) and of the articulation.
    qpos: dict[str, int]
    dof: dict[str, int]
    actuators: dict[str, int]
    camera: int
    bodies: dict[str, int]
    # Scene geom id -> (solid index, object id); the robot's colliding geoms.
    solid_of_geom: dict[int, tuple[int, int]] = field(default_factory=dict)
    tool_geoms: set[int] = field(default_factory=set)
    # The fingertips' colliding geoms (a grasp squeezes with them).
    fingertip_geoms: set[int] = field(default_factory=set)
    # Scene geom ids on metal, and on dark surfaces (depth dropout).
    metal_geoms: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    dark_geoms: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))


ARM_JOINTS = ["joint_arm_l3", "joint_arm_l2", "joint_arm_l1", "joint_arm_l0"]
ROBOT_JOINTS = ["base_x", "base_y", "base_yaw", "joint_lift", *ARM_JOINTS, "arm_sag",
                "joint_wrist_yaw", "joint_wrist_pitch", "joint_wrist_roll",
                "joint_gripper_finger_left", "joint_gripper_finger_right"]
ARTICULATION_JOINT = "target_articulation"
FINGER_BODIES = ["link_gripper_finger_left", "link_gripper_finger_right"]
FINGERTIP_BODIES = ["link_gripper_fingertip_left", "link_gripper_fingertip_right"]
# The fingertip pads' colour, as the URDF's (dark grey rubber).
DARK_ALBEDO = 0.1


def _shape(solid: dict[str, Any]) -> tuple[Any, list[float], float]:
    """A solid's MuJoCo geom type, size and volume."""
    import mujoco  # noqa: PLC0415

    (kind, params), = solid["shape"].items()
    if kind == "Box":
        half = params["half"]
        return mujoco.mjtGeom.mjGEOM_BOX, list(half), 8.0 * half[0] * half[1] * half[2]
    if kind == "Cylinder":
        r, h = params["radius"], params["half_height"]
        return mujoco.mjtGeom.mjGEOM_CYLINDER, [r, h, 0.0], math.pi * r * r * 2 * h
    if kind == "Sphere":
        r = params["radius"]
        return mujoco.mjtGeom.mjGEOM_SPHERE, [r, 0.0, 0.0], 4.0 / 3.0 * math.pi * r ** 3
    raise SceneError(f"unknown solid shape `{kind}` in the scene description")


def _robot(spec: Any, description: dict[str, Any]) -> None:
    """The episode's robot: the camera where its mount really puts it, the fingers and grasp
    centre off the URDF's by the grasp offset, the push tool for push tasks, the gripper's
    friction and squeeze."""
    import mujoco  # noqa: PLC0415

    imp = description["imperfections"]
    cam = description["camera"]
    mount = spec.body("gripper_camera_color_optical_frame").add_body(
        name="true_camera", pos=list(imp["camera_translation_m"]),
        quat=quat_from_euler_xyz(*imp["camera_rotation_rad"]).tolist())
    mount.add_camera(name="d405", quat=list(MUJOCO_FROM_OPTICAL_WXYZ),
                     resolution=[cam["width"], cam["height"]],
                     focal_pixel=[cam["fx"], cam["fy"]],
                     principal_pixel=[cam["cx"] - 0.5 * cam["width"], cam["cy"] - 0.5 * cam["height"]],
                     sensor_size=[cam["width"] * 1e-5, cam["height"] * 1e-5])
    offset = np.array(imp["grasp_offset_m"])
    for name in [*FINGER_BODIES, "link_grasp_center"]:
        body = spec.body(name)
        body.pos = (np.array(body.pos) + offset).tolist()
    grip = description["grip"]
    for name in [*FINGER_BODIES, *FINGERTIP_BODIES]:
        for geom in spec.body(name).geoms:
            if geom.contype:
                geom.friction = [grip["finger_friction"], 0.005, 0.0001]
    # The fingertips meet 0.171 m from the finger joints (stretch_body's finger_length_m).
    # One actuator closes both fingers (the right follows the left through an equality), as
    # the SG3's one motor does: each fingertip squeezes with half its torque over the lever.
    finger_lever_m = 0.171
    actuator = spec.actuator("gripper")
    torque = 2.0 * grip["grip_force_n"] * finger_lever_m
    actuator.forcerange = [-torque, torque]
    if description["target"]["interaction"] == "push":
        ty, tz = imp["push_tool_tilt_rad"]
        tool = spec.body("link_grasp_center").add_body(
            name="push_tool", pos=list(imp["push_tool_offset_m"]),
            quat=quat_from_euler_xyz(0.0, ty, tz).tolist())
        tool.add_geom(name="push_tool_rod", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                      fromto=[PUSH_TOOL_START_M, 0, 0, PUSH_TOOL_REACH_M - PUSH_TOOL_RADIUS_M, 0, 0],
                      size=[PUSH_TOOL_RADIUS_M, 0, 0], rgba=[0.82, 0.79, 0.72, 1.0],
                      contype=ROBOT_CONTYPE, conaffinity=ROBOT_CONAFFINITY, condim=3,
                      friction=[0.3, 0.005, 0.0001], group=1, mass=0.01,
                      solref=[CONTACT_TIMECONST_S, 1.0])
    else:
        spec.body("link_grasp_center").add_body(name="push_tool")


def _scene(spec: Any, description: dict[str, Any], rng: np.random.Generator) -> None:
    """Every solid as a geom: static ones in the world, the articulation's in its own body on
    its joint."""
    import mujoco  # noqa: PLC0415

    materials = [add_material(spec, i, m, rng) for i, m in enumerate(description["materials"])]
    art = description["articulation"]
    moving = set(art["solids"])
    anchor = np.array(art["anchor"])
    body = spec.worldbody.add_body(name="target_part", pos=anchor.tolist())
    joint_type = (mujoco.mjtJoint.mjJNT_HINGE if art["joint"] == "hinge"
                  else mujoco.mjtJoint.mjJNT_SLIDE)
    stiffness = art["spring_stiffness"]
    springref = -art["spring_preload"] / stiffness if stiffness > 0 else 0.0
    # A switch's mechanism (its spring's plunger, a rocker's cam) moves with it: some armature
    # keeps a few grams stable against its stops. A hinge's stops are as stiff as the
    # contacts; a slide's are a direct stiffness (MuJoCo's time-constant stops scale with the
    # moving mass: a 5 g button sank 5 mm past its stop under the 70 N guarded push).
    stop = ([-SLIDE_STOP_STIFFNESS_N_M, -SLIDE_STOP_DAMPING_N_S_M] if art["joint"] == "slide"
            else [CONTACT_TIMECONST_S, 1.0])
    body.add_joint(name=ARTICULATION_JOINT, type=joint_type, axis=list(art["axis"]),
                   range=list(art["range"]), limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                   frictionloss=art["friction"], damping=[0.02 * max(art["mass_kg"], 0.05), 0, 0],
                   stiffness=[stiffness, 0, 0], springref=springref,
                   armature=ARTICULATION_ARMATURE, solref_limit=stop)
    volumes = {i: _shape(description["solids"][i])[2] for i in moving}
    total_volume = max(sum(volumes.values()), 1e-12)
    for i, solid in enumerate(description["solids"]):
        geom_type, size, _ = _shape(solid)
        position = np.array(solid["position"])
        parent = body if i in moving else spec.worldbody
        if i in moving:
            position = position - anchor
        geom = parent.add_geom(name=f"solid_{i}", type=geom_type, size=size,
                               pos=position.tolist(), quat=list(solid["rotation_wxyz"]),
                               material=materials[solid["material"]],
                               contype=SCENE_CONTYPE, conaffinity=SCENE_CONAFFINITY, condim=4,
                               friction=[0.5, 0.005, 0.0001], group=0,
                               solref=[CONTACT_TIMECONST_S, 1.0])
        if i in moving:
            geom.mass = art["mass_kg"] * volumes[i] / total_volume
        else:
            geom.density = 0.0


def build(description: dict[str, Any], model_path: Optional[str] = None,
          light_seed: Optional[int] = None) -> SceneModel:
    """The compiled model of the episode `description` gives."""
    import mujoco  # noqa: PLC0415

    path = model_path or default_model_path()
    try:
        spec = mujoco.MjSpec.from_file(path)
    except Exception as e:  # the bindings raise their own types
        raise SceneError(f"cannot load the robot model {path}: {e}") from e
    seed = int(description["seed"]) if light_seed is None else light_seed
    rng = np.random.default_rng(seed ^ 0x6d6a)
    _robot(spec, description)
    _scene(spec, description, rng)
    add_lights(spec, description, rng)
    spec.visual.headlight.active = 0
    spec.visual.global_.offwidth = int(description["camera"]["width"])
    spec.visual.global_.offheight = int(description["camera"]["height"])
    spec.visual.quality.shadowsize = 0
    spec.visual.map.znear = 0.005
    spec.visual.map.zfar = 20.0
    spec.stat.extent = 2.0
    try:
        model = spec.compile()
    except Exception as e:
        raise SceneError(f"the MuJoCo model of {description['id']} does not compile: {e}") from e

    def joint_qpos(name: str) -> int:
        return int(model.joint(name).qposadr[0])

    def joint_dof(name: str) -> int:
        return int(model.joint(name).dofadr[0])

    names = [*ROBOT_JOINTS, ARTICULATION_JOINT]
    scene = SceneModel(
        model=model, description=description,
        qpos={n: joint_qpos(n) for n in names},
        dof={n: joint_dof(n) for n in names},
        actuators={model.actuator(i).name: i for i in range(model.nu)},
        camera=int(model.camera("d405").id),
        bodies={n: int(model.body(n).id) for n in [
            "base_link", "true_camera", "link_grasp_center", "push_tool", *FINGERTIP_BODIES,
            "target_part", "link_arm_l4", "link_gripper_s3_body"]},
    )
    metal = np.zeros(model.ngeom, dtype=bool)
    dark = np.zeros(model.ngeom, dtype=bool)
    solids = description["solids"]
    mats = description["materials"]
    for g in range(model.ngeom):
        name = model.geom(g).name
        if name.startswith("solid_"):
            i = int(name.removeprefix("solid_"))
            scene.solid_of_geom[g] = (i, int(solids[i]["object"]))
            material = mats[solids[i]["material"]]
            metal[g] = material["kind"] == "metal"
            dark[g] = float(np.mean(material["base"])) < DARK_ALBEDO
        elif model.geom_contype[g] == ROBOT_CONTYPE:
            scene.tool_geoms.add(g)
            dark[g] = True
            if model.body(int(model.geom_bodyid[g])).name in FINGERTIP_BODIES:
                scene.fingertip_geoms.add(g)
    scene.metal_geoms, scene.dark_geoms = metal, dark
    return scene


def start_qpos(scene: SceneModel) -> np.ndarray:
    """The model's state at the episode's start: the true joints at the start pose (the wrist
    off its encoders by their offsets), the arm's segments sharing its extension, nothing
    moved."""
    return qpos_at(scene, scene.description["start"])


def qpos_at(scene: SceneModel, joints: dict[str, float]) -> np.ndarray:
    """The model's state with the robot at `joints` (the scene file's joint names, as
    `start`), the wrist off its encoders by the episode's offsets, nothing moved."""
    model = scene.model
    qpos = model.qpos0.copy()
    offsets = scene.description["imperfections"]["wrist_offsets_rad"]
    q = scene.qpos
    qpos[q["base_x"]] = joints["base_x"]
    qpos[q["base_y"]] = joints["base_y"]
    qpos[q["base_yaw"]] = joints["base_theta"]
    qpos[q["joint_lift"]] = joints["lift"]
    for name in ARM_JOINTS:
        qpos[q[name]] = joints["arm"] / len(ARM_JOINTS)
    qpos[q["joint_wrist_yaw"]] = joints["wrist_yaw"] + offsets[0]
    qpos[q["joint_wrist_pitch"]] = joints["wrist_pitch"] + offsets[1]
    qpos[q["joint_wrist_roll"]] = joints["wrist_roll"] + offsets[2]
    qpos[q["joint_gripper_finger_left"]] = joints["gripper"]
    qpos[q["joint_gripper_finger_right"]] = joints["gripper"]
    qpos[q[ARTICULATION_JOINT]] = 0.0
    return qpos
