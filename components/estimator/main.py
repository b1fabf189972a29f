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
from collections.abc import Sequence

from components import bus
from components.estimator.config import METHODS, EstimatorConfig
from components.estimator.logic import EstimatorLogic, PoseError
from components.runtime import Context, Reactive, Spec
from components.shell import build as build_config
from components.shell import component_spec, load_table, shell_main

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
    return build_config(
        EstimatorConfig,
        load_table(args.config, COMPONENT),
        "estimator",
        method=args.method,
        h=args.h,
        coast_ms=args.coast_ms,
    )


class Estimator(Reactive):
    """The estimator's steps: each pose -> one estimate, in arrival order."""

    name = COMPONENT

    def __init__(self, config: EstimatorConfig) -> None:
        self.config = config
        self.logic = EstimatorLogic(config)
        self._was_stale = True

    def start(self, ctx: Context) -> None:
        self.clock, self.ctx = ctx.clock, ctx
        self.pub = ctx.publisher(bus.ESTIMATE)
        ctx.add_status(lambda: {"stale": self.logic.stale})
        c = self.config
        log.info("estimator: method %s, h %g m, coast %g ms", c.method, c.h, c.coast_ms)
        ctx.subscribe(bus.POSE, self.on_pose)

    def on_pose(self, msg: dict) -> None:
        try:
            body, event = self.logic.on_pose(msg)
        except PoseError as exc:
            self.ctx.reject(exc.reason, str(exc))
            return
        self.ctx.count(event)
        if event == "stale" and not self._was_stale:
            log.warning(
                "estimator: no measurement for more than %g ms: estimates are stale",
                self.config.coast_ms,
            )
        elif event == "restarted":
            log.info("estimator: measurement (seq %d): filter (re)started", msg["seq"])
        self._was_stale = event in ("stale", "no_fix")
        if body is not None:
            body["t"] = self.clock.now_ns()
            self.pub.put(body)


def build(argv: Sequence[str] | None) -> Spec:
    return component_spec(argv, parse_args, make_config, Estimator)


def main(argv: Sequence[str] | None = None) -> int:
    return shell_main("ddr-estimator", argv, build)


if __name__ == "__main__":
    sys.exit(main())
