"""``ddr-experiment robot`` and ``tune`` on the emulated stack (simulated clock), and bad input.

Short runs (one case, a few simulated seconds) so the whole file stays within a few seconds;
the full experiment (`ddr-experiment robot --seeds 2`) is docs/RESULTS.md's table.
"""

from __future__ import annotations

import json
import tomllib

import pytest

from components.controller.config import ControllerConfig
from components.experiment import robot
from components.experiment.cli import main

KEYS = {
    "case",
    "law",
    "trajectory",
    "setup",
    "seeds",
    "e_max_mm",
    "e_rms_mm",
    "chatter",
    "converged",
    "thesis_mm",
    "thesis_source",
}


def test_robot_one_case_json_and_figures(tmp_path):
    out, plots = tmp_path / "r.json", tmp_path / "plots"
    args = ["robot", "--cases", "circle-ber", "--setup", "ddr-smc", "--duration", "6"]
    assert main([*args, "--workers", "1", "--json", str(out), "--plots", str(plots)]) == 0
    (entry,) = json.loads(out.read_text())["cases"]
    assert set(entry) >= KEYS
    assert (entry["case"], entry["law"], entry["setup"], entry["seeds"]) == (
        "circle-ber",
        "ber",
        "ddr-smc",
        1,
    )
    assert entry["converged"] is True
    assert entry["e_max_mm"]["mean"] == entry["e_max_mm"]["max"] < 20.0
    assert 0 < entry["e_rms_mm"]["mean"] <= entry["e_max_mm"]["mean"]
    assert 0 < entry["chatter"]["mean"] < 1.0 and entry["chatter_unit"] == "V"
    assert entry["thesis_mm"] == 80.0 and "4.4" in entry["thesis_source"]
    names = sorted(p.name for p in plots.iterdir())
    assert names == [f"circle-ber_ddr-smc_{k}.png" for k in ("errors", "theta", "wheels", "xy")]


def test_a_run_that_does_not_track_is_recorded_not_converged_and_the_experiment_goes_on(
    tmp_path, monkeypatch
):
    # TWA with the laws' offline gains and no motor compensation: its volts stay below the
    # EMG30s' breakaway, the robot never moves (what the tuning files fix)
    (tmp_path / "controller-sim-twa.toml").write_text("[controller]\n")
    monkeypatch.setattr(robot, "CONFIG_DIR", tmp_path)
    out = tmp_path / "r.json"
    args = ["robot", "--cases", "circle-twa", "--setup", "ddr-smc", "--duration", "6"]
    assert main([*args, "--workers", "1", "--json", str(out)]) == 0
    (entry,) = json.loads(out.read_text())["cases"]
    assert entry["converged"] is False
    assert "never moved" in entry["reason"] and "stopped tracking" not in entry["reason"]
    assert entry["e_max_mm"]["mean"] > 300


def test_tune_writes_the_best_point_with_how_it_was_found(tmp_path):
    out = tmp_path / "c.toml"
    grid = "L=0.01:10:2:log,emf=0.5,coulomb_v=0.72"
    args = ["tune", "--law", "ber", "--grid", grid, "--seeds", "1", "--duration", "8"]
    assert main([*args, "--workers", "1", "--out", str(out)]) == 0
    text = out.read_text()
    assert f"--grid {grid}" in text and "2 grid points x 1 seeds" in text
    table = tomllib.loads(text)["controller"]
    assert table == {"L": 10.0, "emf": 0.5, "coulomb_v": 0.72}  # L = 0.01 cannot track
    ControllerConfig(law="ber", **table)  # a valid controller configuration


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["robot", "--cases", "circle-xyz"], ["circle-xyz", "circle-sta", "circle-ber"]),
        (["robot", "--setup", "paper"], ["paper", "thesis", "ddr-smc"]),
        (["robot", "--seeds", "0"], ["--seeds", ">= 1"]),
        (["robot", "--duration", "nan"], ["--duration"]),
        (["tune", "--law", "pid"], ["pid", "sta", "ber"]),
        (["tune", "--law", "sta", "--grid", "kp=1:2:3"], ["kp", "k1", "k2", "predict_ms"]),
        (["tune", "--law", "sta", "--grid", "k1=1:2:0"], ["no point"]),
        (["tune", "--law", "sta", "--grid", ","], ["empty grid", "k1"]),
        (["tune", "--law", "cta", "--setup", "thesis", "--grid", "emf=0.5"], ["emf", "k4"]),
        (["tune", "--law", "sta", "--seeds", "0"], ["--seeds"]),
    ],
)
def test_bad_input_is_one_line_listing_the_valid_values_exit_2(args, words, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "Traceback" not in err
    for word in words:
        assert word in err


def test_thesis_setup_is_the_thesis_loop_from_the_thesis_start():
    over = robot.overrides(robot.CASES["circle-sta"], "thesis", "c.toml")
    assert over["saturation"] == "clip" and over["bridge_config"] == ""  # latency_ms = 0
    assert "predict_ms" in robot.controller_table("sta", "ddr-smc")
    assert "predict_ms" not in robot.controller_table("sta", "thesis")
    twa = robot.controller_table("twa", "thesis")  # its own file, no motor compensation
    assert "emf" not in twa and "coulomb_v" not in twa and twa["L"] > 1
    run = robot.run_one("circle-sta", "thesis", 0, 2.0, series=True)
    # point p starts where sections 3.4 and 4.3 put it: (-0.7, 0.7) m, theta = 0
    assert run["series"]["p"][0] == pytest.approx([-0.7, 0.7], abs=0.01)
    assert run["series"]["theta"][0] == pytest.approx(0.0, abs=0.01)
