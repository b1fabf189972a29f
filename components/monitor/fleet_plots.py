"""Plots of a fleet's run (matplotlib, Agg, PNG), from its :class:`FleetStream`.

=========================  ==================================================================
file                       content
=========================  ==================================================================
``fleet_paths.png``        every robot's point p in the XY plane, start and end marked, and
                           the formation's edges at a few instants when there is a formation
``fleet_distance.png``     the minimum distance between points a over every pair, against
                           time, with the safety distance D_s
``formation_error.png``    the formation error (max over edges), against time, with the
                           reach bound (only with a formation)
=========================  ==================================================================
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from components.monitor.fleet import D_S, REACH_M, FleetStream

#: Instants (fractions of the run) at which the formation's edges are drawn on the paths.
GRAPH_AT = (0.0, 0.5, 1.0)


def plot_fleet(fleet: FleetStream, out_dir: str | Path) -> list[Path]:
    """Write the fleet's figures to ``out_dir``; returns the paths written (none before
    the first sample)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not len(fleet.t):
        return []
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t = np.asarray(fleet.t) - fleet.t[0]
    written: list[Path] = []

    fig, ax = plt.subplots(figsize=(7, 6))
    paths = [np.asarray(p).reshape(-1, 2) for p in fleet.paths]
    for rid, path in zip(fleet.robots, paths, strict=True):
        if not len(path):
            continue
        (line,) = ax.plot(path[:, 0], path[:, 1], lw=1, label=rid)
        ax.plot(*path[0], "o", color=line.get_color(), ms=4)
        ax.plot(*path[-1], "s", color=line.get_color(), ms=4)
    steps = min(len(p) for p in paths)
    if fleet.formation is not None and fleet.formation.edges and steps:
        for frac in GRAPH_AT:
            k = min(int(frac * (steps - 1)), steps - 1)
            for i, j in fleet.formation.edges:
                a, b = paths[i][k], paths[j][k]
                ax.plot([a[0], b[0]], [a[1], b[1]], "k-", lw=0.6, alpha=0.3 + 0.7 * frac)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("point p of every robot (o start, s end)")
    ax.set_aspect("equal", adjustable="datalim")
    if len(fleet.robots) <= 12:
        ax.legend(fontsize="small")
    written.append(_save(fig, out / "fleet_paths.png"))

    if len(fleet.min_d):
        fig, ax = plt.subplots(figsize=(8, 3.5))
        ax.plot(t[: len(fleet.min_d)], fleet.min_d, lw=1, label="min over pairs")
        ax.axhline(D_S, color="r", ls="--", lw=1, label=f"D_s = {D_S} m")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("distance between points a [m]")
        ax.legend()
        written.append(_save(fig, out / "fleet_distance.png"))

    if fleet.formation is not None and len(fleet.err):
        fig, ax = plt.subplots(figsize=(8, 3.5))
        ax.semilogy(t[: len(fleet.err)], np.maximum(np.asarray(fleet.err), 1e-5), lw=1)
        ax.axhline(REACH_M, color="r", ls="--", lw=1, label=f"{REACH_M * 100:g} cm")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("formation error, max over edges [m]")
        ax.legend()
        written.append(_save(fig, out / "formation_error.png"))
    return written


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path
