"""``deploy/launch <profile> --clock sim``: the launcher's simulated run, as a user runs it.

``deploy/launch sim --clock sim --duration 60 --seed 3 --summary a.json``
run twice gives identical files, within the wall clock's 20 mm bound; the bad options are
refused before anything starts, with exit status 2 and one line naming them.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest
from support import REPO, truth_hz

LAUNCH = [sys.executable, "-m", "deploy.launcher"]


def launch(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*LAUNCH, *args], cwd=REPO, capture_output=True, text=True, timeout=timeout
    )


def test_same_seed_same_summary_file_and_within_the_wall_bound(tmp_path):
    files = []
    for run in ("a", "b"):
        out = tmp_path / f"{run}.json"
        p = launch(
            "sim", "--clock", "sim", "--duration", "60", "--seed", "3", "--summary", str(out),
            "--run-dir", str(tmp_path / run),
        )  # fmt: skip
        assert p.returncode == 0, p.stderr
        files.append(out.read_bytes())
    assert files[0] == files[1]
    s = json.loads(files[0])
    assert (s["clock"], s["seed"], s["duration"], s["restarts"]) == ("sim", 3, 60.0, 0)
    assert s["error_source"] == "sim/truth" and s["samples"] >= 0.99 * truth_hz() * 30
    assert s["e_max"] < 0.020
    assert "simulated 60.0 s in" in p.stderr
    assert (tmp_path / "a" / "logs" / "sim.log").stat().st_size > 0


def test_plots_record_and_live_line_on_the_simulated_clock(tmp_path):
    rec = tmp_path / "rec.jsonl"
    p = launch(
        "sim", "--clock", "sim", "--duration", "6", "--plots", str(tmp_path / "plots"),
        "--record", str(rec), "--live", "--run-dir", str(tmp_path / "run"),
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert len(list((tmp_path / "plots").glob("*.png"))) >= 4
    lines = rec.read_text().splitlines()
    assert len(lines) > 1000
    first = json.loads(lines[0])
    assert first["key"].startswith("ddr/ddr1/") and first["t"] >= 1_767_225_600 * 10**9
    assert "alive 6/6" in p.stderr


def test_speed_one_runs_in_real_time(tmp_path):
    t0 = time.monotonic()
    p = launch(
        "sim", "--clock", "sim", "--speed", "1", "--duration", "2", "--run-dir", str(tmp_path)
    )
    assert p.returncode == 0, p.stderr
    assert time.monotonic() - t0 >= 2.0  # paced: 2 simulated seconds take 2 wall seconds


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--seed", "x"], "--seed"),
        (["--seed", "1.5"], "--seed"),
        (["--speed", "0"], "--speed"),
        (["--speed", "-2"], "--speed"),
        (["--speed", "nan"], "--speed"),
        (["--speed", "fast"], "--speed"),
        (["--clock", "gps"], "--clock"),
    ],
)
def test_bad_options_are_refused_before_anything_starts(tmp_path, args, words):
    p = launch("sim", "--clock", "sim", "--duration", "1", "--run-dir", str(tmp_path), *args)
    assert p.returncode == 2
    assert words in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "logs").exists()


def test_a_profile_without_emulators_refuses_the_simulated_clock(tmp_path):
    p = launch("real", "--clock", "sim", "--duration", "1", "--run-dir", str(tmp_path))
    assert p.returncode == 2
    assert p.stderr.strip().count("\n") == 0  # one line
    assert "has no emulators" in p.stderr and "--clock sim" in p.stderr
