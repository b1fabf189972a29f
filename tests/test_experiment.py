"""ddr-experiment: precision orders (tables 3.1, 4.1), JSON form, figures, subcommands."""

import json

import pytest

from components.experiment.cli import main

EXPECTED = {
    "sta": {"e1": 2},
    "sgn": {"e1": 1},
    "cta": {"e1": 3, "e2": 2},
    "twa": {"e1": 2, "e2": 1},
}


def _check_orders(doc, taus):
    for law, keys in EXPECTED.items():
        for key, order in keys.items():
            tol = 0.4 if (law, key) == ("cta", "e1") else 0.3
            assert doc["orders"][law][key] == pytest.approx(order, abs=tol), (law, key)
    runs = {(r["law"], r["tau"]): r for r in doc["runs"]}
    big, small = max(taus), min(taus)
    for law, keys in (("lin", ("e1",)), ("ber", ("e1", "e2"))):
        for key in keys:
            ratio = runs[(law, big)][f"{key}_max"] / runs[(law, small)][f"{key}_max"]
            assert ratio < 3.0, (law, key, ratio)  # disturbance-limited


def _run(tmp_path, *args):
    out = tmp_path / "p.json"
    assert main(["precision", "--json", str(out), *args]) == 0
    return json.loads(out.read_text())


def test_precision_short_circle_orders_and_json_form(tmp_path, capsys):
    doc = _run(tmp_path, "--duration", "20", "--taus", "1e-3,2.5e-4")
    _check_orders(doc, [1e-3, 2.5e-4])
    assert set(doc) >= {"runs", "orders", "disturbance"}
    assert "sin" in doc["disturbance"] and "matched" in doc["disturbance"]
    run = doc["runs"][0]
    assert set(run) == {"law", "tau", "trajectory", "duration", "e1_max", "e2_max"}
    assert all(r["e2_max"] is None for r in doc["runs"] if r["law"] in ("sta", "sgn", "lin"))
    assert "e2" not in doc["orders"]["sta"]
    out = capsys.readouterr().out
    assert "Table 3.1" in out and "Table 4.1" in out


def test_precision_holds_on_the_lemniscate_with_other_taus(tmp_path):
    doc = _run(tmp_path, "--duration", "20", "--taus", "2e-3,5e-4", "--trajectory", "lemniscate")
    _check_orders(doc, [2e-3, 5e-4])


@pytest.mark.slow
def test_default_precision_experiment(tmp_path):
    doc = _run(tmp_path)
    assert {r["tau"] for r in doc["runs"]} == {1e-3, 1e-4}
    assert {r["duration"] for r in doc["runs"]} == {60.0}
    _check_orders(doc, [1e-3, 1e-4])


def test_precision_writes_the_figures(tmp_path):
    plots = tmp_path / "plots"
    assert (
        main(
            [
                "precision",
                "--plots",
                str(plots),
                "--duration",
                "2",
                "--taus",
                "2e-3,1e-3",
                "--laws",
                "sta,cta",
                "--workers",
                "1",
            ]
        )
        == 0
    )
    names = {p.name for p in plots.glob("*.png")}
    for tag in ("rd1_circle", "rd2_circle"):
        for fig in (
            "xy",
            "outputs",
            "theta",
            "controls",
            "errors",
            "errors_converged",
            "precision",
        ):
            assert f"{tag}_{fig}.png" in names


def test_scenario_and_zero_dynamics_subcommands(tmp_path, capsys):
    out = tmp_path / "s.json"
    assert (
        main(
            [
                "regulation",
                "--laws",
                "sta,lin",
                "--duration",
                "2",
                "--json",
                str(out),
                "--plots",
                str(tmp_path),
                "--workers",
                "1",
            ]
        )
        == 0
    )
    doc = json.loads(out.read_text())
    assert set(doc["laws"]) == {"sta", "lin"}
    assert (tmp_path / "rd1_regulation_xy.png").exists()
    assert (
        main(
            [
                "zero-dynamics",
                "--plots",
                str(tmp_path),
                "--ratios",
                "0.5,1.5",
                "--duration",
                "3",
                "--tau",
                "2e-3",
            ]
        )
        == 0
    )
    assert (tmp_path / "zero_dynamics_theta.png").exists()
    assert (tmp_path / "zero_dynamics_xy.png").exists()


def test_bad_arguments_exit_with_usage_error():
    with pytest.raises(SystemExit) as err:
        main(["precision", "--laws", "sta,pid"])
    assert err.value.code == 2
    with pytest.raises(SystemExit):
        main(["precision", "--taus", "0"])
