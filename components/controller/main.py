"""``ddr-controller``: ``estimate`` -> ``cmd/wheels`` + ``reference`` (any law, any trajectory).

Relative-degree-1 laws (sta, sgn, lin) command wheel speeds (``kind: velocity``, rad/s),
relative-degree-2 laws (cta, twa, ber) command motor voltages (``kind: voltage``, V). The
reference time starts at the first fresh estimate. Without a fresh estimate for
``--stale-ms`` (or when the estimator flags its estimate stale) the controller publishes stop
commands (right = left = 0, ``stopped: true`` and a ``reason``) at ``--stop-rate-hz``; when
estimates return it resets the law's integrators and tracks again (``--recovery``).
"""

from __future__ import annotations

import logging
import sys

from components import bus
from components.controller.config import ControllerConfig
from components.controller.logic import ControllerLogic, EstimateError
from components.runtime import Context
from components.settings import Shell
from components.shell import entry_points

log = logging.getLogger("ddr.controller")

COMPONENT = "controller"


SHELL = Shell(
    "ddr-controller",
    __doc__.splitlines()[0],
    ControllerConfig,
    COMPONENT,
    config_help="TOML file ([controller] table or top level; gains in [controller.gains])",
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


build, main = entry_points(SHELL, Controller)


if __name__ == "__main__":
    sys.exit(main())
