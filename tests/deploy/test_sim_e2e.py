"""End to end on the wall clock: ``deploy/launch sim --duration N --summary`` with the real
processes over zenoh on loopback (the thin real-time layer: the tracking figures of every law
and camera are tests/stack/test_sim_tracking.py's, on the simulated clock)."""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

from proc_util import pid_alive
from support import launch_argv, truth_hz, wait_until

COMPONENTS = {"firmware-sim", "gateway", "camera-sim", "vision-bridge", "estimator", "controller"}


def run_sim(tmp_path: Path, *extra: str, duration: float = 10.0) -> tuple[dict, str]:
    summary = tmp_path / "summary.json"
    cmd = launch_argv(
        "sim",
        "--duration",
        str(duration),
        "--run-dir",
        str(tmp_path / "run"),
        "--summary",
        str(summary),
        "--live",
        *extra,
    )
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=duration + 120)
    pids = [int(p) for p in re.findall(r"started pid (\d+)", proc.stderr)]
    assert wait_until(lambda: not any(pid_alive(p) for p in pids), 10), "a process survived"
    assert proc.returncode == 0, proc.stderr
    assert set(re.findall(r"(\S+): ready", proc.stderr)) == COMPONENTS
    return json.loads(summary.read_text()), proc.stderr


def test_sim_profile_runs_the_whole_loop_and_writes_the_summary(tmp_path: Path):
    s, err = run_sim(tmp_path)
    assert set(s) >= {
        "law",
        "trajectory",
        "duration",
        "samples",
        "e_rms",
        "e_max",
        "latency_ms",
        "frames",
        "restarts",
    }
    assert (s["law"], s["trajectory"], s["restarts"]) == ("sta", "circle", 0)
    assert s["duration"] >= 10.0
    assert s["error_source"] == "sim/truth"
    # Every sim/truth of the second half (>= 5 s): 250 or more at 50 Hz (wall clock: a few
    # may be late or lost).
    assert s["samples"] > 0.8 * truth_hz() * 5
    # The profile starts the robot on the circle's start with the live STA gains
    # (deploy/config): the realistic-camera bound (20 mm) holds through the launcher too
    # (measured 5-8 mm max over 5-10 s; a sign error anywhere drives the robot metres off).
    assert 0 < s["e_rms"] <= s["e_max"] < 0.020
    # The realistic camera runs at 30 fps: about 300 frames in 10 s plus the start-up (loose:
    # the machine is shared, and no frames come while the marker is out of view).
    assert s["frames"]["received"] > 150
    lat = s["latency_ms"]
    assert 0 < lat["p50"] <= lat["p99"] <= lat["max"] < 1000
    assert s["messages"]["cmd/wheels"] > 200 and s["messages"]["gateway/sent"] > 200
    assert "alive 6/6" in err
