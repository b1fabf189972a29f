"""The experiments' benches' shared baseline: an experiment's command timed as a child
process, and as many plain ``sim`` profile runs of the same length (nominal robot, the
profile's own STA) on 2 workers, in the same call (``bench_robustness.py``,
``bench_disturbance.py``)."""

from __future__ import annotations

import os
import subprocess
import sys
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


def timed(cmd: list[str]) -> float:
    """Wall seconds of ``cmd`` run from the repository (it must succeed)."""
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True)
    return time.perf_counter() - t0


def plain_seconds(runs: int, duration: float) -> float:
    """Wall seconds of ``runs`` plain ``sim`` runs of ``duration`` simulated s on 2 workers."""
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=2) as pool:
        list(pool.map(_plain, [(k, duration) for k in range(runs)]))
    return time.perf_counter() - t0


def print_baseline(name: str, study_s: float, plain_s: float, runs: int) -> None:
    """The baseline's line and the ratio of ``name`` (its ``study_s`` seconds) to it."""
    print(
        f"baseline: {runs} plain sim-profile runs, {plain_s:.1f} s, {plain_s / runs:.2f} s per run"
    )
    print(f"ratio {name} / baseline: {study_s / plain_s:.2f}")


def print_load() -> None:
    """The machine's load average: other work on a shared machine slows both the same way."""
    print(f"load average: {' '.join(f'{v:.1f}' for v in os.getloadavg())}")
