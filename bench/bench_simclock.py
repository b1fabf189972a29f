"""Benchmark of the simulated clock: how much faster than real time, and where the time goes.

1. Whole process, startup included: ``deploy/launch sim --clock sim --duration 60 --seed 3
   --summary F`` (the default ``make run`` scenario: STA, circle, realistic camera) and the
   same with ``--camera ideal`` (200 Hz), as child processes, timed by the wall and by their
   CPU time (user + system: the robust figure on a shared machine). The figure is simulated
   seconds per second: by the wall, startup included, and for the simulated part alone by
   CPU time (the difference of this run and a 5 s one over the difference of their
   durations, so every one-time cost cancels; the startup is what remains of the 5 s run, and
   the imports' share of it a process that only imports what the run imports). Goal: the
   simulated part at 50x real time or more for the realistic camera.
2. Where the time goes: the same scenario in this process with the runtime's CPU meter
   (``SimRuntime(meter=True)``): CPU milliseconds per simulated second of each component (its
   deliveries with their decoding, its datagrams, its deadlines) and the rest (the event
   loop, the bus's puts, the observer's collector), next to a budget of 20 ms per robot per
   simulated second (this project's split, the fleet's 50 robots at real time on one core).
   Then a cProfile run of the same scenario: the bus's and the message codec's shares and
   the top 10 frames by own time.
3. Startup: each process's import time (``python -X importtime -c "import MODULE"``) and
   the heavy libraries among it.

Every time is printed raw and scaled to the reference workload's quiet time (``reference.py``,
timed in the same run), as ``raw [scaled]``; the goals are judged on the raw figures (the
scaled ones say how a quieter minute of the machine would have read). Run:
``.venv/bin/python bench/bench_simclock.py [--duration 60] [--repeat 2]``.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import logging
import pstats
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from reference import QUIET_STEP_S, reference_step

ROOT = Path(__file__).resolve().parent.parent
IMPORTS = (
    "import deploy.launcher, deploy.simrun, components.vision_bridge.main, "
    "components.estimator.main, components.controller.main, components.gateway.main, "
    "firmware_sim.main, firmware_sim.camera_main, components.monitor.summary, "
    "filterpy.kalman"  # imported when the estimator builds its filter: scipy, about 1 s
)
#: CPU ms per simulated second, per component, for one robot (this project's split of 20 ms).
BUDGET_MS = {
    "firmware-sim": 6.0,
    "camera-sim": 2.0,
    "estimator": 3.0,
    "controller": 3.0,
    "vision-bridge": 2.0,
    "gateway": 1.5,
    "(event loop, bus, observer)": 2.5,
}
#: The processes of a run and the module each starts from.
PROCESSES = {
    "launcher": "deploy.launcher",
    "vision-bridge": "components.vision_bridge.main",
    "estimator": "components.estimator.main",
    "controller": "components.controller.main",
    "gateway": "components.gateway.main",
    "firmware-sim": "firmware_sim.main",
    "camera-sim": "firmware_sim.camera_main",
    "monitor": "components.monitor.main",
    "(estimator's filter, imported when it is built)": "filterpy.kalman",
}
HEAVY = ("zenoh", "numpy", "scipy", "filterpy", "matplotlib", "mcap", "foxglove", "numba")


def _run(cmd: list[str]) -> tuple[float, float]:
    """Run a child to the end: (wall seconds, its CPU seconds, user + system)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime


def whole_process(duration: float, camera: str, repeat: int) -> dict:
    """The run of ``duration`` simulated seconds and a short one, each ``repeat`` times: the
    simulated part's CPU per simulated second is the difference of the two runs' least CPU
    over the difference of their durations, so every one-time cost (imports, the compiled
    kernels' load, building the components) cancels; the startup is what remains of the
    short run. The import floor is timed apart, for the startup's split."""
    short = min(5.0, duration / 4)
    with tempfile.TemporaryDirectory() as tmp:
        summary = Path(tmp) / "summary.json"

        def cmd(seconds: float) -> list[str]:
            return [
                sys.executable, "-m", "deploy.launcher", "sim", "--clock", "sim",
                "--duration", str(seconds), "--seed", "3", "--camera", camera,
                "--summary", str(summary), "--run-dir", tmp,
            ]  # fmt: skip

        shorts = [_run(cmd(short)) for _ in range(repeat)]
        runs = [_run(cmd(duration)) for _ in range(repeat)]
        result = json.loads(summary.read_text())
    floors = [_run([sys.executable, "-c", IMPORTS]) for _ in range(repeat)]
    wall, cpu = min(r[0] for r in runs), min(r[1] for r in runs)
    short_cpu = min(r[1] for r in shorts)
    per_s = max(cpu - short_cpu, 1e-9) / (duration - short)
    return {
        "camera": camera,
        "wall_s": [r[0] for r in runs],
        "cpu_s": cpu,
        "speed": duration / wall,
        "startup_cpu_s": short_cpu - short * per_s,
        "import_floor_cpu_s": statistics.median(f[1] for f in floors),
        "cpu_speed_without_startup": 1.0 / per_s,
        "e_max_mm": result["e_max"] * 1e3,
    }


def where(duration: float, camera: str) -> dict:
    from deploy.simrun import run_profile

    logging.disable(logging.INFO)
    run_profile("sim", {"camera": camera}, duration=0.1, seed=3)  # imports out of the figures
    t0 = time.process_time()
    out = run_profile(
        "sim", {"camera": camera}, duration=duration, seed=3, meter=True, keep_messages=False
    )  # the launcher's observer: the summary's figures, not every message
    total = time.process_time() - t0
    cpu = dict(out.sim.rt.cpu_s or {})
    cpu["(event loop, bus, observer)"] = total - sum(cpu.values())
    return {
        "events": out.sim.clock.events,
        "ms_per_sim_s": {k: 1e3 * v / duration for k, v in sorted(cpu.items())},
        "total_cpu_s": total,
    }


def profile(duration: float, camera: str) -> pstats.Stats:
    from deploy.simrun import run_profile

    prof = cProfile.Profile()
    prof.enable()
    run_profile("sim", {"camera": camera}, duration=duration, seed=3, keep_messages=False)
    prof.disable()
    return pstats.Stats(prof)


def shares(stats: pstats.Stats) -> tuple[float, dict[str, float], list]:
    """Total own time, own time of the bus and the codec, top 10 frames by own time."""
    rows = [(key, st[2]) for key, st in stats.stats.items()]  # (file, line, name), tottime
    total = sum(t for _, t in rows)
    parts = {"bus (simbus.py, bus.py)": 0.0, "codec (messages.py, msgpack)": 0.0}
    for (path, _, name), t in rows:
        if path.endswith(("components/simbus.py", "components/bus.py")):
            parts["bus (simbus.py, bus.py)"] += t
        elif path.endswith("core/messages.py") or "msgpack" in name or "msgpack" in path:
            parts["codec (messages.py, msgpack)"] += t
    top = sorted(rows, key=lambda kv: -kv[1])[:10]
    return total, parts, top


def import_times() -> dict[str, tuple[float, dict[str, float]]]:
    """Per process: its import time (s) and that of the heavy libraries it pulls in."""
    out = {}
    for name, module in PROCESSES.items():
        err = subprocess.run(
            [sys.executable, "-X", "importtime", "-c", f"import {module}"],
            cwd=ROOT, capture_output=True, text=True, check=True,
        ).stderr  # fmt: skip
        total, heavy = 0.0, {}
        for line in err.splitlines():
            m = re.match(r"import time:\s+\d+ \|\s+(\d+) \| (\s*)(\S+)", line)
            if not m:
                continue
            us, depth, mod = int(m[1]), len(m[2]), m[3]
            if mod == module and depth == 0:
                total = us / 1e6
            if mod in HEAVY:
                heavy[mod] = max(heavy.get(mod, 0.0), us / 1e6)
        out[name] = (total, heavy)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=60.0, help="simulated seconds (60)")
    p.add_argument("--repeat", type=int, default=2, help="whole-process runs per case (2)")
    p.add_argument("--profile-seconds", type=float, default=10.0, help="cProfile run (10)")
    args = p.parse_args(argv)
    ref = reference_step()
    scale = QUIET_STEP_S / ref
    print(
        f"reference workload (numpy loop, CTA): {ref * 1e6:.1f} us/step now, "
        f"{QUIET_STEP_S * 1e6:.1f} us/step quiet: [scaled] = raw x {scale:.2f}"
    )
    ok = True
    for camera in ("realistic", "ideal"):
        r = whole_process(args.duration, camera, args.repeat)
        sim_cpu = r["cpu_speed_without_startup"]
        met = sim_cpu >= 50.0 if camera == "realistic" else True  # raw: the scale only informs
        print(
            f"1. {camera:9s} camera: {args.duration:.0f} simulated s in "
            f"{', '.join(f'{w:.2f}' for w in r['wall_s'])} s wall, {r['cpu_s']:.2f} CPU s "
            f"[{r['cpu_s'] * scale:.2f}]: {r['speed']:.1f}x real time by the wall; startup "
            f"{r['startup_cpu_s']:.2f} CPU s [{r['startup_cpu_s'] * scale:.2f}], of which imports "
            f"{r['import_floor_cpu_s']:.2f}; the simulated part by CPU time "
            f"{sim_cpu:.1f}x [{sim_cpu / scale:.1f}x] real time"
            + (f" (goal 50x: {'met' if met else 'NOT met'})" if camera == "realistic" else "")
            + f"; e_max {r['e_max_mm']:.2f} mm",
            flush=True,
        )
        ok &= met
    w = where(args.duration, "realistic")
    print(f"2. realistic camera, CPU ms per simulated second ({w['events']} events):")
    print(f"   {'part':30s} {'raw':>7} {'[scaled]':>9} {'budget':>7}")
    total_scaled = 0.0
    for name, ms in sorted(w["ms_per_sim_s"].items(), key=lambda kv: -kv[1]):
        total_scaled += ms * scale
        print(f"   {name:30s} {ms:7.1f} {ms * scale:9.1f} {BUDGET_MS.get(name, 0.0):7.1f}")
    total = sum(w["ms_per_sim_s"].values())
    met = total <= sum(BUDGET_MS.values())  # raw, as the speed goal
    ok &= met
    print(
        f"   {'total':30s} {total:7.1f} {total_scaled:9.1f} {sum(BUDGET_MS.values()):7.1f}"
        f"  ({'within' if met else 'OVER'} budget)"
    )
    stats = profile(args.profile_seconds, "realistic")
    own, parts, top = shares(stats)
    print(f"   cProfile of {args.profile_seconds:g} simulated s: {own:.2f} s own time in all")
    for name, t in parts.items():
        print(f"   {name:30s} {100 * t / own:5.1f} %")
    print("   top 10 frames by own time:")
    for (path, line, name), t in top:
        where_ = f"{Path(path).name}:{line}({name})" if line else name
        print(f"     {100 * t / own:5.1f} %  {where_}")
    print("3. import time of each process, s raw [scaled] (and its heavy libraries):")
    for name, (total_s, heavy) in import_times().items():
        libs = ", ".join(f"{k} {v:.2f}" for k, v in sorted(heavy.items(), key=lambda kv: -kv[1]))
        print(f"   {name:14s} {total_s:5.2f} [{total_s * scale:5.2f}]  {libs}".rstrip())
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
