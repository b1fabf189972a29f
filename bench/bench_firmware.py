"""Benchmark of the emulated robot's real-time physics.

Runs the real ``FirmwareSim`` component on the wall clock (:class:`components.runtime.WallThread`:
world + ESPino on a real UDP port + physics stepped to each truth slot) with ``sim/truth``
published on a loopback zenoh session, while a UDP sender plays the gateway (30 Hz two-byte
packets). Reports the physics step rate sustained (sim time against wall time), the truth
periods handled more than 5 ms after their slot (goal: 1 kHz physics with < 1 % of the 200 Hz
truth periods late), the worst lateness, the truth rate and the process's CPU.

    .venv/bin/python bench/bench_firmware.py [--seconds 10] [--physics-hz 1000] [--no-bus]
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
    ap.add_argument(
        "--switch-interval-ms",
        type=float,
        default=5.0,
        help="sys.setswitchinterval in ms (Python's default 5)",
    )
    ap.add_argument("--no-bus", action="store_true", help="physics + UDP only, no zenoh")
    args = ap.parse_args(argv)
    sys.setswitchinterval(args.switch_interval_ms * 1e-3)

    from components.runtime import WallThread
    from firmware_sim.config import EspinoConfig, SimConfig
    from firmware_sim.main import COMPONENT, FirmwareSim

    cfg = SimConfig(
        physics_hz=args.physics_hz, truth_hz=args.truth_hz, espino=EspinoConfig(udp_port=0)
    )
    node = sub = None
    received = [0]
    if not args.no_bus:
        from components.bus import TRUTH, BusOptions, open_node

        port = free_port()
        node = open_node(COMPONENT, BusOptions(listen=(f"tcp/127.0.0.1:{port}",)), {})
        sub = open_node("bench_listener", BusOptions(connect=(f"tcp/127.0.0.1:{port}",)), {})
        sub.subscribe(TRUTH, lambda msg: received.__setitem__(0, received[0] + 1))
    host = WallThread(FirmwareSim(cfg), node)
    sim = host.component
    stop = threading.Event()

    def gateway() -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            k = 0
            while not stop.wait(1 / 30):
                b = 128 - (k // 30) % 40
                s.sendto(bytes([b, b + 2]), ("127.0.0.1", sim.port))
                k += 1

    host.start()  # the physics timeline starts here (FirmwareSim.start)
    t0, cpu0 = time.monotonic(), time.process_time()
    g = threading.Thread(target=gateway, daemon=True)
    g.start()
    time.sleep(args.seconds)
    elapsed, proc_cpu = time.monotonic() - t0, time.process_time() - cpu0
    st, ticks = sim.stats(), sim.ticks  # at the same instant as elapsed
    stop.set()
    host.stop()
    g.join()
    if node is not None:
        time.sleep(0.2)
        sub.close()
        node.close()
    periods = max(1, ticks)
    print(
        f"bench_firmware: {args.seconds:.0f} s at {args.physics_hz:.0f} Hz target, "
        f"truth {args.truth_hz:.0f} Hz ({'no bus' if args.no_bus else 'zenoh loopback'}), "
        f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs"
    )
    rate = st["steps"] / elapsed
    print(
        f"  physics step rate    {rate:8.1f} Hz  ({st['steps']} steps, "
        f"sim time {st['sim_time_s']:.3f} s in {elapsed:.3f} s wall)"
    )
    print(
        f"  late by > 5 ms       {st['late_5ms']:8d}     "
        f"({100 * st['late_5ms'] / periods:.2f} % of {ticks} truth periods), "
        f"worst {st['max_late_ms']:.2f} ms"
    )
    print(
        f"  truth published      {st['truth_published'] / elapsed:8.1f} Hz"
        + (f", {st['truth_errors']} errors" if st["truth_errors"] else "")
        + ("" if args.no_bus else f"  (received {received[0] / elapsed:.1f} Hz)")
    )
    print(f"  CPU process          {100 * proc_cpu / elapsed:8.1f} % of one core")
    print(f"  datagrams accepted   {sim.firmware.counters['accepted']:8d}")
    goal = rate >= 0.99 * args.physics_hz and st["late_5ms"] < 0.01 * periods
    print(f"  goal (>= 99 % of rate, < 1 % of truth periods late): {'met' if goal else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
