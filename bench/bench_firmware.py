"""Benchmark of the emulated robot's real-time physics (issue 3).

Runs the real ``FirmwareSim`` (world + ESPino UDP server + deadline-scheduled physics) with
``sim/truth`` published on a loopback zenoh session, while a UDP sender plays the gateway
(30 Hz two-byte packets). Reports the physics step rate sustained, the fraction of late steps
(a step that finishes after its slot; goal: 1 kHz with < 1 % late while publishing truth at
200 Hz), the worst lateness, the truth rate and the CPU used (physics thread and process).

    .venv/bin/python bench/bench_firmware.py [--seconds 10] [--physics-hz 1000] [--spin-us 0]
"""

from __future__ import annotations

import argparse
import os
import socket
import sys
import threading
import time


def free_port(kind: int = socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--physics-hz", type=float, default=1000.0)
    ap.add_argument("--truth-hz", type=float, default=200.0)
    ap.add_argument("--spin-us", type=float, default=300.0)
    ap.add_argument(
        "--switch-interval-ms",
        type=float,
        default=5.0,
        help="sys.setswitchinterval in ms (Python's default 5)",
    )
    ap.add_argument("--no-bus", action="store_true", help="physics + UDP only, no zenoh")
    args = ap.parse_args(argv)
    sys.setswitchinterval(args.switch_interval_ms * 1e-3)

    from firmware_sim.config import EspinoConfig, SimConfig
    from firmware_sim.main import FirmwareSim

    cfg = SimConfig(
        physics_hz=args.physics_hz,
        truth_hz=args.truth_hz,
        spin_us=args.spin_us,
        espino=EspinoConfig(udp_port=0),
    )
    node = None
    publish = None
    received = [0]
    if not args.no_bus:
        from components.bus import TRUTH, BusOptions, Node

        port = free_port()
        node = Node("bench_firmware", BusOptions(listen=(f"tcp/127.0.0.1:{port}",)), {})
        sub = Node("bench_listener", BusOptions(connect=(f"tcp/127.0.0.1:{port}",)), {})
        sub.subscribe(TRUTH, lambda msg: received.__setitem__(0, received[0] + 1))
        publish = node.publisher(TRUTH).put
    sim = FirmwareSim(cfg, publish)
    stop = threading.Event()

    def gateway() -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            k = 0
            while not stop.wait(1 / 30):
                b = 128 - (k // 30) % 40
                s.sendto(bytes([b, b + 2]), ("127.0.0.1", sim.server.port))
                k += 1

    t_cpu0 = os.times()
    sim.start()
    g = threading.Thread(target=gateway, daemon=True)
    g.start()
    time.sleep(args.seconds)
    stop.set()
    sim.stop()
    g.join()
    t_cpu1 = os.times()
    st = sim.runner.stats()
    proc_cpu = (t_cpu1.user - t_cpu0.user) + (t_cpu1.system - t_cpu0.system)
    if node is not None:
        time.sleep(0.2)
        sub.close()
        node.close()
    print(
        f"bench_firmware: {args.seconds:.0f} s at {args.physics_hz:.0f} Hz target, "
        f"truth {args.truth_hz:.0f} Hz ({'no bus' if args.no_bus else 'zenoh loopback'}), "
        f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs"
    )
    print(f"  physics step rate    {st['step_rate_hz']:8.1f} Hz  ({st['steps']} steps)")
    print(
        f"  late steps           {st['late']:8d}     ({100 * st['late_fraction']:.2f} %), "
        f"overruns {st['overruns']}, worst {st['max_late_ms']:.2f} ms"
    )
    print(
        f"  late by > 5 ms       {st['late_5ms']:8d}     "
        f"({100 * st['late_5ms'] / max(1, st['steps']):.2f} %)"
    )
    print(
        f"  truth published      {st['truth_published'] / st['elapsed_s']:8.1f} Hz"
        + ("" if args.no_bus else f"  (received {received[0] / st['elapsed_s']:.1f} Hz)")
    )
    print(
        f"  CPU physics thread   {100 * st['cpu_fraction']:8.1f} %   "
        f"process {100 * proc_cpu / st['elapsed_s']:.1f} % of one core"
    )
    print(f"  datagrams accepted   {sim.firmware.counters['accepted']:8d}")
    goal = st["step_rate_hz"] >= 0.99 * args.physics_hz and st["late_fraction"] < 0.01
    print(f"  goal (>= 99 % of rate, < 1 % late): {'met' if goal else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
