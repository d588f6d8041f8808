"""`svm-camera-d405`: the camera stage's `d405` backend, an Intel RealSense D405 through
`pyrealsense2`.

The device is opened at the sensor level (each sensor opened with the stream profiles it
offers, all started into one `rs.syncer`), which works the same on a real D405 (one "Stereo
Module" delivers depth and colour) and on a D435-like device (two sensors), and on a
`pyrealsense2.software_device` (the tests' fake camera, `--software-device MODULE`). Depth
z16 is aligned to colour rgb8 (`rs.align`), the depth scale comes from the depth sensor and
the intrinsics from the colour profile, and each frame is written in place into a loaned
`RgbdFrame`, stamped by converting the device's timestamp to CLOCK_MONOTONIC. A camera that
is unplugged or stops delivering ends the process with status 1, so that the supervisor
restarts it.
"""

from __future__ import annotations

import argparse
import ctypes
import importlib
import logging
import os
import sys
import threading
import time
from typing import Any, Optional

import numpy as np

from .clock import DeviceClock, monotonic_from_wall_s, monotonic_ns
from .messages import MAX_HEIGHT, MAX_WIDTH, RgbdFrame
from .stage import (
    Stage, StageArgs, StageError, check_backend, check_ranges, set_parent_death_signal,
    setup_logging,
)

log = logging.getLogger("svm_hw.d405")


class CameraError(RuntimeError):
    """The camera cannot be opened or stopped delivering; the message says which and why."""


def _rs() -> Any:
    try:
        import pyrealsense2 as rs  # noqa: PLC0415 - optional at import time, for --help
    except ImportError as e:
        raise CameraError(f"cannot import pyrealsense2 ({e}); pip install pyrealsense2 "
                          "(and Debian's libusb-1.0-0)") from e
    return rs


class Camera:
    """An opened, streaming RealSense device: depth aligned to colour."""

    def __init__(self, device: Any, width: int, height: int, fps: int,
                 exposure_us: Optional[float]) -> None:
        rs = _rs()
        self.rs = rs
        self.device = device
        wanted = {
            rs.stream.depth: rs.format.z16,
            rs.stream.color: rs.format.rgb8,
        }
        chosen: dict[int, tuple[Any, list[Any]]] = {}
        found: dict[Any, Any] = {}
        offered: list[str] = []
        for index, sensor in enumerate(device.query_sensors()):
            for profile in sensor.get_stream_profiles():
                if not profile.is_video_stream_profile():
                    continue
                video = profile.as_video_stream_profile()
                stream, fmt = profile.stream_type(), profile.format()
                offered.append(f"{stream} {fmt} {video.width()}x{video.height()}@{profile.fps()}")
                if (wanted.get(stream) == fmt and stream not in found
                        and video.width() == width and video.height() == height
                        and profile.fps() == fps):
                    found[stream] = (index, sensor, profile)
                    chosen.setdefault(index, (sensor, []))[1].append(profile)
        for stream, fmt in wanted.items():
            if stream not in found:
                raise CameraError(
                    f"the camera offers no {stream} {fmt} {width}x{height} @ {fps} fps profile; "
                    f"it offers: {', '.join(sorted(set(offered))) or 'nothing'}")
        _, depth_sensor, _ = found[rs.stream.depth]
        _, color_sensor, color_profile = found[rs.stream.color]
        self.depth_scale_m = float(depth_sensor.as_depth_sensor().get_depth_scale())
        intr = color_profile.as_video_stream_profile().get_intrinsics()
        self.intrinsics = (float(intr.fx), float(intr.fy), float(intr.ppx), float(intr.ppy))
        self.width, self.height = width, height
        if exposure_us is not None:
            self._set_exposure(color_sensor, exposure_us)
        self.syncer = rs.syncer()
        self.sensors = [sensor for sensor, _ in chosen.values()]
        for sensor, profiles in chosen.values():
            sensor.open(profiles)
        for sensor in self.sensors:
            sensor.start(self.syncer)
        self.align = rs.align(rs.stream.color)
        self.clock = DeviceClock()

    def _set_exposure(self, sensor: Any, exposure_us: float) -> None:
        rs = self.rs
        if not sensor.supports(rs.option.exposure):
            raise CameraError("--exposure-us: the colour sensor has no exposure option")
        if sensor.supports(rs.option.enable_auto_exposure):
            sensor.set_option(rs.option.enable_auto_exposure, 0)
        try:
            sensor.set_option(rs.option.exposure, float(exposure_us))
        except RuntimeError as e:
            rng = sensor.get_option_range(rs.option.exposure)
            raise CameraError(f"--exposure-us {exposure_us}: {e} (range {rng.min}..{rng.max}, "
                              f"step {rng.step})") from e
        log.info("exposure fixed at %.0f us", sensor.get_option(rs.option.exposure))

    def next_frames(self, timeout_s: float) -> tuple[Any, Any, int]:
        """The next depth and colour pair, depth aligned to colour, and its capture instant on
        CLOCK_MONOTONIC. Raises CameraError when nothing arrives within `timeout_s`."""
        rs = self.rs
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise CameraError(f"no frame for {timeout_s:.1f} s: the camera was unplugged "
                                  "or stopped delivering")
            try:
                frames = self.syncer.wait_for_frames(max(1, int(left * 1000)))
            except RuntimeError as e:
                raise CameraError(f"no frame for {timeout_s:.1f} s ({e}): the camera was "
                                  "unplugged or stopped delivering") from e
            arrival_ns = monotonic_ns()
            if frames.size() < 2:
                continue  # the syncer hands over a lone frame while it pairs the streams
            aligned = self.align.process(frames)
            depth, color = aligned.get_depth_frame(), aligned.get_color_frame()
            if not depth or not color:
                continue
            return depth, color, self._capture_ns(color, arrival_ns)

    def _capture_ns(self, frame: Any, arrival_ns: int) -> int:
        rs = self.rs
        ms = frame.get_timestamp()
        domain = frame.get_frame_timestamp_domain()
        if domain in (rs.timestamp_domain.global_time, rs.timestamp_domain.system_time):
            return min(monotonic_from_wall_s(ms / 1000.0), arrival_ns)
        return self.clock.to_monotonic_ns(ms, arrival_ns)

    def write(self, frame: RgbdFrame, depth: Any, color: Any, sequence: int,
              capture_ns: int) -> None:
        h = frame.header
        h.sequence = sequence
        h.capture_ns = capture_ns
        h.width, h.height = self.width, self.height
        h.intrinsics.fx, h.intrinsics.fy, h.intrinsics.cx, h.intrinsics.cy = self.intrinsics
        h.depth_scale_m = self.depth_scale_m
        h.trace.capture_ns = capture_ns
        n = self.width * self.height
        # One copy from the driver's buffer into shared memory per image; no intermediate.
        rgb = memoryview(color.get_data())
        dep = memoryview(depth.get_data())
        if rgb.nbytes != 3 * n or dep.nbytes != 2 * n:
            raise CameraError(f"frame of {rgb.nbytes} colour and {dep.nbytes} depth bytes; "
                              f"expected {3 * n} and {2 * n}")
        ctypes.memmove(ctypes.addressof(frame.rgb), _address(rgb), 3 * n)
        ctypes.memmove(ctypes.addressof(frame.depth), _address(dep), 2 * n)

    def stop(self) -> None:
        for sensor in self.sensors:
            try:
                sensor.stop()
                sensor.close()
            except RuntimeError:
                pass


def _address(view: memoryview) -> int:
    """The address of a (read-only) buffer, for memmove: pyrealsense2's buffers are read
    through numpy, without a copy."""
    return int(np.frombuffer(view, dtype=np.uint8).ctypes.data)


def find_device(serial: Optional[str]) -> tuple[Any, Any]:
    """The RealSense device to use (by serial, or the only D405) and its context."""
    rs = _rs()
    context = rs.context()
    devices = list(context.query_devices())
    described = [f"{d.get_info(rs.camera_info.name)} ({d.get_info(rs.camera_info.serial_number)})"
                 for d in devices]
    if serial:
        for d in devices:
            if d.get_info(rs.camera_info.serial_number) == serial:
                return d, context
        raise CameraError(f"no RealSense camera with serial {serial}; connected: "
                          f"{', '.join(described) or 'none'}")
    d405 = [d for d in devices if "D405" in d.get_info(rs.camera_info.name)]
    if len(d405) == 1:
        return d405[0], context
    if not d405:
        raise CameraError("no RealSense D405 found (is it plugged in? `rs-enumerate-devices` "
                          f"lists what librealsense sees); connected: {', '.join(described) or 'none'}")
    raise CameraError(f"{len(d405)} D405 cameras; pick one with --serial: {', '.join(described)}")


class CameraStage:
    def __init__(self, stage: Stage, camera: Camera, timeout_s: float) -> None:
        self.stage = stage
        self.camera = camera
        self.timeout_s = timeout_s
        self.frames = stage.output(stage.name("camera/rgbd"), RgbdFrame)
        # Never reuse a predecessor's numbers: start at the monotonic clock in ms, as the
        # Rust cameras do.
        self.sequence = monotonic_ns() // 1_000_000
        self.failure: Optional[BaseException] = None

    def capture(self) -> None:
        first = True
        try:
            while not self.stage.stopping:
                depth, color, capture_ns = self.camera.next_frames(
                    max(self.timeout_s, 5.0) if first else self.timeout_s)
                first = False
                started = time.perf_counter()
                self.sequence += 1
                seq = self.sequence
                self.frames.publish(lambda f: self.camera.write(f, depth, color, seq, capture_ns))
                self.stage.record(started, seq)
        except BaseException as e:  # noqa: BLE001 - the stage ends on any capture failure
            if not self.stage.stopping:
                self.failure = e
                self.stage.request_stop(f"capture failed: {e}")

    def run(self) -> str:
        thread = threading.Thread(target=self.capture, name="svm-capture", daemon=True)
        thread.start()
        reason = self.stage.run([], [])
        thread.join(timeout=2.0)
        return reason


def parse_args(argv: Optional[list[str]] = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="svm-camera-d405",
                                     description="SVM camera stage, backend `d405`")
    StageArgs.add_to(parser, default_backend="d405")
    parser.add_argument("--fps", type=int, default=15, choices=[15, 30])
    parser.add_argument("--serial", default=None, help="the camera's serial (default: the only D405)")
    parser.add_argument("--exposure-us", type=float, default=None,
                        help="fixed colour exposure (us); default: auto exposure")
    parser.add_argument("--frame-timeout-s", type=float, default=1.0,
                        help="no frame for this long: the camera is gone, exit 1")
    parser.add_argument("--software-device", metavar="MODULE",
                        default=os.environ.get("SVM_D405_SOFTWARE_DEVICE") or None,
                        help="tests only: a module whose make_device() returns a fed "
                             "pyrealsense2.software_device instead of a real camera "
                             "(python/fakes/svm_fake_d405.py); default: "
                             "$SVM_D405_SOFTWARE_DEVICE")
    return parser.parse_args(argv)


def main(argv: Optional[list[str]] = None) -> int:
    setup_logging()
    set_parent_death_signal()
    args = parse_args(argv)
    if not check_backend(args.backend, "d405", "camera"):
        return 2
    if not check_ranges([("--frame-timeout-s", args.frame_timeout_s, 0.1, 10.0)]):
        return 2
    camera: Optional[Camera] = None
    feeder: Any = None
    try:
        if args.software_device:
            log.warning("no camera: frames of the software device of `%s`",
                        args.software_device)
            feeder = importlib.import_module(args.software_device).make_device(
                fps=args.fps, width=MAX_WIDTH, height=MAX_HEIGHT)
            device = feeder.device
        else:
            device, _context = find_device(args.serial)
        camera = Camera(device, MAX_WIDTH, MAX_HEIGHT, args.fps, args.exposure_us)
        if feeder is not None:
            feeder.start()
        stage = Stage(StageArgs.from_namespace("camera", args))
        stage.install_signal_handlers()
        node = CameraStage(stage, camera, args.frame_timeout_s)
        log.info("d405 camera stage running (pid %d): %dx%d @ %d fps, depth scale %g m, "
                 "fx %.1f fy %.1f cx %.1f cy %.1f", os.getpid(), MAX_WIDTH, MAX_HEIGHT,
                 args.fps, camera.depth_scale_m, *camera.intrinsics)
        reason = node.run()
        if node.failure is not None:
            raise node.failure
        log.info("stopping (%s) after %d frames", reason, stage.processed)
        return 0
    except (CameraError, StageError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    except Exception as e:  # noqa: BLE001 - one line, then a non-zero exit
        print(f"error: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    finally:
        if feeder is not None:
            feeder.stop()
        if camera is not None:
            camera.stop()



def main_exit() -> None:
    """The console entry point: `main()` as the exit status."""
    sys.exit(main())


if __name__ == "__main__":
    sys.exit(main())
