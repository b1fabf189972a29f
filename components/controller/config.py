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

from dataclasses import dataclass, field
from typing import Any

from components.contract import TELEOP
from components.core.laws import make_law
from components.core.robot import RobotParams
from components.core.tracking import MotorParams, TrackingController
from components.core.trajectories import make_trajectory
from components.shell import ConfigError, check_number

RECOVERY = ("resume", "restart")


@dataclass(frozen=True)
class ControllerConfig:
    """Parameters of ``ddr-controller``.

    Attributes
    ----------
    law : str
        sta | sgn | lin (relative degree 1 -> wheel speeds) or cta | twa | ber (relative
        degree 2 -> voltages).
    trajectory : str
        regulation | line | circle | lemniscate.
    trajectory_params : dict
        Fields of the trajectory (``radius``, ``period``, ``center``, ``bx``, ``by``, ...).
    gains : dict
        Gain fields of the law (each a number or ``[x, y]``); missing ones take the defaults.
    L : float or None
        Disturbance constant for the homogeneous gain scaling of section 4.2 (None: gains as
        given).
    h, r, d : float
        The controller's robot model: point-p offset, wheel radius, wheel distance [m].
    d_right, d_left : float
        Motor gains of eq. 4.5 [rad/s^2 per V] (voltage laws).
    emf, coulomb_v : float
        Compensation of the motors' back-EMF [V s/rad] and friction [V] at the measured wheel
        speeds (voltage laws; :class:`~components.core.tracking.MotorParams`). Default 0: the
        thesis's loop, where the law rejects them as the disturbance of eq. 4.5.
    stale_ms : float
        No fresh estimate for this long -> stop commands (right = left = 0). Default 150 ms.
    stop_rate_hz : float
        Rate of the stop commands while stopped. Default 20 Hz.
    recovery : str
        What happens to the reference time when fresh estimates return after a stop:
        ``resume`` (default) continues the reference from where it stopped (the reference
        time only runs while tracking); ``restart`` starts it again at 0. In both cases the
        law's integrators are reset. The first tracking start is always at t = 0.
    first_dt_ms : float
        Time step given to the law on the first sample after a (re)start [ms].
    predict_ms : float
        Capture-to-action delay tau compensated by prediction [ms], 0 (default, the thesis's
        controller) to 1000; wheel-speed laws only. The law gets the pose predicted for
        t_capture + tau from the commands not yet acting and tracks p_d(t + tau)
        (:mod:`components.core.prediction`).
    teleop_timeout_ms : float
        Teleop (``law = "teleop"`` or ``cmd/mode``): no ``cmd/vel`` for this long on the
        controller's own receive clock -> stop commands. Default 500 ms (ros2_controllers'
        ``diff_drive_controller`` ``cmd_vel_timeout``).
    teleop_rate_hz : float
        Rate at which teleop repeats the last fresh command. Default 50 Hz.
    actuator : str
        Bus component that drives the wheels (default ``gateway``; empty: not watched). Once
        its liveliness token has been seen, losing it stops tracking (the law would otherwise
        integrate the growing error of a robot that cannot move, and wind up); its return
        restarts tracking as after a stale estimate (integrators reset, ``recovery``).
    """

    law: str = "sta"  # or "teleop": start in teleop; tracking then uses sta
    trajectory: str = "circle"
    trajectory_params: dict[str, Any] = field(default_factory=dict)
    gains: dict[str, Any] = field(default_factory=dict)
    L: float | None = None
    h: float = 0.1
    r: float = 0.05
    d: float = 0.272
    d_right: float = 187.0
    d_left: float = 187.0
    emf: float = 0.0
    coulomb_v: float = 0.0
    stale_ms: float = 150.0
    stop_rate_hz: float = 20.0
    recovery: str = "resume"
    first_dt_ms: float = 10.0
    actuator: str = "gateway"
    predict_ms: float = 0.0
    teleop_timeout_ms: float = 500.0
    teleop_rate_hz: float = 50.0

    @property
    def tracking_law(self) -> str:
        """The law used while tracking (``sta`` for a controller started in teleop)."""
        return "sta" if self.law == TELEOP.name else self.law

    def __post_init__(self) -> None:
        for name in (
            "stale_ms",
            "stop_rate_hz",
            "first_dt_ms",
            "teleop_timeout_ms",
            "teleop_rate_hz",
        ):
            check_number("controller", name, getattr(self, name), positive=True)
        check_number("controller", "predict_ms", self.predict_ms, minimum=0.0, maximum=1000.0)
        if self.recovery not in RECOVERY:
            raise ConfigError(
                f"controller.recovery must be one of {RECOVERY}, got {self.recovery!r}"
            )
        if not isinstance(self.actuator, str):
            raise ConfigError(
                f"controller.actuator must be a component name, got {self.actuator!r}"
            )
        for name in ("trajectory_params", "gains"):
            if not isinstance(getattr(self, name), dict):
                raise ConfigError(f"controller.{name} must be a table, got {getattr(self, name)!r}")
        tracker = self.make_tracker()  # validates law, gains, trajectory and model
        if self.predict_ms > 0 and tracker.kind != "velocity":
            raise ConfigError(
                f"controller.predict_ms applies to the wheel-speed laws (sta, sgn, lin), "
                f"not to {self.law!r} (a voltage does not fix the velocity)"
            )
        if (self.emf or self.coulomb_v) and tracker.kind != "voltage":
            raise ConfigError(
                f"controller.emf and coulomb_v apply to the voltage laws (cta, twa, ber), "
                f"not to {self.law!r}"
            )

    def make_tracker(self) -> TrackingController:
        """A fresh tracking controller for these parameters (ConfigError if they are bad)."""
        try:
            gains = {k: tuple(v) if isinstance(v, list) else v for k, v in self.gains.items()}
            law = make_law(self.tracking_law, L=self.L, **gains)
            traj = make_trajectory(self.trajectory, **dict(self.trajectory_params))
            robot = RobotParams(r=self.r, d=self.d, h=self.h)
            motor = MotorParams(
                d_right=self.d_right, d_left=self.d_left, emf=self.emf, coulomb_v=self.coulomb_v
            )
            return TrackingController(law, traj, robot, motor)
        except (ValueError, TypeError) as exc:
            raise ConfigError(f"controller: {exc}") from None
