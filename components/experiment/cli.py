"""``ddr-experiment``: offline reproduction of the thesis's simulations (sections 3.3-3.4, 4.3).

Subcommands
-----------
precision     tables 3.1 and 4.1: max error after convergence per law and tau, fitted orders
filters       section 3.5, figs. 3.27-3.29: Kalman filter and Levant's differentiator, open loop
robustness    each law on drawn emulated robots: e_max, e_rms p50/p95/max, not converged
zero-dynamics section 3.3.3: theta against eqs. 3.26, 3.28, 3.39 (figures 3.3 and 3.4)
regulation | line | circle | lemniscate
              one scenario with the thesis's initial conditions, figures of section 3.4/4.3
robot         the robot experiments of sections 3.5 and 4.4 on the emulated stack (robot.py)
tune          a law's live gains searched on the emulated stack (tune.py)
disturbance   every law against disturbances over time on the emulated stack (disturbance.py)
fleet-offline the formation law and the safety filter on the offline fleet (fleet.py)
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from components.clock import stopwatch
from components.core.laws import LAW_NAMES
from components.core.trajectories import TRAJECTORY_NAMES
from components.experiment import disturbance, fleet, robot, robustness, tune
from components.experiment.estimated import ESTIMATORS
from components.experiment.pool import run_jobs
from components.experiment.runs import Case, precision_summary, run_cases
from components.experiment.tables import RD1, RD2, format_estimation, format_tables
from components.settings import number_type

__all__ = ["main"]


def _laws(text: str) -> list[str]:
    names = [s.strip().lower() for s in text.split(",") if s.strip()]
    bad = [n for n in names if n not in LAW_NAMES]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"unknown law(s) {bad}; choose from {','.join(LAW_NAMES)}")
    return names


_count = number_type(int, lambda v: v >= 1, "expected an integer >= 1")


def _floats(text: str) -> list[float]:
    try:
        values = [float(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers a,b,..., got {text!r}") from None
    if not values or any(not (math.isfinite(v) and v > 0) for v in values):
        raise argparse.ArgumentTypeError(f"expected positive numbers, got {text!r}")
    return values


def _one(parse: Callable[[str], list[Any]], what: str) -> Callable[[str], Any]:
    """A flag's parser of exactly one ``what``, from ``parse`` of a comma-separated list."""

    def one(text: str) -> Any:
        values = parse(text)
        if len(values) != 1:
            raise argparse.ArgumentTypeError(f"expected one {what}, got {text!r}")
        return values[0]

    return one


_law = _one(_laws, f"law of {','.join(LAW_NAMES)}")
_positive = _one(_floats, "positive number")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ddr-experiment", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("precision", help="tables 3.1 and 4.1 (precision against tau)")
    p.add_argument("--json", type=Path, help="write the summary JSON here")
    p.add_argument("--plots", type=Path, help="write PNG figures into this folder")
    p.add_argument("--laws", type=_laws, default=list(LAW_NAMES))
    p.add_argument("--taus", type=_floats, default=[1e-3, 1e-4])
    p.add_argument("--trajectory", choices=TRAJECTORY_NAMES, default="circle")
    p.add_argument("--duration", type=_positive, default=60.0, help="seconds (default 60)")
    p.add_argument("--workers", type=int, default=0, help="processes (default: all cores)")
    p.add_argument(
        "--estimator",
        choices=ESTIMATORS,
        default="exact",
        help="p' seen by the relative-degree-2 laws (fig. 4.6; default exact)",
    )

    z = sub.add_parser(
        "zero-dynamics", help="section 3.3.3: theta measured against eqs. 3.26, 3.28, 3.39"
    )
    z.add_argument("--json", nargs="?", const="-", help="write the JSON here (alone: print it)")
    z.add_argument("--plots", type=Path, help="figures 3.3 and 3.4 into this folder")
    z.add_argument("--law", type=_law, default="sta", help="relative degree 1 or 2 (default sta)")
    z.add_argument("--ratios", type=_floats, default=[0.15, 0.5, 1.0, 1.5], help="h/R values")
    z.add_argument("--tau", type=_positive, default=1e-3)
    z.add_argument("--duration", type=_positive, default=60.0)

    f = sub.add_parser("filters", help="section 3.5 (figs. 3.27-3.29): Kalman vs Levant, open loop")
    f.add_argument("--json", nargs="?", const="-", help="write the JSON here (alone: print it)")
    f.add_argument("--plots", type=Path, help="write PNG figures into this folder")
    f.add_argument("--duration", type=_positive, default=30.0, help="seconds (default 30)")
    f.add_argument("--seed", type=int, default=0, help="camera noise and losses (default 0)")
    f.add_argument("--camera", choices=("realistic", "ideal"), default="realistic")
    f.add_argument("--levant-l", type=_positive, help="Levant's L for x, y [m/s^3] (default 1)")

    r = sub.add_parser("robustness", help="each law on emulated robots its model does not know")
    r.add_argument("--samples", type=_count, required=True, help="robots drawn (>= 1)")
    r.add_argument("--laws", type=_laws, default=["sta", "lin", "cta"], help="default sta,lin,cta")
    r.add_argument("--seed", type=int, default=0, help="draws and camera noise (default 0)")
    r.add_argument("--json", nargs="?", const="-", help="write the JSON here (alone: print it)")
    r.add_argument("--plots", type=Path, help="write PNG figures into this folder")
    r.add_argument(
        "--duration",
        type=_positive,
        default=robustness.DURATION_S,
        help=f"seconds per run (default {robustness.DURATION_S:g})",
    )
    r.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    r.add_argument(
        "--gains", choices=robot.GAINS, default="nominal", help="nominal (default) | robust"
    )

    for name in TRAJECTORY_NAMES:
        s = sub.add_parser(name, help=f"{name} scenario with the thesis's initial conditions")
        s.add_argument("--laws", type=_laws, default=None, help="default: sta,sgn,lin,cta,twa,ber")
        s.add_argument("--tau", type=_positive, default=1e-3)
        s.add_argument("--duration", type=_positive, default=20.0 if name == "regulation" else 60.0)
        s.add_argument("--plots", type=Path, help="write PNG figures into this folder")
        s.add_argument("--json", type=Path, help="write max errors per law here")
        s.add_argument("--workers", type=int, default=0)
    robot.add_parser(sub)
    tune.add_parser(sub)
    disturbance.add_parser(sub)
    fleet.add_parser(sub)
    return parser


def _precision(args) -> int:
    est = args.estimator
    cases = [
        Case(law, tau, args.trajectory, args.duration, estimator=est if law in RD2 else "exact")
        for law in args.laws
        for tau in args.taus
    ]
    # with an estimator, the relative-degree-2 runs again with the exact p', for comparison
    twins = [dataclasses.replace(c, estimator="exact") for c in cases if c.estimator != "exact"]
    elapsed = stopwatch()
    results = run_cases(cases + twins, workers=args.workers or None)
    results, exact_results = results[: len(cases)], results[len(cases) :]
    summary = precision_summary(cases, results)
    summary["estimator"] = est
    if twins:
        exact = precision_summary(twins, exact_results)
        summary["orders_exact"] = exact["orders"]
    summary["elapsed_s"] = round(elapsed(), 2)
    print(format_tables(summary))
    if twins:
        print(format_estimation(summary))
    print(f"disturbance: {summary['disturbance']}", flush=True)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2) + "\n")
    if args.plots:
        groups = [
            ([r for c, r in zip(cases, results, strict=True) if c.law in group], tag)
            for group, tag in ((RD1, "rd1"), (RD2, "rd2"))
        ]
        jobs = [(sel, args.plots, f"{tag}_{args.trajectory}") for sel, tag in groups if sel]
        # each group's figures in a process of its own: a second of wall time on two cores
        run_jobs(
            _precision_figures, jobs, workers=min(len(jobs), args.workers or os.cpu_count() or 1)
        )
        print(f"figures in {args.plots}", file=sys.stderr)
    return 0


def _precision_figures(results: list, out: Path, prefix: str) -> None:
    """The scenario figures of one group's coarsest step and its precision figure."""
    from components.experiment.plots import precision_figure, scenario_figures

    coarse = max(r.tau for r in results)
    scenario_figures([r for r in results if r.tau == coarse], out, prefix)
    precision_figure(results, out, prefix)


def _scenario(args) -> int:
    laws = args.laws or list(LAW_NAMES)
    cases = [Case(law, args.tau, args.command, args.duration) for law in laws]
    results = run_cases(cases, workers=args.workers or None)
    table = {r.law: {"e1_max": r.e1_peak, "e2_max": r.e2_peak} for r in results}
    for law, row in table.items():
        e2 = "" if row["e2_max"] is None else f"  max|e2| = {row['e2_max']:.3e} m/s"
        print(f"{law:<4} max|e1| (second half) = {row['e1_max']:.3e} m{e2}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(
            json.dumps(
                {
                    "scenario": args.command,
                    "tau": args.tau,
                    "duration": args.duration,
                    "laws": table,
                },
                indent=2,
            )
        )
    if args.plots:
        from components.experiment.plots import scenario_figures

        for group, tag in ((RD1, "rd1"), (RD2, "rd2")):
            sel = [r for r in results if r.law in group]
            if sel:
                scenario_figures(sel, args.plots, f"{tag}_{args.command}")
    return 0


def _zero_dynamics(args) -> int:
    from components.experiment.zero_dynamics import format_report, report

    doc, cases = report(args.law, args.tau, args.duration, args.ratios)
    print(format_report(doc), file=sys.stderr if args.json == "-" else sys.stdout)
    _write_json(args.json, doc)
    if args.plots:
        from components.experiment.plots import zero_dynamics_figures

        for path in zero_dynamics_figures(cases, args.plots):
            print(path, file=sys.stderr)
    return 0


def _filters(args) -> int:
    from components.estimator.main import SHELL
    from components.experiment.filters import compare, figures, run_filters, thesis_command
    from deploy.data import CONFIG_DIR

    base = ["--config", str(CONFIG_DIR / f"estimator-sim-{args.camera}.toml")]
    levant = SHELL.config(SHELL.parse([*base, "--method", "levant"]))
    if args.levant_l is not None:
        levant = dataclasses.replace(levant, levant_l_xy=args.levant_l)
    configs = {"kf": SHELL.config(SHELL.parse([*base, "--method", "kf"])), "levant": levant}
    run = run_filters(args.duration, args.seed, camera=args.camera)
    results, series = compare(run, configs)
    doc = {
        "duration": args.duration,
        "seed": args.seed,
        "camera": args.camera,
        "command": "w_r = w_l = (R w0 / r) sign(cos w0 t) cos w0 t, R = 0.7 m, T = 60 s "
        f"(peak {thesis_command(0.0, 0.7, 60.0):.3f} rad/s)",
        "filters": {k: v for k, v in results.items() if k != "camera"},
        "camera_frames": results["camera"],
        "tuning": {k: dataclasses.asdict(c) for k, c in configs.items()},
    }
    out = sys.stderr if args.json == "-" else sys.stdout
    print(
        f"{'filter':<8}{'pos rms mm':>12}{'vel rms mm/s':>14}{'pos lag ms':>12}"
        f"{'vel lag ms':>12}{'theta_dot rms mrad/s':>22}",
        file=out,
    )
    for name, r in doc["filters"].items():
        print(
            f"{name:<8}{r['position_rms_mm']:>12.2f}{r['velocity_rms_mm_s']:>14.1f}"
            f"{r['position_lag_ms']:>12.0f}{r['velocity_lag_ms']:>12.0f}"
            f"{r['theta_dot_rms_mrad_s']:>22.1f}",
            file=out,
        )
    print(f"camera  {results['camera']['position_rms_mm']:>12.2f}", file=out)
    _write_json(args.json, doc)
    if args.plots:
        for path in figures(run, series, args.plots):
            print(path, file=sys.stderr)
    return 0


def _robustness(args) -> int:
    from components.experiment.robustness import figures, format_sensitivity, sensitivity, study

    elapsed = stopwatch()
    doc, runs, robots = study(
        args.samples,
        args.laws,
        args.seed,
        args.duration,
        workers=args.workers or 2,
        progress=lambda msg: print(msg, file=sys.stderr, flush=True),
        tables=robot.gains_tables(args.laws, args.gains),
    )
    doc["gains"] = args.gains
    out = sys.stderr if args.json == "-" else sys.stdout
    print(f"{args.samples} robots x {len(args.laws)} laws in {elapsed():.0f} s", file=out)
    print(
        f"{'law':<5}{'e_max mm p50/p95/max':>26}{'e_rms mm p50/p95/max':>26}{'not converged':>15}",
        file=out,
    )
    for law, row in doc["laws"].items():
        cells = [
            "/".join(
                "-" if row[k][q] is None else f"{row[k][q]:.1f}" for q in ("p50", "p95", "max")
            )
            for k in ("e_max_mm", "e_rms_mm")
        ]
        print(f"{law:<5}{cells[0]:>26}{cells[1]:>26}{row['not_converged']:>15}", file=out)
    if args.samples >= 3:
        print(format_sensitivity(sensitivity(runs, robots, args.laws)), file=out)
    _write_json(args.json, doc)
    if args.json and args.json != "-":
        runs_path = Path(args.json).with_name(Path(args.json).stem + "_runs.json")
        runs_path.write_text(json.dumps({"runs": runs, "robots": robots}, indent=1) + "\n")
    if args.plots:
        for path in figures(runs, robots, args.laws, args.plots):
            print(path, file=sys.stderr)
    return 0


def _write_json(target: str | None, doc: dict) -> None:
    """``--json OUT`` writes the document to OUT; ``--json`` alone (or ``-``) prints it."""
    if target is None:
        return
    text = json.dumps(doc, indent=2) + "\n"
    if target == "-":
        sys.stdout.write(text)
        return
    path = Path(target)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ddr-experiment``; returns the exit status."""
    args = _parser().parse_args(argv)
    if hasattr(args, "func"):
        return args.func(args)
    if getattr(args, "workers", 0) < 0:
        print("ddr-experiment: --workers must be >= 0", file=sys.stderr)
        return 2
    if args.command == "precision":
        return _precision(args)
    if args.command == "zero-dynamics":
        return _zero_dynamics(args)
    if args.command == "filters":
        return _filters(args)
    if args.command == "robustness":
        return _robustness(args)
    return _scenario(args)


if __name__ == "__main__":
    sys.exit(main())
