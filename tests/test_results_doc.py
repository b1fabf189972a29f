"""docs/RESULTS.md is what ``make results`` renders from its template and the committed JSON."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from components.experiment import cli
from components.experiment.results import (
    RESULTS,
    estimated_table,
    filters_table,
    main,
    precision_table,
    render,
)

ROOT = Path(__file__).resolve().parents[1]
RESULTS_DIR = ROOT / "docs" / "results"
TEMPLATE = RESULTS_DIR / "RESULTS.in.md"


def test_results_md_is_what_the_template_and_the_committed_json_render(monkeypatch):
    monkeypatch.chdir(ROOT)  # the page names its JSON by their paths in the repository
    rendered = render(TEMPLATE.read_text(), RESULTS_DIR.relative_to(ROOT))
    assert (ROOT / "docs" / "RESULTS.md").read_text() == rendered, "run make results"


def test_every_committed_json_is_rendered_and_every_table_has_its_json():
    used = set(re.findall(r"^\{\{table ([a-z-]+)\}\}$", TEMPLATE.read_text(), re.MULTILINE))
    assert used == set(RESULTS)
    committed = {p.stem for p in RESULTS_DIR.glob("*.json")}
    assert committed == {stem for r in RESULTS.values() for stem in r.sources}


SOURCES = [argv for r in RESULTS.values() for argv in r.sources.values()]


@pytest.mark.parametrize("argv", SOURCES, ids=lambda argv: "-".join(argv[:1] + argv[-1:]))
def test_the_regenerating_command_is_one_ddr_experiment_accepts(argv):
    args = cli._parser().parse_args([*argv, "--json", "x.json"])
    assert args.command == argv[0] and str(args.json) == "x.json"


def test_precision_table_by_hand():
    runs = [
        {"law": "sta", "tau": 1e-3, "e1_max": 5.864103e-7, "e2_max": None},
        {"law": "sta", "tau": 1e-4, "e1_max": 5.866e-9, "e2_max": None},
        {"law": "ber", "tau": 1e-3, "e1_max": 4.7071e-5, "e2_max": 4.4349e-5},
    ]
    doc = {"runs": runs, "orders": {"sta": {"e1": 1.99985}, "ber": {"e1": -7e-6, "e2": None}}}
    assert precision_table(doc).splitlines() == [
        "| law | error | tau = 1e-3 | tau = 1e-4 | order | thesis |",
        "|---|---|---|---|---|---|",
        "| STA | e1 [m] | 5.86e-7 | 5.87e-9 | 2.00 | 2 |",
        # a slope of -0.000007 prints as no order, not "-0.00"; no run at 1e-4: "-"
        "| BER | e1 [m] | 4.71e-5 | - | 0.00 | bounded |",
        "| BER | e2 [m/s] | 4.43e-5 | - | n/a | bounded |",
    ]


def test_an_unknown_table_is_refused_by_name(tmp_path: Path):
    with pytest.raises(ValueError, match=r"\{\{table nope\}\}: no such table"):
        render("text\n{{table nope}}\n", tmp_path)


def test_check_fails_on_a_stale_page_and_passes_once_rendered(tmp_path: Path, capsys):
    (tmp_path / "precision.json").write_text(
        json.dumps(
            {"runs": [{"law": "sgn", "tau": 2.5e-4, "e1_max": 8.1e-6}], "orders": {"sgn": {}}}
        )
    )
    template = tmp_path / "in.md"
    template.write_text("# Page\n\n{{table precision}}\n")
    out = tmp_path / "RESULTS.md"
    out.write_text("# Page\n\nold\n")
    flags = ["--template", str(template), "--json-dir", str(tmp_path), "--out", str(out)]
    assert main([*flags, "--check"]) == 1
    assert main(flags) == 0
    assert main([*flags, "--check"]) == 0
    page = out.read_text()
    assert "| law | error | tau = 2.5e-4 | order | thesis |" in page
    assert "| SGN | e1 [m] | 8.10e-6 | n/a | 1 |" in page
    assert main([*flags, "--regenerate", "nope"]) == 2
    assert "--regenerate: unknown ['nope']" in capsys.readouterr().err


def test_filters_table_by_hand():
    kf = {"position_rms_mm": 1.7404, "velocity_rms_mm_s": 22.3167, "theta_dot_rms_mrad_s": 47.01}
    levant = {"position_rms_mm": 2.0596, "velocity_rms_mm_s": 17.78, "theta_dot_rms_mrad_s": 77.6}
    doc = {
        "camera_frames": {"position_rms_mm": 2.3892},
        "filters": {
            "kf": {**kf, "position_lag_ms": 4.0, "velocity_lag_ms": 90.0},
            "levant": {**levant, "position_lag_ms": 6.0, "velocity_lag_ms": 190.0},
        },
    }
    assert filters_table(doc).splitlines()[2:] == [
        "| camera poses | 2.39 mm | | | | |",
        "| Kalman filter | 1.74 mm | 22.3 mm/s | 47 mrad/s | 4 ms | 90 ms |",
        "| Levant | 2.06 mm | 17.8 mm/s | 78 mrad/s | 6 ms | 190 ms |",
    ]


def test_estimated_table_by_hand():
    exact = {"cta": {"e1": 2.9906, "e2": 1.9969}, "ber": {"e1": 2.7e-5, "e2": -4.4e-5}}
    levant = {"orders_exact": exact, "orders": {"cta": {"e1": 2.996, "e2": 2.0}, "ber": {}}}
    kalman = {"orders_exact": exact, "orders": {"cta": {"e1": 1.481, "e2": 0.915}, "ber": {}}}
    assert estimated_table(levant, kalman).splitlines()[2:] == [
        "| CTA | e1 | 2.99 | 3.00 | 1.48 | 3 |",
        "| CTA | e2 | 2.00 | 2.00 | 0.92 | 2 |",
        "| BER | e1 | 0.00 | n/a | n/a | bounded |",
        "| BER | e2 | 0.00 | n/a | n/a | bounded |",
    ]
