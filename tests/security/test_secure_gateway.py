"""The real ddr-gateway behind the secure router obeys the controller and nobody else.

Hand-derived bytes (eq. A.1, W_SAT = 100 rpm, full scale 200 rpm):
  controller: +2 rad/s = 19.099 rpm -> 128 - 128*19.099/200 = 115.78 -> 116;
  camera_sim: -5 rad/s = -47.746 rpm -> 128 + 127*47.746/200 = 158.32 -> 158.
"""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from support import free_port, velocity_command

from components import bus

REPO = Path(__file__).resolve().parents[2]


class UdpSink:
    """Stands in for the ESPino: records every 2-byte wheel packet."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", free_port(socket.SOCK_DGRAM)))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.packets: list[tuple[int, ...]] = []
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._loop, daemon=True)
        self._t.start()

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                data, _ = self.sock.recvfrom(64)
            except TimeoutError:
                continue
            self.packets.append(tuple(data))

    def close(self) -> None:
        self._stop.set()
        self._t.join(2.0)
        self.sock.close()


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
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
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
        n0 = len(sink.packets)
        end = time.monotonic() + 1.5
        seq = 0
        while time.monotonic() < end:
            seq += 1
            pub_cam.put(velocity_command(seq, -5.0))
            time.sleep(0.05)
        during_attack = sink.packets[n0:]
        # The controller drives it.
        pub = ctl.publisher(bus.CMD_WHEELS)
        ok = False
        deadline = time.monotonic() + 10.0
        s = 1000
        while time.monotonic() < deadline and not ok:
            s += 1
            pub.put(velocity_command(s, 2.0))
            time.sleep(0.05)
            ok = (116, 116) in sink.packets
        status = bus.query_status(mon, "gateway", timeout=3.0)
    print(
        f"\nsecure gateway: {len(during_attack)} packets during camera_sim's attack, all "
        f"{sorted(set(during_attack))}; controller's (116, 116) arrived: {ok}; "
        f"gateway counters {status and status['counters']}"
    )
    assert proc.poll() is None
    assert during_attack, "the gateway's watchdog should keep sending stop packets"
    assert set(during_attack) == {(128, 128)}
    assert (158, 158) not in sink.packets
    assert ok
