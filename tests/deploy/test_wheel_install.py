"""The project installed as a wheel (not editable) runs from any directory.

The wheel is built from a copy of the sources (so the build leaves nothing in the checkout) and
installed without its dependencies into a fresh venv; the venv finds the dependencies in the
project's own .venv through a ``.pth`` line (this project's choice: no second download of numba,
matplotlib and zenoh; a path added by a ``.pth`` line is not a site folder, so the checkout's
editable install, itself a ``.pth`` hook there, stays out). Then, from a folder outside the
repository, ``ddr-launch`` runs the ``sim`` profile on the simulated clock and
``ddr-experiment robot`` runs one case, both reading their profiles, roles and tuning files
from the installed package, and writing nothing into it.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest
from support import truth_hz

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
SOURCES = ("pyproject.toml", "README.md", "components", "firmware_sim", "deploy")


def _files(folder: Path) -> set[str]:
    return {
        str(p.relative_to(folder))
        for p in folder.rglob("*")
        if p.is_file() and "__pycache__" not in p.parts
    }


def _run(argv: list[str], cwd: Path, timeout: float) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    return subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def venv(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(
                ROOT / name,
                src / name,
                ignore=shutil.ignore_patterns("__pycache__", "*.egg-info", "certs", "*.log"),
            )
        else:
            shutil.copy2(ROOT / name, src / name)
    build = _run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", str(src), "-w", str(tmp)],
        tmp,
        300,
    )
    assert build.returncode == 0, build.stderr
    (wheel,) = tmp.glob("ddr_smc-*.whl")
    env = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env)], check=True)
    python = env / "bin" / "python"
    purelib = _run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"], tmp, 60
    )
    site = Path(purelib.stdout.strip())
    (site / "ddr-deps.pth").write_text(sysconfig.get_path("purelib") + "\n")
    install = _run(
        [
            sys.executable,
            "-m",
            "pip",
            "--python",
            str(python),
            "install",
            "-q",
            "--no-deps",
            str(wheel),
        ],
        tmp,
        300,
    )
    assert install.returncode == 0, install.stderr
    return env


def test_the_wheel_is_what_runs(venv: Path, tmp_path: Path):
    probe = _run(
        [
            str(venv / "bin" / "python"),
            "-c",
            "import components, deploy.data as d; print(components.__file__); print(d.CONFIG_DIR)",
        ],
        tmp_path,
        60,
    )
    assert probe.returncode == 0, probe.stderr
    module, config = probe.stdout.split()
    assert Path(module).is_relative_to(venv) and Path(config).is_relative_to(venv)
    assert (Path(config) / "controller-sim-sta.toml").is_file()


def test_launch_and_robot_experiment_run_from_outside_the_repository(venv: Path, tmp_path: Path):
    site = next((venv / "lib").glob("python3*/site-packages"))
    before = _files(site / "deploy") | _files(site / "components")
    launch = _run(
        [
            str(venv / "bin" / "ddr-launch"),
            "sim",
            "--clock",
            "sim",
            "--duration",
            "10",
            "--summary",
            "s.json",
        ],
        tmp_path,
        120,
    )
    assert launch.returncode == 0, launch.stderr
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["converged"] is True, summary["reason"]
    # every truth of the second half (5 s), within a few
    assert summary["samples"] > 0.9 * truth_hz() * 5 and summary["e_max"] < 0.02
    assert (tmp_path / "out" / "logs").is_dir()  # the run's files go to the current folder

    robot = _run(
        [
            str(venv / "bin" / "ddr-experiment"),
            "robot",
            "--cases",
            "circle-sta",
            "--seeds",
            "1",
            "--json",
            "r.json",
        ],
        tmp_path,
        300,
    )
    assert robot.returncode == 0, robot.stderr
    cases = json.loads((tmp_path / "r.json").read_text())["cases"]
    assert {(c["case"], c["setup"]) for c in cases} == {
        ("circle-sta", "thesis"),
        ("circle-sta", "ddr-smc"),
    }
    for c in cases:  # both setups track within docs/RESULTS.md's figures (3.1-6.3 mm), with margin
        assert c["converged"] and c["e_max_mm"]["max"] < 20.0, c
    assert _files(site / "deploy") | _files(site / "components") == before
