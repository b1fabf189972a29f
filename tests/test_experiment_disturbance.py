"""``ddr-experiment disturbance``, ``tune --objective robust`` and the gains choice of the
experiments and profiles."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import pytest

from components.experiment import disturbance, robust, robustness, tune
from components.experiment.cli import main
from components.experiment.robot import CONFIG_DIR, gains_path
from components.settings import ConfigError
from deploy.profile import load_profile, resolve_vars
from firmware_sim.config import CameraConfig
from firmware_sim.disturbance import parse

LAWS = ("sta", "sgn", "lin", "cta", "twa", "ber")


@pytest.mark.parametrize("kind", list(disturbance.KINDS))
def test_each_case_writes_a_fault_file_the_emulator_accepts(kind):
    k = disturbance.KINDS[kind]
    f = 0.2 if k.periodic else 0.0
    (d,) = parse(tomllib.loads(disturbance.fault_text(kind, 2.0, f, 10.0))["disturbance"], "x")
    assert d.kind == kind and d.for_s == math.inf
    assert d.at_s == (15.0 if kind == "push" else 10.0)  # a push lands 5 s into the window
    assert d.frequency_hz == f
    value = {
        "drift": d.speed_mps,
        "slope": d.angle_deg,
        "slip_patch": d.slip[0],
        "push": d.impulse_ns,
        "payload": d.factor,
        "torque": d.torque_nm[0],
    }[kind]
    assert value == pytest.approx(2.0 * k.reference)


def test_p95_is_the_nearest_rank_and_a_failed_run_counts_as_infinite():
    assert robust.p95([float(v) for v in range(1, 21)]) == 19.0  # rank ceil(0.95 * 20) = 19
    assert robust.p95([1.0, 2.0, 3.0]) == 3.0  # fewer than 20 runs: the worst
    assert robust.p95([1.0] * 19 + [math.inf]) == 1.0
    assert robust.p95([1.0] * 18 + [math.inf] * 2) == math.inf


def test_the_robust_set_is_nine_disturbances_and_the_drawn_robots():
    jobs = robust.jobs("sta", {}, 3, 20.0)
    assert [j[0] for j in jobs].count("robot") == 3
    assert len(jobs) == 3 + 9
    assert [j[3]["index"] for j in jobs[:3]] == [0, 1, 2]
    # the robots run as the robustness study runs them; the disturbances for --duration
    assert [j[4] for j in jobs[:3]] == [robustness.DURATION_S] * 3 == [12.0] * 3
    assert {j[-1] for j in jobs[3:]} == {20.0}


def test_the_robust_score_is_the_worse_part_of_robots_and_disturbances():
    robots = [float(v) for v in range(1, 21)]  # p95: 19
    assert robust.score(robots, [3.0, 5.0]) == 19.0
    assert robust.score(robots, [3.0, 30.0]) == 30.0  # nine runs: their worst
    assert robust.score(robots, []) == 19.0
    assert robust.score([1.0] * 18 + [math.inf] * 2, [1.0]) == math.inf


def test_the_robust_header_says_where_the_nominal_gains_rank():
    nominal = {"k1": 0.2, "k2": 0.024, "predict_ms": 60.0}  # controller-sim-sta.toml
    other = {"k1": 0.3, "k2": 0.024, "predict_ms": 60.0}
    (line,) = tune._nominal_line("sta", [(0.004, other), (0.005, nominal)])
    assert line == "# The nominal gains (controller-sim-sta.toml): score 5.00 mm, rank 2 of 2."
    (line,) = tune._nominal_line("sta", [(0.004, nominal), (0.005, other)])
    assert line.endswith("score 4.00 mm, the robust optimum.")
    assert tune._nominal_line("sta", [(0.004, other)]) == []


def test_the_table_gives_each_case_and_its_ratio_to_the_undisturbed():
    doc = {
        "undisturbed": {"sta": 2.0, "lin": 4.0},
        "cases": [
            {
                "law": law,
                "kind": "torque",
                "magnitude": 1.0,
                "frequency_hz": 0.2,
                "e_max_mm": {"mean": e, "max": e},
                "converged": law == "sta",
            }
            for law, e in (("sta", 3.0), ("lin", 14.0))
        ],
    }
    table = disturbance.format_table(doc).splitlines()
    assert table[0] == "| disturbance | STA | LIN |"
    assert table[2] == "| none | 2.0 | 4.0 |"
    assert table[3] == "| torque -0.03 N m per wheel at 0.2 Hz | 3.0 (x1.5) | 14.0 (x3.5) ! |"


def test_a_short_sweep_writes_the_json_the_plots_and_the_table(tmp_path, capsys):
    out = tmp_path / "d.json"
    args = ["disturbance", "--laws", "sta", "--kinds", "torque", "--frequencies", "0"]
    rc = main([*args, "--duration", "8", "--workers", "1", "--json", str(out)])
    rc_plots = main(["disturbance", "--table", str(out)])
    assert rc == 0 and rc_plots == 0
    doc = json.loads(out.read_text())
    assert set(doc["undisturbed"]) == {"sta"} and doc["undisturbed"]["sta"] > 0
    (case,) = doc["cases"]
    assert (case["law"], case["kind"], case["magnitude"], case["frequency_hz"]) == (
        "sta",
        "torque",
        1.0,
        0.0,
    )
    assert case["seeds"] == 1 and case["effort_unit"] == "rad/s" and case["effort"] > 0
    assert case["e_max_mm"]["mean"] > 0
    printed = capsys.readouterr().out
    assert printed.count("| torque -0.03 N m per wheel |") == 2  # the run, then --table
    paths = disturbance.figures(doc, tmp_path / "plots")
    assert {p.name for p in paths} == {"disturbance_map_sta.png", "disturbance_torque.png"}
    assert all(p.stat().st_size > 1000 for p in paths)


@pytest.mark.parametrize(
    "args",
    [
        ["disturbance", "--kinds", "wind"],
        ["disturbance", "--laws", "pid"],
        ["disturbance", "--magnitudes", "0"],
        ["disturbance", "--frequencies", "-1"],
        ["disturbance", "--gains", "fast"],
        ["disturbance", "--seeds", "0"],
        ["robot", "--gains", "fast"],
        ["tune", "--law", "sta", "--objective", "fastest"],
        ["tune", "--law", "sta", "--objective", "robust", "--setup", "thesis"],
        ["tune", "--law", "sta", "--objective", "robust", "--robots", "0"],
        ["disturbance", "--camera", "ideal", "--latency-ms", "10"],
        ["disturbance", "--latency-ms", "10,20"],
        ["disturbance", "--latency-ms", "-5"],
        ["disturbance", "--point", "L=32"],
        ["disturbance", "--laws", "cta", "--point", "k9=1"],
        ["disturbance", "--laws", "cta", "--point", "L=8:16:2"],
    ],
)
def test_bad_arguments_exit_2_in_one_line(args, capsys):
    assert main(args) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("ddr-experiment")


@pytest.mark.parametrize("law", LAWS)
def test_every_law_has_robust_gains_that_say_how_they_were_found(law):
    path = gains_path(law, "ddr-smc", "robust")
    assert path == CONFIG_DIR / f"controller-robust-{law}.toml"
    text = path.read_text()
    assert "--objective robust" in text and "p95" in text
    assert tomllib.loads(text)["controller"]


def test_the_profiles_pick_the_gains_sim_nominal_and_real_robust():
    sim, real = load_profile("sim"), load_profile("real")
    assert resolve_vars(sim, {})["controller_config"].endswith("/controller-sim-sta.toml")
    robust_sim = resolve_vars(sim, {"gains": "robust", "law": "cta"})["controller_config"]
    assert robust_sim.endswith("/controller-robust-cta.toml") and Path(robust_sim).exists()
    assert resolve_vars(real, {})["controller_config"].endswith("/controller-robust-sta.toml")
    nominal_real = resolve_vars(real, {"gains": "nominal"})["controller_config"]
    assert nominal_real.endswith("/controller-sim-sta.toml")
    with pytest.raises(ConfigError, match="gains = 'fast'"):
        resolve_vars(sim, {"gains": "fast"})


def test_a_camera_latency_moves_the_bridge_and_the_prediction_with_it():
    base = {"controller": {"predict_ms": 60.0, "gains": {"k1": 0.2}}}
    out = disturbance.latency_settings(base, 60.0)
    assert out["camera-sim"] == {"latency_s": 0.06}
    assert out["vision-bridge"] == {"latency_ms": 60.0}
    assert out["controller"] == {"predict_ms": 90.0, "gains": {"k1": 0.2}}  # 60 + (60 - 30)
    assert base["controller"]["predict_ms"] == 60.0  # the caller's table is left alone
    volts = disturbance.latency_settings({"controller": {"L": 8.0}}, 0.0)["controller"]
    assert volts == {"L": 8.0}  # a law without prediction


def test_the_presets_latency_is_the_run_without_latency_ms():
    assert 1e3 * CameraConfig().latency_s == disturbance.CAMERA_LATENCY_MS
    runs = [
        disturbance.run_case("sta", "torque", 1.0, 0.0, "ddr-smc", 0, 8.0, latency_ms=lat)
        for lat in (None, disturbance.CAMERA_LATENCY_MS, 0.0)
    ]
    assert all(r["converged"] for r in runs)
    assert runs[0]["e_max"] == runs[1]["e_max"] and runs[0]["effort"] == runs[1]["effort"]
    assert runs[2]["e_max"] != runs[0]["e_max"]  # the camera's latency reached the run


def test_a_point_sets_keys_over_the_gains_file():
    cta = disturbance.point_over_gains(["cta"], "ddr-smc", "robust", "L=32")
    robust_cta = tomllib.loads(gains_path("cta", "ddr-smc", "robust").read_text())["controller"]
    assert cta == {**robust_cta, "L": 32.0}
    sta = disturbance.point_over_gains(["sta"], "ddr-smc", "nominal", "k2=0.05")
    nominal_sta = tomllib.loads(gains_path("sta", "ddr-smc").read_text())["controller"]
    assert sta["gains"] == {**nominal_sta["gains"], "k2": 0.05}
    assert sta["predict_ms"] == nominal_sta["predict_ms"]
