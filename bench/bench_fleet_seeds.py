"""The hexagon's done-when table: ``deploy/launch fleet --robots 6 --formation hexagon --clock
sim --seed S --summary F`` for every seed, one after another, as the command line runs it.

Printed per seed: ``converged``, ``formation_error_m`` ``final`` and ``rms``, ``reach_time_s``,
``min_distance_m``, ``contacts`` and the run's wall time (seconds, the whole command: startup,
the simulated run and the summary), then the seeds that missed the bounds (a contact,
``min_distance_m`` < 0.34 m or ``final`` > 0.01 m) and the reach times' range. Exit 1 when
a seed missed them.

Run: ``.venv/bin/python bench/bench_fleet_seeds.py [--seeds 1-20] [--duration S]
[--formation hexagon] [--robots 6] [-- EXTRA LAUNCH ARGS]`` (``--duration`` omitted: the
profile's default for a fleet run).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: The done-when bounds: the minimum distance between points a [m], the final edge error [m].
MIN_DISTANCE_M = 0.34
FINAL_M = 0.01


def seeds(text: str) -> list[int]:
    """``"1-20"`` or ``"1,4,7"`` -> the seeds."""
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += range(int(lo), int(hi or lo) + 1)
    return out


def run(seed: int, args: argparse.Namespace, extra: list[str], out: Path) -> dict:
    """One seed's run: its summary and wall time."""
    summary = out / f"seed{seed}.json"
    cmd = [str(ROOT / "deploy" / "launch"), "fleet", "--robots", str(args.robots)]
    cmd += ["--formation", args.formation, "--clock", "sim", "--seed", str(seed)]
    cmd += ["--summary", str(summary), *extra]
    if args.duration is not None:
        cmd += ["--duration", str(args.duration)]
    start = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - start
    if not summary.exists():
        raise SystemExit(f"seed {seed}: no summary (exit {proc.returncode}): {proc.stderr[-500:]}")
    data = json.loads(summary.read_text())
    data["wall_s"] = wall
    data["exit"] = proc.returncode
    return data


def missed(d: dict) -> bool:
    """Whether a run missed the done-when bounds."""
    final = d["formation_error_m"]["final"]
    return d["contacts"] > 0 or d["min_distance_m"] < MIN_DISTANCE_M or final > FINAL_M


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    extra: list[str] = []
    if "--" in argv:
        i = argv.index("--")
        argv, extra = argv[:i], argv[i + 1 :]
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=seeds, default=seeds("1-20"))
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--formation", default="hexagon")
    ap.add_argument("--robots", type=int, default=6)
    args = ap.parse_args(argv)
    print(f"{'seed':>4} {'conv':>5} {'final mm':>9} {'rms mm':>7} {'reach s':>8} "
          f"{'min d m':>8} {'contacts':>8} {'wall s':>7}")  # fmt: skip
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in args.seeds:
            d = run(seed, args, extra, Path(tmp))
            rows.append((seed, d))
            fe = d["formation_error_m"]
            reach = d["reach_time_s"]
            print(
                f"{seed:>4} {d['converged']!s:>5} {fe['final'] * 1e3:>9.2f} "
                f"{fe['rms'] * 1e3:>7.2f} {'-' if reach is None else f'{reach:.1f}':>8} "
                f"{d['min_distance_m']:>8.3f} {d['contacts']:>8} {d['wall_s']:>7.1f}",
                flush=True,
            )
    bad = [s for s, d in rows if missed(d)]
    reach = [d["reach_time_s"] for _, d in rows if d["reach_time_s"] is not None]
    duration = rows[0][1]["duration"]
    print(f"{len(rows) - len(bad)}/{len(rows)} within the bounds in {duration:g} s runs", end="")
    print(f"; reach times {min(reach):.1f}-{max(reach):.1f} s" if reach else "")
    if bad:
        print(f"missed: seeds {', '.join(map(str, bad))}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
