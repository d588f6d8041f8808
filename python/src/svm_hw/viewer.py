"""`svm-viewer`: the viewer stage, backend `rerun`. It subscribes to every topic of a pipeline
and logs the episode to Rerun (`rerun-sdk`), to an `.rrd` file (`--rrd`) or to a running
viewer (`--connect`), on the `capture` timeline (CLOCK_MONOTONIC, seconds):

* `world/camera`: the camera's pose in odom at the frame's capture, by forward kinematics of
  the reported joints over the shipped URDF (`--urdf`); `world/camera/image`: its pinhole,
  with the raw frame (`raw`, JPEG), the inpainted frame (`inpainted`, JPEG), depth (`depth`,
  metres from the frame's scale) and the gripper mask (`mask`, a segmentation);
* `world/camera/image/target` and `.../box`: perception's pixel target and detector box;
* `world/target` and `world/camera/target`: the lifted 3D point in odom and in the camera;
  `world/tool` and `world/camera/tool`: the tool point (grasp centre, or the push tip for a
  push goal) in both;
* `task/phase` and `task/goal`: text logs; `metrics/*`: the servo's remaining error and the
  capture → target and capture → command latencies.

It never slows the pipeline: every input is read latest-only (what it skips is counted as
dropped in its heartbeat), and large images are logged every `--frame-every`-th frame.
"""

from __future__ import annotations

import argparse
import collections
import logging
import math
import os
import sys
import time
from typing import Any, Optional

import numpy as np

from .messages import (
    InpaintedFrame, PixelTarget, PointTarget, RgbdFrame, RobotCommand, RobotState, TargetStatus,
    TaskGoal, TaskPhase, TaskStatus,
)
from .stage import (
    Input, Stage, StageArgs, StageError, check_backend, check_ranges, set_parent_death_signal,
    setup_logging,
)
from .urdf_fk import CAMERA_LINK, GRASP_CENTER_LINK, UrdfChain, odom_from_base, stretch_positions

log = logging.getLogger("svm_hw.viewer")

# The servo's default push-tool tip in the grasp-centre frame (svm-servo's
# `push_tip_in_grasp`).
PUSH_TIP_IN_GRASP = np.array([0.06, 0.0, 0.0, 1.0])
PUSH = 2  # shm_types::Interaction::Push


def _rr() -> Any:
    try:
        import rerun as rr  # noqa: PLC0415 - optional until the stage runs
    except ImportError as e:
        raise StageError(f"cannot import rerun ({e}); scripts/setup-python.sh installs "
                         "rerun-sdk") from e
    return rr


class Viewer:
    def __init__(self, stage: Stage, rr: Any, chain: UrdfChain, frame_every: int,
                 depth_every: int, jpeg_quality: int) -> None:
        self.stage = stage
        self.rr = rr
        self.chain = chain
        self.frame_every = frame_every
        self.depth_every = depth_every
        self.jpeg_quality = jpeg_quality
        n = stage.name
        self.frames: Input[RgbdFrame] = stage.input(n("camera/rgbd"), RgbdFrame)
        self.inpainted: Input[InpaintedFrame] = stage.input(n("inpainter/frame"), InpaintedFrame)
        self.pixels: Input[PixelTarget] = stage.input(n("perception/pixel"), PixelTarget)
        self.points: Input[PointTarget] = stage.input(n("lifter/point"), PointTarget)
        self.states: Input[RobotState] = stage.input(n("robot/state"), RobotState)
        self.status: Input[TaskStatus] = stage.input(n("task/status"), TaskStatus)
        self.goals: Input[TaskGoal] = stage.input(n("task/goal"), TaskGoal)
        self.commands: Input[RobotCommand] = stage.input(n("robot/command"), RobotCommand)
        self.recent_states: collections.deque[RobotState] = collections.deque(maxlen=400)
        self.goal: Optional[TaskGoal] = None
        self.last_phase: Optional[int] = None
        self.frame_count = 0
        self.inpainted_count = 0
        self.last_commanded_capture = 0
        rr.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rr.log("world/camera/image/mask", rr.AnnotationContext(
            [(0, "free", (0, 0, 0, 0)), (255, "gripper", (255, 64, 64, 128))]), static=True)

    def _time(self, ns: int) -> None:
        self.rr.set_time("capture", duration=ns * 1e-9)

    def _state_at(self, ns: int) -> Optional[RobotState]:
        """The newest state at or before `ns` (the oldest kept, if all are later)."""
        for s in reversed(self.recent_states):
            if s.stamp_ns <= ns:
                return s
        return self.recent_states[0] if self.recent_states else None

    def _poses(self, ns: int) -> Optional[tuple[np.ndarray, np.ndarray]]:
        """odom_from_camera and the tool point in odom at `ns`."""
        state = self._state_at(ns)
        if state is None:
            return None
        position = list(state.position)
        joints = stretch_positions(position)
        odom_from_base_link = odom_from_base(position)
        camera = odom_from_base_link @ self.chain.base_from_link(CAMERA_LINK, joints)
        grasp = odom_from_base_link @ self.chain.base_from_link(GRASP_CENTER_LINK, joints)
        push = self.goal is not None and self.goal.interaction == PUSH
        tool = grasp @ (PUSH_TIP_IN_GRASP if push else np.array([0.0, 0.0, 0.0, 1.0]))
        return camera, tool[:3]

    def _log_jpeg(self, entity: str, rgb: Any, width: int, height: int) -> None:
        image = np.frombuffer(rgb, dtype=np.uint8, count=3 * width * height)
        self.rr.log(entity, self.rr.Image(image.reshape(height, width, 3)).compress(
            jpeg_quality=self.jpeg_quality))

    def _next_due(self, frames: Input[Any], count: int) -> tuple[int, Any, bool]:
        """The new frame count, the newest frame of `frames` if it is a `frame_every`-th one
        (else None), and whether depth and mask are due with it. Frames not due are released
        uncopied: each is 1.5 MB."""
        if not frames.has_samples():
            return count, None, False
        count += 1
        if (count - 1) % self.frame_every:
            frames.discard()
            return count, None, False
        return count, frames.latest(), (count - 1) % (self.frame_every * self.depth_every) == 0

    # --- handlers --------------------------------------------------------------------------

    def on_state(self) -> None:
        for s in self.states.drain():
            self.recent_states.append(s)

    def on_goal(self) -> None:
        rr = self.rr
        for g in self.goals.drain():
            self.goal = g if g.goal_id else None
            self._time(int(g.stamp_ns))
            what = (f"label `{g.label.get()}`" if g.label.get()
                    else f"click {g.click_u:.0f},{g.click_v:.0f} on frame {g.click_frame_sequence}")
            rr.log("task/goal", rr.TextLog(f"goal {g.goal_id}: {what}" if g.goal_id else "cancel"))

    def on_status(self) -> None:
        rr = self.rr
        for s in self.status.drain():
            self._time(int(s.stamp_ns))
            if math.isfinite(s.remaining_error_m):
                rr.log("metrics/remaining_error_m", rr.Scalars(s.remaining_error_m))
            if s.phase != self.last_phase:
                self.last_phase = s.phase
                reason = s.reason.get()
                rr.log("task/phase", rr.TextLog(
                    TaskPhase.name_of(s.phase) + (f" ({reason})" if reason else ""),
                    level="WARN" if s.phase == TaskPhase.FAILED else "INFO"))

    def on_command(self) -> None:
        rr = self.rr
        c = self.commands.latest()
        if c is None:
            return
        capture, commanded = int(c.trace.capture_ns), int(c.trace.commanded_ns)
        if capture and commanded and capture != self.last_commanded_capture:
            self.last_commanded_capture = capture
            self._time(capture)
            rr.log("metrics/capture_to_command_ms", rr.Scalars((commanded - capture) * 1e-6))

    def on_frame(self) -> None:
        started = time.perf_counter()
        self.frame_count, f, full = self._next_due(self.frames, self.frame_count)
        if f is None:
            return
        rr = self.rr
        h = f.header
        w, hh = int(h.width), int(h.height)
        n = w * hh
        self._time(int(h.capture_ns))
        poses = self._poses(int(h.capture_ns))
        if poses is not None:
            camera, _ = poses
            rr.log("world/camera", rr.Transform3D(translation=camera[:3, 3],
                                                  mat3x3=camera[:3, :3]))
        i = h.intrinsics
        rr.log("world/camera/image", rr.Pinhole(
            image_from_camera=[[i.fx, 0, i.cx], [0, i.fy, i.cy], [0, 0, 1]],
            resolution=[w, hh], camera_xyz=rr.ViewCoordinates.RDF))
        self._log_jpeg("world/camera/image/raw", f.rgb, w, hh)
        if full:
            depth = np.frombuffer(f.depth, dtype=np.uint16, count=n).reshape(hh, w)
            rr.log("world/camera/image/depth",
                   rr.DepthImage(depth, meter=1.0 / h.depth_scale_m if h.depth_scale_m else 1000.0))
        self.stage.record(started, int(h.sequence))

    def on_inpainted(self) -> None:
        self.inpainted_count, f, full = self._next_due(self.inpainted, self.inpainted_count)
        if f is None:
            return
        rr = self.rr
        h = f.header
        w, hh = int(h.width), int(h.height)
        n = w * hh
        self._time(int(h.capture_ns))
        self._log_jpeg("world/camera/image/inpainted", f.rgb, w, hh)
        if full:
            mask = np.frombuffer(f.mask, dtype=np.uint8, count=n).reshape(hh, w)
            rr.log("world/camera/image/mask", rr.SegmentationImage(mask))
        rr.log("metrics/masked_from_history", rr.Scalars(float(f.filled_from_sources)))

    def on_pixel(self) -> None:
        rr = self.rr
        for p in self.pixels.drain():
            self._time(int(p.capture_ns))
            if math.isfinite(p.u) and math.isfinite(p.v):
                colour = (0, 220, 0) if p.status == TargetStatus.VALID else (255, 160, 0)
                rr.log("world/camera/image/target",
                       rr.Points2D([[p.u, p.v]], radii=6.0, colors=[colour]))
            x0, y0, x1, y1 = (float(v) for v in p.bbox)
            if x1 > x0 and y1 > y0:
                rr.log("world/camera/image/box", rr.Boxes2D(
                    array=[[x0, y0, x1, y1]], array_format=rr.Box2DFormat.XYXY,
                    labels=[f"{p.score:.2f}"]))
            if p.trace.localized_ns and p.capture_ns:
                rr.log("metrics/capture_to_pixel_ms",
                       rr.Scalars((int(p.trace.localized_ns) - int(p.capture_ns)) * 1e-6))

    def on_point(self) -> None:
        rr = self.rr
        for p in self.points.drain():
            self._time(int(p.capture_ns))
            if p.status != TargetStatus.VALID:
                continue
            rr.log("world/target", rr.Points3D([list(p.point_odom)], radii=0.01,
                                               colors=[(0, 220, 0)]))
            rr.log("world/camera/target", rr.Points3D([list(p.point_camera)], radii=0.01,
                                                      colors=[(0, 220, 0)]))
            poses = self._poses(int(p.capture_ns))
            if poses is not None:
                camera, tool = poses
                tool_in_camera = np.linalg.inv(camera) @ np.append(tool, 1.0)
                rr.log("world/tool", rr.Points3D([tool], radii=0.01, colors=[(60, 120, 255)]))
                rr.log("world/camera/tool", rr.Points3D([tool_in_camera[:3]], radii=0.01,
                                                        colors=[(60, 120, 255)]))
                rr.log("metrics/target_to_tool_m",
                       rr.Scalars(float(np.linalg.norm(np.array(p.point_odom) - tool))))


def parse_args(argv: Optional[list[str]] = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="svm-viewer", description="SVM viewer stage, backend `rerun`")
    StageArgs.add_to(parser, default_backend="rerun")
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--rrd", help="write the recording to this .rrd file")
    where.add_argument("--connect", metavar="URL",
                       help="stream to a running viewer (e.g. rerun+http://127.0.0.1:9876/proxy)")
    parser.add_argument("--urdf", required=True, help="the Stretch URDF (camera and tool poses)")
    parser.add_argument("--frame-every", type=int, default=2,
                        help="log every n-th raw and inpainted frame (JPEG costs CPU)")
    parser.add_argument("--depth-every", type=int, default=3,
                        help="of those, log depth and mask every n-th")
    parser.add_argument("--jpeg-quality", type=int, default=80)
    return parser.parse_args(argv)


def main(argv: Optional[list[str]] = None) -> int:
    setup_logging()
    set_parent_death_signal()
    args = parse_args(argv)
    if not check_backend(args.backend, "rerun", "viewer"):
        return 2
    if not check_ranges([("--frame-every", args.frame_every, 1, 100),
                         ("--depth-every", args.depth_every, 1, 100),
                         ("--jpeg-quality", args.jpeg_quality, 10, 100)]):
        return 2
    rr = None
    try:
        rr = _rr()
        chain = UrdfChain(args.urdf)
        rr.init("svm", spawn=False)
        if args.rrd:
            directory = os.path.dirname(os.path.abspath(args.rrd))
            os.makedirs(directory, exist_ok=True)
            rr.save(args.rrd)
        else:
            rr.connect_grpc(args.connect)
        stage = Stage(StageArgs.from_namespace("viewer", args))
        stage.install_signal_handlers()
        viewer = Viewer(stage, rr, chain, args.frame_every, args.depth_every, args.jpeg_quality)
        log.info("viewer running (pid %d): logging to %s", os.getpid(), args.rrd or args.connect)
        reason = stage.run([
            (viewer.states, viewer.on_state), (viewer.goals, viewer.on_goal),
            (viewer.status, viewer.on_status), (viewer.commands, viewer.on_command),
            (viewer.frames, viewer.on_frame), (viewer.inpainted, viewer.on_inpainted),
            (viewer.pixels, viewer.on_pixel), (viewer.points, viewer.on_point),
        ], [])
        log.info("stopping (%s): %d camera frames seen, %d not logged (not due, or a newer one "
                 "waiting); %d inpainted frames not logged; %d commands skipped for newer ones",
                 reason, viewer.frame_count,
                 viewer.frames.skipped, viewer.inpainted.skipped, viewer.commands.skipped)
        return 0
    except (StageError, OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    finally:
        if rr is not None:
            try:
                rr.disconnect()  # flushes and closes the file or the connection
            except Exception as e:  # noqa: BLE001
                log.error("closing the recording failed: %s", e)


def main_exit() -> None:
    """The console entry point: `main()` as the exit status."""
    sys.exit(main())


if __name__ == "__main__":
    sys.exit(main())
