"""The real ddr-gateway behind the secure router obeys the controller and nobody else.

Hand-derived bytes (eq. A.1, W_SAT = 100 rpm, full scale 200 rpm):
  controller: +2 rad/s = 19.099 rpm -> 128 - 128*19.099/200 = 115.78 -> 116;
  camera_sim: -5 rad/s = -47.746 rpm -> 128 + 127*47.746/200 = 158.32 -> 158.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest
from support import REPO, UdpSink, stop, velocity_command

from components import bus


def _wheel_bytes(sink: UdpSink) -> list[tuple[int, ...]]:
    """The 2-byte wheel packets the stand-in ESPino has received, as tuples of bytes."""
    return [tuple(data) for _, data in sink.snapshot()]


def _node(certs, component: str) -> bus.Node:
    d, _ = certs
    opts = bus.BusOptions(mode="client", zenoh_config=str(d / "zenoh" / f"{component}.json5"))
    return bus.open_node(component, opts)


@pytest.fixture
def gateway_proc(certs, router, tmp_path):
    d, _ = certs
    sink = UdpSink()
    log = open(tmp_path / "gateway.log", "w")  # noqa: SIM115 - closed below
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "components.gateway.main",
            "--zenoh-mode",
            "client",
            "--zenoh-config",
            str(d / "zenoh" / "gateway.json5"),
            "--espino",
            f"127.0.0.1:{sink.port}",
        ],
        cwd=REPO,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    yield proc, sink
    stop(proc)
    log.close()
    sink.close()
    if proc.returncode not in (0, -signal.SIGTERM):
        print((tmp_path / "gateway.log").read_text())


def test_real_gateway_obeys_only_the_controller(certs, gateway_proc):
    proc, sink = gateway_proc
    with (
        _node(certs, "monitor") as mon,
        _node(certs, "camera_sim") as cam,
        _node(certs, "controller") as ctl,
    ):
        assert bus.wait_alive(mon, ["gateway", "camera_sim", "controller"], timeout=20.0)
        # A valid certificate with the wrong identity tries to drive the robot for 1.5 s.
        pub_cam = cam.publisher(bus.CMD_WHEELS)
        n0 = len(_wheel_bytes(sink))
        end = time.monotonic() + 1.5
        seq = 0
        while time.monotonic() < end:
            seq += 1
            pub_cam.put(velocity_command(seq, -5.0))
            time.sleep(0.05)
        during_attack = _wheel_bytes(sink)[n0:]
        # The controller drives it.
        pub = ctl.publisher(bus.CMD_WHEELS)
        ok = False
        deadline = time.monotonic() + 10.0
        s = 1000
        while time.monotonic() < deadline and not ok:
            s += 1
            pub.put(velocity_command(s, 2.0))
            time.sleep(0.05)
            ok = (116, 116) in _wheel_bytes(sink)
        status = bus.query_status(mon, "gateway", timeout=3.0)
    print(
        f"\nsecure gateway: {len(during_attack)} packets during camera_sim's attack, all "
        f"{sorted(set(during_attack))}; controller's (116, 116) arrived: {ok}; "
        f"gateway counters {status and status['counters']}"
    )
    assert proc.poll() is None
    assert during_attack, "the gateway's watchdog should keep sending stop packets"
    assert set(during_attack) == {(128, 128)}
    assert (158, 158) not in _wheel_bytes(sink)
    assert ok
