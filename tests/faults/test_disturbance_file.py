"""The ``[[disturbance]]`` tables of a fault file: every bad input refused in one line naming
the file, the table and key, and the value (exit 2 from the launcher, before anything starts);
refused on the ``real`` profile; passed to the emulated robot on both clocks."""

from __future__ import annotations

import itertools
import math
import subprocess
from pathlib import Path

import pytest
from support import REPO

from components.settings import ConfigError
from deploy.faults import load_faults
from deploy.simrun import run_profile
from firmware_sim.disturbance import Disturbance

LAUNCH = REPO / "deploy" / "launch"


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "faults.toml"
    path.write_text(text)
    return path


def test_every_kind_parses_with_its_fields(tmp_path):
    path = _write(
        tmp_path,
        """
[[disturbance]]
kind = "drift"
at_s = 10
for_s = 20
speed_mps = 0.05
direction_deg = 90
frequency_hz = 0.5
[[disturbance]]
kind = "slope"
at_s = 1
angle_deg = 3
direction_deg = 180
[[disturbance]]
kind = "slip_patch"
at_s = 0
region = [0, -1, 1, 1]
slip = [0.3, 0.1]
[[disturbance]]
kind = "push"
at_s = 5
impulse_ns = 0.5
direction_deg = 45
[[disturbance]]
kind = "payload"
at_s = 2
factor = 1.5
[[disturbance]]
kind = "torque"
at_s = 0
torque_nm = [-0.05, 0.02]
frequency_hz = 1
""",
    )
    plan = load_faults(path, ["firmware-sim"])
    assert plan.disturbances == (
        Disturbance("drift", 10.0, 20.0, speed_mps=0.05, direction_deg=90.0, frequency_hz=0.5),
        Disturbance("slope", 1.0, angle_deg=3.0, direction_deg=180.0),
        Disturbance("slip_patch", 0.0, region=(0.0, -1.0, 1.0, 1.0), slip=(0.3, 0.1)),
        Disturbance("push", 5.0, impulse_ns=0.5, direction_deg=45.0),
        Disturbance("payload", 2.0, factor=1.5),
        Disturbance("torque", 0.0, torque_nm=(-0.05, 0.02), frequency_hz=1.0),
    )
    assert plan.disturbances[2].for_s == math.inf  # omitted: to the end of the run
    assert "disturbance drift: at_s 10.0, for_s 20.0" in plan.describe()[0]


BAD = [
    ("kind = 'wind'\nat_s = 0\n", "disturbance[0].kind", "'wind'", "unknown kind"),
    ("at_s = 0\n", "disturbance[0].kind", "None", "missing"),
    (
        "kind = 'drift'\nat_s = 0\nspeed_mps = 1\nspeed = 2\n",
        "disturbance[0].speed",
        "2",
        "unknown key",
    ),
    (
        "kind = 'push'\nat_s = 0\nimpulse_ns = 1\nfor_s = 2\n",
        "disturbance[0].for_s",
        "2",
        "unknown key",
    ),
    (
        "kind = 'drift'\nat_s = 0\nfor_s = -1\nspeed_mps = 1\n",
        "disturbance[0].for_s",
        "-1",
        "negative",
    ),
    ("kind = 'drift'\nat_s = -3\nspeed_mps = 1\n", "disturbance[0].at_s", "-3", "negative"),
    ("kind = 'drift'\nat_s = 0\nfor_s = 0\nspeed_mps = 1\n", "disturbance[0].for_s", "0", "> 0"),
    ("kind = 'drift'\nat_s = 0\n", "disturbance[0].speed_mps", "", "missing"),
    (
        "kind = 'slip_patch'\nat_s = 0\nregion = [0, 0, 1, 1]\nslip = [0.95, 0]\n",
        "disturbance[0].slip[0]",
        "0.95",
        "<= 0.9",
    ),
    (
        "kind = 'slip_patch'\nat_s = 0\nregion = [0, 0, 1, 1]\nslip = [-0.1, 0]\n",
        "disturbance[0].slip[0]",
        "-0.1",
        ">= 0",
    ),
    (
        "kind = 'slip_patch'\nat_s = 0\nregion = [0, 0, 1]\nslip = [0.1, 0]\n",
        "disturbance[0].region",
        "[0, 0, 1]",
        "[x0, y0, x1, y1]",
    ),
    (
        "kind = 'slip_patch'\nat_s = 0\nregion = [1, 0, 0, 1]\nslip = [0.1, 0]\n",
        "disturbance[0].region",
        "[1, 0, 0, 1]",
        "x1 > x0",
    ),
    ("kind = 'payload'\nat_s = 0\nfactor = 0\n", "disturbance[0].factor", "0", "> 0"),
    ("kind = 'payload'\nat_s = 0\nfactor = -2\n", "disturbance[0].factor", "-2", "> 0"),
    ("kind = 'torque'\nat_s = 0\ntorque_nm = 0.1\n", "disturbance[0].torque_nm", "0.1", "pair"),
    ("kind = 'torque'\nat_s = 0\ntorque_nm = [0.1, nan]\n", "torque_nm[1]", "nan", "finite"),
    ("kind = 'slope'\nat_s = 0\nangle_deg = 60\n", "disturbance[0].angle_deg", "60", "<= 45"),
    ("kind = 'slope'\nat_s = 0\nangle_deg = 'steep'\n", "angle_deg", "'steep'", "number"),
    ("kind = 'drift'\nat_s = 0\nspeed_mps = 1\nfrequency_hz = -1\n", "frequency_hz", "-1", ">= 0"),
]


@pytest.mark.parametrize(("body", "key", "value", "reason"), BAD)
def test_a_bad_disturbance_is_refused_naming_file_key_and_value(tmp_path, body, key, value, reason):
    path = _write(tmp_path, "[[disturbance]]\n" + body)
    with pytest.raises(ConfigError) as err:
        load_faults(path, [])
    text = str(err.value)
    assert "\n" not in text
    assert text.startswith(f"{path}: ") and key in text and value in text and reason in text


def _launch(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(LAUNCH), *args], cwd=REPO, capture_output=True, text=True, timeout=60
    )


@pytest.mark.parametrize("profile", ["sim", "real"])
def test_the_launcher_refuses_a_bad_disturbance_in_one_line_exit_2(tmp_path, profile):
    path = _write(tmp_path, "[[disturbance]]\nkind = 'payload'\nat_s = 1\nfactor = 0\n")
    r = _launch(profile, "--faults", str(path), "--run-dir", str(tmp_path / "run"))
    assert r.returncode == 2, r.stderr
    (line,) = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert str(path) in line and "disturbance[0].factor = 0" in line


def test_the_real_profile_refuses_disturbances(tmp_path):
    path = _write(tmp_path, "[[disturbance]]\nkind = 'drift'\nat_s = 1\nspeed_mps = 0.05\n")
    run_dir = tmp_path / "run"
    r = _launch("real", "--faults", str(path), "--run-dir", str(run_dir), "--duration", "1")
    assert r.returncode == 2, r.stderr
    assert str(path) in r.stderr and "disturbance[0].kind" in r.stderr
    assert "no emulated robot" in r.stderr
    assert not (run_dir / "logs").exists()


def test_a_dry_run_gives_the_emulated_robot_the_fault_file(tmp_path):
    path = _write(tmp_path, "[[disturbance]]\nkind = 'drift'\nat_s = 1\nspeed_mps = 0.05\n")
    r = _launch("sim", "--dry-run", "--faults", str(path), "--run-dir", str(tmp_path / "run"))
    assert r.returncode == 0, r.stderr
    fw = next(ln.split() for ln in r.stdout.splitlines() if ln.startswith("firmware-sim "))
    assert fw[fw.index("--disturbances") + 1] == str(path.resolve())
    assert "fault: disturbance drift: at_s 1.0, speed_mps 0.05" in r.stdout


def test_on_the_simulated_clock_the_emulated_robot_drifts(tmp_path):
    # point a's motion less what its wheels rolled (truth at 200 Hz, r (w_r + w_l) / 2 along the
    # heading) is the drift: 0.05 m/s towards -y for 1 s
    path = _write(
        tmp_path,
        "[[disturbance]]\nkind = 'drift'\nat_s = 0.5\nfor_s = 1.0\nspeed_mps = 0.05\n"
        "direction_deg = -90\n",
    )
    out = run_profile("sim", {}, duration=2.0, faults=path)
    truth = [m for topic, m in out.collector.messages() if topic.endswith("sim/truth")]
    rolled = [0.0, 0.0]
    for a, b in itertools.pairwise(truth):
        dt = (b["t"] - a["t"]) / 1e9
        v = 0.05 * (sum(a["wheel_speed"]) + sum(b["wheel_speed"])) / 4
        mid = (a["theta"] + b["theta"]) / 2
        rolled[0] += v * dt * math.cos(mid)
        rolled[1] += v * dt * math.sin(mid)
    drift_x = truth[-1]["x"] - truth[0]["x"] - rolled[0]
    drift_y = truth[-1]["y"] - truth[0]["y"] - rolled[1]
    assert drift_y == pytest.approx(-0.05, abs=2e-3) and abs(drift_x) < 2e-3
