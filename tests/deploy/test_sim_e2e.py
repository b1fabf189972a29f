"""End to end: ``deploy/launch sim --duration N --summary`` with the real processes on loopback."""

from __future__ import annotations

import json
import re
import socket
import subprocess
from pathlib import Path

import pytest
from proc_util import pid_alive
from support import free_port, wait_until

ROOT = Path(__file__).resolve().parents[2]
COMPONENTS = {"firmware-sim", "gateway", "camera-sim", "vision-bridge", "estimator", "controller"}


def run_sim(tmp_path: Path, *extra: str, duration: float = 10.0) -> tuple[dict, str]:
    port, tuio, espino = free_port(), free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_DGRAM)
    summary = tmp_path / "summary.json"
    cmd = [
        str(ROOT / "deploy" / "launch"),
        "sim",
        "--port",
        str(port),
        "--set",
        f"tuio_port={tuio}",
        "--set",
        f"espino_port={espino}",
        "--duration",
        str(duration),
        "--run-dir",
        str(tmp_path / "run"),
        "--summary",
        str(summary),
        "--live",
        *extra,
    ]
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
    # sim/truth at 200 Hz over the second half (>= 5 s): at least several hundred samples.
    assert s["samples"] > 300
    # The profile starts the robot on the circle's start with the live STA gains
    # (deploy/config): the realistic-camera bound holds through the launcher too
    # (measured 5-8 mm max over 5-10 s; a sign error anywhere drives the robot metres off).
    assert 0 < s["e_rms"] <= s["e_max"] < 0.020
    # The realistic camera runs at 30 fps: about 300 frames in 10 s plus the start-up (loose:
    # the machine is shared, and no frames come while the marker is out of view).
    assert s["frames"]["received"] > 150
    lat = s["latency_ms"]
    assert 0 < lat["p50"] <= lat["p99"] <= lat["max"] < 1000
    assert s["messages"]["cmd/wheels"] > 200 and s["messages"]["gateway/sent"] > 200
    assert "alive 6/6" in err


@pytest.mark.parametrize("law", ["cta"])
def test_relative_degree_two_law_runs_with_regulation_off(tmp_path: Path, law: str):
    s, _ = run_sim(tmp_path, "--law", law, duration=6.0)
    assert s["law"] == law
    log = (tmp_path / "run" / "logs" / "firmware-sim.log").read_text()
    assert "--regulation off" in log.splitlines()[0]
    assert s["messages"]["cmd/wheels"] > 100
    # CTA builds its voltage in its integrators first (about 6 s to converge from rest, up to
    # 0.1 m behind meanwhile); converged runs are tests/stack/test_e2e.py's.
    assert s["e_max"] is not None and s["e_max"] < 0.25


def test_ideal_camera_runs_at_its_preset_rate(tmp_path: Path):
    s, _ = run_sim(tmp_path, "--camera", "ideal", duration=6.0)
    log = (tmp_path / "run" / "logs" / "camera-sim.log").read_text()
    assert "--preset ideal" in log.splitlines()[0] and "--fps" not in log.splitlines()[0]
    # The ideal preset's 200 fps: well over the realistic camera's 30 fps x 6 s = 180 frames
    # (a loose bound, the machine is shared).
    assert s["frames"]["received"] > 400
