"""Geometry of the differential drive robot (thesis ch. 2 and 3.1).

Conventions
-----------
* Wheel order is (right, left). Angles in rad, lengths in m, wheel speeds in rad/s.
* Vectors put their two components FIRST and any batch axes after them: a point is an
  array of shape ``(2,)`` or ``(2, ...)``; ``theta`` has the batch shape ``(...)``.
  Matrices put the batch axes first: ``D(theta)`` has shape ``(..., 2, 2)``.
* The right wheel sits on the body's -y side (at ``-d/2``), so that a faster right wheel
  turns the robot counter-clockwise as M (eq. 2.2) says. The thesis's wheel-position
  formula (section 3.4) places it at ``+d/2``, which contradicts eq. 2.2; we follow eq. 2.2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from components.core.checks import check_numbers

__all__ = [
    "D",
    "D_dot",
    "D_inv",
    "M",
    "RobotParamError",
    "RobotParams",
    "drift",
    "p_dot",
    "point_a",
    "point_p",
    "wheel_positions",
    "wheel_speeds",
]


class RobotParamError(ValueError):
    """A robot parameter is out of range (e.g. ``h <= 0``, where D is singular)."""


@dataclass(frozen=True)
class RobotParams:
    """Robot geometry (thesis sections 3.4 and 4.3).

    Parameters
    ----------
    r : float
        Wheel radius [m], > 0.
    d : float
        Distance between the wheels [m], > 0.
    h : float
        Distance from point a (axle centre) to the controlled point p [m], > 0:
        ``det D(theta) = -2 a1 a2 h`` (eq. 3.6) vanishes at h = 0.
    """

    r: float = 0.05
    d: float = 0.272
    h: float = 0.1

    def __post_init__(self) -> None:
        check_numbers(self, ("r", "d", "h"), RobotParamError)

    @property
    def a1(self) -> float:
        """a1 = r/2 [m] (eq. 2.2)."""
        return self.r / 2.0

    @property
    def a2(self) -> float:
        """a2 = r/d [-] (eq. 2.2)."""
        return self.r / self.d


def _check_h(h: float) -> float:
    if not math.isfinite(h) or h <= 0:
        raise RobotParamError(f"h must be a finite number > 0, got {h!r}")
    return float(h)


def M(params: RobotParams) -> np.ndarray:
    """Wheel map [v_a, omega] = M [w_r, w_l] (eq. 2.2), shape (2, 2)."""
    a1, a2 = params.a1, params.a2
    # eq. 2.2: M = [[+a1, +a1], [+a2, -a2]]
    return np.array([[a1, a1], [a2, -a2]])


def D(theta, params: RobotParams) -> np.ndarray:
    """Decoupling matrix D(theta) = B(X) (eq. 3.6), shape ``theta.shape + (2, 2)``."""
    c, s = np.cos(theta), np.sin(theta)
    a1, ha2 = params.a1, params.h * params.a2
    # eq. 3.6
    row_x = np.stack([a1 * c - ha2 * s, a1 * c + ha2 * s], axis=-1)
    row_y = np.stack([a1 * s + ha2 * c, a1 * s - ha2 * c], axis=-1)
    return np.stack([row_x, row_y], axis=-2)


def D_inv(theta, params: RobotParams) -> np.ndarray:
    """Inverse of D(theta) (eq. 3.6, det D = -2 a1 a2 h), shape ``theta.shape + (2, 2)``."""
    c, s = np.cos(theta), np.sin(theta)
    a1, ha2 = params.a1, params.h * params.a2
    k = 1.0 / (2.0 * a1 * params.a2 * params.h)
    # adj(D) / det(D) with det(D) = -2 a1 a2 h
    row_r = np.stack([ha2 * c - a1 * s, a1 * c + ha2 * s], axis=-1)
    row_l = np.stack([a1 * s + ha2 * c, ha2 * s - a1 * c], axis=-1)
    return k * np.stack([row_r, row_l], axis=-2)


def D_dot(theta, theta_dot, params: RobotParams) -> np.ndarray:
    """Time derivative of D (text after eq. 4.2), shape ``broadcast(theta, theta_dot) + (2, 2)``."""
    theta, theta_dot = np.broadcast_arrays(np.asarray(theta, float), np.asarray(theta_dot, float))
    c, s = np.cos(theta), np.sin(theta)
    a1, ha2 = params.a1, params.h * params.a2
    row_x = np.stack([-a1 * s - ha2 * c, -a1 * s + ha2 * c], axis=-1)
    row_y = np.stack([a1 * c - ha2 * s, a1 * c + ha2 * s], axis=-1)
    return theta_dot[..., None, None] * np.stack([row_x, row_y], axis=-2)


def point_p(a, theta, h: float) -> np.ndarray:
    """Point p from point a (eq. 3.1): p = a + h [cos theta, sin theta]."""
    h = _check_h(h)
    a = np.asarray(a, float)
    # eq. 3.1 (np.array of the two same-shape components: np.stack's result, at a tenth of
    # its cost for the estimator's scalars)
    return np.array([a[0] + h * np.cos(theta), a[1] + h * np.sin(theta)])


def point_a(p, theta, h: float) -> np.ndarray:
    """Point a from point p (inverse of eq. 3.1): a = p - h [cos theta, sin theta]."""
    h = _check_h(h)
    p = np.asarray(p, float)
    return np.stack([p[0] - h * np.cos(theta), p[1] - h * np.sin(theta)])


def p_dot(a_dot, theta, theta_dot, h: float) -> np.ndarray:
    """Velocity of point p (eq. 3.2): p' = a' + h theta' [-sin theta, cos theta]."""
    h = _check_h(h)
    a_dot = np.asarray(a_dot, float)
    # eq. 3.2 (np.array as in point_p)
    return np.array(
        [a_dot[0] - h * theta_dot * np.sin(theta), a_dot[1] + h * theta_dot * np.cos(theta)]
    )


def wheel_speeds(p_dot_, theta, params: RobotParams) -> np.ndarray:
    """Wheel speeds [w_r, w_l] = D^-1(theta) p' (eq. 3.11 solved exactly), rad/s.

    Unlike eq. 4.2 (which takes v_a as a square root and so loses its sign) this keeps
    the sign of the forward speed. Shape ``(2, ...)``.
    """
    pd = np.asarray(p_dot_, float)
    c, s = np.cos(theta), np.sin(theta)
    # v_a = c x' + s y' ; omega = (-s x' + c y') / h  (eq. 3.23 with p' in place of p_d')
    v = c * pd[0] + s * pd[1]
    om = (c * pd[1] - s * pd[0]) / params.h
    # [w_r, w_l] = M^-1 [v_a, omega] (eq. 2.2)
    va, oa = v / params.a1, om / params.a2
    return np.stack([0.5 * (va + oa), 0.5 * (va - oa)])


def drift(p_dot_, theta, params: RobotParams, theta_dot=None) -> np.ndarray:
    """Known term f = D'(theta, theta') F (eq. 4.10), F = D^-1 p' exactly, m/s^2.

    ``theta_dot`` defaults to the rate implied by ``p_dot_`` (omega of D^-1 p').
    Shape ``(2, ...)``.
    """
    pd = np.asarray(p_dot_, float)
    c, s = np.cos(theta), np.sin(theta)
    h = params.h
    v = c * pd[0] + s * pd[1]
    om = (c * pd[1] - s * pd[0]) / h
    w = om if theta_dot is None else theta_dot
    # D'(theta, w) [w_r, w_l] = w [-s v - h c om, c v - h s om]
    return np.stack([w * (-s * v - h * c * om), w * (c * v - h * s * om)])


def wheel_positions(a, theta, d: float) -> tuple[np.ndarray, np.ndarray]:
    """Positions of the (right, left) wheel centres in the XY plane [m] (section 3.4).

    R(x_a, y_a, theta) applied to [0, -d/2] (right) and [0, +d/2] (left); see the
    module notes for the sign. Each has shape ``(2, ...)``.
    """
    a = np.asarray(a, float)
    c, s = np.cos(theta), np.sin(theta)
    half = 0.5 * d
    right = np.stack([a[0] + s * half, a[1] - c * half])
    left = np.stack([a[0] - s * half, a[1] + c * half])
    return right, left
