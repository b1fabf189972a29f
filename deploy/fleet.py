"""``deploy/launch fleet --formation NAME|FILE``: what a formation sets in a fleet profile.

A formation (:func:`components.formation_file.load_formation`) gives each robot its offset
c_i from the centre and the centre's reference p_c(t) (``static``, ``circle``, ``line``,
``lemniscate``: :data:`components.core.formation.CENTRE_TRAJECTORIES`). Until the
controllers run the distributed formation law, each robot's controller tracks its own slot
p_c(t) + c_i with the single-robot law: the same trajectory kind, anchored at c_i plus the
centre's anchor (the regulation goal, the circle's centre, the line's start). The formation
is then reached by each robot on its own, not by consensus, and nothing keeps the bodies
apart on the way (this project's interim wiring; the fleet summary measures both).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from components.core.formation import CENTRE_TRAJECTORIES, Formation, start_poses
from components.formation_file import load_formation
from components.settings import ConfigError
from deploy.profile import Profile


def _pair(v: Any) -> tuple[float, float]:
    return float(v[0]), float(v[1])


def formation_overrides(
    profile: Profile, spec: str, values: Mapping[str, str]
) -> tuple[Formation, dict[str, str]]:
    """The formation ``spec`` for the expanded fleet ``profile``, and the variables it sets:
    ``starts`` (the file's, else drawn from ``seed``), ``trajectory`` (the kind every robot
    tracks), ``anchors`` (c_i + the centre's anchor), ``radius``, ``period``, ``slope`` and
    the ``arena``.

    ``values["trajectory"]`` other than the profile's default names the centre's reference
    (``--set trajectory=circle``), replacing the formation's own.
    """
    if not profile.robots:
        raise ConfigError(
            f"{profile.path}: --formation needs a fleet profile (one with a [fleet] table)"
        )
    asked = values.get("trajectory", "")
    centre = None if asked == profile.vars.get("trajectory") else asked
    if centre is not None and centre not in CENTRE_TRAJECTORIES:
        raise ConfigError(
            f"trajectory = {centre!r}: with --formation, the centre's reference is one of "
            f"{list(CENTRE_TRAJECTORIES)}"
        )
    formation = load_formation(spec, len(profile.robots), trajectory=centre)
    kind, params = CENTRE_TRAJECTORIES[formation.trajectory]
    if kind in ("circle", "lemniscate"):
        base = _pair(params["center"])
    else:
        base = (float(params["bx"]), float(params["by"]))
    seed = int(values.get("seed") or 0)
    try:
        starts = start_poses(formation, seed)
    except ValueError as exc:
        raise ConfigError(f"--formation {spec}: {exc}") from None
    out = {
        "trajectory": kind,
        "anchors": ";".join(
            f"{cx + base[0]:.6g},{cy + base[1]:.6g}" for cx, cy in formation.offsets
        ),
        "starts": ";".join(",".join(f"{v:.6g}" for v in pose) for pose in starts),
        "radius": str(params.get("radius", "")),
        "period": str(params.get("period", "")),
        "slope": f"{params['mx']:g},{params['my']:g}" if "mx" in params else "",
        "arena": f"{formation.arena[0]:g},{formation.arena[1]:g}",
    }
    return formation, out
