"""Trajectory-tracking controller: law + reference + robot model (eq. 3.15, 4.16-4.17).

This is the code the live controller runs at each sample, and the simulator
(:mod:`components.core.simulate`) calls the same transform functions and the same law.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from components.core.checks import check_numbers
from components.core.laws import Law
from components.core.robot import RobotParams
from components.core.trajectories import Reference, Trajectory

__all__ = [
    "Command",
    "MotorParams",
    "TrackingController",
    "TrackingError",
    "velocity_transform",
    "voltage_transform",
]


class TrackingError(ValueError):
    """Bad input to the tracking controller (missing velocity, non-finite value, ...)."""


@dataclass(frozen=True)
class MotorParams:
    """Motor gains d_m = K_m / (J_m R_m) > 0 [rad/s^2 per V] of eq. 4.5, per wheel.

    Defaults from the identified EMG30 constants referred to the output shaft
    (K = 0.486 N m/A, J = 3.65e-4 kg m^2, R = 7.10 ohm): d = 0.486 / (3.65e-4 * 7.10) = 187.

    ``emf`` [V s/rad] and ``coulomb_v`` [V] compensate the known part of the motor's
    disturbance Delta_m = b_m phi_m(t, omega) of eq. 4.5: the back-EMF and the voltage that
    holds the friction, ``emf w + coulomb_v sign(w)`` added to each motor's voltage at the
    wheel speed w that moves p along the reference, D^-1(theta) p_d' (a feedforward, this
    project's addition: the measured speed would close a positive feedback around the motor's
    own damping through the camera's delay; the thesis leaves all of Delta_m to the law, which
    the defaults 0 keep). Without it the laws without an integrator (TWA, BER) must
    out-gain about 1.3 V at the circle's wheel speeds (our measurement on the emulated EMG30s).
    """

    d_right: float = 187.0
    d_left: float = 187.0
    emf: float = 0.0
    coulomb_v: float = 0.0

    def __post_init__(self) -> None:
        check_numbers(self, ("d_right", "d_left"), TrackingError)
        check_numbers(self, ("emf", "coulomb_v"), TrackingError, ">= 0", lambda v: v >= 0)

    def compensate(self, right, left, wr, wl):
        """The voltages (right, left) with ``emf w + coulomb_v sign(w)`` added at the wheel
        speeds ``wr``, ``wl`` [rad/s] (class doc)."""
        if self.emf or self.coulomb_v:
            right += self.emf * wr + self.coulomb_v * ((wr > 0) - (wr < 0))
            left += self.emf * wl + self.coulomb_v * ((wl > 0) - (wl < 0))
        return right, left


@dataclass(frozen=True)
class Command:
    """One controller output.

    kind is "velocity" (right/left wheel speeds [rad/s]) or "voltage" (motor volts [V]);
    e1 = p - p_d [m], e2 = p' - p_d' [m/s] (None for relative degree 1), nu the law output.
    """

    kind: str
    right: float
    left: float
    e1: np.ndarray
    e2: np.ndarray | None
    reference: Reference
    nu: np.ndarray


def velocity_transform(qx, qy, c, s, a1, a2, h):
    """Wheel speeds u = D^-1(theta) q with q = nu + p_d' (eq. 3.15); c, s = cos, sin theta.

    Works on floats and arrays. Returns (w_right, w_left) [rad/s].
    """
    # D^-1 q = M^-1 [c qx + s qy, (-s qx + c qy)/h] (eq. 3.6 inverted)
    v = (c * qx + s * qy) / a1
    om = (c * qy - s * qx) / (h * a2)
    return 0.5 * (v + om), 0.5 * (v - om)


def voltage_transform(nux, nuy, pddx, pddy, pdot_x, pdot_y, c, s, theta_dot, a1, a2, h, dr, dl):
    """Voltages V = D_m^-1 D^-1 (-f + nu + p_d'') (eq. 4.16-4.17), f = D' D^-1 p' (eq. 4.10).

    Works on floats and arrays. Returns (V_right, V_left) [V].
    """
    # F = D^-1 p' expressed as forward speed v and rate om of point a (exact, not eq. 4.2)
    v = c * pdot_x + s * pdot_y
    om = (c * pdot_y - s * pdot_x) / h
    # f = D'(theta, theta') F = theta' [-s v - h c om, c v - h s om]
    fx = theta_dot * (-s * v - h * c * om)
    fy = theta_dot * (c * v - h * s * om)
    # eq. 4.17: u = -f + nu + p_d''
    qx, qy = nux + pddx - fx, nuy + pddy - fy
    # eq. 4.16: V = D_m^-1 D^-1 u (D^-1 as in velocity_transform)
    va = (c * qx + s * qy) / a1
    oa = (c * qy - s * qx) / (h * a2)
    return 0.5 * (va + oa) / dr, 0.5 * (va - oa) / dl


def _vec(name: str, value) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise TrackingError(f"{name} must be 2 finite numbers, got {value!r}")
    return arr


def _num(name: str, value) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise TrackingError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(value):
        raise TrackingError(f"{name} must be finite, got {value!r}")
    return value


class TrackingController:
    """Law + trajectory + robot model: one command per sample.

    Parameters
    ----------
    law : Law
        A relative-degree-1 law gives wheel-speed commands (eq. 3.15), a relative-degree-2
        law gives voltage commands (eq. 4.16-4.17).
    trajectory : Trajectory
        Reference p_d(t); t is the time since tracking started [s].
    robot : RobotParams, optional
        Geometry used by the controller's model (defaults to the thesis robot).
    motor : MotorParams, optional
        Motor gains d_m for the voltage case (defaults to :class:`MotorParams`).
    """

    def __init__(
        self,
        law: Law,
        trajectory: Trajectory,
        robot: RobotParams | None = None,
        motor: MotorParams | None = None,
    ) -> None:
        if not isinstance(law, Law):
            raise TrackingError(f"law must be a Law, got {law!r}")
        self.law = law
        self.trajectory = trajectory
        self.robot = RobotParams() if robot is None else robot
        self.motor = MotorParams() if motor is None else motor
        self.kind = "velocity" if law.relative_degree == 1 else "voltage"

    def reset(self) -> None:
        """Restart the law's integrators (the caller restarts its time origin)."""
        self.law.reset()

    def update(self, t, dt, p, theta, p_dot=None, theta_dot=None) -> Command:
        """Command for time t [s] (since tracking started), sample step dt [s].

        ``p`` [m] and ``theta`` [rad] are the measured point p and heading; the voltage
        case also needs ``p_dot`` [m/s] (``theta_dot`` [rad/s] defaults to the rate that
        ``p_dot`` implies, eq. 3.23). :meth:`step` in arrays.
        """
        px, py = _vec("p", p)
        vx = vy = None
        if p_dot is not None:
            vx, vy = _vec("p_dot", p_dot)
        right, left, e1, e2, ref, nu = self.step(
            t, dt, float(px), float(py), theta, vx, vy, theta_dot
        )
        return Command(
            kind=self.kind,
            right=right,
            left=left,
            e1=np.array(e1),
            e2=None if e2 is None else np.array(e2),
            reference=Reference(*(np.array(v) for v in ref)),
            nu=np.array(nu),
        )

    def step(self, t, dt, px: float, py: float, theta, vx=None, vy=None, theta_dot=None):
        """:meth:`update` in plain floats, the controller's per-frame form: (right, left, e1,
        e2 or None, (p_d, p_d', p_d''), nu), each vector a pair of floats."""
        t, dt, theta = _num("t", t), _num("dt", dt), _num("theta", theta)
        if dt <= 0:
            raise TrackingError(f"dt must be > 0, got {dt!r}")
        px, py = _num("p", px), _num("p", py)
        ref = (pd, pd_dot, pd_ddot) = self.trajectory.at(t)
        r = self.robot
        c, s = math.cos(theta), math.sin(theta)
        # eq. 3.13: e1 = p - p_d
        ex, ey = px - pd[0], py - pd[1]
        if self.kind == "velocity":
            nux, nuy = self.law.step(dt, ex, ey)
            # eq. 3.15: u = D^-1 (nu + p_d')
            right, left = velocity_transform(
                nux + pd_dot[0], nuy + pd_dot[1], c, s, r.a1, r.a2, r.h
            )
            e2 = None
        else:
            if vx is None or vy is None:
                raise TrackingError(f"law {self.law.name} (relative degree 2) needs p_dot")
            vx, vy = _num("p_dot", vx), _num("p_dot", vy)
            if theta_dot is None:
                theta_dot = (c * vy - s * vx) / r.h
            theta_dot = _num("theta_dot", theta_dot)
            # eq. 4.14: e2 = p' - p_d'
            e2 = (vx - pd_dot[0], vy - pd_dot[1])
            nux, nuy = self.law.step(dt, ex, ey, e2[0], e2[1])
            right, left = voltage_transform(
                nux,
                nuy,
                pd_ddot[0],
                pd_ddot[1],
                vx,
                vy,
                c,
                s,
                theta_dot,
                r.a1,
                r.a2,
                r.h,
                self.motor.d_right,
                self.motor.d_left,
            )
            m = self.motor
            if m.emf or m.coulomb_v:
                # the wheel speeds that move p along the reference: D^-1(theta) p_d' (eq. 3.15)
                wr, wl = velocity_transform(pd_dot[0], pd_dot[1], c, s, r.a1, r.a2, r.h)
                right, left = m.compensate(right, left, wr, wl)
        return float(right), float(left), (ex, ey), e2, ref, (float(nux), float(nuy))
