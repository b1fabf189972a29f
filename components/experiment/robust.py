"""The robust objective of ``ddr-experiment tune --objective robust``: a candidate's gains scored
on robots it does not know.

The set (fixed, so every candidate meets the same robots and disturbances) has two parts:

* the robots: the first ``robots`` robots the robustness study draws with seed 0
  (:func:`robustness.draw`: motor, body, camera, MD25 ramp, load torque and slip spread), each
  run as ``ddr-experiment robustness`` runs it (the same camera seed and
  :data:`robustness.DURATION_S` seconds), so the tuning robots are the study's first ones;
* the disturbances: every kind of :mod:`components.experiment.disturbance` at its reference
  magnitude, constant and, for the periodic kinds, at 0.2 Hz (nine runs of ``duration`` s).

The score is the worse of the two parts' 95th percentiles (nearest rank) of e_max, a run that
did not converge counting as infinite: a point must hold both on the drawn robots and under
the disturbances, and neither part's size outweighs the other's. With fewer than 20 runs in a
part the nearest rank is its largest, so the disturbances' figure is their worst case. This
project's procedure: the thesis tunes by hand (sec. 5.1, the gains "had to be scaled and
adjusted"). Eight robots were too few to stand for the study's hundred (their p95 chose gains
that were worse on the hundred), hence ``--robots 40`` by default.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from components.clock import stopwatch
from components.experiment import disturbance, robustness
from components.experiment.pool import run_jobs

__all__ = [
    "DISTURBANCES",
    "FREQUENCY_HZ",
    "ROBOTS",
    "ROBOT_SEED",
    "jobs",
    "p95",
    "run_job",
    "score",
    "score_points",
]

ROBOT_SEED = 0
#: Robots of the set by default (``tune --robots``).
ROBOTS = 40
FREQUENCY_HZ = 0.2
#: (kind, magnitude, frequency) of the disturbance set.
DISTURBANCES = tuple(
    (kind, 1.0, f)
    for kind, k in disturbance.KINDS.items()
    for f in ((0.0, FREQUENCY_HZ) if k.periodic else (0.0,))
)


def jobs(law: str, table: dict, robots: int, duration: float) -> list[tuple]:
    """The runs of one candidate ``table`` of ``law``: the robots (the robustness study's run
    length), then the disturbances (``duration`` s each)."""
    out: list[tuple] = [
        ("robot", law, table, robustness.draw(ROBOT_SEED, k), robustness.DURATION_S)
        for k in range(robots)
    ]
    out += [("disturbance", law, table, kind, m, f, duration) for kind, m, f in DISTURBANCES]
    return out


def run_job(job: tuple) -> tuple[float, str]:
    """(e_max [m] of one run of the set, infinity when it did not converge; why not)."""
    if job[0] == "robot":
        _, law, table, robot, duration = job
        r = robustness.run_sample(law, robot, ROBOT_SEED + robot["index"], duration, table)
        ok, e = r["converged"], r["e_max_mm"]
        e = e / 1e3 if e is not None else None
        what = f"robot {robot['index']}"
    else:
        _, law, table, kind, m, f, duration = job
        r = disturbance.run_case(law, kind, m, f, "ddr-smc", 0, duration, table=table)
        ok, e = r["converged"], r["e_max"]
        what = f"{kind} at {f:g} Hz"
    if ok and e is not None:
        return e, ""
    return math.inf, f"{what}: {r['reason']}"


def p95(values: Sequence[float]) -> float:
    """95th percentile, nearest rank (the value at rank ceil(0.95 n))."""
    ranked = sorted(values)
    return ranked[max(0, math.ceil(0.95 * len(ranked)) - 1)]


def score(robots: Sequence[float], disturbances: Sequence[float]) -> float:
    """The worse of the robots' and the disturbances' p95 of e_max (either part may be empty)."""
    return max((p95(part) for part in (robots, disturbances) if part), default=math.inf)


def score_points(
    law: str,
    tables: Sequence[dict],
    robots: int,
    duration: float,
    workers: int,
    progress: Callable[[str], None],
) -> list[tuple[float, float, list[float]]]:
    """Per candidate: (:func:`score` [m], mean e_max [m] of the converged runs, every e_max
    in the order of :func:`jobs`)."""
    per = [jobs(law, t, robots, duration) for t in tables]
    flat = [job for js in per for job in js]
    elapsed = stopwatch()
    results: list[float] = []
    finished = 0

    def done(i: int, result: tuple[float, str]) -> None:
        nonlocal finished
        finished += 1
        if result[1]:
            progress(f"point {i // len(per[0]) + 1}: not converged: {result[1]}")
        if finished % len(per[0]) == 0:
            progress(f"[{finished // len(per[0])}/{len(tables)}] points ({elapsed():.0f} s)")

    results = [e for e, _why in run_jobs(run_job, [(job,) for job in flat], workers, done)]
    out = []
    for k in range(len(tables)):
        mine = results[k * len(per[0]) : (k + 1) * len(per[0])]
        finite = [e for e in mine if math.isfinite(e)]
        mean = sum(finite) / len(finite) if finite else math.inf
        out.append((score(mine[:robots], mine[robots:]), mean, mine))
    return out
