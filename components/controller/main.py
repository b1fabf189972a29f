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
from collections.abc import Callable

from components import bus, contract
from components.controller.commands import Teleop, curve, plan_trajectory
from components.controller.config import ControllerConfig
from components.controller.formation import HEAR_M, FormationLogic
from components.controller.logic import ControllerLogic, EstimateError
from components.core.robot import RobotParams
from components.core.trajectories import TrajectoryError
from components.runtime import Context
from components.settings import Shell
from components.shell import component_spec, shell_main

log = logging.getLogger("ddr.controller")

COMPONENT = "controller"
#: Period at which the whole reference curve is published again (late joiners get it) [s].
PATH_PERIOD_S = 2.0
#: How long a starting controller waits for the mission's epoch [s] (no keeper: from 0).
EPOCH_TIMEOUT_S = 0.5


SHELL = Shell(
    "ddr-controller",
    __doc__.splitlines()[0],
    ControllerConfig,
    COMPONENT,
    config_help="TOML file ([controller] table or top level; gains in [controller.gains])",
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
        self.fleet: FormationLogic | None = None

    def join_fleet(self, robot: str) -> None:
        """Formation mode (``--formation``) as fleet robot ``robot`` (ConfigError if it is
        not one of the fleet's ids)."""
        self.fleet = FormationLogic(self.config, robot)
        self.logic = self.fleet

    def start(self, ctx: Context) -> None:
        self.clock, self.ctx = ctx.clock, ctx
        logic, c = self.logic, self.config
        self.cmd_pub = ctx.publisher(bus.CMD_WHEELS)
        self.ref_pub = ctx.publisher(bus.REFERENCE)
        self.path_pub = ctx.publisher(contract.REFERENCE_PATH)
        ctx.add_status(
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
        # the mission's epoch: the one given (--epoch-ns), else the launcher's, so that a
        # controller restarted mid-mission resumes it (components/mission.py)
        if c.epoch_ns:
            logic.resume_at(c.epoch_ns)
        else:
            epoch = ctx.ask(contract.REFERENCE_EPOCH, EPOCH_TIMEOUT_S)
            logic.resume_at(None if epoch is None else epoch.get("epoch_ns"))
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
        fleet = self.fleet
        if fleet is not None:
            ctx.add_status(fleet.status)
            log.info(
                "controller: formation %s as %s (robot %d of %d), neighbours %s, hears %s",
                c.formation,
                fleet.robot_id,
                fleet.index,
                c.robots,
                ", ".join(fleet.neighbour_ids) or "none",
                f"the robots within {HEAR_M:g} m"
                if fleet.nearby
                else f"{len(fleet.peer_ids)} peer(s)",
            )
            self._hearing: dict[str, Callable[[], None]] = {}
            for peer in fleet.peer_ids:
                self._hear(peer)
            if fleet.nearby:
                ctx.subscribe(contract.FLEET_POSES, self.on_frame, robot=contract.FLEET)
        # Every estimate is a sample of the discrete-time law: each is used, in order.
        ctx.subscribe(bus.ESTIMATE, self.on_estimate)
        ctx.subscribe(contract.CMD_VEL, self.on_cmd_vel)
        ctx.subscribe(contract.CMD_MODE, self.on_mode)
        ctx.subscribe(contract.CMD_PLAN, self.on_plan)

    def _hear(self, peer: str) -> None:
        fleet = self.fleet
        self._hearing[peer] = self.ctx.subscribe(
            bus.ESTIMATE,
            lambda msg: fleet.on_peer(peer, msg, self.clock.monotonic()),
            robot=peer,
        )

    def on_frame(self, msg: dict) -> None:
        """The fleet's camera frame: hear the robots that came near, drop those gone far."""
        start, stop = self.fleet.on_frame(msg)
        for peer in start:
            self._hear(peer)
        for peer in stop:
            self._hearing.pop(peer)()
        if start or stop:
            self.ctx.count("hearing.changed", len(start) + len(stop))

    def on_cmd_vel(self, msg: dict) -> None:
        if self.mode != "teleop":
            self.ctx.count("ignored.cmd_vel")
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
            self.ctx.reject("plan", str(exc))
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
            self.ctx.reject(exc.reason, str(exc))
            return
        if out is not None:
            command, reference = out
            command["t"] = self.clock.now_ns()
            self.cmd_pub.put(command)
            self.ref_pub.put(reference)

    def tick(self, mono: float) -> float:
        if mono >= self._next_path:
            self._next_path = mono + PATH_PERIOD_S
            fleet = self.fleet
            if fleet is None:
                traj = self.logic.tracker.trajectory
            else:  # the centre's reference moved to this robot's offset
                traj = fleet.centre.offset(*(float(v) for v in fleet.law.offset))
            xs, ys = curve(traj)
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
                self.ctx.count("stop_commands" if cmd["stopped"] else "teleop_out")
                self.cmd_pub.put(cmd)
            return min(self.teleop.next_deadline(mono), self._next_path)
        halt = self.logic.on_tick(mono)
        if halt is not None:
            halt["t"] = self.clock.now_ns()
            self.ctx.count("stop_commands")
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


def build(argv=None, settings=None):
    """The controller's spec from its command line (and its table given as an object,
    :func:`components.shell.component_spec`); in formation mode its ``--robot`` must be one of
    the fleet's (a ConfigError, exit 2, otherwise)."""
    spec = component_spec(argv, SHELL, Controller, settings=settings)
    if spec.component.config.formation:
        robot = spec.options.robot if spec.options is not None else contract.DEFAULT_ROBOT
        spec.component.join_fleet(robot)
    return spec


def main(argv=None) -> int:
    return shell_main(SHELL.prog, argv, build)


if __name__ == "__main__":
    sys.exit(main())
