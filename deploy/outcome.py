"""What a run of a profile leaves, on either clock, and the one place its summary is made.

:mod:`deploy.simrun` and :mod:`deploy.wallrun` both end by calling :func:`run_summary` on what
their collector computed as the messages arrived; the launcher writes, prints and judges what
it returns.
"""

from __future__ import annotations

from collections.abc import Callable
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


def fleet_run_summary(
    profile: Any,
    values: dict[str, str],
    collector: Any,
    status_of: Callable[[str, str], dict[str, Any] | None],
    restarts: dict[str, int],
    *,
    clock: str,
    seed: Any,
    duration: float,
    **extra: Any,
) -> dict[str, Any]:
    """A fleet's run summary (:func:`components.monitor.fleet.fleet_summary`): each robot's
    own, made by :func:`run_summary` from its collector's stream and its components' status
    (``status_of(robot, component)``), with the fleet's figures around them. The fleet-level
    processes' status is asked of their node (``values["robot"]``, ``fleet``): the arena's
    ``firmware_sim`` gives each robot its part (its ESPino's counters), the one camera's and
    bridge's counters are the fleet's stream, the same in every robot's ``links``."""
    from components.monitor.fleet import fleet_summary
    from components.monitor.summary import LINK_COMPONENTS, frames_from_status

    mine, shared = profile_components(profile), profile_components(profile, per_robot=False)
    fleet_level = {c: status_of(values["robot"], c) for c in LINK_COMPONENTS if c in shared}
    per_robot: dict[str, Any] = {}
    for rid in profile.robots:
        status = {**fleet_level, **{c: status_of(rid, c) for c in LINK_COMPONENTS if c in mine}}
        if "firmware_sim" in fleet_level:
            status["firmware_sim"] = robot_status(fleet_level["firmware_sim"], rid)
        per_robot[rid] = run_summary(
            profile,
            {**values, "robot": rid},
            collector.collectors[rid].stream,
            clock=clock,
            seed=seed,
            duration=duration,
            restarts=restarts.get(rid, 0),
            frames=frames_from_status(status.get(profile.frames_component)),
            status=status,
        )
    common = {
        "law": values.get("law", ""),
        "trajectory": values.get("trajectory", ""),
        "duration": duration,
        "profile": profile.name,
        "clock": clock,
        "seed": seed,
        **extra,
    }
    return fleet_summary(collector.fleet, per_robot, restarts, common)


def profile_components(profile: Any, per_robot: bool = True) -> set[str]:
    """The bus components of a fleet profile's per-robot processes (or of the others)."""
    return {p.component for p in profile.processes if (p.robot_index is not None) == per_robot}


def robot_status(arena: dict[str, Any] | None, robot: str) -> dict[str, Any] | None:
    """One robot's part of the arena emulator's status (its ESPino's counters: the wheel
    link's far end), as a single robot's ``firmware_sim`` status reads."""
    if arena is None:
        return None
    return arena.get("robots", {}).get(robot, arena)
