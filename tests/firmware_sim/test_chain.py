"""Both console scripts together: eq. A.1 forward bytes sent to the emulated ESPino move the
robot forward, and the emulated camera sees it move along +x (the sign chain end to end)."""

from __future__ import annotations

import socket
import subprocess
import sys

import pytest
from pythonosc.osc_bundle import OscBundle
from support import free_port, stop, wait_until

from firmware_sim.config import CameraMapping

PEER = "tcp/127.0.0.1:0"  # each peer also listens, so peers reach each other directly


@pytest.mark.slow
def test_forward_bytes_move_the_filmed_fiducial_along_plus_x(tcp_port):
    from components.bus import BusOptions, open_node, wait_alive

    endpoint = f"tcp/127.0.0.1:{tcp_port}"
    espino = free_port(socket.SOCK_DGRAM)
    tuio = free_port(socket.SOCK_DGRAM)
    mp = CameraMapping()
    procs: list[subprocess.Popen] = []
    with (
        open_node("test_chain", BusOptions(listen=(endpoint,))) as node,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx,
    ):
        rx.bind(("127.0.0.1", tuio))
        rx.settimeout(0.1)
        try:
            procs.append(
                subprocess.Popen(
                    [
                        sys.executable,
                        "-m",
                        "firmware_sim.main",
                        "--connect",
                        endpoint,
                        "--listen",
                        PEER,
                        "--udp-port",
                        str(espino),
                        "--x",
                        "-0.5",
                        "--y",
                        "0.2",
                        "--log-level",
                        "WARNING",
                    ],
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.PIPE,
                )
            )
            procs.append(
                subprocess.Popen(
                    [
                        sys.executable,
                        "-m",
                        "firmware_sim.camera_main",
                        "--connect",
                        endpoint,
                        "--listen",
                        PEER,
                        "--preset",
                        "ideal",
                        "--fps",
                        "50",
                        "--port",
                        str(tuio),
                        "--log-level",
                        "WARNING",
                    ],
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.PIPE,
                )
            )
            assert wait_alive(node, ["firmware_sim", "camera_sim"], timeout=30.0)
            seen: list[tuple[float, float, float]] = []

            def filmed(pred) -> bool:
                tx.sendto(bytes([64, 64]), ("127.0.0.1", espino))  # +100 rpm both wheels
                try:
                    data, _ = rx.recvfrom(65536)
                except TimeoutError:
                    return False
                for m in OscBundle(data):
                    if m.params[0] == "set":
                        _, _, _, x_n, y_n, a = m.params[:6]
                        seen.append(mp.to_world(x_n * mp.width_px, y_n * mp.height_px, a))
                return bool(seen) and pred(seen[-1])

            assert wait_until(lambda: filmed(lambda p: True), timeout=20.0, interval=0.0)
            x0 = seen[-1][0]
            assert x0 == pytest.approx(-0.5, abs=0.05)
            assert wait_until(lambda: filmed(lambda p: p[0] > x0 + 0.1), timeout=20.0, interval=0.0)
            _, y, theta = seen[-1]
            assert y == pytest.approx(0.2, abs=0.01) and abs(theta) < 0.05
        finally:
            codes = [stop(p) for p in procs]
    assert codes == [0] * len(procs), [p.stderr.read().decode()[-2000:] for p in procs]
