"""Benchmark of the simulated clock: how much faster than real time, and where the time goes.

1. Whole process, startup included: ``deploy/launch sim --clock sim --duration 60 --seed 3
   --summary F`` (the default ``make run`` scenario: STA, circle, realistic camera) and the
   same with ``--camera ideal`` (200 Hz), as child processes, wall-clock timed. The figure is
   simulated seconds per wall second. Goals (this project's): at least 20x (60 s in at most 3 s) for
   the realistic camera, 5x for the ideal camera at 200 Hz. The baseline in the same run is a
   process that only imports what the run imports (its startup floor).
2. Where the time goes: the same scenarios in this process with the runtime's CPU meter
   (``SimRuntime(meter=True)``): CPU milliseconds per simulated second of each component (its
   deliveries with their decoding, its datagrams, its deadlines), and the rest (the event
   loop, the bus's puts, the observer's collector).

Run: ``.venv/bin/python bench/bench_simclock.py [--duration 60] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
IMPORTS = (
    "import deploy.launcher, deploy.simrun, components.vision_bridge.main, "
    "components.estimator.main, components.controller.main, components.gateway.main, "
    "firmware_sim.main, firmware_sim.camera_main, components.monitor.summary"
)


def _wall(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True)
    return time.perf_counter() - t0


def whole_process(duration: float, camera: str, repeat: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        summary = Path(tmp) / "summary.json"
        cmd = [
            sys.executable, "-m", "deploy.launcher", "sim", "--clock", "sim",
            "--duration", str(duration), "--seed", "3", "--camera", camera,
            "--summary", str(summary), "--run-dir", tmp,
        ]  # fmt: skip
        walls = [_wall(cmd) for _ in range(repeat)]
        result = json.loads(summary.read_text())
    floor = statistics.median(_wall([sys.executable, "-c", IMPORTS]) for _ in range(repeat))
    best = min(walls)
    return {
        "camera": camera,
        "wall_s": walls,
        "speed": duration / best,
        "startup_floor_s": floor,
        "speed_without_startup": duration / max(best - floor, 1e-9),
        "e_max_mm": result["e_max"] * 1e3,
    }


def where(duration: float, camera: str) -> dict:
    from deploy.simrun import run_profile

    run_profile("sim", {"camera": camera}, duration=0.1, seed=3)  # imports out of the figures
    t0 = time.process_time()
    out = run_profile("sim", {"camera": camera}, duration=duration, seed=3, meter=True)
    total = time.process_time() - t0
    cpu = dict(out.sim.rt.cpu_s or {})
    cpu["(event loop, bus, observer)"] = total - sum(cpu.values())
    return {
        "events": out.sim.clock.events,
        "ms_per_sim_s": {k: 1e3 * v / duration for k, v in sorted(cpu.items())},
        "total_cpu_s": total,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=60.0, help="simulated seconds (60)")
    p.add_argument("--repeat", type=int, default=3, help="whole-process runs per case (3)")
    args = p.parse_args(argv)
    goals = {"realistic": 20.0, "ideal": 5.0}
    ok = True
    for camera, goal in goals.items():
        r = whole_process(args.duration, camera, args.repeat)
        met = r["speed"] >= goal
        ok &= met
        print(
            f"{camera:9s} camera: {args.duration:.0f} simulated s in "
            f"{', '.join(f'{w:.2f}' for w in r['wall_s'])} s wall (best: {r['speed']:.1f}x real "
            f"time, goal {goal:.0f}x: {'met' if met else 'NOT met'}); startup floor "
            f"{r['startup_floor_s']:.2f} s, {r['speed_without_startup']:.1f}x without it; "
            f"e_max {r['e_max_mm']:.2f} mm"
        )
    for camera in goals:
        w = where(args.duration, camera)
        print(f"{camera} camera, CPU ms per simulated second ({w['events']} events):")
        for name, ms in sorted(w["ms_per_sim_s"].items(), key=lambda kv: -kv[1]):
            print(f"  {name:30s} {ms:7.1f}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
