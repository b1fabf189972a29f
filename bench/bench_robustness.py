"""Benchmark of ``ddr-experiment robustness``: is ``--samples 100`` (STA, LIN, CTA) within 10 min?

Times ``--samples N`` of the study (default 10, 2 workers) as a child process and, as the
baseline in the same run, the same number of plain ``sim`` profile runs of the same length
(nominal robot, the profile's own STA) on the same 2 workers. It prints the study's wall
seconds per run, the ratio to the baseline's (the drawn robots' cost: higher frame rates, the
temporary firmware files), the projection to 100 samples x 3 laws and the machine's load
average (other work on a shared machine slows both the same way).

Run: ``.venv/bin/python bench/bench_robustness.py [--samples 10] [--duration 12]``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from plain_runs import plain_seconds, print_baseline, print_load, timed


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=10)
    p.add_argument("--duration", type=float, default=12.0)
    args = p.parse_args()
    laws = 3
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "components.experiment.cli", "robustness"]
        cmd += ["--samples", str(args.samples), "--duration", str(args.duration)]
        cmd += ["--json", str(Path(tmp) / "r.json")]
        study_s = timed(cmd)
    runs = args.samples * laws
    plain_s = plain_seconds(runs, args.duration)
    per_run = study_s / runs
    print(f"study: {args.samples} samples x {laws} laws = {runs} runs of {args.duration:g} s")
    print(f"  {study_s:.1f} s wall, {per_run:.2f} s per run on 2 workers")
    print_baseline("study", study_s, plain_s, runs)
    print(f"projected --samples 100: {per_run * 300:.0f} s (goal 600 s)")
    print_load()
    return 0


if __name__ == "__main__":
    sys.exit(main())
