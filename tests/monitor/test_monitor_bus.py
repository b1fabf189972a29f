"""ddr-monitor as a real process on loopback: live line, who is alive, recording, plots."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from support import free_port, wait_until

PUBLISHER = """
import signal, sys, threading
from components import bus
stop = threading.Event()
signal.signal(signal.SIGTERM, lambda *_: stop.set())
opts = bus.BusOptions(listen=(sys.argv[1],))
with bus.open_node("controller", opts) as node:
    pub = node.publisher("cmd/wheels")
    print("up", flush=True)
    seq = 0
    while not stop.wait(0.02):
        t = __import__("time").time_ns()
        pub.put({"seq": seq, "t_capture": t, "t": t, "kind": "velocity", "right": 1.0,
                 "left": 2.0, "law": "sta", "e1": [0.001, 0.0], "e2": None})
        seq += 1
"""


def test_monitor_shows_rates_alive_and_records(tmp_path: Path):
    ep = f"tcp/127.0.0.1:{free_port()}"
    pub = subprocess.Popen([sys.executable, "-c", PUBLISHER, ep], stdout=subprocess.PIPE, text=True)
    try:
        assert pub.stdout is not None and pub.stdout.readline().strip() == "up"
        rec = tmp_path / "rec.jsonl"
        mon = subprocess.run(
            [
                sys.executable,
                "-m",
                "components.monitor.main",
                "--connect",
                ep,
                "--duration",
                "3",
                "--interval",
                "0.5",
                "--record",
                str(rec),
                "--plots",
                str(tmp_path / "p"),
            ],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert mon.returncode == 0, mon.stderr
        lines = mon.stdout.splitlines()
        assert any("alive controller" in ln for ln in lines), mon.stdout
        assert any("R  +1.00 L  +2.00 rad/s" in ln for ln in lines), mon.stdout
        recorded = [json.loads(x) for x in rec.read_text().splitlines()]
        assert len(recorded) > 20
        assert {r["key"] for r in recorded} == {"ddr/ddr1/cmd/wheels"}
        assert recorded[0]["msg"]["left"] == 2.0
        assert (tmp_path / "p" / "wheels.png").exists()
    finally:
        pub.terminate()
        pub.wait(timeout=10)
    assert wait_until(lambda: pub.poll() is not None, 5)
