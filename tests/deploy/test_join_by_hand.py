"""Joining by hand: emulators started with only ``--connect`` against a running ``deploy/launch
real`` join the bus (they also listen, so the profile's peers reach them), and a process that
hears nothing on a topic it needs says so in its log and its status."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from pathlib import Path

from support import free_port, launch_argv, stop_all, wait_until

from components import bus

BIN = Path(sys.executable).parent


def _spawn(argv: list[str], log: Path) -> subprocess.Popen:
    return subprocess.Popen(
        argv, stdout=log.open("w"), stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL
    )


def test_emulators_started_by_hand_join_a_running_profile(tmp_path: Path):
    port, tuio, espino = free_port(), free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_DGRAM)
    endpoint = f"tcp/127.0.0.1:{port}"
    summary = tmp_path / "summary.json"
    run_dir = tmp_path / "run"
    launcher = subprocess.Popen(
        launch_argv(
            "real",
            "--set",
            "espino_host=127.0.0.1",
            "--duration",
            "6",  # counted from the profile's own processes: the two by hand start inside it
            "--summary",
            str(summary),
            "--run-dir",
            str(run_dir),
            port=port,
            tuio=tuio,
            espino=espino,
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    hand: list[subprocess.Popen] = []
    try:
        log = run_dir / "logs" / "launcher.log"
        assert wait_until(lambda: log.exists() and "bus: peer session" in log.read_text(), 60)
        # As a user would, from the README: only --connect to the profile's endpoint.
        common = ["--connect", endpoint]
        at_start = ["--x", "0.7", "--y", "-0.1", "--theta", "1.5707963267948966"]
        firmware = [str(BIN / "ddr-firmware-sim"), *common, "--udp-port", str(espino), *at_start]
        hand.append(_spawn(firmware, tmp_path / "firmware.log"))
        hand.append(
            _spawn(
                [str(BIN / "ddr-camera-sim"), *common, "--port", str(tuio)], tmp_path / "cam.log"
            )
        )
        # One more by hand, for a robot nobody publishes: it must say it hears nothing.
        nowhere = str(free_port(socket.SOCK_DGRAM))
        hand.append(
            _spawn(
                [str(BIN / "ddr-camera-sim"), *common, "--robot", "ghost", "--port", nowhere],
                tmp_path / "ghost.log",
            )
        )
        t_ghost = time.monotonic()
        ghost_log = tmp_path / "ghost.log"
        assert wait_until(
            lambda: "nothing heard on ddr/ghost/sim/truth" in ghost_log.read_text(), 30
        )
        replies: list[dict] = []
        with bus.open_node("probe", bus.BusOptions(robot="ghost", connect=(endpoint,))) as probe:
            assert wait_until(
                lambda: replies.append(bus.query_status(probe, "camera_sim", 1.0)) or replies[-1],
                10,
            )
        status = replies[-1]
        assert "sim/truth" in status["silent"], status
        assert status["silent"]["sim/truth"] > bus.SILENCE_S
        # said within a few seconds of starting (its interpreter's start-up included)
        assert time.monotonic() - t_ghost < 30
        _, err = launcher.communicate(timeout=120)
        assert launcher.returncode == 0, err
    finally:
        stop_all([launcher, *hand])
    s = json.loads(summary.read_text())
    # The camera filmed sim/truth (not "lost" frames) and the loop ran on the emulated robot.
    assert s["messages"]["sim/truth"] > 200, s["messages"]
    assert s["frames"]["received"] > 60 and s["frames"]["held"] < s["frames"]["received"] // 5
    assert s["samples"] > 100 and s["error_source"] == "sim/truth"
    assert s["messages"]["gateway/sent"] > 60
