"""``docs/RESULTS.md`` rendered from the experiments' committed JSON (``make results``).

The measured tables that ``ddr-experiment`` writes as JSON are kept in ``docs/results/``
(``<file>.json``). The page's prose, and the tables measured by hand (benches, fault runs),
are a template, ``docs/results/RESULTS.in.md``, in which a line ``{{table <name>}}`` stands
for the table :data:`RESULTS` renders from its JSON files, and the commands that wrote them.
Rendering reruns nothing: it reads the JSON and writes Markdown, so ``make results`` takes a
second and the page cannot drift from the JSON (a test renders it and compares).
``--regenerate NAME,...`` reruns the named experiments to rewrite their JSON first (seconds
for ``filters``, a minute or two each for ``precision``, ``estimated`` and ``robot``, about five
minutes of two cores for ``disturbance``).

Usage (from the repository root)::

    python -m components.experiment.results            # docs/RESULTS.md from docs/results
    python -m components.experiment.results --check    # exit 1 when docs/RESULTS.md is stale
    python -m components.experiment.results --regenerate precision,robot
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from components.experiment import disturbance, robot
from components.experiment.tables import EXPECTED_ORDERS, RD1, RD2

__all__ = [
    "RESULTS",
    "Result",
    "command",
    "estimated_table",
    "filters_table",
    "main",
    "precision_table",
    "render",
]

#: A template line that stands for a rendered table.
_PLACEHOLDER = re.compile(r"^\{\{table ([a-z-]+)\}\}$", re.MULTILINE)


def _sci(value: float) -> str:
    """``5.86e-7``: three significant digits, the exponent without padding."""
    mantissa, exponent = f"{value:.2e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def _tau(value: float) -> str:
    """``1e-3``, ``2.5e-4``: a sample step as the thesis's tables write it."""
    mantissa, exponent = f"{value:e}".split("e")
    return f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)}"


def _order(value: float | None) -> str:
    if value is None:
        return "n/a"
    text = f"{value:.2f}"
    return "0.00" if text == "-0.00" else text  # a slope of -0.000 is no order


def precision_table(doc: dict) -> str:
    """Tables 3.1 and 4.1 of the thesis, from ``ddr-experiment precision --json``: the axis
    peak of each error at each tau, the measured order and the theory's."""
    taus = sorted({r["tau"] for r in doc["runs"]}, reverse=True)
    cell = {(r["law"], r["tau"]): r for r in doc["runs"]}
    units = {"e1": "e1 [m]", "e2": "e2 [m/s]"}
    lines = [
        "| law | error | " + " | ".join(f"tau = {_tau(t)}" for t in taus) + " | order | thesis |",
        "|---|---|" + "---|" * len(taus) + "---|---|",
    ]
    for law in (*RD1, *RD2):
        if law not in doc["orders"]:
            continue
        for key in ("e1",) if law in RD1 else ("e1", "e2"):
            values = [_sci(cell[(law, t)][f"{key}_max"]) if (law, t) in cell else "-" for t in taus]
            expected = EXPECTED_ORDERS[law][key]
            theory = "bounded" if expected is None else f"{expected:g}"
            lines.append(
                f"| {law.upper()} | {units[key]} | "
                + " | ".join(values)
                + f" | {_order(doc['orders'][law].get(key))} | {theory} |"
            )
    return "\n".join(lines)


def filters_table(doc: dict) -> str:
    """The filter comparison of ``ddr-experiment filters --json`` (section 3.5, figs.
    3.27-3.29): each filter's errors against the truth, and the camera poses' own."""
    lines = [
        "| | position rms | velocity rms | theta' rms | position lag | velocity lag |",
        "|---|---|---|---|---|---|",
        f"| camera poses | {doc['camera_frames']['position_rms_mm']:.2f} mm | | | | |",
    ]
    for key, name in (("kf", "Kalman filter"), ("levant", "Levant")):
        f = doc["filters"][key]
        lines.append(
            f"| {name} | {f['position_rms_mm']:.2f} mm | {f['velocity_rms_mm_s']:.1f} mm/s "
            f"| {f['theta_dot_rms_mrad_s']:.0f} mrad/s | {f['position_lag_ms']:.0f} ms "
            f"| {f['velocity_lag_ms']:.0f} ms |"
        )
    return "\n".join(lines)


def estimated_table(levant: dict, kalman: dict) -> str:
    """Table 4.1's orders with p' estimated (fig. 4.6): ``ddr-experiment precision
    --estimator levant|kalman --json``, each with the exact p' orders of the same runs."""
    lines = [
        "| law | error | exact p' | Levant | Kalman | theory |",
        "|---|---|---|---|---|---|",
    ]
    for law in RD2:
        if law not in levant["orders_exact"]:
            continue
        for key in ("e1", "e2"):
            expected = EXPECTED_ORDERS[law][key]
            cells = (
                levant["orders_exact"][law].get(key),
                levant["orders"][law].get(key),
                kalman["orders"][law].get(key),
            )
            lines.append(
                f"| {law.upper()} | {key} | "
                + " | ".join(_order(v) for v in cells)
                + f" | {'bounded' if expected is None else f'{expected:g}'} |"
            )
    return "\n".join(lines)


@dataclass(frozen=True)
class Result:
    """One generated table: the commands that write its JSON files (by file name, without
    ``.json``), and how the table is rendered from their documents (in that order)."""

    sources: dict[str, tuple[str, ...]]
    table: Callable[..., str]


def command(argv: Sequence[str], path: Path) -> str:
    """The ``ddr-experiment`` command line that writes ``path``."""
    return " ".join(("ddr-experiment", *argv, "--json", path.as_posix()))


_ESTIMATED = ("precision", "--laws", "cta,twa,ber", "--duration", "20", "--taus", "1e-3,2.5e-4")

#: The generated tables, by their name in the template.
RESULTS = {
    "precision": Result({"precision": ("precision",)}, precision_table),
    "filters": Result({"filters": ("filters",)}, filters_table),
    "estimated": Result(
        {
            "estimated-levant": (*_ESTIMATED, "--estimator", "levant"),
            "estimated-kalman": (*_ESTIMATED, "--estimator", "kalman"),
        },
        estimated_table,
    ),
    "robot": Result(
        {"robot": ("robot", "--seeds", "2")}, lambda doc: robot.format_table(doc["cases"])
    ),
    "disturbance": Result(
        {"disturbance": ("disturbance", "--seeds", "3")}, disturbance.format_table
    ),
}


def render(template: str, json_dir: Path) -> str:
    """The template with each ``{{table <name>}}`` line replaced by the table rendered from
    its JSON files in ``json_dir`` and a line naming each file and the command that wrote it."""

    def table(match: re.Match) -> str:
        name = match.group(1)
        if name not in RESULTS:
            raise ValueError(f"{{{{table {name}}}}}: no such table (known: {sorted(RESULTS)})")
        result = RESULTS[name]
        paths = {stem: json_dir / f"{stem}.json" for stem in result.sources}
        docs = [json.loads(path.read_text()) for path in paths.values()]
        written = "; ".join(
            f"`{path.as_posix()}`, written by `{command(result.sources[stem], path)}`"
            for stem, path in paths.items()
        )
        return f"{result.table(*docs)}\n\n*Rendered from {written}.*"

    return _PLACEHOLDER.sub(table, template)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m components.experiment.results", description=__doc__.split("\n")[0]
    )
    p.add_argument("--template", type=Path, default=Path("docs/results/RESULTS.in.md"))
    p.add_argument("--json-dir", type=Path, default=Path("docs/results"))
    p.add_argument("--out", type=Path, default=Path("docs/RESULTS.md"))
    p.add_argument("--check", action="store_true", help="exit 1 when --out is not up to date")
    p.add_argument(
        "--regenerate",
        default="",
        help=f"rerun these experiments into their JSON first ({','.join(RESULTS)})",
    )
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    names = [n for n in args.regenerate.split(",") if n]
    unknown = [n for n in names if n not in RESULTS]
    if unknown:
        print(f"--regenerate: unknown {unknown}; known: {','.join(RESULTS)}", file=sys.stderr)
        return 2
    from components.experiment.cli import main as experiment

    for name in names:
        for stem, argv in RESULTS[name].sources.items():
            path = args.json_dir / f"{stem}.json"
            print(command(argv, path), file=sys.stderr)
            status = experiment([*argv, "--json", str(path)])
            if status:
                return status
    try:
        text = render(args.template.read_text(), args.json_dir)
    except (OSError, ValueError) as exc:
        print(f"{args.template}: {exc}", file=sys.stderr)
        return 2
    if args.check:
        if not args.out.is_file() or args.out.read_text() != text:
            print(f"{args.out} is not what {args.template} renders: run make results")
            return 1
        return 0
    args.out.write_text(text)
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
