"""The six-robot hexagon on the whole emulated stack (arena, camera, bridge, and per robot an
estimator, a controller and a gateway) on the simulated clock, as the command line runs it:
``deploy/launch fleet --robots 6 --formation hexagon --clock sim --seed S --summary F`` with
the profile's default duration. Marked slow (about 30 s of wall time a seed on this machine):
seeds 2, 3 and 5 here, the ones the 0.7 m ring and the STA's unbounded integral used to keep
out of the formation; ``bench/bench_fleet_seeds.py`` runs all 20 and prints the table."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
@pytest.mark.parametrize("seed", [2, 3, 5])
def test_the_hexagon_forms_on_the_emulated_stack(seed, tmp_path):
    summary = tmp_path / "f.json"
    cmd = [str(ROOT / "deploy" / "launch"), "fleet", "--robots", "6", "--formation", "hexagon"]
    cmd += ["--clock", "sim", "--seed", str(seed), "--summary", str(summary)]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    d = json.loads(summary.read_text())
    assert d["duration"] == 60.0  # the fleet profile's [fleet].duration_s
    assert d["converged"] is True
    assert d["contacts"] == 0
    assert d["min_distance_m"] >= 0.34
    assert d["formation_error_m"]["final"] <= 0.01
    assert d["reach_time_s"] is not None
