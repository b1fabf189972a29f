"""Benchmark of a change to the simulated clock's cost: this tree against another revision,
side by side in the same call.

The machine's speed varies from minute to minute (five sessions share two cores), so a
figure from an earlier run says little about a change; this bench runs the same workloads in
this tree and in ``--against REV`` (``git archive`` of it in a temporary folder, imported
first through ``PYTHONPATH``), alternating them ``--rounds`` times, each in a child process of
its own, and prints the least CPU time of each and their ratio:

* ``sim``: ``deploy/launch sim --clock sim --seed 3`` as a function (the default scenario,
  realistic camera), CPU ms per simulated second (imports and a 0.2 s warm-up excluded), and
  whether its summary is the same in both trees (the cut kept the simulated figures);
* ``sim50``: the same with ``sim/truth`` at 50 Hz (``truth_hz = 50`` in the firmware's
  settings: the realistic camera films at 30 fps and moves the latest truth on to its
  capture instant, so it needs no more), and the same check;
* ``fleet N``: ``deploy/launch fleet --robots N --clock sim --seed 1``, CPU ms per robot per
  simulated second, and the same check;
* ``physics``: the arena's physics step alone, 10 robots driving, microseconds per robot-step;
* ``estimator``: the estimator's logic alone (its Kalman filter), microseconds per pose frame.

Run: ``.venv/bin/python bench/bench_against.py [--against REV] [--rounds 3] [--fleet 10]
[--duration 10] [--only sim50 ...]``; without ``--against``, the revision where this branch
left ``main``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from trees import revision_tree

ROOT = Path(__file__).resolve().parent.parent


def child(kind: str, duration: float, repeat: int) -> dict:
    """One workload in this process, from whatever tree ``PYTHONPATH`` puts first."""
    import logging

    logging.disable(logging.INFO)
    if kind == "physics":
        return {"value": physics(repeat)}
    if kind == "estimator":
        return {"value": estimator(repeat)}
    from deploy.profile import load_profile
    from deploy.simrun import run_profile

    if kind in ("sim", "sim50"):
        args, kw, n = ("sim", {"camera": "realistic"}), {"seed": 3}, 1
        if kind == "sim50":
            kw["settings"] = {"firmware-sim": {"truth_hz": 50}}
    else:
        n = int(kind.removeprefix("fleet"))
        args, kw = (load_profile("fleet", robots=n),), {"seed": 1, "keep_messages": False}
    run_profile(*args, duration=0.2, **kw)  # imports and first builds out of the figure
    best, summary = float("inf"), None
    for _ in range(repeat):
        t0 = time.process_time()
        out = run_profile(*args, duration=duration, **kw)
        best = min(best, time.process_time() - t0)
        summary = out.summary
    return {"value": 1e3 * best / (duration * n), "summary": json.dumps(summary, sort_keys=True)}


def physics(repeat: int, n: int = 10, steps: int = 3000) -> float:
    """Microseconds of CPU per robot-step of an arena of ``n`` robots driving apart."""
    from dataclasses import replace

    from components.contract import fleet_robot_ids
    from firmware_sim.arena import Arena
    from firmware_sim.config import SimConfig

    best = float("inf")
    for _ in range(repeat):
        starts = tuple((-2.5 + 0.55 * i, 0.0, 0.0) for i in range(n))
        arena = Arena(replace(SimConfig(), robots=n, starts=starts), fleet_robot_ids(n))
        for i, world in enumerate(arena.worlds):  # I2C writes: speed bytes, mode 0
            world.bus.write_register(world.md25.address, 0, 150 + i)
            world.bus.write_register(world.md25.address, 1, 160 - i)
        for _ in range(500):
            arena.step()
        t0 = time.process_time()
        for _ in range(steps):
            arena.step()
        best = min(best, time.process_time() - t0)
    return 1e6 * best / (steps * n)


def estimator(repeat: int, frames: int = 3000) -> float:
    """Microseconds of CPU per pose frame of the estimator's logic (its Kalman filter, the
    default): a 0.5 m circle seen at 30 Hz, every 10th frame held (a coast)."""
    import math

    from components.estimator.config import EstimatorConfig
    from components.estimator.logic import EstimatorLogic

    poses = []
    for k in range(frames):
        t = k / 30.0
        poses.append({
            "seq": k, "t_capture": 1_000_000_000 + k * 33_333_333, "valid": True,
            "held": k % 10 == 9, "x": 0.5 * math.cos(t), "y": 0.5 * math.sin(t),
            "theta": t + math.pi / 2,
        })  # fmt: skip
    best = float("inf")
    for _ in range(repeat):
        logic = EstimatorLogic(EstimatorConfig())
        t0 = time.process_time()
        for pose in poses:
            logic.on_pose(pose)
        best = min(best, time.process_time() - t0)
    return 1e6 * best / frames


def run_child(tree: Path, kind: str, duration: float, repeat: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [sys.executable, __file__, "--child", kind, "--duration", str(duration),
           "--repeat", str(repeat)]  # fmt: skip
    p = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, check=False)
    if p.returncode != 0:
        raise SystemExit(f"bench_against: {kind} in {tree} failed:\n{p.stderr[-2000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--against", help="git revision of the baseline (default: where HEAD left main)"
    )
    ap.add_argument("--rounds", type=int, default=3, help="alternations of the two trees (3)")
    ap.add_argument("--repeat", type=int, default=2, help="runs per child, least kept (2)")
    ap.add_argument("--duration", type=float, default=10.0, help="simulated s per run (10)")
    ap.add_argument("--fleet", type=int, default=10, help="robots of the fleet workload (10)")
    ap.add_argument(
        "--only", nargs="+", metavar="WORKLOAD",
        help="these workloads only (physics, estimator, sim, sim50, fleetN; default all)",
    )  # fmt: skip
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(child(args.child, args.duration, args.repeat)))
        return 0
    if args.against is None:
        base = subprocess.run(
            ["git", "-C", str(ROOT), "merge-base", "HEAD", "main"],
            capture_output=True, text=True, check=False,
        )  # fmt: skip
        if base.returncode != 0:  # not a checkout with a main branch: nothing to compare
            print("bench_against: no --against given and no main branch here: nothing to compare")
            return 0
        args.against = base.stdout.strip()
    with revision_tree(ROOT, args.against, "bench_against") as base:
        rev = subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", "--short", args.against],
            capture_output=True, text=True, check=True,
        ).stdout.strip()  # fmt: skip
        print(
            f"this tree against {rev}: least CPU of {args.rounds} alternated "
            f"rounds x {args.repeat} runs, {args.duration:g} simulated s per run"
        )
        units = {
            "sim": "ms / sim s",
            "sim50": "ms / sim s",
            "physics": "us / robot-step",
            "estimator": "us / frame",
        }
        for kind in args.only or ("physics", "estimator", "sim", "sim50", f"fleet{args.fleet}"):
            old, new = [], []
            for _ in range(args.rounds):
                old.append(run_child(base, kind, args.duration, args.repeat))
                new.append(run_child(ROOT, kind, args.duration, args.repeat))
            a, b = min(r["value"] for r in old), min(r["value"] for r in new)
            same = ""
            if "summary" in old[0]:
                same = "; summary " + (
                    "the same" if old[0]["summary"] == new[0]["summary"] else "DIFFERS"
                )
            print(
                f"  {kind:9s} {units.get(kind, 'ms / robot / sim s'):18s} {rev} "
                f"{a:7.2f}  this tree {b:7.2f}  ratio {b / a:.3f}{same}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
