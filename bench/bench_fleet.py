"""Benchmark of the fleet on the simulated clock: how many robots in real time.

For N = 1, 5, 10, 20, 50 robots, ``deploy/launch fleet --robots N --clock sim --duration D
--summary F`` as a function (:func:`deploy.simrun.run_profile`, every robot's whole stack:
the arena's motors and MD25s, the camera frames, the bridge, estimator, controller and
gateway, the bus messages, and the fleet's summary), each N in a child process of its own
so that its peak memory is its own. Printed per N:

* ``sim/wall``: simulated seconds per wall second of the run (the event loop, from the first
  component started to the last message; imports and the profile's build excluded), raw and
  scaled to the reference workload's quiet time as ``raw [scaled]``. The issue's goals: N =
  10 at 5x or more, N = 50 at 1x or more (judged on the scaled figure).
* ``CPU ms / robot / sim s``: the child's CPU time (user + system, ``resource.getrusage``)
  over the run (a 0.2 s warm-up run of one robot first takes the imports), per robot and
  simulated second, raw and scaled to the reference workload's
  quiet time (``reference.py``, timed in the same call) as ``raw [scaled]``; and its ratio to
  N = 1's, the baseline of the same call (1.0: the fleet costs N single robots).
* ``peak MB``: the child's peak resident memory (``ru_maxrss``), startup included.

Then where the milliseconds go, for ``--where N`` robots (default 20; 0 skips it), in a child
of its own: each component's CPU ms per robot per simulated second from the runtime's meter
(``SimRuntime(meter=True)``, summed over the robots' instances; the rest is the event loop,
the bus and the launcher's observers, which decode every robot's messages for the summary),
then a cProfile run of the same fleet: the top 10 frames by own time.

Run: ``.venv/bin/python bench/bench_fleet.py [--quick] [--duration S] [--robots 1,5,10]
[--where N]``; ``--quick`` is N = 1, 5, 10 for 2 simulated seconds.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import resource
import subprocess
import sys
import time
from pathlib import Path

from reference import QUIET_STEP_S, reference_step

ROOT = Path(__file__).resolve().parent.parent
FULL = (1, 5, 10, 20, 50)
QUICK = (1, 5, 10)
#: Real-time goals (sim/wall) of the issue, by N.
GOALS = {10: 5.0, 50: 1.0}


def child(n: int, duration: float) -> dict:
    """One fleet run of ``n`` robots in this process: its figures."""
    from deploy.profile import load_profile
    from deploy.simrun import run_profile

    # a short warm-up run first: the imports and the first builds (filterpy pulls in scipy)
    # are not the fleet's cost per simulated second
    run_profile(load_profile("fleet", robots=1), duration=0.2, seed=1, keep_messages=False)
    profile = load_profile("fleet", robots=n)
    before = resource.getrusage(resource.RUSAGE_SELF)
    out = run_profile(profile, duration=duration, seed=1, keep=True, keep_messages=False)
    after = resource.getrusage(resource.RUSAGE_SELF)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    links = [r["links"] for r in out.summary["per_robot"].values()]
    return {
        "robots": n,
        "duration": out.summary["duration"],
        "wall_s": out.wall_s,
        "cpu_s": cpu,
        "peak_mb": after.ru_maxrss / 1024,  # kB on Linux
        # every robot's loop closed: its packets reached its ESPino
        "min_wheel_packets": min(lk["wheels"]["received"] or 0 for lk in links),
        "contacts": out.summary["contacts"],
    }


def where(n: int, duration: float) -> dict:
    """CPU ms per robot per simulated second of each role, and cProfile's top 10 frames."""
    from deploy.profile import load_profile
    from deploy.simrun import run_profile

    run_profile(load_profile("fleet", robots=1), duration=0.2, seed=1, keep_messages=False)
    profile = load_profile("fleet", robots=n)
    t0 = time.process_time()
    out = run_profile(profile, duration=duration, seed=1, keep_messages=False, meter=True)
    total = time.process_time() - t0
    roles: dict[str, float] = {}
    for name, cpu in (out.sim.rt.cpu_s or {}).items():
        role = name.split("@")[0]  # estimator@r01 -> estimator
        roles[role] = roles.get(role, 0.0) + cpu
    roles["(event loop, bus, observers)"] = total - sum(roles.values())
    prof = cProfile.Profile()
    prof.enable()
    run_profile(profile, duration=duration, seed=1, keep_messages=False)
    prof.disable()
    rows = [(key, st[2]) for key, st in pstats.Stats(prof).stats.items()]  # own time
    own = sum(t for _, t in rows)
    top = sorted(rows, key=lambda kv: -kv[1])[:10]
    return {
        "robots": n,
        "ms": {k: 1e3 * v / (n * duration) for k, v in roles.items()},
        "top": [
            [100 * t / own, f"{Path(path).name}:{line}({name})" if line else name]
            for (path, line, name), t in top
        ],
    }


def run_child(n: int, duration: float, mode: str = "--child") -> dict:
    cmd = [sys.executable, __file__, mode, str(n), "--duration", str(duration)]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False)
    if p.returncode != 0:
        raise SystemExit(f"bench_fleet: N = {n} failed:\n{p.stderr[-2000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 1, 5, 10 for 2 simulated s")
    ap.add_argument("--duration", type=float, help="simulated seconds per run (default 3)")
    ap.add_argument("--robots", help="comma-separated N values (default 1,5,10,20,50)")
    ap.add_argument("--where", type=int, default=20, help="robots of the cost split (20; 0: none)")
    ap.add_argument("--child", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--child-where", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    duration = args.duration or (2.0 if args.quick else 3.0)
    if args.child is not None:
        print(json.dumps(child(args.child, duration)))
        return 0
    if args.child_where is not None:
        print(json.dumps(where(args.child_where, duration)))
        return 0
    ns = tuple(int(v) for v in args.robots.split(",")) if args.robots else None
    ns = ns or (QUICK if args.quick else FULL)
    if 1 not in ns:
        ns = (1, *ns)  # the baseline
    ref = reference_step()
    scale = QUIET_STEP_S / ref
    print(
        f"reference workload: {ref * 1e6:.1f} us/step now, {QUIET_STEP_S * 1e6:.1f} quiet: "
        f"[scaled] = raw x {scale:.2f}; {duration:g} simulated s per run"
    )
    rows = [run_child(n, duration) for n in ns]
    base = rows[0]["cpu_s"] / (rows[0]["robots"] * rows[0]["duration"])
    print(
        f"{'N':>4} {'sim/wall [scaled]':>18} {'CPU ms/robot/sim s':>22} {'x N=1':>6} "
        f"{'peak MB':>8} {'goal':>6} {'packets/robot':>14} {'contacts':>9}"
    )
    failed = False
    for r in rows:
        ratio = r["duration"] / r["wall_s"]
        quiet = ratio / scale
        per = r["cpu_s"] / (r["robots"] * r["duration"])
        goal = GOALS.get(r["robots"])
        mark = "" if goal is None else (f">={goal:g} ok" if quiet >= goal else f">={goal:g} NO")
        print(
            f"{r['robots']:>4} {ratio:>7.2f}x [{quiet:>7.2f}x] "
            f"{per * 1e3:>10.1f} [{per * 1e3 * scale:>8.1f}] {per / base:>6.2f} "
            f"{r['peak_mb']:>8.0f} {mark:>6} {r['min_wheel_packets']:>14} {r['contacts']:>9}"
        )
        failed |= r["min_wheel_packets"] == 0
    if args.where > 0:
        w = run_child(args.where, duration, "--child-where")
        print(f"N = {w['robots']}: CPU ms per robot per simulated second, raw [scaled]:")
        for name, ms in sorted(w["ms"].items(), key=lambda kv: -kv[1]):
            print(f"   {name:30s} {ms:7.2f} [{ms * scale:6.2f}]")
        total = sum(w["ms"].values())
        print(f"   {'total':30s} {total:7.2f} [{total * scale:6.2f}]")
        print("   cProfile of the same run, top 10 frames by own time:")
        for share, frame in w["top"]:
            print(f"     {share:5.1f} %  {frame}")
    if failed:
        print("bench_fleet: some robot's loop never closed (no wheel packet reached its ESPino)")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
