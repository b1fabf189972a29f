"""Benchmark of the controller's formation mode: CPU per robot per simulated second.

For a fleet of N robots in the hexagon formation (named shape, robots 0.7 m apart), one
controller's work in one simulated second at 30 estimates/s: its own 30 estimates through
the formation law and the safety filter (``FormationLogic.on_estimate``), and the others'
estimates it hears (decoded and validated as the bus does, ``messages.decode``, then
``on_peer``): 30 (N - 1) with ``--safety-peers all``, 30 x neighbours with ``neighbours``,
and with ``nearby`` (the default) the bridge's frame of all N markers (decoded, then
``on_frame``) and 30 x the robots it hears (its neighbours and those within 2 m).
Printed as CPU ms per robot per simulated second and as a ratio against the single robot's
controller (``ControllerLogic.on_estimate``, 30 estimates), timed in the same run; and the
fleet's total against one simulated second (< 1: that much faster than real time, for the
controllers alone; the arena, the camera and the other roles come on top).

Run: ``.venv/bin/python bench/bench_fleet_control.py [--sizes 6,10,20,50] [--seconds 5]``.
"""

from __future__ import annotations

import argparse
import math
import time

from components import contract
from components.controller.config import ControllerConfig
from components.controller.formation import FormationLogic
from components.controller.logic import ControllerLogic
from components.core.formation import named_formation
from components.core.messages import decode, encode

RATE_HZ = 30
H = 0.1


def estimate(k: int, p, theta: float) -> dict:
    t = 1_000_000_000 + k * 33_333_333
    a = [p[0] - H * math.cos(theta), p[1] - H * math.sin(theta)]
    return {
        "seq": k,
        "t_capture": t,
        "t": t,
        "a": a,
        "theta": theta,
        "a_dot": [0.01, 0.0],
        "theta_dot": 0.0,
        "p": list(p),
        "p_dot": [0.01, 0.0],
        "method": "kf",
    }


def single(seconds: float) -> float:
    """CPU seconds of the single robot's controller for ``seconds`` of estimates."""
    logic = ControllerLogic(ControllerConfig())
    n = int(seconds * RATE_HZ)
    t0 = time.process_time()
    for k in range(n):
        logic.on_estimate(estimate(k, (0.7, 0.01), 1.6), k / RATE_HZ)
    return time.process_time() - t0


def fleet(n: int, peers: str, seconds: float) -> tuple[float, int]:
    """CPU seconds of one fleet controller (robot r01) and the peers it hears."""
    formation = named_formation("hexagon", n)
    cfg = ControllerConfig(formation="hexagon", robots=n, safety_peers=peers)
    logic = FormationLogic(cfg, contract.fleet_robot_ids(n)[0])
    payloads = {
        rid: encode(contract.ESTIMATE, estimate(0, formation.offsets[j], 0.0))
        for j, rid in enumerate(contract.fleet_robot_ids(n))
    }
    ids = contract.fleet_robot_ids(n)
    frame = encode(
        contract.FLEET_POSES,
        {
            "seq": 1,
            "t_capture": 1,
            "t": 1,
            "robots": list(ids),
            "x": [float(o[0]) for o in formation.offsets],
            "y": [float(o[1]) for o in formation.offsets],
            "theta": [0.0] * n,
        },
    )
    steps = int(seconds * RATE_HZ)
    own = formation.offsets[0]
    t0 = time.process_time()
    for k in range(steps):
        mono = k / RATE_HZ
        if logic.nearby:
            logic.on_frame(decode(contract.FLEET_POSES, frame))
        for rid in (ids[j] for j in sorted(logic.hearing)):
            msg = decode(contract.ESTIMATE, payloads[rid])
            msg["t_capture"] = msg["t"] = estimate(k, (0, 0), 0)["t"]
            logic.on_peer(rid, msg, mono)
        logic.on_estimate(estimate(k, (own[0] + 0.05, own[1]), 0.3), mono)
    return time.process_time() - t0, len(logic.hearing)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="6,10,20,50")
    parser.add_argument("--seconds", type=float, default=5.0, help="simulated (default 5)")
    args = parser.parse_args()
    base = single(args.seconds) / args.seconds
    print(f"single robot controller: {base * 1e3:.2f} ms CPU per simulated second (baseline)")
    print(
        f"{'N':>4} {'peers':>10} {'heard':>5} {'ms/robot/s':>11} {'x single':>9} {'fleet s/s':>10}"
    )
    for n in (int(v) for v in args.sizes.split(",")):
        for peers in ("nearby", "all", "neighbours"):
            cpu, heard = fleet(n, peers, args.seconds)
            per = cpu / args.seconds
            print(
                f"{n:>4} {peers:>10} {heard:>5} {per * 1e3:>11.2f} {per / base:>9.1f} "
                f"{per * n:>10.3f}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
