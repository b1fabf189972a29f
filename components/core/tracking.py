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
    value = float(value)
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
        ``p_dot`` implies, eq. 3.23).
        """
        t, dt, theta = _num("t", t), _num("dt", dt), _num("theta", theta)
        if dt <= 0:
            raise TrackingError(f"dt must be > 0, got {dt!r}")
        p = _vec("p", p)
        ref = self.trajectory(t)
        r = self.robot
        c, s = math.cos(theta), math.sin(theta)
        # eq. 3.13: e1 = p - p_d
        e1 = p - ref.p
        if self.kind == "velocity":
            nux, nuy = self.law.step(dt, float(e1[0]), float(e1[1]))
            # eq. 3.15: u = D^-1 (nu + p_d')
            right, left = velocity_transform(
                nux + ref.p_dot[0], nuy + ref.p_dot[1], c, s, r.a1, r.a2, r.h
            )
            e2 = None
        else:
            if p_dot is None:
                raise TrackingError(f"law {self.law.name} (relative degree 2) needs p_dot")
            p_dot = _vec("p_dot", p_dot)
            if theta_dot is None:
                theta_dot = (c * p_dot[1] - s * p_dot[0]) / r.h
            theta_dot = _num("theta_dot", theta_dot)
            # eq. 4.14: e2 = p' - p_d'
            e2 = p_dot - ref.p_dot
            nux, nuy = self.law.step(dt, float(e1[0]), float(e1[1]), float(e2[0]), float(e2[1]))
            right, left = voltage_transform(
                nux,
                nuy,
                ref.p_ddot[0],
                ref.p_ddot[1],
                p_dot[0],
                p_dot[1],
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
                wr, wl = velocity_transform(
                    float(ref.p_dot[0]), float(ref.p_dot[1]), c, s, r.a1, r.a2, r.h
                )
                right, left = m.compensate(right, left, wr, wl)
        return Command(
            kind=self.kind,
            right=float(right),
            left=float(left),
            e1=e1,
            e2=e2,
            reference=ref,
            nu=np.array([float(nux), float(nuy)]),
        )
