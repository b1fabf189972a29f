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
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def _plain(args: tuple[int, float]) -> float:
    import logging

    logging.disable(logging.WARNING)
    from deploy.simrun import run_profile

    seed, duration = args
    return run_profile("sim", {"law": "sta"}, duration=duration, seed=seed).summary["e_max"]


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
        t0 = time.perf_counter()
        subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True)
        study_s = time.perf_counter() - t0
    runs = args.samples * laws
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=2) as pool:
        list(pool.map(_plain, [(k, args.duration) for k in range(runs)]))
    plain_s = time.perf_counter() - t0
    per_run = study_s / runs
    print(f"study: {args.samples} samples x {laws} laws = {runs} runs of {args.duration:g} s")
    print(f"  {study_s:.1f} s wall, {per_run:.2f} s per run on 2 workers")
    print(
        f"baseline: {runs} plain sim-profile runs, {plain_s:.1f} s, {plain_s / runs:.2f} s per run"
    )
    print(f"ratio study / baseline: {study_s / plain_s:.2f}")
    print(f"projected --samples 100: {per_run * 300:.0f} s (goal 600 s)")
    print(f"load average: {' '.join(f'{v:.1f}' for v in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
