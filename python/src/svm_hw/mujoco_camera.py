"""`svm-camera-mujoco`: the camera stage's `mujoco` backend, the D405 in the MuJoCo world.

As the Rust world's `sim` camera: every frame period (`--fps`, the scene file's by default)
it takes the newest `sim/world` truth of the robot stage, sets its own copy of the episode's
model to the state the truth carries (MuJoCo's `qpos`), renders the wrist camera with MuJoCo's
renderer (svm_hw.mujoco_render: colour and depth in one pass, headless through EGL), applies
the D405's errors and publishes the frame on `camera/rgbd`, stamped with the truth's stamp —
the instant whose world it shows. A new episode in the truth rebuilds the model from
`svm sim scene`.
"""

from __future__ import annotations

import argparse
import ctypes
import logging
import sys
import time
from typing import Optional

import numpy as np

from .clock import monotonic_ns
from .messages import TASK_FAMILIES, RgbdFrame, SimWorld
from .mujoco_render import DepthSensor, WristRenderer, use_egl
from .mujoco_scene import SceneError, SceneModel, build, describe, svm_binary
from .mujoco_world import set_state
from .stage import (
    Stage, StageArgs, check_backend, check_ranges, set_parent_death_signal, setup_logging,
)

log = logging.getLogger("svm_hw.mujoco_camera")

# The geom pass (where depth drops out on metal and dark surfaces) runs on every this many
# frames; the frames between reuse its map (the view moves a few pixels a frame).
GEOM_PASS_EVERY = 3


class View:
    """One episode's model, renderer and depth sensor."""

    def __init__(self, scene: SceneModel, key: tuple[int, int, int]) -> None:
        import mujoco  # noqa: PLC0415

        self.key = key
        self.scene = scene
        self.data = mujoco.MjData(scene.model)
        self.renderer = WristRenderer(scene)
        episode, seed, _ = key
        self.sensor = DepthSensor(scene.description, (seed * 1_000_003) ^ episode)
        self.frames = 0
        self.metal: Optional[np.ndarray] = None
        self.dark: Optional[np.ndarray] = None

    def capture(self, truth: SimWorld) -> tuple[np.ndarray, np.ndarray]:
        qpos = np.ctypeslib.as_array(truth.qpos)[: truth.qpos_len]
        set_state(self.scene.model, self.data, qpos)
        rgb, depth = self.renderer.render(self.data)
        if self.frames % GEOM_PASS_EVERY == 0:
            geoms = np.repeat(np.repeat(self.renderer.geoms(self.data), 2, 0), 2, 1)
            seen = geoms >= 0
            index = np.maximum(geoms, 0)
            self.metal = self.scene.metal_geoms[index] & seen
            self.dark = self.scene.dark_geoms[index] & seen
        self.frames += 1
        return self.sensor.apply(rgb, depth, self.metal, self.dark)

    def close(self) -> None:
        self.renderer.close()


class MujocoCameraStage:
    def __init__(self, stage: Stage, svm: str, scenes: Optional[str]) -> None:
        self.stage = stage
        self.svm = svm
        self.scenes = scenes
        self.truths = stage.input(stage.name("sim/world"), SimWorld)
        self.frames_out = stage.output(stage.name("camera/rgbd"), RgbdFrame)
        self.view: Optional[View] = None
        self._held: Optional[SimWorld] = None
        self.last_stamp = 0
        # Frame numbers keep growing across restarts of this stage: milliseconds of the clock.
        self.sequence = monotonic_ns() // 1_000_000

    def on_frame_tick(self) -> None:
        truth = self.truths.latest() or self._held
        if truth is None or truth.stamp_ns == self.last_stamp:
            return
        self._held = truth
        started = time.perf_counter()
        key = (int(truth.episode), int(truth.scene_seed), int(truth.family))
        if self.view is None or self.view.key != key:
            if not 0 <= truth.family < len(TASK_FAMILIES):
                log.error("sim/world: unknown task family code %d", truth.family)
                return
            family = TASK_FAMILIES[truth.family]
            try:
                scene = build(describe(self.svm, family, key[1], self.scenes))
            except SceneError as e:
                log.error("episode %d: %s", key[0], e)
                return
            if self.view is not None:
                self.view.close()
            self.view = View(scene, key)
            # Blocking, between two heartbeats: config/mujoco.toml's heartbeat timeout allows it.
            log.info("episode %d: rendering %s (its model and renderer made in %.2f s)", key[0],
                     scene.description["id"], time.perf_counter() - started)
        rgb, depth = self.view.capture(truth)
        self.last_stamp = truth.stamp_ns
        self.sequence += 1
        camera = self.view.scene.description["camera"]
        sequence = self.sequence

        def fill(f: RgbdFrame) -> None:
            h = f.header
            h.sequence = sequence
            h.capture_ns = truth.stamp_ns
            h.width, h.height = rgb.shape[1], rgb.shape[0]
            h.intrinsics.fx, h.intrinsics.fy = camera["fx"], camera["fy"]
            h.intrinsics.cx, h.intrinsics.cy = camera["cx"], camera["cy"]
            h.depth_scale_m = camera["depth_scale_m"]
            h.trace.capture_ns = truth.stamp_ns
            n = rgb.shape[0] * rgb.shape[1]
            ctypes.memmove(ctypes.addressof(f.rgb), np.ascontiguousarray(rgb).ctypes.data, 3 * n)
            ctypes.memmove(ctypes.addressof(f.depth), np.ascontiguousarray(depth).ctypes.data,
                           2 * n)

        self.frames_out.publish(fill)
        self.stage.record(started, sequence)


def main(argv: Optional[list[str]] = None) -> int:
    setup_logging()
    set_parent_death_signal()
    use_egl()
    parser = argparse.ArgumentParser(prog="svm-camera-mujoco", description=__doc__.split("\n\n")[0])
    StageArgs.add_to(parser, default_backend="mujoco")
    parser.add_argument("--fps", type=float, default=15.0, help="frame rate")
    parser.add_argument("--scenes", default=None, help="scene-distribution spec (TOML)")
    parser.add_argument("--svm", default=None, help="the svm binary that describes scenes")
    ns = parser.parse_args(argv)
    args = StageArgs.from_namespace("camera", ns)
    if not check_backend(args.backend, "mujoco", "camera"):
        return 2
    if not check_ranges([("--fps", ns.fps, 1.0, 60.0)]):
        return 2
    try:
        svm = svm_binary(ns.svm)
    except SceneError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    stage = Stage(args)
    camera = MujocoCameraStage(stage, svm, ns.scenes)
    stage.install_signal_handlers()
    # Truths arrive at the robot's rate and wake nothing: each frame tick takes the newest.
    reason = stage.run([], [(1.0 / ns.fps, camera.on_frame_tick)])
    log.info("stopped (%s)", reason)
    return 0


def main_exit() -> None:
    sys.exit(main())


if __name__ == "__main__":
    main_exit()

