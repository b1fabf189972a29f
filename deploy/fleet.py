"""``deploy/launch fleet --formation NAME|FILE``: what a formation sets in a fleet profile.

A formation (:func:`components.formation_file.load_formation`) gives each robot its offset
c_i from the centre, the graph, the leaders and the centre's reference. Every robot's
controller then runs in formation mode on it (``ddr-controller --formation ... --robots N``:
the distributed law on its neighbours' estimates and the safety filter,
:mod:`components.controller.formation`); the launcher places the robots at the formation's
start poses (the file's, else drawn from ``--seed``) in its arena and measures the formation
error (:class:`components.monitor.fleet.FleetStream`).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from components.core.formation import SHAPES, TRAJECTORIES, Formation, start_poses
from components.formation_file import load_formation
from components.settings import ConfigError
from deploy.profile import Profile


def formation_overrides(
    profile: Profile, spec: str, values: Mapping[str, str]
) -> tuple[Formation, dict[str, str]]:
    """The formation ``spec`` for the expanded fleet ``profile``, and the variables it sets:
    ``formation`` (a shape's name, or the file's absolute path), ``formation_robots`` (N),
    ``formation_trajectory`` (the centre's reference when ``values["trajectory"]`` names one
    other than the profile's default, ``--set trajectory=circle``; else empty: the file's),
    ``starts`` and ``arena``.
    """
    if not profile.robots:
        raise ConfigError(
            f"{profile.path}: --formation needs a fleet profile (one with a [fleet] table)"
        )
    asked = values.get("trajectory", "")
    centre = None if asked == profile.vars.get("trajectory") else asked
    if centre is not None and centre not in TRAJECTORIES:
        raise ConfigError(
            f"trajectory = {centre!r}: with --formation, the centre's reference is one of "
            f"{list(TRAJECTORIES)}"
        )
    formation = load_formation(spec, len(profile.robots), trajectory=centre)
    seed = int(values.get("seed") or 0)
    try:
        starts = start_poses(formation, seed)
    except ValueError as exc:
        raise ConfigError(f"--formation {spec}: {exc}") from None
    out = {
        "formation": spec if spec in SHAPES else str(Path(spec).resolve()),
        "formation_robots": str(len(profile.robots)),
        "formation_trajectory": centre or "",
        "starts": ";".join(",".join(f"{v:.9g}" for v in pose) for pose in starts),
        "arena": f"{formation.arena[0]:g},{formation.arena[1]:g}",
    }
    return formation, out
