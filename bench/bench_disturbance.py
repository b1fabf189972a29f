"""Benchmark of ``ddr-experiment disturbance``: is the default sweep (``--seeds 3``, 180 runs)
within 10 min?

Times a slice of the sweep (default: STA and CTA, one seed, every kind: 20 runs of 20 s, 2
workers) as a child process and, as the baseline in the same call, as many plain ``sim``
profile runs of the same length (nominal robot, the profile's own STA) on 2 workers of its own.
It prints the sweep's wall seconds per run, the ratio to the baseline's (what a disturbance
case adds: the fault table, the effort over the window, CTA's voltages), the projection to the
default sweep's 180 runs and the machine's load average (other work on a shared machine slows
both the same way).

Run: ``.venv/bin/python bench/bench_disturbance.py [--laws sta,cta] [--seeds 1]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from plain_runs import plain_seconds, print_baseline, print_load, timed

#: Runs of the default sweep: 6 laws x (1 undisturbed + 9 cases) x 3 seeds.
DEFAULT_RUNS = 180


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--laws", default="sta,cta")
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--duration", type=float, default=20.0)
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "d.json"
        cmd = [sys.executable, "-m", "components.experiment.cli", "disturbance"]
        cmd += ["--laws", args.laws, "--seeds", str(args.seeds), "--workers", "2"]
        cmd += ["--duration", str(args.duration), "--json", str(out)]
        sweep_s = timed(cmd)
        doc = json.loads(out.read_text())
    runs = sum(c["seeds"] for c in doc["cases"]) + len(doc["undisturbed"]) * args.seeds
    plain_s = plain_seconds(runs, args.duration)
    per_run = sweep_s / runs
    print(f"sweep: --laws {args.laws} --seeds {args.seeds}: {runs} runs of {args.duration:g} s")
    print(f"  {sweep_s:.1f} s wall (start-up included), {per_run:.2f} s per run on 2 workers")
    print_baseline("sweep", sweep_s, plain_s, runs)
    projected = per_run * DEFAULT_RUNS
    print(f"projected default sweep ({DEFAULT_RUNS} runs): {projected:.0f} s (goal 600 s)")
    print_load()
    return 0


if __name__ == "__main__":
    sys.exit(main())
