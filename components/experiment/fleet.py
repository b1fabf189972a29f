"""``ddr-experiment fleet-offline``: the formation law and the safety filter on the offline
fleet (:mod:`components.core.fleet_sim`), one run per seed, and their figures.

Each run draws the start poses from its seed (:func:`components.core.formation.start_poses`),
runs every robot's formation law and barrier filter on the kinematic robots with the
camera's delay, and reports the fleet figures (:mod:`components.core.fleet_metrics`):
``formation_error_m`` {final, rms}, ``reach_time_s``, ``min_distance_m``, ``contacts`` and
``converged`` (no contact, the final error within 1 cm). ``--drift V`` adds a constant
velocity of V m/s, drawn per robot from the seed, to every robot's point a (a slope, a slipping
wheel). ``--plots DIR`` draws the first seed's run: the paths with the graph at a few
instants, the max edge error against time, and the closest pair's distance against time with
D_s and the contact distance.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from components.core.fleet_metrics import edge_errors, min_pair_distance
from components.core.fleet_sim import FleetRun, simulate_fleet
from components.core.formation import (
    CONTACT_M,
    D_S,
    SHAPES,
    Formation,
    named_formation,
    start_poses,
)

__all__ = ["add_parser", "figures", "main"]

#: The linear baseline's gains: LIN (eq. 3.48) as the proportional consensus law.
LIN_GAINS = {"k1": 0.5, "k2": 0.0, "k3": 0.0}


def _seeds(text: str) -> list[int]:
    lo, sep, hi = text.partition("-")
    try:
        return list(range(int(lo), int(hi) + 1)) if sep else [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seeds A-B or A,B,.., got {text!r}") from None


def add_parser(sub) -> None:
    """Register ``fleet-offline`` on the ``ddr-experiment`` subparsers."""
    p = sub.add_parser("fleet-offline", help="the formation law and safety filter, offline")
    p.add_argument("--formation", choices=SHAPES, default="hexagon", help="default hexagon")
    p.add_argument("--robots", type=int, default=6, help="N (default 6)")
    p.add_argument("--leaderless", action="store_true", help="no leader: rendezvous")
    p.add_argument("--laws", default="sta", help="sta and/or lin (default sta)")
    p.add_argument("--seeds", type=_seeds, default=list(range(1, 21)), help="default 1-20")
    p.add_argument("--duration", type=float, default=60.0, help="seconds (default 60)")
    p.add_argument("--drift", type=float, default=0.0, help="m/s on each point a (default 0)")
    p.add_argument("--json", type=Path, help="write the runs' figures here")
    p.add_argument("--plots", type=Path, help="the first seed's figures into this folder")
    p.set_defaults(func=main)


def _run(formation: Formation, law: str, seed: int, args) -> FleetRun:
    drift = None
    if args.drift:
        drift = args.drift * np.random.default_rng(seed).normal(size=(formation.n, 2))
    return simulate_fleet(
        formation,
        start_poses(formation, seed),
        law=law,
        gains=LIN_GAINS if law == "lin" else None,
        duration=args.duration,
        drift=drift,
    )


def main(args: argparse.Namespace) -> int:
    """``ddr-experiment fleet-offline``; returns the exit status."""
    laws = [v.strip() for v in args.laws.split(",") if v.strip()]
    if not laws or any(v not in ("sta", "lin") for v in laws) or args.robots < 1:
        print("ddr-experiment fleet-offline: --laws takes sta,lin; --robots >= 1", file=sys.stderr)
        return 2
    formation = named_formation(
        args.formation, args.robots, leaders=() if args.leaderless else (0,)
    )
    rows = []
    print(
        f"{'law':<4} {'seed':>4} {'final mm':>9} {'rms mm':>7} {'reach s':>8} "
        f"{'min m':>6} {'contacts':>8}"
    )
    for law in laws:
        for seed in args.seeds:
            run = _run(formation, law, seed, args)
            fig = run.figures
            final = fig["formation_error_m"]["final"]
            row = {
                "law": law,
                "seed": seed,
                **fig,
                "contacts": len(run.contacts),
                "converged": not run.contacts and final <= 0.01,
            }
            rows.append(row)
            reach = "-" if fig["reach_time_s"] is None else f"{fig['reach_time_s']:.1f}"
            print(
                f"{law:<4} {seed:>4} {final * 1e3:>9.2f} "
                f"{fig['formation_error_m']['rms'] * 1e3:>7.2f} {reach:>8} "
                f"{fig['min_distance_m']:>6.3f} {len(run.contacts):>8}",
                flush=True,
            )
            if args.plots and seed == args.seeds[0]:
                for path in figures(run, formation, args.plots, f"{law}_seed{seed}"):
                    print(path, file=sys.stderr)
    for law in laws:
        mine = [r for r in rows if r["law"] == law]
        reach = [r["reach_time_s"] for r in mine if r["reach_time_s"] is not None]
        print(
            f"{law}: {sum(r['converged'] for r in mine)}/{len(mine)} converged, "
            f"final <= {max(r['formation_error_m']['final'] for r in mine) * 1e3:.2f} mm, "
            f"min distance {min(r['min_distance_m'] for r in mine):.3f} m, "
            f"contacts {sum(r['contacts'] for r in mine)}, "
            f"reach {min(reach, default=float('nan')):.1f}-{max(reach, default=float('nan')):.1f} s"
        )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        doc = {
            "formation": args.formation,
            "robots": args.robots,
            "leaderless": args.leaderless,
            "duration": args.duration,
            "drift": args.drift,
            "runs": rows,
        }
        args.json.write_text(json.dumps(doc, indent=2) + "\n")
    return 0 if all(r["converged"] for r in rows) else 1


def figures(run: FleetRun, formation: Formation, folder: Path, prefix: str) -> list[Path]:
    """Paths with the graph at a few instants; max edge error and closest distance against
    time (with D_s and the contact distance). Returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    out = []
    fig, ax = plt.subplots(figsize=(8, 5.5))
    for i in range(formation.n):
        ax.plot(run.p[:, i, 0], run.p[:, i, 1], lw=1, label=f"robot {i}")
    instants = np.linspace(0, len(run.t) - 1, 4).astype(int)
    for k, shade in zip(instants, (0.8, 0.6, 0.4, 0.0), strict=True):
        for a, b in formation.edges:
            ax.plot(*run.p[k, [a, b]].T, color=str(shade), lw=0.8)
        ax.scatter(*run.p[k].T, color=str(shade), s=8)
    w, h = formation.arena
    ax.add_patch(plt.Rectangle((-w / 2, -h / 2), w, h, fill=False, lw=1.5))
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(
        "point p of every robot; the graph at "
        + ", ".join(f"{run.t[k]:.0f}" for k in instants)
        + " s"
    )
    ax.legend(fontsize=7, loc="upper right")
    out.append(folder / f"{prefix}_paths.png")
    fig.savefig(out[-1], dpi=120)
    plt.close(fig)
    err = [float(edge_errors(run.p[k], formation).max(initial=0.0)) for k in range(len(run.t))]
    dist = [min_pair_distance(run.a[k])[0] for k in range(len(run.t))]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    top.semilogy(run.t, np.maximum(err, 1e-5))
    top.axhline(0.01, color="k", ls=":", label="1 cm")
    top.set_ylabel("max edge error [m]")
    top.legend()
    bottom.plot(run.t, dist)
    bottom.axhline(D_S, color="tab:orange", ls="--", label=f"D_s = {D_S} m")
    bottom.axhline(CONTACT_M, color="tab:red", ls=":", label=f"contact {CONTACT_M:.2f} m")
    bottom.set_ylabel("closest pair of points a [m]")
    bottom.set_xlabel("t [s]")
    bottom.legend()
    out.append(folder / f"{prefix}_errors.png")
    fig.savefig(out[-1], dpi=120)
    plt.close(fig)
    return out
