"""Controller parameters (``[controller]`` table of ``--config FILE``, overridden by flags).

Example TOML::

    [controller]
    law = "cta"
    trajectory = "circle"
    stale_ms = 150
    [controller.trajectory_params]
    radius = 0.7
    period = 60.0
    center = [0.0, 0.0]
    [controller.gains]          # fields of the law's gains, a number or [x, y]
    k1 = [3.0, 3.0]
    k2 = 2.5
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import Any, NamedTuple

from components.contract import CONTROLLER_LAWS, TELEOP
from components.core.consensus import ETA_MAX, ETA_MAX_CTA
from components.core.formation import D_S
from components.core.formation import TRAJECTORIES as FORMATION_TRAJECTORIES
from components.core.laws import make_law
from components.core.robot import RobotParams
from components.core.safety import V_MAX
from components.core.tracking import MotorParams, TrackingController
from components.core.trajectories import TRAJECTORY_NAMES, make_trajectory
from components.settings import (
    ConfigError,
    Flag,
    check,
    delay_ms,
    number_list,
    rate_hz,
    setting,
    span_ms,
)

RECOVERY = ("resume", "restart")


def _pair(text: str) -> list[float]:
    """``X,Y`` of a flag -> [x, y]."""
    return number_list(text, (2,), "X,Y")


def _gain(text: str) -> tuple[str, Any]:
    """``NAME=X`` or ``NAME=X,Y`` of ``--gain`` -> (name, x or [x, y])."""
    expected = "NAME=X or NAME=X,Y"
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
    vals = number_list(value, (1, 2), expected, shown=text)
    return name, vals[0] if len(vals) == 1 else vals


def _gain_tuples(gains: dict[str, Any]) -> dict[str, Any]:
    """Gain fields with each [x, y] list as the tuple the laws take."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in gains.items()}


class FormationTuning(NamedTuple):
    """What the formation law takes of the configuration (``formation_tuning``)."""

    gains: dict[str, Any]
    feedforward: float
    child_weight: float


#: The trajectory flags (defaults: the thesis values) and the trajectory fields they set.
TRAJECTORY_FLAGS = (
    Flag("--radius", ("radius",), float, metavar="X", help="circle/lemniscate radius R [m] (0.7)"),
    Flag("--period", ("period",), float, metavar="X", help="circle/lemniscate period T [s] (60)"),
    Flag("--center", ("center",), _pair, metavar="X,Y", help="circle/lemniscate centre [m]"),
    Flag("--goal", ("bx", "by"), _pair, metavar="X,Y", help="regulation goal b [m]"),
    Flag("--slope", ("mx", "my"), _pair, metavar="MX,MY", help="line slope m [m/s]"),
    Flag("--start", ("bx", "by"), _pair, metavar="BX,BY", help="line start b [m]"),
)


@dataclass(frozen=True)
class ControllerConfig:
    """Parameters of ``ddr-controller``; each field's declaration gives its flag, unit and help.

    Relative-degree-1 laws (sta, sgn, lin) command wheel speeds, relative-degree-2 laws (cta,
    twa, ber) voltages. ``emf`` and ``coulomb_v`` compensate the motors' back-EMF and friction
    at the measured wheel speeds (voltage laws; :class:`~components.core.tracking.MotorParams`);
    0, the default, is the thesis's loop, where the law rejects them as the disturbance of
    eq. 4.5. ``recovery``: what happens to the reference time when fresh estimates return
    after a stop: ``resume`` continues the reference from where it stopped (the reference
    time only runs while tracking); ``restart`` starts it again at 0; in both cases the law's
    integrators are reset, and the first tracking start is always at t = 0. ``predict_ms``:
    the law gets the pose predicted for t_capture + tau from the commands not yet acting and
    tracks p_d(t + tau) (:mod:`components.core.prediction`). ``actuator``: once its
    liveliness token has been seen, losing it stops tracking (the law would otherwise
    integrate the growing error of a robot that cannot move, and wind up); its return
    restarts tracking as after a stale estimate. ``law = "teleop"`` starts the controller in
    teleop (``cmd/vel`` -> wheel speeds; switched by ``cmd/mode``).
    """

    law: str = setting(
        "sta",
        help="control law; teleop: wheel speeds from cmd/vel (tracking then uses sta)",
        choices=tuple(CONTROLLER_LAWS),
        flag=True,
    )
    trajectory: str = setting(
        "circle", help="reference trajectory", choices=TRAJECTORY_NAMES, flag=True
    )
    trajectory_params: dict[str, Any] = setting(
        help="fields of the trajectory (radius, period, center, bx, by, ...)",
        default_factory=dict,
        flag=TRAJECTORY_FLAGS,
    )
    gains: dict[str, Any] = setting(
        help="gain fields of the law, each a number or [x, y]; missing ones take the defaults",
        default_factory=dict,
        flag=Flag(
            "--gain",
            parse=_gain,
            action="append",
            metavar="NAME=X[,Y]",
            help="law gain, e.g. k1=1.5 or k2=0.5,0.6 (repeatable; overrides --config)",
        ),
    )
    L: float | None = setting(
        None,
        help="disturbance constant for the gain scaling of sec. 4.2 (none: gains as given)",
        flag=Flag("--L", metavar="X"),
    )
    h: float = setting(0.1, help="point-p offset h", unit="m", flag=True)
    r: float = setting(0.05, help="wheel radius of the controller's model", unit="m")
    d: float = setting(0.272, help="wheel distance of the controller's model", unit="m")
    d_right: float = setting(187.0, help="right motor gain of eq. 4.5", unit="rad/s^2 per V")
    d_left: float = setting(187.0, help="left motor gain of eq. 4.5", unit="rad/s^2 per V")
    emf: float = setting(0.0, help="back-EMF compensation (voltage laws)", unit="V s/rad")
    coulomb_v: float = setting(0.0, help="friction compensation (voltage laws)", unit="V")
    stale_ms: float = span_ms(150.0, "stop after this long without a fresh estimate", flag=True)
    stop_rate_hz: float = rate_hz(20.0, "stop command rate", flag=True)
    recovery: str = setting(
        "resume",
        help="reference time after a stop: resume or restart at 0",
        choices=RECOVERY,
        flag=True,
    )
    first_dt_ms: float = span_ms(
        10.0, "time step given to the law on the first sample after a (re)start"
    )
    actuator: str = setting(
        "gateway",
        help="stop while this component's liveliness token is gone ('' disables)",
        flag=Flag("", metavar="COMPONENT"),
    )
    predict_ms: float = delay_ms(
        0.0,
        "capture-to-action delay compensated by prediction (0: off; wheel-speed laws)",
        flag=True,
    )

    teleop_timeout_ms: float = span_ms(
        500.0,
        "teleop: stop when no cmd/vel arrived for this long on the controller's own receive"
        " clock (ros2_controllers' diff_drive_controller cmd_vel_timeout)",
        flag=True,
    )
    teleop_rate_hz: float = rate_hz(
        50.0, "teleop: rate at which the last fresh command is repeated"
    )

    # formation mode (components/controller/formation.py)
    formation: str = setting(
        "",
        help="formation mode: a shape (line, wedge, hexagon, circle) or a formation file; "
        "'' tracks the trajectory alone",
        flag=Flag("", metavar="NAME|FILE"),
    )
    robots: int = setting(
        0, help="formation mode: the fleet's size N (robots r01..rNN)", minimum=0, flag=True
    )
    formation_trajectory: str = setting(
        "",
        help="formation mode: the centre's trajectory in place of the file's ('' keeps it)",
        choices=("", *FORMATION_TRAJECTORIES),
        flag=True,
    )
    epoch_ns: int = setting(
        0,
        help="the mission's time origin on the estimates' clock (ns); 0: the launcher's "
        "(ddr/<robot>/reference/epoch), else the first estimate",
        minimum=0,
        flag=True,
    )
    neighbour_stale_ms: float = span_ms(
        300.0, "formation mode: stop while a neighbour's estimate is older than this", flag=True
    )
    safety_peers: str = setting(
        "nearby",
        help="formation mode: the robots whose estimates the safety filter hears (nearby: "
        "those within 2 m, from the bridge's ddr/fleet/vision/poses)",
        choices=("nearby", "all", "neighbours"),
        flag=True,
    )
    feedforward: float = setting(
        0.5,
        help="formation mode: share of the neighbours' velocities fed forward",
        minimum=0,
        maximum=1,
    )
    pinning: float = setting(3.0, help="formation mode: a leader's pinning gain b_i", above=0)
    child_weight: float = setting(
        1.0,
        help="formation mode: the weight a_ij of a neighbour farther from the leaders than "
        "this robot (1: the undirected graph)",
        minimum=0,
        maximum=1,
    )
    neighbour_velocity_tau_ms: float = setting(
        1000.0,
        help="formation mode, the wheel-speed laws: time constant of the low-pass on the "
        "neighbours' velocities (0: none)",
        unit="ms",
        minimum=0,
    )
    moving_formation: dict[str, Any] = setting(
        help="formation mode with a moving centre (a trajectory other than static): "
        "child_weight, feedforward and gains (a table of the law's gain fields, over gains) "
        "in place of the others",
        default_factory=dict,
    )
    eta_max: float = setting(
        ETA_MAX,
        help="formation mode: the bound of the STA's integral (anti-windup)",
        unit="m/s",
        above=0,
    )
    eta_max_cta: float = setting(
        ETA_MAX_CTA,
        help="formation mode: the bound of the CTA's integral (anti-windup)",
        unit="m/s^2",
        above=0,
    )
    d_s: float = setting(
        D_S,
        help="formation mode: safety distance between points a",
        unit="m",
        minimum=0.34,
        flag=True,
    )
    safety_gamma: float = setting(
        4.0, help="formation mode: barrier rate gamma", unit="1/s", above=0
    )
    v_max: float = setting(
        V_MAX, help="formation mode: speed bound of point a", unit="m/s", above=0
    )

    def formation_tuning(self, trajectory: str) -> FormationTuning:
        """The formation law's gains, kappa and child weight for a centre on ``trajectory``:
        ``moving_formation``'s over the others when it moves."""
        over = self.moving_formation if trajectory != "static" else {}
        return FormationTuning(
            {**self.gains, **over.get("gains", {})},
            float(over.get("feedforward", self.feedforward)),
            float(over.get("child_weight", self.child_weight)),
        )

    @property
    def tracking_law(self) -> str:
        """The law used while tracking (``sta`` for a controller started in teleop)."""
        return "sta" if self.law == TELEOP.name else self.law

    def __post_init__(self) -> None:
        check(self, "controller")
        tracker = self.make_tracker()  # validates law, gains, trajectory and model
        if self.predict_ms > 0 and tracker.kind != "velocity":
            raise ConfigError(
                f"applies to the wheel-speed laws (sta, sgn, lin), not to {self.law!r} "
                "(a voltage does not fix the velocity)",
                key="predict_ms",
                where="controller",
            )
        if self.formation:
            if self.law == TELEOP.name:
                raise ConfigError(
                    "formation mode needs a tracking law (sta, sgn, lin, cta, twa, ber), "
                    f"not {self.law!r}",
                    key="law",
                    where="controller",
                )
            if self.robots < 1:
                raise ConfigError(
                    "must be >= 1 with a formation (--robots N)", key="robots", where="controller"
                )
            self._check_moving_formation()
        if (self.emf or self.coulomb_v) and tracker.kind != "voltage":
            raise ConfigError(
                f"emf and coulomb_v apply to the voltage laws (cta, twa, ber), not to {self.law!r}",
                where="controller",
            )

    def _check_moving_formation(self) -> None:
        """``moving_formation``: known keys, kappa and the weight in [0, 1], gains the law's."""
        where, key = "controller", "moving_formation"
        unknown = sorted(set(self.moving_formation) - {"child_weight", "feedforward", "gains"})
        if unknown:
            raise ConfigError(
                f"unknown key(s) {unknown} (expected child_weight, feedforward, gains)",
                key=key,
                where=where,
            )
        for name in ("child_weight", "feedforward"):
            value = self.moving_formation.get(name, 0.0)
            if not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0:
                raise ConfigError(
                    f"{name} must be a number in [0, 1], got {value!r}", key=key, where=where
                )
        gains = self.moving_formation.get("gains", {})
        try:
            if not isinstance(gains, dict):
                raise TypeError(f"gains must be a table of gain fields, got {gains!r}")
            make_law(self.tracking_law, L=self.L, **_gain_tuples({**self.gains, **gains}))
        except (ValueError, TypeError) as exc:
            raise ConfigError(str(exc), key=key, where=where) from None

    def make_tracker(self) -> TrackingController:
        """A fresh tracking controller for these parameters (ConfigError if they are bad)."""
        try:
            law = make_law(self.tracking_law, L=self.L, **_gain_tuples(self.gains))
            traj = make_trajectory(self.trajectory, **dict(self.trajectory_params))
            robot = RobotParams(r=self.r, d=self.d, h=self.h)
            motor = MotorParams(
                d_right=self.d_right, d_left=self.d_left, emf=self.emf, coulomb_v=self.coulomb_v
            )
            return TrackingController(law, traj, robot, motor)
        except (ValueError, TypeError) as exc:
            raise ConfigError(str(exc), where="controller") from None
