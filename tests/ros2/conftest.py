"""Fixtures of the ROS 2 bridge tests: a zenoh router standing in for ``rmw_zenohd``, and the
outside client (``ros_client.py``, zenoh-ros2-sdk) as processes of their own."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from support import free_port, stop_all, wait_until

from components import zenoh_transport

CLIENT = Path(__file__).with_name("ros_client.py")


@pytest.fixture
def bridge_topics() -> dict[str, str]:
    """The ROS topics the bridge publishes for robot ``ddr1``, with their types (``/clock``
    only on the simulated clock, so not among them)."""
    return {
        "/ddr1/odom": "nav_msgs/msg/Odometry",
        "/tf": "tf2_msgs/msg/TFMessage",
        "/tf_static": "tf2_msgs/msg/TFMessage",
        "/ddr1/reference_path": "nav_msgs/msg/Path",
        "/ddr1/reference": "geometry_msgs/msg/PoseStamped",
        "/ddr1/smc/error": "geometry_msgs/msg/Vector3Stamped",
        "/ddr1/wheel_commands": "sensor_msgs/msg/JointState",
        "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
        "/ddr1/ground_truth": "nav_msgs/msg/Odometry",
    }


class Procs:
    """Processes a test started; every one is stopped at its end, by pid."""

    def __init__(self) -> None:
        self.procs: list[subprocess.Popen] = []

    def start(self, *argv: str, ready: str | None = None, timeout: float = 20.0):
        p = subprocess.Popen(list(argv), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.procs.append(p)
        if ready is not None:
            line = p.stdout.readline()
            err = p.stderr.read() if p.poll() is not None else ""
            assert ready in line, f"{argv[:4]} did not say {ready!r}: {line!r} {err}"
        return p

    def client(self, *args: object, ready: bool = True) -> subprocess.Popen:
        return self.start(
            sys.executable, str(CLIENT), *map(str, args), ready="ready" if ready else None
        )


@pytest.fixture
def procs() -> Iterator[Procs]:
    ps = Procs()
    yield ps
    stop_all(ps.procs)


@pytest.fixture
def ros_router(procs: Procs) -> int:
    """A zenoh router on a free loopback port (what ``rmw_zenohd`` is to a ROS graph)."""
    port = free_port()
    procs.start(
        sys.executable, "-m", "deploy.router", "--listen", f"tcp/127.0.0.1:{port}",
        ready="listening",
    )  # fmt: skip
    assert wait_until(lambda: zenoh_transport.unreachable(f"tcp/127.0.0.1:{port}") is None, 10)
    return port
