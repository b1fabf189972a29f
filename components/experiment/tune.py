"""``ddr-experiment tune``: a law's live gains searched on the emulated stack, written as a
controller TOML that says how it was found.

Every point of the grid (the product of each key's values) runs the law's circle case of
``ddr-experiment robot`` (:mod:`components.experiment.robot`, ``sim`` profile on the simulated
clock) for each seed; its score is the mean over the seeds of e_max over the second half (the
run summary's error, :mod:`components.core.metrics`), and a point with a run that did not
converge scores infinity. The best point is written with its figures and the command that
found it, so ``deploy/config/controller-sim-<law>.toml`` can be regenerated (this project's
procedure; the thesis says only that its experimental gains "had to be scaled and adjusted",
sec. 5.1).

``--objective robust`` scores a point instead by the worse of two 95th percentiles of e_max,
over a fixed set of robots the model does not know and over disturbances in time
(:mod:`components.experiment.robust`), which gave ``deploy/config/controller-robust-<law>.toml``;
``--objective nominal`` (the default) is the score above.

Grid keys: the law's gain fields (``components.core.laws``), ``L`` (the homogeneous scaling of
sec. 4.2) and ``predict_ms`` for the wheel-speed laws, ``emf`` and ``coulomb_v`` (the motor
compensation, ``components.core.tracking.MotorParams``) for the voltage laws. A key's values
are ``a:b:n`` (n values from a to b, evenly spaced; ``n = 1`` is a alone), ``a:b:n:log``
(geometric spacing) or one number.
"""

from __future__ import annotations

import argparse
import itertools
import math
import shlex
import sys
from pathlib import Path

import numpy as np

from components import contract
from components.experiment import robust, robustness
from components.experiment.grid import grid_keys, parse_grid, point_table
from components.experiment.robot import (
    CASES,
    SETUPS,
    UsageError,
    config_path,
    names,
    positive_float,
    positive_int,
    run_all,
    toml_text,
    workers_of,
)
from components.settings import read_toml

__all__ = ["DEFAULT_GRIDS", "add_parser", "grid_keys", "parse_grid", "point_table", "score"]

#: The grids that gave ``deploy/config/controller-<sim|thesis>-<law>.toml`` (``--seeds 2``).
#: ``emf = 0.5`` V s/rad and ``coulomb_v = 0.72`` V reproduce the EMG30 datasheet's no-load
#: point (12 V at 216 rpm with 0.15 A: 0.15 A x 4.8 ohm = 0.72 V, (12 - 0.72) V / 22.6 rad/s
#: = 0.50 V s/rad; R = 12 V / 2.5 A stall), this project's fit.
DEFAULT_GRIDS = {
    "ddr-smc": {
        "sta": "k1=0.2:0.4:3,k2=0.024:0.048:3,predict_ms=60",
        "sgn": "k1=0.01:0.08:4:log,predict_ms=60",
        "lin": "k1=1:4:3:log,k2=0.5:2:3:log,predict_ms=60",
        "cta": "L=2:16:4:log,emf=0.5,coulomb_v=0.72",
        "twa": "L=0.5:4:4:log,emf=0.5,coulomb_v=0.72",
        "ber": "L=2:32:5:log,emf=0.5,coulomb_v=0.72",
    },
    # the robust objective's grids (ddr-smc setup): the nominal best point and higher gains;
    # small, for a shared 2-core machine (the files of CTA with --robots 8, of SGN, LIN, TWA
    # and BER with 4, tuned with the earlier score; STA's around its nominal point, lower and
    # higher gains and a longer prediction for the drawn cameras' latency, with --robots 40)
    "robust": {
        "sta": "k1=0.1:0.3:3,k2=0.012:0.048:3:log,predict_ms=60:90:2",
        "sgn": "k1=0.01:0.04:2:log,predict_ms=60",
        "lin": "k1=2:4:2,k2=1,predict_ms=60",
        "cta": "L=2:16:4:log,emf=0.5,coulomb_v=0.72",
        "twa": "L=2:4:2:log,emf=0.5,coulomb_v=0.72",
        "ber": "L=16:32:2:log,emf=0.5,coulomb_v=0.72",
    },
    "thesis": {
        "sta": "k1=0.2:0.4:3,k2=0.024:0.048:3",
        "sgn": "k1=0.05:0.2:3:log",
        "lin": "k1=0.5:2:3:log,k2=0.25:0.5:2",
        "cta": "L=4:32:4:log",
        "twa": "L=10:40:4:log",
        "ber": "L=50:400:4:log",
    },
}


def score(runs: list[dict]) -> float:
    """Mean e_max [m] over the seeds; infinity when a run did not converge."""
    if any(not r["converged"] for r in runs):
        return math.inf
    return float(np.mean([r["e_max"] for r in runs]))


def _text(point: dict[str, float]) -> str:
    """A grid point as ``k1 = 1, k2 = 0.5``."""
    return ", ".join(f"{k} = {v:g}" for k, v in point.items())


def _command(
    args: argparse.Namespace,
    law: str,
    mode: tuple[str, ...],
    grid: str,
    runs: tuple[str, ...],
    duration: float,
) -> str:
    """The ``ddr-experiment tune`` command line that regenerates a tuning file: ``--law``, the
    ``mode`` flags, ``--grid``, the ``runs`` flags, ``--duration`` and ``--out``."""
    out = ["--out", str(args.out)] if args.out else []
    flags = [*mode, "--grid", grid, *runs, "--duration", f"{duration:g}", *out]
    return shlex.join(["ddr-experiment", "tune", "--law", law, *flags])


def _write_best(args: argparse.Namespace, best: dict[str, float], header: list[str]) -> None:
    """The best point's gains as TOML (``--out`` or stdout), under the ``header`` comments."""
    lines = [*header, "# See deploy/config/README.md."]
    _write(args.out, toml_text(point_table(best), "\n".join(lines)))


def add_parser(sub) -> None:
    """Register ``tune`` on the ``ddr-experiment`` subparsers."""
    p = sub.add_parser("tune", help="search a law's live gains on the emulated stack")
    p.add_argument("--law", required=True, help=f"one of {','.join(contract.LAW_NAMES)}")
    p.add_argument("--setup", default="ddr-smc", help="ddr-smc (default) | thesis")
    p.add_argument("--grid", help="KEY=a:b:n[:log],... (default: the law's DEFAULT_GRIDS)")
    p.add_argument("--seeds", default="2", help="runs per point, seeds 0..N-1 (default 2)")
    p.add_argument("--duration", help="simulated seconds per run (default 60; robust objective 20)")
    p.add_argument("--out", type=Path, help="TOML to write (default: stdout)")
    p.add_argument("--workers", default="0", help="processes (default: all cores)")
    p.add_argument(
        "--objective",
        default="nominal",
        help="nominal (default: mean e_max on the undisturbed emulator) | robust (the worse "
        "p95 of e_max over drawn robots and over the disturbance set)",
    )
    p.add_argument(
        "--robots",
        default=str(robust.ROBOTS),
        help=f"robust: robots drawn (seed 0; default {robust.ROBOTS})",
    )
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    """``ddr-experiment tune``; returns the exit status."""
    try:
        (law,) = names(args.law, list(contract.LAW_NAMES), "law")
        (setup,) = names(args.setup, list(SETUPS), "setup")
        (objective,) = names(args.objective, list(OBJECTIVES), "objective")
        if objective == "robust" and setup != "ddr-smc":
            raise UsageError("--objective robust tunes the ddr-smc setup only")
        robots = positive_int(args.robots, "--robots")
        grids = DEFAULT_GRIDS["robust" if objective == "robust" else setup]
        grid_text = args.grid if args.grid is not None else grids[law]
        grid = parse_grid(grid_text, law, setup)
        seeds = positive_int(args.seeds, "--seeds")
        default_s = "20" if objective == "robust" else "60"
        duration = positive_float(args.duration or default_s, "--duration")
        points = [
            dict(zip(grid, combo, strict=True)) for combo in itertools.product(*grid.values())
        ]
        case = next(c for c in CASES.values() if c.law == law and c.trajectory == "circle")
        jobs = [
            (case.name, setup, s, duration, point_table(pt)) for pt in points for s in range(seeds)
        ]
        workers = workers_of(args.workers, len(jobs))
    except UsageError as exc:
        print(f"ddr-experiment tune: {exc}", file=sys.stderr)
        return 2
    if objective == "robust":
        return _robust(args, law, grid_text, points, robots, duration, workers)
    runs = run_all(jobs, workers)
    ranked = []
    for i, pt in enumerate(points):
        rs = runs[i * seeds : (i + 1) * seeds]
        e_rms = float(np.mean([r["e_rms"] or math.inf for r in rs]))
        ranked.append((score(rs), e_rms, pt))
    ranked.sort(key=lambda row: (row[0], row[1]))
    for sc, e_rms, pt in ranked:
        print(
            f"{sc * 1e3:10.2f} mm e_max  {e_rms * 1e3:8.2f} mm e_rms  {_text(pt)}", file=sys.stderr
        )
    best_score, best_rms, best = ranked[0]
    if not math.isfinite(best_score):
        print(f"ddr-experiment tune: no point of the grid converged ({case.name})", file=sys.stderr)
    command = _command(args, law, ("--setup", setup), grid_text, ("--seeds", str(seeds)), duration)
    _write_best(
        args,
        best,
        [
            f"# {law.upper()} gains for the emulated robot (sim profile, {setup} setup of",
            "# ddr-experiment robot), generated by",
            f"#   {command}",
            f"# (components/experiment/tune.py): {len(points)} grid points x {seeds} seeds of",
            f"# {case.name} in the {setup} setup, {duration:g} s on the simulated clock; score =",
            "# mean e_max over the seeds (second half; a run that did not converge: infinity).",
            f"# Best: {_text(best)}: e_max {best_score * 1e3:.2f} mm mean, e_rms "
            f"{best_rms * 1e3:.2f} mm.",
        ],
    )
    return 0 if math.isfinite(best_score) else 1


OBJECTIVES = ("nominal", "robust")


def _robust(args, law, grid_text, points, robots, duration, workers) -> int:
    """``--objective robust``: every point scored on the set of :mod:`robust`; the header
    also says how the nominal gains (``controller-sim-<law>.toml``) score when they are a
    point of the grid."""
    from components.clock import stopwatch

    elapsed = stopwatch()
    tables = [point_table(pt) for pt in points]
    scored = robust.score_points(
        law, tables, robots, duration, workers, lambda m: print(m, file=sys.stderr, flush=True)
    )
    ranked = sorted(zip(scored, points, strict=True), key=lambda row: (row[0][0], row[0][1]))
    for (sc, mean, every), pt in ranked:
        parts = f"robots p95 {robust.p95(every[:robots]) * 1e3:.2f}, disturbances p95 "
        parts += f"{robust.p95(every[robots:]) * 1e3:.2f}"
        print(
            f"{sc * 1e3:10.2f} mm score ({parts})  {mean * 1e3:8.2f} mm mean  {_text(pt)}",
            file=sys.stderr,
        )
    (best_score, best_mean, best_every), best = ranked[0]
    n = len(robust.jobs(law, {}, robots, duration))
    command = _command(
        args, law, ("--objective", "robust"), grid_text, ("--robots", str(robots)), duration
    )
    nominal = _nominal_line(law, [(row[0][0], row[1]) for row in ranked])
    _write_best(
        args,
        best,
        [
            f"# {law.upper()} robust gains for the emulated robot (sim profile, ddr-smc setup),",
            "# generated by",
            f"#   {command}",
            f"# (components/experiment/tune.py, components/experiment/robust.py): {len(points)}",
            f"# grid points x {n} runs ({robots} robots drawn with seed 0, "
            f"{robustness.DURATION_S:g} s each, and the",
            f"# disturbance set, {duration:g} s each) on the simulated clock, in "
            f"{elapsed():.0f} s;",
            "# score = the worse of the two parts' p95 (nearest rank) of e_max (a run not",
            "# converged: infinity).",
            f"# Best: {_text(best)}: score {best_score * 1e3:.2f} mm (robots p95 "
            f"{robust.p95(best_every[:robots]) * 1e3:.2f} mm, disturbances p95 "
            f"{robust.p95(best_every[robots:]) * 1e3:.2f} mm), mean {best_mean * 1e3:.2f} mm.",
            *nominal,
        ],
    )
    return 0 if math.isfinite(best_score) else 1


def _nominal_line(law: str, ranked: list[tuple[float, dict[str, float]]]) -> list[str]:
    """The header's line on the nominal gains: their score and rank when the grid has them
    (``ranked``: (score, point), best first), else nothing."""
    nominal = read_toml(config_path(law, "ddr-smc")).get("controller", {})
    flat = {**{k: v for k, v in nominal.items() if k != "gains"}, **nominal.get("gains", {})}
    for rank, (sc, pt) in enumerate(ranked, 1):
        if all(math.isclose(flat.get(k, math.nan), v) for k, v in pt.items()):
            what = "the robust optimum" if rank == 1 else f"rank {rank} of {len(ranked)}"
            file = f"controller-sim-{law}.toml"
            return [f"# The nominal gains ({file}): score {sc * 1e3:.2f} mm, {what}."]
    return []


def _write(out: Path | None, text: str) -> None:
    """The tuning file to ``out`` (its folders made), or to standard output."""
    if out:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)
        print(f"wrote {out}", file=sys.stderr)
    else:
        sys.stdout.write(text)
