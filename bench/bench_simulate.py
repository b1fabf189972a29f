"""Benchmark of the offline closed-loop simulator (components.core.simulate).

1. For each law: the 60 s thesis circle at tau = 1e-4 (600 000 samples) with the compiled
   loop (numba), against the plain loop (the same loop as Python, with the law objects) and
   the per-step numpy loop of ``reference.py`` (same model), in the same process. The plain
   and numpy loops run over the first ``--baseline-seconds`` of simulated time (default 2 s)
   and are extrapolated to 60 s; the three must agree on e1 over that stretch. CPU seconds.
2. A whole process: ``ddr-experiment precision --laws cta --taus 1e-3,1e-4 --plots DIR``
   (60 s circle, CTA, tau 1e-3 then 1e-4, figures), its CPU seconds (user + system of the
   child) against the numpy loop's for the same 660 000 steps.
3. The default ``precision`` experiment with figures (12 runs), CPU and wall seconds (its goal,
   under 5 s, by the wall: its runs and its two groups of figures use every core).

Every time is printed raw and scaled to the reference workload's quiet time
(``reference.py``), timed in the same run. Run: ``.venv/bin/python bench/bench_simulate.py``.
"""

from __future__ import annotations

import argparse
import math
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np
from reference import INITIAL, QUIET_STEP_S, numpy_loop, reference_step

from components.core.laws import LAW_NAMES, make_law
from components.core.simulate import compiled_available, simulate
from components.core.trajectories import make_trajectory

TAU, DURATION = 1e-4, 60.0


def _child(argv: list[str]) -> tuple[float, float]:
    """Run a child process to the end: (its CPU seconds, wall seconds)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    return cpu, wall


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--laws", default=",".join(LAW_NAMES))
    parser.add_argument("--baseline-seconds", type=float, default=2.0)
    parser.add_argument("--skip-process", action="store_true", help="leave out parts 2 and 3")
    args = parser.parse_args(argv)
    if not compiled_available():
        print("numba is not importable: the compiled loop cannot be measured", file=sys.stderr)
        return 1
    ref = reference_step()
    scale = QUIET_STEP_S / ref
    print(
        f"reference workload (numpy loop, CTA): {ref * 1e6:.1f} us/step now, "
        f"{QUIET_STEP_S * 1e6:.1f} us/step quiet: scaled = raw x {scale:.2f}"
    )
    traj = make_trajectory("circle")
    base_s = args.baseline_seconds
    grow = DURATION / base_s
    # warm the compiled code (loaded from its on-disk cache, or compiled on a first run)
    for name in ("sta", "cta"):
        simulate(make_law(name), traj, 1e-3, 0.01)
    print(
        f"1. circle 60 s at tau = {TAU:g} ({round(DURATION / TAU)} samples), CPU s; plain and "
        f"numpy loops over {base_s:g} s, extrapolated"
    )
    print(
        f"{'law':<5}{'compiled':>10}{'scaled':>8}{'plain':>8}{'numpy':>8}"
        f"{'x plain':>9}{'x numpy':>9}{'max|de1|':>10}"
    )
    ratios = []
    for name in args.laws.split(","):
        t0 = time.process_time()
        res = simulate(make_law(name), traj, TAU, DURATION, initial=INITIAL, compiled=True)
        fast = time.process_time() - t0
        t0 = time.process_time()
        plain = simulate(make_law(name), traj, TAU, base_s, initial=INITIAL, compiled=False)
        slow = (time.process_time() - t0) * grow
        t0 = time.process_time()
        e1 = numpy_loop(make_law(name), traj, TAU, base_s)
        naive = (time.process_time() - t0) * grow
        m = e1.shape[1]
        diff = max(
            float(np.max(np.abs(e1 - res.e1[:, :m]))),
            float(np.max(np.abs(plain.e1 - res.e1[:, :m]))),
        )
        ratios.append(naive / fast)
        print(
            f"{name:<5}{fast:>10.3f}{fast * scale:>8.3f}{slow:>8.1f}{naive:>8.1f}"
            f"{slow / fast:>9.1f}{naive / fast:>9.1f}{diff:>10.1e}",
            flush=True,
        )
    gmean = math.exp(sum(map(math.log, ratios)) / len(ratios))
    print(f"   x numpy: min {min(ratios):.1f}, geometric mean {gmean:.1f} (goal >= 10)")
    if args.skip_process:
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        cli = [sys.executable, "-m", "components.experiment.cli", "precision"]
        cpu, wall = _child(
            [*cli, "--laws", "cta", "--taus", "1e-3,1e-4", "--plots", f"{tmp}/c", "--json",
             f"{tmp}/c.json"]
        )  # fmt: skip
        t0 = time.process_time()
        numpy_loop(make_law("cta"), traj, TAU, base_s)
        naive = (time.process_time() - t0) / round(base_s / TAU) * 660_000
        print(
            "2. whole process, precision --laws cta --taus 1e-3,1e-4 --plots (660 000 steps): "
            f"{cpu:.2f} CPU s ({cpu * scale:.2f} scaled), {wall:.2f} wall s; numpy loop for the "
            f"same steps {naive:.1f} CPU s: {naive / cpu:.1f}x (goal >= 10x)",
            flush=True,
        )
        cpu, wall = _child([*cli, "--plots", f"{tmp}/p", "--json", f"{tmp}/p.json"])
        print(
            f"3. default precision experiment with figures (12 runs): {cpu:.2f} CPU s "
            f"({cpu * scale:.2f} scaled), {wall:.2f} wall s (goal < 5 s by the wall: "
            f"{'met' if wall < 5.0 else 'not met'})"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
