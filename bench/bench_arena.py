"""Benchmark of the fleet's world side on the simulated clock: the arena, the camera, the bridge.

For N robots (default 1, 5, 10, 20, 50) it builds, from the command lines a fleet profile
gives, one ``ddr-firmware-sim --robots N`` (1 kHz physics, every robot's truth at the fleet
profile's ``truth_hz``, contacts), one ``ddr-camera-sim --robots N`` (realistic, 30 fps, one
TUIO stream) and one ``ddr-vision-bridge --robots N`` on the simulated clock with the runtime's
CPU meter, drives every robot with 30 Hz wheel packets on its own port (the gateways' rate) for
``--seconds`` simulated seconds, and prints per N: the simulated-to-wall ratio of the three
together, each one's CPU milliseconds per robot per simulated second, and that cost against N =
1's (the baseline run in the same call: 1.0 means the per-robot work does not grow with the
fleet). The fleet's target is N = 50 at >= 1x real time with every robot's whole stack
(estimator, controller, gateway too), so this world side should stay well under 20 ms per robot
per simulated second (the budget of ``bench/bench_simclock.py``).

    .venv/bin/python bench/bench_arena.py [--seconds 5] [--robots 1,5,10,20,50] [--truth-hz HZ]
"""

from __future__ import annotations

import argparse
import math
import time

from deploy.profile import load_profile


def run(n: int, seconds: float, truth_hz: float) -> dict[str, float]:
    from components.clock import SimClock
    from components.restart import RestartPolicy
    from components.runtime import SimRuntime
    from components.simbus import MemoryBus, SimNetwork
    from components.vision_bridge import main as bridge
    from firmware_sim import camera_main
    from firmware_sim import main as firmware

    cols = math.ceil(math.sqrt(n))
    starts = ";".join(
        f"{-2.5 + 0.5 * (i % cols):.2f},{-1.5 + 0.5 * (i // cols):.2f},0" for i in range(n)
    )
    common = ["--robot", "fleet", "--robots", str(n), "--log-level", "WARNING"]
    view = ["--px-per-m", "100", "--h-a", "320", "--k-a", "240"]
    argv = {
        "firmware_sim": [
            *common,
            f"--starts={starts}",
            "--udp-port",
            "8888",
            "--truth-hz",
            f"{truth_hz:g}",
        ],
        "camera_sim": [*common, *view, "--port", "3333"],
        "vision_bridge": [*common, *view, "--udp-port", "3333"],
    }
    builds = {"firmware_sim": firmware.build, "camera_sim": camera_main.build,
              "vision_bridge": bridge.build}  # fmt: skip
    clock = SimClock()
    rt = SimRuntime(clock, MemoryBus(clock), SimNetwork(clock), meter=True)
    for name, build in builds.items():
        rt.add(name, lambda build=build, name=name: build(argv[name]), RestartPolicy())
        rt.start(name)
    gateway = rt.net.socket(("127.0.0.1", 0))
    for k in range(round(seconds * 30)):
        for i in range(n):  # turning on the spot (right +31, left -31 rpm): no contacts
            clock.call_at(k / 30, gateway.sendto, bytes([108, 148]), ("127.0.0.1", 8888 + i))
    t0 = time.perf_counter()
    clock.run(until=seconds)
    wall = time.perf_counter() - t0
    cpu = rt.cpu_s or {}
    out = {"ratio": seconds / wall}
    for name in builds:
        out[name] = 1e3 * cpu.get(name, 0.0) / n / seconds
    out["contacts"] = rt.component("firmware_sim").status()["contacts"]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--robots", default="1,5,10,20,50")
    ap.add_argument(
        "--truth-hz", type=float, default=float(load_profile("fleet").vars["truth_hz"]),
        help="the arena's truth rate (default: the fleet profile's)",
    )  # fmt: skip
    args = ap.parse_args(argv)
    counts = [int(v) for v in args.robots.split(",")]
    if counts[0] != 1:
        counts.insert(0, 1)  # the baseline
    print(f"world side, {args.seconds:g} simulated s, truth {args.truth_hz:g} Hz; "
          "ms of CPU per robot per simulated s")  # fmt: skip
    print(f"{'N':>4} {'sim/wall':>9} {'firmware':>9} {'camera':>8} {'bridge':>8} "
          f"{'total':>8} {'x N=1':>7} {'contacts':>8}")  # fmt: skip
    base = None
    for n in counts:
        r = run(n, args.seconds, args.truth_hz)
        total = r["firmware_sim"] + r["camera_sim"] + r["vision_bridge"]
        base = base or total
        print(f"{n:4d} {r['ratio']:8.2f}x {r['firmware_sim']:9.2f} {r['camera_sim']:8.2f} "
              f"{r['vision_bridge']:8.2f} {total:8.2f} {total / base:7.2f} "
              f"{r['contacts']:8d}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
