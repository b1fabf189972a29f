"""A simulated run never imports zenoh: the launcher's ``--clock sim`` passes in a Python where
``import zenoh`` fails (a meta-path finder installed by ``sitecustomize`` on PYTHONPATH)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from support import REPO

BLOCKER = """\
import sys


class _NoZenoh:
    def find_spec(self, name, path=None, target=None):
        if name == "zenoh" or name.startswith("zenoh."):
            raise ImportError("zenoh is blocked in this test")
        return None


sys.meta_path.insert(0, _NoZenoh())
"""


def _env(tmp_path: Path) -> dict[str, str]:
    blocker = tmp_path / "blocker"
    blocker.mkdir()
    (blocker / "sitecustomize.py").write_text(BLOCKER)
    return {**os.environ, "PYTHONPATH": f"{blocker}{os.pathsep}{REPO}"}


def test_the_blocker_blocks(tmp_path):
    p = subprocess.run(
        [sys.executable, "-c", "import zenoh"],
        cwd=tmp_path,
        env=_env(tmp_path),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 1 and "zenoh is blocked in this test" in p.stderr


def test_a_simulated_run_passes_without_zenoh(tmp_path):
    summary, record = tmp_path / "s.json", tmp_path / "run.mcap"
    argv = [
        sys.executable, "-m", "deploy.launcher", "sim", "--clock", "sim", "--duration", "5",
        "--summary", str(summary), "--record", str(record), "--run-dir", str(tmp_path / "run"),
    ]  # fmt: skip
    p = subprocess.run(
        argv,
        cwd=REPO,
        env=_env(tmp_path),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    s = json.loads(summary.read_text())
    assert s["clock"] == "sim" and s["duration"] == 5.0 and s["converged"] is True
    assert record.stat().st_size > 10_000
