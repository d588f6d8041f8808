"""A fake D405 for tests: a `pyrealsense2.software_device` shaped like the real camera (one
"Stereo Module" sensor with z16 depth and rgb8 colour, depth units 0.0001 m, a settable
exposure) fed with synthetic frames of a textured wall (python/fakes/README.md)."""

from __future__ import annotations

import os
import threading
import time
from typing import Any

import numpy as np
import pyrealsense2 as rs

# What the fake declares; the tests check that the frames carry exactly this.
FX, FY, CX, CY = 385.5, 385.0, 321.25, 239.75
DEPTH_UNITS_M = 0.0001


def wall_images(width: int, height: int, depth_m: float) -> tuple[np.ndarray, np.ndarray]:
    """A flat wall `depth_m` in front of the camera with a texture a tracker can hold: blobs
    of many sizes on a smooth gradient, and a dark square target at the centre."""
    rng = np.random.default_rng(405)
    v, u = np.mgrid[0:height, 0:width].astype(np.float32)
    image = 110 + 40 * np.sin(u / 37.0) * np.cos(v / 29.0)
    for _ in range(160):
        cu, cv = rng.uniform(0, width), rng.uniform(0, height)
        r = rng.uniform(3, 18)
        image += rng.uniform(-70, 70) * np.exp(-((u - cu) ** 2 + (v - cv) ** 2) / (2 * r * r))
    image[height // 2 - 12:height // 2 + 12, width // 2 - 12:width // 2 + 12] = 30
    gray = np.clip(image, 0, 255).astype(np.uint8)
    color = np.stack([gray, (gray * 0.9).astype(np.uint8), (gray * 0.8).astype(np.uint8)], -1)
    depth = np.full((height, width), int(round(depth_m / DEPTH_UNITS_M)), np.uint16)
    return np.ascontiguousarray(color), depth


class FakeD405:
    """The software device and the thread that feeds it at `fps`."""

    def __init__(self, fps: int, width: int, height: int) -> None:
        self.fps, self.width, self.height = fps, width, height
        self.stop_after = int(os.environ.get("SVM_FAKE_D405_STOP_AFTER", "0"))
        depth_m = float(os.environ.get("SVM_FAKE_D405_DEPTH_M", "0.45"))
        self.color, self.depth = wall_images(width, height, depth_m)
        self.device = rs.software_device()
        self.device.register_info(rs.camera_info.name, "Intel RealSense D405 (software)")
        self.device.register_info(rs.camera_info.serial_number, "000000000405")
        self.sensor = self.device.add_sensor("Stereo Module")
        intr = rs.intrinsics()
        intr.width, intr.height = width, height
        intr.fx, intr.fy, intr.ppx, intr.ppy = FX, FY, CX, CY
        intr.model = rs.distortion.brown_conrady
        intr.coeffs = [0.0] * 5
        self.profiles = {}
        for uid, (stream, fmt, bpp) in enumerate(((rs.stream.depth, rs.format.z16, 2),
                                                  (rs.stream.color, rs.format.rgb8, 3))):
            vs = rs.video_stream()
            vs.type, vs.index, vs.uid = stream, 0, uid
            vs.width, vs.height, vs.fps, vs.bpp, vs.fmt = width, height, fps, bpp, fmt
            vs.intrinsics = intr
            self.profiles[stream] = self.sensor.add_video_stream(vs)
        identity = rs.extrinsics()
        identity.rotation = [1, 0, 0, 0, 1, 0, 0, 0, 1]
        identity.translation = [0, 0, 0]
        self.profiles[rs.stream.depth].register_extrinsics_to(self.profiles[rs.stream.color],
                                                              identity)
        self.sensor.add_read_only_option(rs.option.depth_units, DEPTH_UNITS_M)
        # pyrealsense2 2.59 reads option_range's positional arguments as (min, max, default,
        # step), checked by reading them back.
        self.sensor.add_option(rs.option.exposure, rs.option_range(1, 165000, 33000, 1), True)
        self.sensor.add_option(rs.option.enable_auto_exposure, rs.option_range(0, 1, 1, 1), True)
        self.device.create_matcher(rs.matchers.dlr_c)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._feed, daemon=True, name="fake-d405")
        self.delivered = 0

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)

    def _feed(self) -> None:
        period = 1.0 / self.fps
        number = 0
        while not self._stop.wait(period):
            if self.stop_after and number >= self.stop_after:
                continue  # unplugged: the device stops delivering
            stamp_ms = time.time() * 1000.0
            for stream, pixels, bpp in ((rs.stream.depth, self.depth, 2),
                                        (rs.stream.color, self.color, 3)):
                frame = rs.software_video_frame()
                frame.pixels = pixels
                frame.bpp = bpp
                frame.stride = self.width * bpp
                frame.timestamp = stamp_ms
                frame.domain = rs.timestamp_domain.global_time
                frame.frame_number = number
                frame.profile = self.profiles[stream].as_video_stream_profile()
                if stream == rs.stream.depth:
                    frame.depth_units = DEPTH_UNITS_M
                self.sensor.on_video_frame(frame)
            number += 1
            self.delivered = number


def make_device(fps: int, width: int, height: int) -> Any:
    return FakeD405(fps, width, height)
