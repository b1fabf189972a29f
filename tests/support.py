"""Helpers for tests: free ports, waiting on a condition with a deadline, stopping processes,
a UDP sink.

``tests`` is on ``sys.path`` (pyproject ``pythonpath``): ``from support import wait_until``.
"""

from __future__ import annotations

import contextlib
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

#: The repository's root.
REPO = Path(__file__).resolve().parents[1]


def launch_argv(
    profile: str, *extra: str, port: int = 0, tuio: int = 0, espino: int = 0
) -> list[str]:
    """``deploy/launch PROFILE`` on bus port ``port``, the camera's datagrams on UDP ``tuio``
    and the wheel packets on UDP ``espino`` (each 0: a free one), then ``extra``."""
    return [
        str(REPO / "deploy" / "launch"),
        profile,
        "--port",
        str(port or free_port()),
        "--set",
        f"tuio_port={tuio or free_port(socket.SOCK_DGRAM)}",
        "--set",
        f"espino_port={espino or free_port(socket.SOCK_DGRAM)}",
        *extra,
    ]


def run_launcher(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """``python -m deploy.launcher ARGS`` from the repository, to its end (output captured)."""
    cmd = [sys.executable, "-m", "deploy.launcher", *args]
    return subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=timeout)


def one_line_error(p: subprocess.CompletedProcess) -> str:
    """The one line on stderr of a process that exited 2 (asserted), for the test to check."""
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    return lines[0]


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


def estimate(seq: int, t: int, step: float = 0.1) -> dict:
    """A valid ``estimate`` message stamped ``t`` [ns], point a at x = ``step * seq``."""
    return {
        "seq": seq, "t_capture": t - 1000, "t": t, "a": [step * seq, 0.0], "theta": 0.0,
        "a_dot": [0.0, 0.0], "theta_dot": 0.0, "p": [step * seq + 0.1, 0.0],
        "p_dot": [0.0, 0.0], "method": "kf",
    }  # fmt: skip


#: A valid ``vision/pose`` message: one fiducial seen, neither held nor invalid.
VISION_POSE = {
    "seq": 1, "t_capture": 5, "t": 6, "x": 0.1, "y": 0.2, "theta": 0.3, "n_fiducials": 1,
    "valid": True, "held": False,
}  # fmt: skip


def first_match(inbox: queue.Queue, pred: Callable[[Any], object], timeout: float) -> tuple:
    """``(monotonic time, item)`` of the first item taken from ``inbox`` for which
    ``pred(item)`` is true, within ``timeout`` s; ``(None, None)`` if none came."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            item = inbox.get(timeout=0.05)
        except queue.Empty:
            continue
        if pred(item):
            return time.monotonic(), item
    return None, None


def truth_hz(camera: str = "realistic") -> float:
    """The ``sim/truth`` rate of the single robot's profiles with ``camera``'s preset
    (``deploy/config/firmware-sim-<camera>.toml``)."""
    from components.experiment.robot import firmware_table

    return float(firmware_table(camera)["truth_hz"])


def record_sim_run(path: Path, duration: float, *sinks: Any) -> None:
    """The ``sim`` profile on the simulated clock for ``duration`` s, its messages recorded to
    the MCAP file ``path`` (robot ``ddr1``) and fed to ``sinks``; the run's INFO logs muted."""
    import logging

    from components.recording.mcap_file import McapRecorder
    from deploy.simrun import run_profile

    rec = McapRecorder(path, "ddr1")
    logging.disable(logging.INFO)
    try:
        run_profile("sim", {}, duration=duration, keep=False, sinks=[rec, *sinks])
    finally:
        logging.disable(logging.NOTSET)
    rec.close()


def stop(proc: subprocess.Popen, timeout: float = 10.0, group: bool = False) -> int:
    """SIGTERM ``proc`` and wait for it; SIGKILL it after ``timeout`` s. ``group``: signal its
    whole process group (one started with ``start_new_session=True``, e.g. a launcher and its
    children), even after the leader has exited. Returns its exit code (negative: the signal
    that ended it, so -9 tells of a hang)."""

    def send(sig: int) -> None:
        if not group:
            proc.send_signal(sig)  # a no-op once the process is gone
            return
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)

    if group or proc.poll() is None:
        send(signal.SIGTERM)
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        send(signal.SIGKILL)
        return proc.wait()


def stop_all(procs: list[subprocess.Popen]) -> None:
    """SIGTERM every process still running, then wait; SIGKILL what is left after 10 s."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    for p in procs:
        stop(p)


class UdpSink:
    """A UDP socket on a free loopback port whose thread records every datagram it receives,
    as ``(time, data)`` (:meth:`receive`: monotonic seconds), in :attr:`packets`."""

    def __init__(self, rcvbuf: int = 0, timeout: float = 0.05) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if rcvbuf:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(timeout)
        self.port = self.sock.getsockname()[1]
        self.packets: list[tuple[Any, bytes]] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def receive(self) -> tuple[Any, bytes]:
        """One datagram and its arrival time (a subclass may stamp it otherwise)."""
        data, _ = self.sock.recvfrom(2048)
        return time.monotonic(), data

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                item = self.receive()
            except TimeoutError:
                continue
            except OSError:
                return
            with self._lock:
                self.packets.append(item)

    def snapshot(self) -> list[tuple[Any, bytes]]:
        """What has arrived so far."""
        with self._lock:
            return list(self.packets)

    def take(self) -> list[tuple[Any, bytes]]:
        """What has arrived since the last take, forgotten here."""
        with self._lock:
            out, self.packets = self.packets, []
        return out

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.sock.close()
