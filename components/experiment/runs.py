"""Offline runs behind ``ddr-experiment``: scenario sweeps and the precision experiment.

A run is described by a small picklable :class:`Case`; :func:`run_cases` executes cases and
reports progress on stderr: in this process when the compiled loop can run them all, else on
worker processes (the plain loop is Python, so processes, not threads, use both cores).
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from components.clock import stopwatch
from components.contract import LAWS
from components.core.laws import make_law
from components.core.simulate import SimResult, simulate, thesis_initial
from components.core.trajectories import make_trajectory
from components.experiment.estimated import make_estimator
from components.experiment.pool import run_jobs

__all__ = ["Case", "fit_orders", "precision_summary", "run_case", "run_cases"]


@dataclass(frozen=True)
class Case:
    """One closed-loop run: law, sample step tau [s], trajectory, duration [s], and how the
    controller gets p' (relative degree 2, :mod:`components.experiment.estimated`)."""

    law: str
    tau: float
    trajectory: str = "circle"
    duration: float = 60.0
    points: int = 4000  # samples kept for plots
    estimator: str = "exact"

    def cost(self) -> float:
        """Relative run time (steps, relative degree 2 being slower, estimators more so)."""
        rd2 = LAWS[self.law].relative_degree == 2
        factor = (1.6 if self.estimator == "exact" else 5.0) if rd2 else 1.0
        return self.duration / self.tau * factor


def run_case(case: Case) -> SimResult:
    """Simulate one case with the thesis's parameters and initial conditions."""
    n = max(1, round(case.duration / case.tau))
    law = make_law(case.law)
    return simulate(
        law,
        make_trajectory(case.trajectory),
        case.tau,
        case.duration,
        initial=thesis_initial(case.trajectory),
        record_every=max(1, n // case.points),
        estimator=make_estimator(case.estimator) if law.relative_degree == 2 else None,
    )


def _timed(case: Case) -> tuple[SimResult, float]:
    elapsed = stopwatch()
    res = run_case(case)
    return res, elapsed()


def run_cases(
    cases: Sequence[Case],
    workers: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[SimResult]:
    """Run cases (longest first) on ``workers`` processes; results in the order given."""
    if progress is None:

        def progress(msg: str) -> None:
            print(msg, file=sys.stderr, flush=True)

    if not workers:
        # every core, even for the compiled loop's exact-p' cases (each well under a second):
        # the workers' start-up costs less than they save, the default precision experiment
        # taking 5.4-5.8 s of wall time on 2 workers against 6.2-7.0 s in this process alone
        # (this project's choice, measured 2026-12-18 on 2 cores)
        workers = os.cpu_count() or 1
    workers = min(len(cases), workers)
    order = sorted(range(len(cases)), key=lambda i: -cases[i].cost())
    results: list[SimResult | None] = [None] * len(cases)
    done = 0

    def report(i: int, seconds: float) -> None:
        c = cases[i]
        est = "" if c.estimator == "exact" else f" p' from {c.estimator}"
        progress(
            f"[{done}/{len(cases)}] {c.law} tau={c.tau:g} {c.trajectory}{est} ({seconds:.1f} s)"
        )

    def finished(k: int, timed: tuple) -> None:
        nonlocal done
        i = order[k]
        results[i], seconds = timed
        done += 1
        report(i, seconds)

    run_jobs(_timed, [(cases[i],) for i in order], workers, finished)
    return results  # type: ignore[return-value]


def fit_orders(taus: Sequence[float], errors: Sequence[float]) -> float | None:
    """Slope of log(error) against log(tau) (least squares); None if undefined."""
    pts = [(math.log(t), math.log(e)) for t, e in zip(taus, errors, strict=True) if e and e > 0]
    if len(pts) < 2 or len({p[0] for p in pts}) < 2:
        return None
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def precision_summary(cases: Sequence[Case], results: Sequence[SimResult]) -> dict:
    """The precision JSON document: runs, fitted orders per law, disturbance text."""
    runs, by_law, disturbances = [], {}, {}
    for case, res in zip(cases, results, strict=True):
        e1, e2 = res.e1_peak, res.e2_peak
        runs.append(
            {
                "law": case.law,
                "tau": case.tau,
                "trajectory": case.trajectory,
                "duration": case.duration,
                "e1_max": e1,
                "e2_max": e2,
            }
        )
        by_law.setdefault(case.law, []).append((case.tau, e1, e2))
        disturbances[res.kind] = res.info["disturbance"]
    orders = {}
    for law, rows in by_law.items():
        taus = [r[0] for r in rows]
        orders[law] = {"e1": fit_orders(taus, [r[1] for r in rows])}
        if rows[0][2] is not None:
            orders[law]["e2"] = fit_orders(taus, [r[2] for r in rows])
    text = "; ".join(
        f"{'relative degree 1' if k == 'velocity' else 'relative degree 2'}: {v}"
        for k, v in sorted(disturbances.items(), key=lambda kv: kv[0] != "velocity")
    )
    return {"runs": runs, "orders": orders, "disturbance": text}
