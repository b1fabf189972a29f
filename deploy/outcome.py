"""What a run of a profile leaves, on either clock, and the one place its summary is made.

:mod:`deploy.simrun` and :mod:`deploy.wallrun` both end by calling :func:`run_summary` on what
their collector computed as the messages arrived; the launcher writes, prints and judges what
it returns.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass
class Outcome:
    """What one run of a profile left.

    ``summary`` is None when nothing was observed (a wall-clock run without ``--summary``);
    ``failed`` lists the critical processes down for good; ``error`` says why a run could not
    start (a router out of reach, a process not ready), empty otherwise; ``sim`` is the
    :class:`~deploy.simrun.SimRun` of a simulated run (its runtime, bus and links, for the
    tests), None on the wall clock.
    """

    summary: dict[str, Any] | None
    collector: Any
    wall_s: float
    failed: list[str] = field(default_factory=list)
    error: str = ""
    sim: Any = None


def run_summary(
    profile: Any,
    values: dict[str, str],
    stream: Any,
    *,
    clock: str,
    seed: Any,
    duration: float,
    restarts: int,
    frames: dict[str, int] | None,
    status: dict[str, Any] | None = None,
    **extra: Any,
) -> dict[str, Any]:
    """The run summary of the collector's ``stream``
    (:class:`components.monitor.summary.RunStream`, computed as the messages arrived, with its
    publishers' clock offsets) and the components' ``status`` replies (the links), with the
    run's ``profile``, ``clock``, ``seed`` and ``extra`` fields after it.

    ``stream`` None (nothing was kept) leaves convergence unjudged.
    """
    from components.monitor.summary import summarize

    common = dict(
        law=values.get("law", ""),
        trajectory=values.get("trajectory", ""),
        duration=duration,
        restarts=restarts,
        frames=frames,
    )
    if stream is None:
        summary = summarize([], **common)
    else:
        summary = stream.summary(
            **common,
            converge_bound_m=profile.converge_bound_m,
            clock_offsets=stream.offsets(),
            status=status,
        )
    summary.update(profile=profile.name, clock=clock, seed=seed, **extra)
    return summary
