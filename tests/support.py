"""Helpers for tests: free ports, waiting on a condition with a deadline, stopping processes.

``tests`` is on ``sys.path`` (pyproject ``pythonpath``): ``from support import wait_until``.
"""

from __future__ import annotations

import signal
import socket
import subprocess
import time
from collections.abc import Callable


def free_port(kind: int = socket.SOCK_STREAM) -> int:
    """A port on 127.0.0.1 that is free now (TCP by default, UDP with SOCK_DGRAM)."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until(pred: Callable[[], object], timeout: float, interval: float = 0.02) -> bool:
    """Poll ``pred`` until it is truthy or ``timeout`` seconds pass; return the last result."""
    deadline = time.monotonic() + timeout
    while True:
        if pred():
            return True
        if time.monotonic() >= deadline:
            return bool(pred())
        time.sleep(interval)


def velocity_command(seq: int, w: float) -> dict:
    """A valid ``cmd/wheels`` message asking both wheels for ``w`` rad/s, stamped now."""
    now = time.time_ns()
    return dict(
        seq=seq,
        t_capture=now,
        t=now,
        kind="velocity",
        right=w,
        left=w,
        law="sta",
        e1=[0.0, 0.0],
        e2=None,
    )


def stop_all(procs: list[subprocess.Popen]) -> None:
    """SIGTERM every process still running, then wait; SIGKILL what is left after 10 s."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
