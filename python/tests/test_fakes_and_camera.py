"""The fake stretch_body's lock and the D405 camera over pyrealsense2's software device."""

import os
import subprocess
import sys

import pytest

from svm_hw.d405 import Camera, CameraError


def test_the_body_lock_is_exclusive_across_processes(tmp_path) -> None:
    env = {**os.environ, "SVM_FAKE_STRETCH_DIR": str(tmp_path),
           "PYTHONPATH": os.pathsep.join(sys.path)}
    holder = subprocess.Popen(
        [sys.executable, "-c", "import stretch_body.robot as r, time; b = r.Robot(); "
         "assert b.startup(); print('up', flush=True); time.sleep(30)"],
        env=env, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "up"
        second = subprocess.run(
            [sys.executable, "-c", "import stretch_body.robot as r; print(r.Robot().startup())"],
            env=env, capture_output=True, text=True, timeout=20)
        assert "Another process is already using Stretch" in second.stdout
        assert second.stdout.strip().endswith("False")
    finally:
        holder.kill()
        holder.wait()
    # The kernel released the dead holder's lock.
    third = subprocess.run(
        [sys.executable, "-c", "import stretch_body.robot as r; b = r.Robot(); "
         "print(b.startup()); b.stop()"], env=env, capture_output=True, text=True, timeout=20)
    assert third.stdout.strip() == "True"


def test_the_camera_reads_scale_intrinsics_and_aligned_frames() -> None:
    import svm_fake_d405 as fake

    from svm_hw.messages import RgbdFrame

    dev = fake.make_device(fps=30, width=640, height=480)
    camera = Camera(dev.device, 640, 480, 30, exposure_us=5000.0)
    dev.start()
    try:
        assert camera.depth_scale_m == pytest.approx(fake.DEPTH_UNITS_M)
        assert camera.intrinsics == pytest.approx((fake.FX, fake.FY, fake.CX, fake.CY))
        depth, color, capture_ns = camera.next_frames(5.0)
        frame = RgbdFrame()
        camera.write(frame, depth, color, 7, capture_ns)
        assert frame.header.sequence == 7 and frame.header.width == 640
        assert frame.header.depth_scale_m == pytest.approx(1e-4)
        assert frame.depth[240 * 640 + 320] == 4500  # the wall at 0.45 m
        # The dark target square at the centre, in the colour channel order of the fake.
        assert frame.rgb[3 * (240 * 640 + 320)] == 30
    finally:
        dev.stop()
        camera.stop()


def test_a_camera_without_the_profile_is_refused_naming_it() -> None:
    import svm_fake_d405 as fake

    dev = fake.make_device(fps=30, width=640, height=480)
    with pytest.raises(CameraError, match="no stream.depth format.z16 640x480 @ 15 fps"):
        Camera(dev.device, 640, 480, 15, exposure_us=None)


def test_a_camera_that_stops_delivering_is_reported(monkeypatch) -> None:
    import svm_fake_d405 as fake

    monkeypatch.setenv("SVM_FAKE_D405_STOP_AFTER", "3")
    dev = fake.make_device(fps=30, width=640, height=480)
    camera = Camera(dev.device, 640, 480, 30, exposure_us=None)
    dev.start()
    try:
        for _ in range(2):
            camera.next_frames(5.0)
        with pytest.raises(CameraError, match="unplugged or stopped delivering"):
            for _ in range(5):
                camera.next_frames(0.5)
    finally:
        dev.stop()
        camera.stop()
