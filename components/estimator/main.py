"""``ddr-estimator``: ``vision/pose`` -> ``estimate`` (Kalman filter or Levant differentiator).

Filters x, y, theta of point a (``--method kf`` default, the thesis's choice, or ``levant``),
and publishes for every pose the filtered a, theta, their rates, and point p and p-dot
(eq. 3.1-3.2, offset ``--h``), carrying the pose's ``seq`` and ``t_capture``. Through lost or
held frames it coasts (predicts only) for ``--coast-ms``; after that its estimates carry
``stale: true`` until a real measurement restarts the filter.
"""

from __future__ import annotations

import argparse
import logging
import sys
import threading
from collections.abc import Sequence

from components import bus
from components.clock import WallClock
from components.estimator.config import METHODS, EstimatorConfig
from components.estimator.logic import EstimatorLogic, PoseError
from components.shell import build, load_table, shell_main

log = logging.getLogger("ddr.estimator")

COMPONENT = "estimator"


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="ddr-estimator", description=__doc__.splitlines()[0])
    bus.add_bus_args(p)
    p.add_argument("--config", metavar="FILE", help="TOML file ([estimator] table or top level)")
    p.add_argument("--method", choices=METHODS, help="kf (default) or levant")
    p.add_argument("--h", type=float, help="point-p offset h [m] (default 0.1)")
    p.add_argument(
        "--coast-ms",
        type=float,
        help="predict-only time through lost frames before stale (default 200)",
    )
    p.add_argument("--log-level", default="INFO", help="logging level (default INFO)")
    return p.parse_args(argv)


def make_config(args: argparse.Namespace) -> EstimatorConfig:
    return build(
        EstimatorConfig,
        load_table(args.config, COMPONENT),
        "estimator",
        method=args.method,
        h=args.h,
        coast_ms=args.coast_ms,
    )


def run(
    node: bus.Node, config: EstimatorConfig, stop: threading.Event, clock: WallClock | None = None
) -> int:
    """Estimate until ``stop`` is set."""
    clock = clock or WallClock()
    logic = EstimatorLogic(config)
    pub = node.publisher(bus.ESTIMATE)
    node.add_status(lambda: {"stale": logic.stale})
    log.info("estimator: method %s, h %g m, coast %g ms", config.method, config.h, config.coast_ms)
    was_stale = True

    def on_pose(msg: dict) -> None:
        nonlocal was_stale
        try:
            body, event = logic.on_pose(msg)
        except PoseError as exc:
            node.reject(exc.reason, str(exc))
            return
        node.count(event)
        if event == "stale" and not was_stale:
            log.warning(
                "estimator: no measurement for more than %g ms: estimates are stale",
                config.coast_ms,
            )
        elif event == "restarted":
            log.info("estimator: measurement (seq %d): filter (re)started", msg["seq"])
        was_stale = event in ("stale", "no_fix")
        if body is not None:
            body["t"] = clock.now_ns()
            pub.put(body)

    # Every pose is filtered, in arrival order, on the subscription's own thread: one thread
    # wake-up less per frame than handing it to this one (bench/bench_latency.py --stages).
    node.subscribe(bus.POSE, on_pose)
    stop.wait()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    return shell_main("ddr-estimator", COMPONENT, argv, parse_args, make_config, run)


if __name__ == "__main__":
    sys.exit(main())
