"""Reference trajectories p_d(t) with exact first and second derivatives (thesis ch. 3-4).

A trajectory is callable: ``traj(t) -> Reference(p, p_dot, p_ddot)``, each of shape ``(2,)``
for a scalar ``t`` [s] and ``(2, N)`` for ``t`` of shape ``(N,)`` (m, m/s, m/s^2).
Trajectories compose: ``a + b`` sums them, ``traj.offset(dx, dy)`` shifts one, and every
periodic trajectory takes a start time ``t0`` (its phase is zero at ``t = t0``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from components import contract

__all__ = [
    "Circle",
    "Lemniscate",
    "Line",
    "Polyline",
    "Reference",
    "Regulation",
    "Sum",
    "Trajectory",
    "TrajectoryError",
    "make_trajectory",
]


class TrajectoryError(ValueError):
    """Unknown trajectory name or bad trajectory parameter."""


class Reference(NamedTuple):
    """Desired output and its derivatives: p_d [m], p_d' [m/s], p_d'' [m/s^2]; arrays of
    shape (2, ...) from :meth:`Trajectory.__call__`, pairs of floats from
    :meth:`Trajectory.at`."""

    p: Any
    p_dot: Any
    p_ddot: Any


def _finite(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise TrajectoryError(f"{name} must be a finite number, got {value!r}")
    return float(value)


def _positive(name: str, value) -> float:
    value = _finite(name, value)
    if value <= 0:
        raise TrajectoryError(f"{name} must be > 0, got {value!r}")
    return value


class Trajectory:
    """Base class: subclasses implement ``_eval(t) -> (p, p_dot, p_ddot)`` on float arrays
    (pairs built with ``np.array([x, y])``, a tenth of ``np.stack``'s cost on one instant)."""

    name = "trajectory"

    def __call__(self, t) -> Reference:
        t = np.asarray(t, dtype=float)
        p, v, a = self._eval(t)
        if t.ndim == 0:  # one instant (a controller's step): fresh (2,) arrays, no broadcast
            return Reference(
                np.array(p, dtype=float), np.array(v, dtype=float), np.array(a, dtype=float)
            )
        shape = (2, *t.shape)
        return Reference(
            np.broadcast_to(p, shape).copy(),
            np.broadcast_to(v, shape).copy(),
            np.broadcast_to(a, shape).copy(),
        )

    def at(self, t: float) -> Reference:
        """p_d, p_d', p_d'' at one instant ``t`` [s] as pairs of floats (a controller's step):
        :meth:`__call__`'s numbers, without its arrays. Subclasses with a closed form write it
        in plain floats (``tests/core/test_trajectories.py`` holds them to ``__call__``)."""
        p, v, a = self(t)
        return Reference(
            (float(p[0]), float(p[1])), (float(v[0]), float(v[1])), (float(a[0]), float(a[1]))
        )

    def _eval(self, t: np.ndarray):  # pragma: no cover - abstract
        raise NotImplementedError

    def __add__(self, other: Trajectory) -> Trajectory:
        if not isinstance(other, Trajectory):
            return NotImplemented
        return Sum(self, other)

    def offset(self, dx: float = 0.0, dy: float = 0.0) -> Trajectory:
        """This trajectory shifted by the constant vector (dx, dy) [m]."""
        return Sum(self, Regulation(dx, dy))


@dataclass(frozen=True)
class Regulation(Trajectory):
    """Goal point (eq. 3.25): p_d = [b_x, b_y], p_d' = p_d'' = 0. Thesis: (0.7, -0.35) m."""

    bx: float = 0.7
    by: float = -0.35
    name = "regulation"

    def __post_init__(self) -> None:
        _finite("bx", self.bx)
        _finite("by", self.by)

    def _eval(self, t):
        z = np.zeros_like(t)
        # eq. 3.25
        return np.array([z + self.bx, z + self.by]), np.array([z, z]), np.array([z, z])


@dataclass(frozen=True)
class Line(Trajectory):
    """Straight line (eq. 3.27): p_d = m t + b. Thesis: m = (0.01, 0.01) m/s, b = (0.7, 0.7) m."""

    mx: float = 0.01
    my: float = 0.01
    bx: float = 0.7
    by: float = 0.7
    t0: float = 0.0
    name = "line"

    def __post_init__(self) -> None:
        for key in ("mx", "my", "bx", "by", "t0"):
            _finite(key, getattr(self, key))

    def _eval(self, t):
        tt = t - self.t0
        z = np.zeros_like(t)
        # eq. 3.27
        p = np.array([self.mx * tt + self.bx, self.my * tt + self.by])
        return p, np.array([z + self.mx, z + self.my]), np.array([z, z])


@dataclass(frozen=True)
class _Periodic(Trajectory):
    """A closed curve of size ``radius`` [m] about ``center`` [m], run once per ``period`` [s]
    from time ``t0`` [s]: the parameters (and their checks) of the circle and the figure-eight."""

    radius: float = 0.7
    period: float = 60.0
    center: tuple[float, float] = (0.0, 0.0)
    t0: float = 0.0

    def __post_init__(self) -> None:
        _positive("radius", self.radius)
        _positive("period", self.period)
        _finite("t0", self.t0)
        if len(self.center) != 2:
            raise TrajectoryError(f"center must be (x, y), got {self.center!r}")
        for value in self.center:
            _finite("center", value)


@dataclass(frozen=True)
class Circle(_Periodic):
    """Circle (eq. 3.50 / 4.34): p_d = c + R [cos wt, sin wt], w = 2 pi / T.

    Thesis: R = 0.7 m, centre (0, 0) m, T = 60 s.
    """

    name = "circle"

    def _eval(self, t):
        R, w = self.radius, 2.0 * math.pi / self.period
        c, s = np.cos(w * (t - self.t0)), np.sin(w * (t - self.t0))
        # eq. 4.34
        p = np.array([R * c + self.center[0], R * s + self.center[1]])
        v = np.array([-R * w * s, R * w * c])
        a = np.array([-R * w * w * c, -R * w * w * s])
        return p, v, a

    def at(self, t: float) -> Reference:
        R, w = self.radius, 2.0 * math.pi / self.period
        c, s = math.cos(w * (t - self.t0)), math.sin(w * (t - self.t0))
        # eq. 4.34, as _eval
        return Reference(
            (R * c + self.center[0], R * s + self.center[1]),
            (-R * w * s, R * w * c),
            (-R * w * w * c, -R * w * w * s),
        )


@dataclass(frozen=True)
class Lemniscate(_Periodic):
    """Figure-eight (eq. 3.55): x_d = R cos wt + h_c, y_d = 0.5 R sin 2wt + k_c.

    The thesis gives only the form (eq. 3.55, the STA experiment of section 3.5, figs.
    3.37-3.42), no values for R, w, h_c or k_c. The defaults R = 0.7 m, T = 60 s (w = 2 pi / T)
    and centre (0, 0) m are this project's choice: the thesis circle's (eq. 3.50).
    """

    name = "lemniscate"

    def _eval(self, t):
        R, w = self.radius, 2.0 * math.pi / self.period
        tt = t - self.t0
        c1, s1 = np.cos(w * tt), np.sin(w * tt)
        c2, s2 = np.cos(2 * w * tt), np.sin(2 * w * tt)
        # eq. 3.55 and its derivatives
        p = np.array([R * c1 + self.center[0], 0.5 * R * s2 + self.center[1]])
        v = np.array([-R * w * s1, R * w * c2])
        a = np.array([-R * w * w * c1, -2.0 * R * w * w * s2])
        return p, v, a

    def at(self, t: float) -> Reference:
        R, w = self.radius, 2.0 * math.pi / self.period
        tt = t - self.t0
        c1, s1 = math.cos(w * tt), math.sin(w * tt)
        c2, s2 = math.cos(2 * w * tt), math.sin(2 * w * tt)
        # eq. 3.55 and its derivatives, as _eval
        return Reference(
            (R * c1 + self.center[0], 0.5 * R * s2 + self.center[1]),
            (-R * w * s1, R * w * c2),
            (-R * w * w * c1, -2.0 * R * w * w * s2),
        )


@dataclass(frozen=True)
class Polyline(Trajectory):
    """Through the vertices ``(xs[i], ys[i])`` at constant ``speed`` [m/s], from the first at
    t = 0, holding the last: a planner's path timed by a speed (this project's reference for a
    ROS 2 ``nav_msgs/Path``; the thesis tracks closed forms only). p_d' is ``speed`` along the
    current segment (0 once the end is reached) and p_d'' is 0 (a corner is a step of p_d').
    """

    xs: tuple[float, ...]
    ys: tuple[float, ...]
    speed: float = 0.1
    name = "plan"

    def __post_init__(self) -> None:
        if len(self.xs) != len(self.ys) or not self.xs:
            raise TrajectoryError("a polyline needs as many x as y, and at least one vertex")
        for v in (*self.xs, *self.ys):
            _finite("vertex", v)
        _positive("speed", self.speed)

    @property
    def duration(self) -> float:
        """Time to the last vertex [s]."""
        return float(self._arc()[-1]) / self.speed

    def _arc(self) -> np.ndarray:
        seg = np.hypot(np.diff(self.xs), np.diff(self.ys))
        return np.concatenate([[0.0], np.cumsum(seg)])

    def _eval(self, t):
        xs, ys, arc = np.asarray(self.xs), np.asarray(self.ys), self._arc()
        s = np.clip(self.speed * t, 0.0, arc[-1])  # arc length reached at t
        p = np.array([np.interp(s, arc, xs), np.interp(s, arc, ys)])
        if len(xs) == 1:
            z = np.zeros_like(t)
            return p, np.array([z, z]), np.array([z, z])
        seg = np.hypot(np.diff(xs), np.diff(ys))
        ux = np.divide(np.diff(xs), seg, out=np.zeros_like(seg), where=seg > 0)
        uy = np.divide(np.diff(ys), seg, out=np.zeros_like(seg), where=seg > 0)
        i = np.clip(np.searchsorted(arc, s, side="right") - 1, 0, len(seg) - 1)
        moving = self.speed * t < arc[-1]
        v = np.array(
            [np.where(moving, self.speed * ux[i], 0.0), np.where(moving, self.speed * uy[i], 0.0)]
        )
        z = np.zeros_like(t)
        return p, v, np.array([z, z])


@dataclass(frozen=True)
class Sum(Trajectory):
    """Sum of two trajectories (positions and derivatives add)."""

    first: Trajectory
    second: Trajectory

    @property
    def name(self) -> str:  # type: ignore[override]
        return f"{self.first.name}+{self.second.name}"

    def _eval(self, t):
        pa, va, aa = self.first._eval(t)
        pb, vb, ab = self.second._eval(t)
        return pa + pb, va + vb, aa + ab


_FACTORIES = {"regulation": Regulation, "line": Line, "circle": Circle, "lemniscate": Lemniscate}

#: The contract's trajectory names (:data:`components.contract.TRAJECTORY_NAMES`); every one
#: has a factory here (tests/core/test_contract.py).
TRAJECTORY_NAMES = contract.TRAJECTORY_NAMES


def make_trajectory(name: str, **params) -> Trajectory:
    """Build a trajectory by name: regulation | line | circle | lemniscate.

    Keyword parameters are the fields of the class (e.g. ``radius``, ``period``, ``center``,
    ``t0``); an unknown name or keyword raises :class:`TrajectoryError`.
    """
    try:
        factory = _FACTORIES[name]
    except KeyError:
        raise TrajectoryError(
            f"unknown trajectory {name!r}; expected one of {', '.join(TRAJECTORY_NAMES)}"
        ) from None
    fields = set(factory.__dataclass_fields__)
    unknown = set(params) - fields
    if unknown:
        raise TrajectoryError(
            f"unknown parameter(s) {sorted(unknown)} for {name!r}; expected {sorted(fields)}"
        )
    if "center" in params:
        params["center"] = tuple(params["center"])
    return factory(**params)
