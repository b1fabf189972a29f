"""What a run of a profile leaves, on either clock, and the one place its summary is made.

:mod:`deploy.simrun` and :mod:`deploy.wallrun` both end by calling :func:`run_summary` on the
messages their collector kept; the launcher writes, prints and judges what it returns.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

Entry = tuple[int, str, dict[str, Any]]  # (t_receive_ns, topic, msg)


@dataclass
class Outcome:
    """What one run of a profile left.

    ``summary`` is None when nothing was observed (a wall-clock run without ``--summary``);
    ``failed`` lists the critical processes down for good; ``error`` says why a run could not
    start (a router out of reach, a process not ready), empty otherwise; ``entries`` are the
    kept messages on one clock (the plots'); ``sim`` is the :class:`~deploy.simrun.SimRun` of
    a simulated run (its runtime, bus and links, for the tests), None on the wall clock.
    """

    summary: dict[str, Any] | None
    collector: Any
    wall_s: float
    failed: list[str] = field(default_factory=list)
    error: str = ""
    entries: list[Entry] = field(default_factory=list)
    sim: Any = None


def run_summary(
    profile: Any,
    values: dict[str, str],
    entries: Sequence[Entry],
    offsets: dict[str, Any] | None,
    *,
    clock: str,
    seed: Any,
    duration: float,
    restarts: int,
    frames: dict[str, int] | None,
    judged: bool = True,
    **extra: Any,
) -> dict[str, Any]:
    """The run summary (:func:`components.monitor.summary.summarize`) of the collector's
    ``entries`` (``(t_receive_ns, topic, msg)``) and their publishers' clock ``offsets``,
    with the run's ``profile``, ``clock``, ``seed`` and ``extra`` fields after it.

    ``judged`` false (no messages were kept) leaves convergence unjudged.
    """
    from components.monitor.summary import summarize

    summary = summarize(
        [(topic, msg) for _, topic, msg in entries],
        law=values.get("law", ""),
        trajectory=values.get("trajectory", ""),
        duration=duration,
        restarts=restarts,
        frames=frames,
        converge_bound_m=profile.converge_bound_m if judged else None,
        clock_offsets=offsets,
    )
    summary.update(profile=profile.name, clock=clock, seed=seed, **extra)
    return summary
