"""``ddr-experiment``: offline reproduction of the thesis's simulations (sections 3.3-3.4, 4.3).

Subcommands
-----------
precision     tables 3.1 and 4.1: max error after convergence per law and tau, fitted orders
zero-dynamics figures 3.3 and 3.4: theta against theta_d and its corrections, h/R cases
regulation | line | circle | lemniscate
              one scenario with the thesis's initial conditions, figures of section 3.4/4.3
robot         the robot experiments of sections 3.5 and 4.4 on the emulated stack (robot.py)
tune          a law's live gains searched on the emulated stack (tune.py)
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from components.clock import stopwatch
from components.core.laws import LAW_NAMES, make_law
from components.core.robot import RobotParams
from components.core.simulate import simulate, thesis_initial
from components.core.trajectories import TRAJECTORY_NAMES, make_trajectory
from components.experiment import robot, tune
from components.experiment.runs import Case, format_tables, precision_summary, run_cases

__all__ = ["main"]

RD1, RD2 = ("sta", "sgn", "lin"), ("cta", "twa", "ber")


class UsageError(ValueError):
    """Bad command-line value."""


def _laws(text: str) -> list[str]:
    names = [s.strip().lower() for s in text.split(",") if s.strip()]
    bad = [n for n in names if n not in LAW_NAMES]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"unknown law(s) {bad}; choose from {','.join(LAW_NAMES)}")
    return names


def _floats(text: str) -> list[float]:
    try:
        values = [float(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers a,b,..., got {text!r}") from None
    if not values or any(not (math.isfinite(v) and v > 0) for v in values):
        raise argparse.ArgumentTypeError(f"expected positive numbers, got {text!r}")
    return values


def _positive(text: str) -> float:
    values = _floats(text)
    if len(values) != 1:
        raise argparse.ArgumentTypeError(f"expected one positive number, got {text!r}")
    return values[0]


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

    z = sub.add_parser("zero-dynamics", help="figures 3.3 and 3.4 (theta on a circle, h/R)")
    z.add_argument("--plots", type=Path, required=True)
    z.add_argument("--ratios", type=_floats, default=[0.15, 0.5, 1.0, 1.5], help="h/R values")
    z.add_argument("--tau", type=_positive, default=1e-3)
    z.add_argument("--duration", type=_positive, default=60.0)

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
    return parser


def _precision(args) -> int:
    cases = [
        Case(law, tau, args.trajectory, args.duration) for law in args.laws for tau in args.taus
    ]
    elapsed = stopwatch()
    results = run_cases(cases, workers=args.workers or None)
    summary = precision_summary(cases, results)
    summary["elapsed_s"] = round(elapsed(), 2)
    print(format_tables(summary))
    print(f"disturbance: {summary['disturbance']}", flush=True)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2) + "\n")
    if args.plots:
        from components.experiment.plots import precision_figure, scenario_figures

        for group, tag in ((RD1, "rd1"), (RD2, "rd2")):
            sel = [r for c, r in zip(cases, results, strict=True) if c.law in group]
            if not sel:
                continue
            prefix = f"{tag}_{args.trajectory}"
            coarse = max(r.tau for r in sel)
            scenario_figures([r for r in sel if r.tau == coarse], args.plots, prefix)
            precision_figure(sel, args.plots, prefix)
        print(f"figures in {args.plots}", file=sys.stderr)
    return 0


def _scenario(args) -> int:
    laws = args.laws or list(LAW_NAMES)
    cases = [Case(law, args.tau, args.command, args.duration) for law in laws]
    results = run_cases(cases, workers=args.workers or None)
    table = {
        r.law: {"e1_max": r.info["e1_max_half"], "e2_max": r.info["e2_max_half"]} for r in results
    }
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


def zero_dynamics_case(ratio: float, tau: float, duration: float) -> dict:
    """Track the thesis circle with STA at h = ratio * R; theta against eq. 3.45-3.46."""
    traj = make_trajectory("circle")
    robot = RobotParams(h=ratio * traj.radius)
    res = simulate(
        make_law("sta"),
        traj,
        tau,
        duration,
        robot=robot,
        initial=thesis_initial("circle"),
        record_every=max(1, round(0.01 / tau)),
    )
    ref = traj(res.t)
    (xd, yd), (xdd, ydd) = ref.p_dot, ref.p_ddot
    f = np.hypot(xd, yd)  # f_d of eq. 3.35 (>= 0)
    theta_d = np.unwrap(np.arctan2(yd, xd))  # eq. 3.31
    theta_d += 2 * np.pi * np.round((res.theta[-1] - theta_d[-1]) / (2 * np.pi))
    th_d_dot = (xd * ydd - yd * xdd) / f**2
    th_d_ddot = np.gradient(th_d_dot, res.t)
    f_dot = (xd * xdd + yd * ydd) / f
    eps1 = -th_d_dot / f  # eq. 3.44
    eps2 = (f * th_d_ddot - f_dot * th_d_dot) / f**3
    h = robot.h
    return {
        "t": res.t,
        "theta": res.theta,
        "theta_d": theta_d,
        "theta_1": theta_d + h * eps1,
        "theta_2": theta_d + h * eps1 + h**2 * eps2,  # eq. 3.46
        "p": res.p,
        "a": res.a,
        "p_d": res.p_d,
    }


def _zero_dynamics(args) -> int:
    from components.experiment.plots import zero_dynamics_figures

    cases = {}
    for ratio in args.ratios:
        print(f"zero dynamics h/R = {ratio:g} ...", file=sys.stderr, flush=True)
        c = zero_dynamics_case(ratio, args.tau, args.duration)
        k0 = len(c["t"]) // 2
        dev = float(np.max(np.abs(c["theta"][k0:] - c["theta_1"][k0:])))
        print(f"h/R = {ratio:g}: max |theta - theta_1| after convergence = {dev:.3e} rad")
        cases[ratio] = c
    for path in zero_dynamics_figures(cases, args.plots):
        print(path, file=sys.stderr)
    return 0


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
    return _scenario(args)


if __name__ == "__main__":
    sys.exit(main())
