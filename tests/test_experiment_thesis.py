"""ddr-experiment filters, precision --estimator, zero-dynamics and robustness."""

import json
import math

import pytest

from components.experiment import robustness
from components.experiment.cli import main
from components.experiment.zero_dynamics import report


def test_zero_dynamics_closed_forms_on_the_offline_simulator():
    doc, _ = report("sta", 2e-3, 40.0, [0.3])
    # eq. 3.26: after convergence the regulated robot stops turning
    assert doc["regulation"]["theta_drift_rad"] < 1e-3
    # eq. 3.28: on the line theta tends to atan2(m_y, m_x) (pi/4 for the thesis's line)
    assert doc["line"]["predicted_rad"] == pytest.approx(math.pi / 4)
    assert doc["line"]["error_rad"] < 2e-3
    # eq. 3.39's rest point on the circle: theta - theta_d = -asin(h / R), constant
    (circle,) = doc["circle"]
    assert circle["predicted_rad"] == pytest.approx(-math.asin(0.3))
    assert circle["offset_spread_rad"] < 1e-3
    assert circle["offset_rad"] == pytest.approx(circle["predicted_rad"], abs=5e-4)
    # ... which the first-order series of eq. 3.46 (-h/R) misses by 4.7 mrad
    assert abs(circle["offset_rad"] - circle["series_rad"]) > 3e-3


def test_zero_dynamics_json_alone_prints_it(capsys):
    args = ["zero-dynamics", "--json", "--duration", "4", "--tau", "2e-3", "--ratios", "0.2,1.5"]
    assert main(args) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) == {"law", "tau", "duration", "regulation", "line", "circle"}
    assert [c["h_over_r"] for c in doc["circle"]] == [0.2, 1.5]
    assert doc["circle"][1]["predicted_rad"] is None  # no rest point for h >= R


def test_estimated_velocities_keep_ctas_orders_with_levant_not_with_kalman(tmp_path):
    orders = {}
    for est in ("levant", "kalman"):
        out = tmp_path / f"{est}.json"
        args = ["precision", "--laws", "cta", "--estimator", est, "--duration", "10"]
        args += ["--taus", "2e-3,1e-3", "--workers", "1", "--json", str(out)]
        assert main(args) == 0
        doc = json.loads(out.read_text())
        assert doc["estimator"] == est
        assert doc["orders_exact"]["cta"]["e1"] == pytest.approx(3, abs=0.3)
        orders[est] = doc["orders"]["cta"]
    # Levant's differentiator is homogeneous: its p' error O(tau^2) keeps table 4.1's orders
    assert orders["levant"]["e1"] == pytest.approx(3, abs=0.3)
    assert orders["levant"]["e2"] == pytest.approx(2, abs=0.3)
    # the linear Kalman filter's lag does not shrink like tau^2: CTA loses an order
    assert orders["kalman"]["e1"] < 2.5


def test_filters_compare_kalman_and_levant_on_the_emulated_cameras_frames(tmp_path, capsys):
    out = tmp_path / "f.json"
    args = ["filters", "--duration", "10", "--json", str(out), "--plots", str(tmp_path)]
    assert main(args) == 0
    doc = json.loads(out.read_text())
    assert set(doc["filters"]) == {"kf", "levant"}
    cam = doc["camera_frames"]
    assert 280 <= cam["frames"] <= 300  # 30 fps for 10 s, through the bridge
    for name, r in doc["filters"].items():
        # both filter the 1 px (4 mm) quantised, noisy camera: better than its raw positions
        assert r["position_rms_mm"] < cam["position_rms_mm"], name
        assert r["velocity_rms_mm_s"] < 40, name  # the command peaks at 73 mm/s
        assert 0 < r["velocity_lag_ms"] < 300, name
    for name in ("x", "y", "theta"):
        assert (tmp_path / f"filters_{name}.png").exists()


def test_open_loop_command_moves_the_emulated_robot_as_the_thesis_wrote_it():
    from components.experiment.filters import run_filters

    run = run_filters(6.0, seed=1)
    # x(t) - x(0) = R sin(w0 t) for w = (R w0 / r) |cos w0 t| (wheel radius r of table A.1)
    travelled = run.truth[-1, 0] - run.truth[0, 0]
    assert travelled == pytest.approx(0.7 * math.sin(2 * math.pi * 6 / 60), rel=0.05)


def test_robustness_draws_are_seeded_and_reach_the_emulated_robot(tmp_path):
    from firmware_sim.main import SHELL

    a, b = robustness.draw(3, 7), robustness.draw(3, 7)
    assert a == b and a != robustness.draw(4, 7)
    for k in range(50):
        r = robustness.draw(0, k)
        assert 0.0475 <= r["wheel_radius_m"] <= 0.0525
        assert 1 <= r["md25_accel"] <= 10
        assert 15 <= r["camera_fps"] <= 60
        assert all(abs(t) <= 0.05 for t in r["load_torque_nm"])
    # the drawn robot given to the emulator as its settings object, a flag still on top
    cfg = SHELL.config(SHELL.parse(["--accel", "2"]), robustness._firmware_params(a))
    assert cfg.body.r == a["wheel_radius_m"] and cfg.body.d == a["track_width_m"]
    assert cfg.disturbance.load_torque == tuple(a["load_torque_nm"])
    assert cfg.motor_scale == tuple(a["motor_scale"]) and cfg.md25.accel == 2


def test_robustness_json_form_and_a_failed_run_is_not_converged(tmp_path):
    out = tmp_path / "r.json"
    args = ["robustness", "--samples", "1", "--laws", "sta", "--duration", "6", "--workers", "1"]
    assert main([*args, "--json", str(out), "--plots", str(tmp_path)]) == 0
    doc = json.loads(out.read_text())
    assert set(doc) == {"samples", "seed", "ranges", "laws", "gains"}
    assert doc["gains"] == "nominal"
    assert doc["samples"] == 1 and doc["seed"] == 0
    assert set(doc["ranges"]) >= {"load_torque", "slip", "camera_latency", "md25_accel"}
    assert all(r["reason"] for r in doc["ranges"].values())
    row = doc["laws"]["sta"]
    assert set(row) == {"e_max_mm", "e_rms_mm", "not_converged"}
    assert set(row["e_max_mm"]) == {"p50", "p95", "max"}
    assert row["not_converged"] == 0 and row["e_max_mm"]["max"] < 20
    runs = json.loads((tmp_path / "r_runs.json").read_text())
    assert runs["runs"][0]["converged"] and runs["robots"][0]["index"] == 0
    assert (tmp_path / "robustness_emax.png").exists()
    # a robot the emulator refuses (negative wheel radius) fails: recorded, with its reason
    bad = {**robustness.draw(0, 0), "wheel_radius_m": -0.05}
    run = robustness.run_sample("sta", bad, 0, 2.0)
    assert run["converged"] is False and "firmware_sim.body.r must be > 0" in run["reason"]
    assert robustness.summarize_runs([run], ["sta"])["sta"]["not_converged"] == 1


@pytest.mark.parametrize(
    "argv",
    [
        ["robustness", "--samples", "0"],
        ["robustness", "--samples", "2", "--laws", "sta,nope"],
        ["precision", "--estimator", "magic"],
        ["zero-dynamics", "--law", "foo"],
    ],
)
def test_bad_input_is_a_usage_error(argv, capsys):
    with pytest.raises(SystemExit) as err:
        main(argv)
    assert err.value.code == 2
    assert "error:" in capsys.readouterr().err


def test_sensitivity_splits_the_samples_by_each_drawn_parameter():
    robots = [robustness.draw(0, k) for k in range(9)]
    # an error that grows with the load torque only
    runs = [
        {"law": "sta", "sample": r["index"], "e_max_mm": 100 * max(map(abs, r["load_torque_nm"]))}
        for r in robots
    ]
    table = robustness.sensitivity(runs, robots, ["sta"])["sta"]
    low, high = table["|load torque| (larger)"]
    assert high > low
    ordered = sorted(run["e_max_mm"] for run in runs)
    assert low == pytest.approx(ordered[1]) and high == pytest.approx(ordered[7])
    assert "|load torque| (larger)" in robustness.format_sensitivity({"sta": table})
