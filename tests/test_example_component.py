"""The worked example of docs/COMPONENTS.md runs: examples/error_logger.py, added to the ``sim``
profile by its one entry (examples/error_logger.toml), on the simulated clock through the
launcher as a user runs it. Its last line is the run summary's tracking error, got by another
route (the launcher's collector and :mod:`components.monitor.summary`)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from support import REPO


def test_the_example_component_logs_the_summarys_tracking_error(tmp_path):
    profile = tmp_path / "sim-with-logger.toml"
    entry = (REPO / "examples" / "error_logger.toml").read_text()
    profile.write_text((REPO / "deploy" / "profiles" / "sim.toml").read_text() + "\n" + entry)
    run_dir, summary = tmp_path / "run", tmp_path / "s.json"
    argv = [
        sys.executable, "-m", "deploy.launcher", str(profile), "--clock", "sim",
        "--duration", "10", "--summary", str(summary), "--run-dir", str(run_dir),
    ]  # fmt: skip
    p = subprocess.run(argv, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "all 7 components started" in p.stderr
    lines = [json.loads(x) for x in (run_dir / "error-log.jsonl").read_text().splitlines()]
    # one line a second (the default --period), then the last words at the end of the run
    assert [x["t_s"] for x in lines[:-1]] == pytest.approx([float(k) for k in range(1, 11)])
    assert lines[-1]["t_s"] == pytest.approx(10.0)
    s = json.loads(summary.read_text())
    last = lines[-1]
    # The summary's collector also hears what is still in flight when the logger stops (one
    # sample at most, 10 ms of the emulator's 100 Hz truth)
    assert abs(last["samples"] - s["samples"]) <= 2
    assert last["e_max"] == pytest.approx(s["e_max"], rel=0.02)
    assert last["e_rms"] == pytest.approx(s["e_rms"], rel=0.02)
    assert last["e_max"] < 0.020  # STA's realistic-camera bound
