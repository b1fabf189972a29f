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

from components import bus, contract
from components.controller.commands import Teleop, curve, plan_trajectory
from components.controller.config import RECOVERY, ControllerConfig
from components.controller.logic import ControllerLogic, EstimateError
from components.core.robot import RobotParams
from components.core.trajectories import TRAJECTORY_NAMES, TrajectoryError
from components.runtime import Context, Spec
from components.shell import ConfigError, component_spec, load_table, shell_main
from components.shell import build as build_config

log = logging.getLogger("ddr.controller")

COMPONENT = "controller"
#: ``--law``: the registry's laws and teleop.
LAW_NAMES = tuple(contract.CONTROLLER_LAWS)
#: Period at which the whole reference curve is published again (late joiners get it) [s].
PATH_PERIOD_S = 2.0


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
    p.add_argument(
        "--law",
        choices=LAW_NAMES,
        help="control law (default sta); teleop: wheel speeds from cmd/vel (tracking: sta)",
    )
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
    p.add_argument(
        "--teleop-timeout-ms",
        type=float,
        help="teleop: stop when no cmd/vel arrived for this long (default 500)",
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
        teleop_timeout_ms=args.teleop_timeout_ms,
    )


class Controller:
    """The controller's steps: each estimate -> command + reference; deadlines -> stops.

    Two modes (``cmd/mode``): ``tracking`` (the law on each estimate) and ``teleop``
    (:class:`~components.controller.commands.Teleop`: ``cmd/vel`` -> wheel speeds; a tracking
    controller ignores ``cmd/vel`` and counts it under ``ignored.cmd_vel``). A ``cmd/plan``
    (a goal or a plan) becomes the tracked reference, from its time 0, in tracking mode. The
    whole reference curve goes out on ``reference/path`` at every change and every 2 s.
    """

    name = COMPONENT

    def __init__(self, config: ControllerConfig) -> None:
        self.config = config
        self.logic = ControllerLogic(config)
        self.mode = "teleop" if config.law == contract.TELEOP.name else "tracking"
        self.teleop = Teleop(
            RobotParams(r=config.r, d=config.d, h=config.h),
            config.teleop_timeout_ms / 1000.0,
            config.teleop_rate_hz,
            config.stop_rate_hz,
        )
        self._next_path = 0.0

    def start(self, ctx: Context) -> None:
        self.clock, self.node = ctx.clock, ctx.node
        logic, c = self.logic, self.config
        self.cmd_pub = ctx.node.publisher(bus.CMD_WHEELS)
        self.ref_pub = ctx.node.publisher(bus.REFERENCE)
        self.path_pub = ctx.node.publisher(contract.REFERENCE_PATH)
        ctx.node.add_status(
            lambda: {
                "tracking": logic.tracking,
                "starts": logic.starts,
                "t_ref": logic.t_ref,
                "stop_reason": logic.stop_reason,
                "actuator_down": logic.actuator_down,
                "mode": self.mode,
                "trajectory": logic.trajectory_name,
                "teleop_commands": self.teleop.commands,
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
        ctx.subscribe(contract.CMD_VEL, self.on_cmd_vel)
        ctx.subscribe(contract.CMD_MODE, self.on_mode)
        ctx.subscribe(contract.CMD_PLAN, self.on_plan)

    def on_cmd_vel(self, msg: dict) -> None:
        if self.mode != "teleop":
            self.node.count("ignored.cmd_vel")
            return
        self.teleop.on_cmd(msg, self.clock.monotonic())

    def on_mode(self, msg: dict) -> None:
        self.set_mode(msg["mode"])

    def set_mode(self, mode: str) -> None:
        if mode == self.mode:
            return
        log.info("controller: mode %s -> %s", self.mode, mode)
        self.mode = mode
        self.teleop.reset()
        if mode == "teleop":
            self.logic.suspend(self.clock.monotonic(), "teleop")

    def on_plan(self, msg: dict) -> None:
        try:
            traj = plan_trajectory(msg)
        except TrajectoryError as exc:
            self.node.reject("plan", str(exc))
            return
        log.info("controller: new %s with %d point(s)", msg["kind"], len(msg["x"]))
        self.set_mode("tracking")
        self.logic.retarget(traj, self.clock.monotonic())
        self._next_path = 0.0  # publish the new curve at once

    def on_estimate(self, msg: dict) -> None:
        if self.mode == "teleop":
            return
        try:
            out = self.logic.on_estimate(msg, self.clock.monotonic())
        except EstimateError as exc:
            self.node.reject(exc.reason, str(exc))
            return
        if out is not None:
            command, reference = out
            command["t"] = self.clock.now_ns()
            self.cmd_pub.put(command)
            self.ref_pub.put(reference)

    def tick(self, mono: float) -> float:
        if mono >= self._next_path:
            self._next_path = mono + PATH_PERIOD_S
            xs, ys = curve(self.logic.tracker.trajectory)
            self.path_pub.put(
                {
                    "t": self.clock.now_ns(),
                    "x": xs,
                    "y": ys,
                    "trajectory": self.logic.trajectory_name,
                }
            )
        if self.mode == "teleop":
            cmd = self.teleop.on_tick(mono, self.logic.last_seq)
            if cmd is not None:
                cmd["t"] = self.clock.now_ns()
                self.node.count("stop_commands" if cmd["stopped"] else "teleop_out")
                self.cmd_pub.put(cmd)
            return min(self.teleop.next_deadline(mono), self._next_path)
        halt = self.logic.on_tick(mono)
        if halt is not None:
            halt["t"] = self.clock.now_ns()
            self.node.count("stop_commands")
            self.cmd_pub.put(halt)
        return min(self.logic.next_deadline(mono), self._next_path)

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
