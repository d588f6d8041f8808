"""Time on `CLOCK_MONOTONIC`, the one clock every SVM message is stamped on.

`stretch_body` stamps its status with wall-clock time (`time.time()`), and the RealSense
driver stamps frames on the host's wall clock (global and system time domains) or the
camera's own clock (hardware domain). Both are converted here: a wall-clock instant maps to
`now_monotonic - (now_wall - instant)`, a device-clock instant through the smallest
arrival-minus-device offset seen so far (a frame never arrives before it was captured).
"""

from __future__ import annotations

import time


def monotonic_ns() -> int:
    """`CLOCK_MONOTONIC` in nanoseconds (as `shm_types::monotonic_ns`)."""
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def monotonic_from_wall_s(wall_s: float) -> int:
    """The `CLOCK_MONOTONIC` instant (ns) of a wall-clock instant (s since the epoch). An
    instant in the future (a clock step) maps to now."""
    now_mono = monotonic_ns()
    age_ns = int((time.time() - wall_s) * 1e9)
    return now_mono - max(0, age_ns)


class DeviceClock:
    """Maps a device clock (ms) to `CLOCK_MONOTONIC` by the smallest offset between arrival
    and device stamp: the estimate approaches the true offset from above and never puts a
    capture after its arrival."""

    def __init__(self) -> None:
        self._offset_ns: int | None = None

    def to_monotonic_ns(self, device_ms: float, arrival_ns: int) -> int:
        device_ns = int(device_ms * 1e6)
        offset = arrival_ns - device_ns
        if self._offset_ns is None or offset < self._offset_ns:
            self._offset_ns = offset
        return device_ns + self._offset_ns
