"""The fake's `hello_utils`: the exclusive body lock and the signal handler."""

from __future__ import annotations

import fcntl
import os
import time
from typing import IO, Optional


def fake_dir() -> str:
    path = os.environ.get("SVM_FAKE_STRETCH_DIR", "/tmp/svm-fake-stretch")
    os.makedirs(path, exist_ok=True)
    return path


class BodyLock:
    """An flock held for the process's lifetime; the kernel releases it when the process dies,
    as the real `filelock` does."""

    def __init__(self, handle: Optional[IO[str]]) -> None:
        self._handle = handle

    def release(self) -> None:
        if self._handle is not None:
            fcntl.flock(self._handle, fcntl.LOCK_UN)
            self._handle.close()
            self._handle = None


def acquire_body_filelock() -> tuple[bool, BodyLock]:
    """Like the real one: tries for one second, then gives up."""
    handle = open(os.path.join(fake_dir(), "stretch_body_filelock"), "a+")
    deadline = time.monotonic() + 1.0
    while True:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return True, BodyLock(handle)
        except BlockingIOError:
            if time.monotonic() > deadline:
                handle.close()
                return False, BodyLock(None)
            time.sleep(0.05)


class ThreadServiceExit(Exception):
    """Raised by the real module's SIGTERM/SIGINT handler."""


def thread_service_shutdown(signum, frame):  # noqa: ANN001 - the signal module's signature
    raise ThreadServiceExit
