"""``ddr-controller``: ``estimate`` -> ``cmd/wheels`` + ``reference`` (any law, any trajectory).

Relative-degree-1 laws (sta, sgn, lin) command wheel speeds (``kind: velocity``, rad/s),
relative-degree-2 laws (cta, twa, ber) command motor voltages (``kind: voltage``, V). The
reference time starts at the first fresh estimate. Without a fresh estimate for
``--stale-ms`` (or when the estimator flags its estimate stale) the controller publishes stop
commands (right = left = 0, ``stopped: true`` and a ``reason``) at ``--stop-rate-hz``; when
estimates return it resets the law's integrators and tracks again (``--recovery``).
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from typing import Any

from components import bus
from components.controller.config import RECOVERY, ControllerConfig
from components.controller.logic import ControllerLogic, EstimateError
from components.core.laws import LAW_NAMES
from components.core.trajectories import TRAJECTORY_NAMES
from components.runtime import Context, Spec
from components.shell import ConfigError, component_spec, load_table, shell_main
from components.shell import build as build_config

log = logging.getLogger("ddr.controller")

COMPONENT = "controller"


def _pair(text: str) -> list[float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y, got {text!r}") from None
    return [x, y]


def _gain(text: str) -> tuple[str, Any]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=X or NAME=X,Y, got {text!r}")
    try:
        vals = [float(v) for v in value.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"bad gain value in {text!r}") from None
    if len(vals) not in (1, 2):
        raise argparse.ArgumentTypeError(f"expected NAME=X or NAME=X,Y, got {text!r}")
    return name, vals[0] if len(vals) == 1 else vals


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="ddr-controller", description=__doc__.splitlines()[0])
    bus.add_bus_args(p)
    p.add_argument(
        "--config",
        metavar="FILE",
        help="TOML file ([controller] table or top level; gains in [controller.gains])",
    )
    p.add_argument("--law", choices=LAW_NAMES, help="control law (default sta)")
    p.add_argument("--trajectory", choices=TRAJECTORY_NAMES, help="reference (default circle)")
    t = p.add_argument_group("trajectory parameters (defaults: the thesis values)")
    t.add_argument("--radius", type=float, help="circle/lemniscate radius R [m] (0.7)")
    t.add_argument("--period", type=float, help="circle/lemniscate period T [s] (60)")
    t.add_argument("--center", type=_pair, metavar="X,Y", help="circle/lemniscate centre [m]")
    t.add_argument("--goal", type=_pair, metavar="X,Y", help="regulation goal b [m]")
    t.add_argument("--slope", type=_pair, metavar="MX,MY", help="line slope m [m/s]")
    t.add_argument("--start", type=_pair, metavar="BX,BY", help="line start b [m]")
    p.add_argument(
        "--gain",
        type=_gain,
        action="append",
        metavar="NAME=X[,Y]",
        help="law gain, e.g. k1=1.5 or k2=0.5,0.6 (repeatable; overrides --config)",
    )
    p.add_argument("--L", type=float, help="disturbance constant for gain scaling (sec. 4.2)")
    p.add_argument("--h", type=float, help="point-p offset h [m] (default 0.1)")
    p.add_argument(
        "--stale-ms", type=float, help="stop after this long without a fresh estimate (default 150)"
    )
    p.add_argument("--stop-rate-hz", type=float, help="stop command rate (default 20)")
    p.add_argument(
        "--recovery",
        choices=RECOVERY,
        help="reference time after a stop: resume (default) or restart at 0",
    )
    p.add_argument(
        "--predict-ms",
        type=float,
        help="capture-to-action delay compensated by prediction, ms (default 0: off; "
        "wheel-speed laws)",
    )
    p.add_argument(
        "--actuator",
        metavar="COMPONENT",
        help="stop while this component's liveliness token is gone (default gateway; '' disables)",
    )
    p.add_argument("--log-level", default="INFO", help="logging level (default INFO)")
    return p.parse_args(argv)


def make_config(args: argparse.Namespace) -> ControllerConfig:
    table = load_table(args.config, COMPONENT)
    for key, known in (("law", LAW_NAMES), ("trajectory", TRAJECTORY_NAMES)):
        if key in table and not isinstance(table[key], str):  # a list/table is unhashable
            raise ConfigError(
                f"controller.{key}: unknown {key} {table[key]!r}; expected one "
                f"of {', '.join(known)}"
            )
    for key in ("trajectory_params", "gains"):
        if key in table and not isinstance(table[key], dict):
            raise ConfigError(f"controller.{key} must be a table, got {table[key]!r}")
    params = dict(table.pop("trajectory_params", {}))
    for flag, fields in (
        ("radius", ("radius",)),
        ("period", ("period",)),
        ("center", ("center",)),
        ("goal", ("bx", "by")),
        ("slope", ("mx", "my")),
        ("start", ("bx", "by")),
    ):
        value = getattr(args, flag)
        if value is None:
            continue
        if len(fields) == 1:
            params[fields[0]] = value
        else:
            params.update(zip(fields, value, strict=True))
    gains = dict(table.pop("gains", {}))
    gains.update(dict(args.gain or ()))
    return build_config(
        ControllerConfig,
        table,
        "controller",
        law=args.law,
        trajectory=args.trajectory,
        trajectory_params=params,
        gains=gains,
        L=args.L,
        h=args.h,
        stale_ms=args.stale_ms,
        stop_rate_hz=args.stop_rate_hz,
        recovery=args.recovery,
        actuator=args.actuator,
        predict_ms=args.predict_ms,
    )


class Controller:
    """The controller's steps: each estimate -> command + reference; deadlines -> stops."""

    name = COMPONENT

    def __init__(self, config: ControllerConfig) -> None:
        self.config = config
        self.logic = ControllerLogic(config)

    def start(self, ctx: Context) -> None:
        self.clock, self.ctx = ctx.clock, ctx
        logic, c = self.logic, self.config
        self.cmd_pub = ctx.publisher(bus.CMD_WHEELS)
        self.ref_pub = ctx.publisher(bus.REFERENCE)
        ctx.add_status(
            lambda: {
                "tracking": logic.tracking,
                "starts": logic.starts,
                "t_ref": logic.t_ref,
                "stop_reason": logic.stop_reason,
                "actuator_down": logic.actuator_down,
            }
        )
        if c.actuator:
            ctx.watch_alive(lambda comp, alive: logic.on_alive(comp, alive, self.clock.monotonic()))
        log.info(
            "controller: law %s (%s), trajectory %s %s, stale %g ms, recovery %s",
            c.law,
            logic.kind,
            c.trajectory,
            c.trajectory_params,
            c.stale_ms,
            c.recovery,
        )
        # Every estimate is a sample of the discrete-time law: each is used, in order.
        ctx.subscribe(bus.ESTIMATE, self.on_estimate)

    def on_estimate(self, msg: dict) -> None:
        try:
            out = self.logic.on_estimate(msg, self.clock.monotonic())
        except EstimateError as exc:
            self.ctx.reject(exc.reason, str(exc))
            return
        if out is not None:
            command, reference = out
            command["t"] = self.clock.now_ns()
            self.cmd_pub.put(command)
            self.ref_pub.put(reference)

    def tick(self, mono: float) -> float:
        halt = self.logic.on_tick(mono)
        if halt is not None:
            halt["t"] = self.clock.now_ns()
            self.ctx.count("stop_commands")
            self.cmd_pub.put(halt)
        return self.logic.next_deadline(mono)

    def close(self) -> None:
        """One last stop command."""
        logic = self.logic
        logic.tracking = False
        logic.stop_reason = "controller shutting down"
        halt = logic.on_tick(float("inf"))
        if halt is not None:
            halt["t"] = self.clock.now_ns()
            self.cmd_pub.put(halt)


def build(argv: Sequence[str] | None) -> Spec:
    return component_spec(argv, parse_args, make_config, Controller)


def main(argv: Sequence[str] | None = None) -> int:
    return shell_main("ddr-controller", argv, build)


if __name__ == "__main__":
    sys.exit(main())
