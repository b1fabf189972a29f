"""Fixtures for the process-shell tests: a zenoh hub on a free loopback port, real processes.

Every process joins the bus as a peer that listens on an ephemeral loopback port and connects
to the test's hub; zenoh's gossip then links the peers directly (a peer that only connects
would not hear the other connecting peers).
"""

from __future__ import annotations

import signal
import subprocess
import sys

import pytest
from support import REPO, UdpSink, free_port, stop_all

from components import bus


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
    stop_all([p for _, p, _ in reversed(started)])
    for name, p, log in reversed(started):
        log.close()
        if p.returncode not in (0, -signal.SIGTERM):
            print(f"--- {name} exited {p.returncode}:\n{(tmp_path / f'{name}.log').read_text()}")


@pytest.fixture
def udp_sink():
    sink = UdpSink()
    yield sink
    sink.close()
