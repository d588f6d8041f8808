"""`svm sim dataset --world mujoco` (this module's `svm-dataset-mujoco`): labelled detector
training data rendered by MuJoCo, in the layout `svm sim dataset` writes for the Rust world
(`images/NNNNNN.png`, `labels/NNNNNN.txt` with YOLO boxes, `classes.txt`, `index.json`), so
that one training run can read both worlds' renders.

Each image is one scene (the families in turn, scene seeds `seed, seed + 1, …`) seen from a
viewpoint drawn around the family's start pose with the ranges of the Rust world's generator
(`crates/svm-sim/src/dataset.rs`, `sample_view`), rendered without the robot and with the
camera's RGB noise. Boxes come from MuJoCo's segmentation pass: every visible object whose
label is one of the classes and that covers at least `--min-pixels` pixels.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from .messages import TASK_FAMILIES
from .mujoco_render import DepthSensor, WristRenderer, use_egl
from .mujoco_scene import SceneError, SceneModel, build, describe, qpos_at, svm_binary
from .mujoco_world import set_state

# A viewpoint's offsets from the start pose, as the Rust world's `sample_view` draws them.
VIEW_RANGES = {
    "base_theta": (-0.18, 0.18),
    "base_forward": (-0.04, 0.04),
    "lift": (-0.07, 0.07),
    "arm": (-0.06, 0.24),
    "wrist_yaw": (-0.3, 0.3),
    "wrist_pitch": (-0.25, 0.25),
    "wrist_roll": (-0.15, 0.15),
}
# The target counts as in view between these distances ahead of the camera (metres).
AHEAD_M = (0.09, 0.75)
VIEW_ATTEMPTS = 6


@dataclass
class LabelledBox:
    """One object's box in pixels (x1, y1 exclusive)."""

    cls: int
    label: str
    object: int
    bbox: tuple[int, int, int, int]
    pixels: int


def sample_view(description: dict[str, Any], rng: np.random.Generator) -> dict[str, float]:
    """Joints around the scene's start pose (clamped to the joint limits)."""
    start = description["start"]
    limits = description["limits"]
    j = dict(start)

    def draw(key: str) -> float:
        lo, hi = VIEW_RANGES[key]
        return float(rng.uniform(lo, hi))

    j["base_theta"] = start["base_theta"] + draw("base_theta")
    forward = draw("base_forward")
    j["base_x"] = start["base_x"] + forward * np.cos(start["base_theta"])
    j["base_y"] = start["base_y"] + forward * np.sin(start["base_theta"])
    for key in ("lift", "arm", "wrist_yaw", "wrist_pitch", "wrist_roll"):
        lim = limits[key]
        j[key] = float(np.clip(start[key] + draw(key), lim["min"], lim["max"]))
    return j


def object_pixels(scene: SceneModel, geoms: np.ndarray) -> np.ndarray:
    """Per pixel, the scene object it shows (-1 for the background)."""
    lookup = np.full(scene.model.ngeom + 1, -1, dtype=np.int32)
    for g, (_, obj) in scene.solid_of_geom.items():
        lookup[g] = obj
    return lookup[np.where(geoms >= 0, geoms, scene.model.ngeom)]


def visible_boxes(description: dict[str, Any], objects: np.ndarray, classes: list[str],
                  min_pixels: int) -> list[LabelledBox]:
    """The box of every object labelled with one of `classes` with enough pixels in view."""
    boxes = []
    for obj in description["objects"]:
        if obj["label"] not in classes:
            continue
        ys, xs = np.nonzero(objects == int(obj["id"]))
        if len(xs) < min_pixels:
            continue
        boxes.append(LabelledBox(
            cls=classes.index(obj["label"]), label=str(obj["label"]), object=int(obj["id"]),
            bbox=(int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1),
            pixels=int(len(xs))))
    return boxes


def target_ahead(scene: SceneModel, data: Any) -> float:
    """How far in front of the camera the target point is (metres along its optical axis)."""
    cam = scene.camera
    point = np.asarray(scene.description["target"]["point"], dtype=np.float64)
    rotation = data.cam_xmat[cam].reshape(3, 3)
    # MuJoCo's cameras look along their -z.
    return float(-(rotation.T @ (point - data.cam_xpos[cam]))[2])


def render_view(description: dict[str, Any], classes: list[str], min_pixels: int
                ) -> tuple[np.ndarray, list[LabelledBox], dict[str, float]]:
    """One dataset image of the scene `description` gives: RGB, boxes, the joints."""
    import mujoco  # noqa: PLC0415

    seed = int(description["seed"])
    scene = build(description)
    data = mujoco.MjData(scene.model)
    rng = np.random.default_rng(seed ^ 0x5EEDDA7A)
    target = int(description["target"]["object"])
    renderer = WristRenderer(scene, show_robot=False)
    try:
        # Mostly views with the target in the image; now and then anywhere (negatives,
        # partial views), as the Rust world's generator does.
        for attempt in range(VIEW_ATTEMPTS):
            joints = sample_view(description, rng)
            set_state(scene.model, data, qpos_at(scene, joints))
            geoms = np.repeat(np.repeat(renderer.geoms(data), 2, 0), 2, 1)
            objects = object_pixels(scene, geoms)
            ahead = target_ahead(scene, data)
            seen = int(np.count_nonzero(objects == target))
            if (seen >= min_pixels and AHEAD_M[0] <= ahead <= AHEAD_M[1]) \
                    or attempt == VIEW_ATTEMPTS - 1:
                break
        rgb, depth = renderer.render(data)
    finally:
        renderer.close()
    sensor = DepthSensor(description, seed)
    rgb, _ = sensor.apply(rgb, depth, None, None)
    boxes = visible_boxes(description, objects, classes, min_pixels)
    return rgb, boxes, joints


def yolo_line(box: LabelledBox, width: int, height: int) -> str:
    x0, y0, x1, y1 = box.bbox
    return (f"{box.cls} {(x0 + x1) / 2 / width:.6f} {(y0 + y1) / 2 / height:.6f} "
            f"{(x1 - x0) / width:.6f} {(y1 - y0) / height:.6f}")


def write_dataset(svm: str, images: int, seed: int, scenes: Optional[str], classes: list[str],
                  min_pixels: int, out: str) -> list[dict[str, Any]]:
    """Renders `images` images into `out`; returns the index."""
    from PIL import Image  # noqa: PLC0415

    os.makedirs(os.path.join(out, "images"), exist_ok=True)
    os.makedirs(os.path.join(out, "labels"), exist_ok=True)
    with open(os.path.join(out, "classes.txt"), "w", encoding="utf-8") as f:
        f.write("\n".join(classes) + "\n")
    index = []
    started = time.monotonic()
    for i in range(images):
        family = TASK_FAMILIES[i % len(TASK_FAMILIES)]
        description = describe(svm, family, seed + i, scenes)
        rgb, boxes, joints = render_view(description, classes, min_pixels)
        scene_id = str(description["id"])
        name = f"{i:06d}"
        Image.fromarray(rgb).save(os.path.join(out, "images", name + ".png"))
        h, w = rgb.shape[:2]
        with open(os.path.join(out, "labels", name + ".txt"), "w", encoding="utf-8") as f:
            f.write("".join(yolo_line(b, w, h) + "\n" for b in boxes))
        index.append({
            "file": f"images/{name}.png", "scene": scene_id, "joints": joints,
            "boxes": [{"class": b.cls, "label": b.label, "object": b.object,
                       "bbox": list(b.bbox),
                       "pixels": b.pixels} for b in boxes],
        })
        if (i + 1) % 200 == 0 or i + 1 == images:
            print(f"{i + 1}/{images} images ({time.monotonic() - started:.0f} s)",
                  file=sys.stderr)
    with open(os.path.join(out, "index.json"), "w", encoding="utf-8") as f:
        json.dump(index, f, indent=1)
    return index


def main(argv: Optional[list[str]] = None) -> int:
    use_egl()
    parser = argparse.ArgumentParser(prog="svm-dataset-mujoco",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=2000, help="images to render")
    parser.add_argument("--seed", type=int, default=4_000_000,
                        help="first scene seed (keep it apart from evaluation seeds)")
    parser.add_argument("--classes", default="knob,handle")
    parser.add_argument("--min-pixels", type=int, default=30)
    parser.add_argument("--scenes", default=None, help="scene-distribution spec (TOML)")
    parser.add_argument("--out", required=True)
    parser.add_argument("--svm", default=None, help="the svm binary that describes scenes")
    ns = parser.parse_args(argv)
    classes = [c.strip() for c in ns.classes.split(",") if c.strip()]
    if not classes or ns.n < 1:
        print("error: --classes needs at least one label and --n at least one image",
              file=sys.stderr)
        return 2
    try:
        index = write_dataset(svm_binary(ns.svm), ns.n, ns.seed, ns.scenes, classes,
                              ns.min_pixels, ns.out)
    except SceneError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    counts = [sum(1 for i in index for b in i["boxes"] if b["class"] == c)
              for c in range(len(classes))]
    empty = sum(1 for i in index if not i["boxes"])
    print(f"wrote {ns.n} images to {ns.out} | boxes: "
          + ", ".join(f"{c} {n}" for c, n in zip(classes, counts))
          + f" | images without a box: {empty}")
    return 0


def main_exit() -> None:
    sys.exit(main())
