"""Fixtures for the process-shell tests: a zenoh hub on a free loopback port, real processes.

Every process joins the bus as a peer that listens on an ephemeral loopback port and connects
to the test's hub; zenoh's gossip then links the peers directly (a peer that only connects
would not hear the other connecting peers).
"""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest
from support import free_port

from components import bus

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def hub():
    """The test's own node, listening on a free loopback port; ``hub.args`` for processes."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    node = bus.open_node("test", bus.BusOptions(listen=(ep,)))
    node.endpoint = ep
    node.args = ["--connect", ep, "--listen", "tcp/127.0.0.1:0"]
    with node:
        yield node


@pytest.fixture
def procs(tmp_path):
    """``start(name, module, *args)`` runs ``python -m module args``; all are stopped after."""
    started: list[tuple[str, subprocess.Popen, object]] = []

    def start(name: str, module: str, *args: str) -> subprocess.Popen:
        log = open(tmp_path / f"{name}.log", "w")  # noqa: SIM115 - closed at teardown
        p = subprocess.Popen(
            [sys.executable, "-m", module, *map(str, args)],
            cwd=REPO,
            stdout=log,
            stderr=subprocess.STDOUT,
        )
        started.append((name, p, log))
        return p

    start.logs = tmp_path
    yield start
    for _, p, _ in reversed(started):
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    for name, p, log in reversed(started):
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
        log.close()
        if p.returncode not in (0, -signal.SIGTERM):
            print(f"--- {name} exited {p.returncode}:\n{(tmp_path / f'{name}.log').read_text()}")


class UdpSink:
    """A plain UDP socket on a free loopback port recording (monotonic time, datagram)."""

    def __init__(self) -> None:
        import socket
        import threading
        import time

        self._time = time.monotonic
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.1)
        self.port = self.sock.getsockname()[1]
        self.packets: list[tuple[float, bytes]] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                data, _ = self.sock.recvfrom(2048)
            except TimeoutError:
                continue
            except OSError:
                return
            with self._lock:
                self.packets.append((self._time(), data))

    def snapshot(self) -> list[tuple[float, bytes]]:
        with self._lock:
            return list(self.packets)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.sock.close()


@pytest.fixture
def udp_sink():
    sink = UdpSink()
    yield sink
    sink.close()
