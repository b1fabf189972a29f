"""Safety between robots, per robot: a barrier filter on the commanded velocity of point p.

The bodies are discs around points a (:data:`~components.core.formation.BODY_RADIUS_M`), so
the constraints are on points a, while the law commands point p. Point p is h ahead of a
(eq. 3.1), and a robot commanded q = p' moves point a along its heading only (eq. 3.2 with
a' = v [cos theta, sin theta], v = e . q, e = [cos theta, sin theta]): the lateral part of q,
n . q = h omega (n = [-sin theta, cos theta]), turns the body about point a without moving
it. So each constraint bounds the forward speed v alone, and v = 0 (turning in place) is
always safe: the filter is a closed form, an interval for v, with no QP to solve.

For each other robot j within :attr:`SafetyParams.radius`, with Delta = a_i - a_j and the
barrier h_ij = |Delta|^2 - D_s^2 (Wang, Ames and Egerstedt 2017, "Safety barrier
certificates for collisions-free multirobot systems", the condition
h_ij' >= -gamma h_ij split reciprocally: each robot takes half, so it needs only where the
other is, not the other's command):

    2 Delta . a_i' >= -(gamma / 2) h_ij   i.e.   (Delta . e) v >= -(gamma / 4) h_ij,

less Delta . d for a measured drift d of point a across the heading (a' = v e + d).

For each wall, with the clearance s = (distance of point a to the wall) - body radius -
:attr:`SafetyParams.wall_gap` (the robot takes all of it): -(e . n_w) v >= -gamma s
(n_w the wall's inward normal, written here per axis). And |v| <= :attr:`SafetyParams.v_max`.

Deadlocks (two robots head-on, or a robot pressed against a pair): when another robot's
constraint cuts the forward speed, the filter turns the robot right, adding
-turn_gain |v_nominal - v| to the lateral part of q (a right-hand rule, this project's
choice: both robots of a head-on pair turn right and pass each other left to left; the
perturbation is deterministic, so a run is the same every time). A robot pressed between
two others on both sides gets tangents that cancel: when other robots have cut its speed for
:attr:`SafetyParams.stuck_s` without a break, it passes every robot on the other side for
:attr:`SafetyParams.detour_s` (this project's choice, the filter's only state; on the
emulated stack the right-hand rule alone left seeds 2 and 5 of the hexagon boxed in at the
centre, one robot between a robot already at its place and a third).

The voltage laws (CTA, TWA, BER: relative degree 2, eq. 4.16-4.17) command the acceleration
of point p, not its velocity. :meth:`SafetyFilter.accelerate` filters them through the same
barriers (this project's choice, a cascade rather than a second-order barrier): the velocity
the law's acceleration would reach within a horizon T, q = p' + T p'', goes through
:meth:`SafetyFilter.filter`; when the filter changes it, the acceleration becomes the one that
reaches the safe velocity in T, (q_safe - p') / T, and otherwise it is the law's.

D_s and the camera's latency: see :data:`components.core.formation.D_S` (0.40 m = 0.34 m of
contact + 2 v_max x 83 ms). The controller also moves each neighbour's point a forward to its
own estimate's capture time with the neighbour's velocity (all capture stamps come from the
one vision bridge), so what is left is its own latency to the command.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from components.core.formation import ARENA, BODY_RADIUS_M, D_S

__all__ = [
    "ACCEL_HORIZON_S",
    "V_MAX",
    "SafeAcceleration",
    "SafeCommand",
    "SafetyFilter",
    "SafetyParams",
]

#: Speed bound of point a [m/s] (this project's choice: about a third of the EMG30s' 0.89 m/s
#: at the wheel, 170 rpm x 0.05 m; the formation's transients need less).
V_MAX = 0.3


#: The horizon T of the voltage laws' cascade [s] (module doc; this project's choice: three
#: camera frames, the time the MD25 and the EMG30s take to change a wheel's speed by a few
#: rad/s at the emulated robot's voltages).
ACCEL_HORIZON_S = 0.1


@dataclass(frozen=True)
class SafetyParams:
    """The barrier filter's parameters (module doc); lengths in m, rates in 1/s."""

    d_s: float = D_S
    gamma: float = 4.0
    v_max: float = V_MAX
    radius: float = 1.5
    zone: float = 0.3
    head_on: float = 0.2
    wall_gap: float = 0.05
    arena: tuple[float, float] = ARENA
    stuck_s: float = 3.0
    detour_s: float = 3.0

    def __post_init__(self) -> None:
        for name in ("d_s", "gamma", "v_max", "radius", "zone", "stuck_s", "detour_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"SafetyParams.{name} must be a finite number > 0, got {value!r}")
        if not (math.isfinite(self.wall_gap) and self.wall_gap >= 0):
            raise ValueError(f"SafetyParams.wall_gap must be >= 0, got {self.wall_gap!r}")


@dataclass(frozen=True)
class SafeCommand:
    """The filtered velocity of point p ``q`` [m/s] and what the filter did.

    ``v_nominal``, ``v``: the forward speed asked and allowed; ``blocked_by``: the robots whose
    constraint bounded v (their indices as given), ``wall``: a wall bounded it; ``closest``:
    the smallest distance to another point a seen [m] (inf without any).
    """

    q: np.ndarray
    v_nominal: float
    v: float
    blocked_by: tuple[int, ...]
    wall: bool
    closest: float

    @property
    def active(self) -> bool:
        return bool(self.blocked_by) or self.wall or self.v != self.v_nominal


@dataclass(frozen=True)
class SafeAcceleration:
    """The filtered acceleration of point p ``acc`` [m/s^2]; ``overridden``: the barriers
    replaced the law's; ``command``: the velocity filter's verdict on q = p' + T p''."""

    acc: np.ndarray
    overridden: bool
    command: SafeCommand


class SafetyFilter:
    """One robot's barrier filter (module doc); ``h`` is its point-p offset [m]."""

    def __init__(self, params: SafetyParams | None = None, h: float = 0.1) -> None:
        self.params = SafetyParams() if params is None else params
        self.h = float(h)
        self.reset()

    def reset(self) -> None:
        """Forget the time blocked and any detour."""
        self.blocked_s = 0.0  # how long other robots have cut the speed, without a break
        self.detour_left_s = 0.0  # time left on the other side (0: the right-hand rule)
        self.detours = 0  # detours begun

    def _pass_side(self, dt: float, blocked: bool) -> None:
        """The deadlock rule's clock: blocked for ``stuck_s`` -> ``detour_s`` on the other side."""
        P = self.params
        if self.detour_left_s > 0:
            self.detour_left_s = max(self.detour_left_s - dt, 0.0)
            return
        self.blocked_s = self.blocked_s + dt if blocked else 0.0
        if self.blocked_s >= P.stuck_s:
            self.blocked_s = 0.0
            self.detour_left_s = P.detour_s
            self.detours += 1

    def filter(
        self, a, theta: float, q, others: Iterable[tuple[int, object]], a_dot=None, dt=0.0
    ) -> SafeCommand:
        """Filter the commanded point-p velocity ``q`` of a robot at point ``a``, heading
        ``theta``, among ``others``: (index, point a [x, y]) of the robots it knows of.
        ``a_dot``: point a's measured velocity; its part across the heading (a drift: a
        slope, a slipping wheel, which no wheel command moves) enters the barriers. ``dt``
        [s]: the time since the last call, the deadlock rule's clock (module doc; 0: none)."""
        P = self.params
        detour = self.detour_left_s > 0
        c, s = math.cos(theta), math.sin(theta)
        # the drift across the heading, d = (n . a') n, n = (-s, c)
        lat = 0.0 if a_dot is None else -s * float(a_dot[0]) + c * float(a_dot[1])
        dx_drift, dy_drift = -s * lat, c * lat
        qx, qy = float(q[0]), float(q[1])
        ax, ay = float(a[0]), float(a[1])
        near = []
        for j, aj in others:
            dx, dy = ax - float(aj[0]), ay - float(aj[1])
            dist2 = dx * dx + dy * dy
            if dist2 <= P.radius * P.radius:
                near.append((dist2, j, dx, dy))
        near.sort()
        # right-hand rule: the part of q towards a close robot turns to the right tangent
        for dist2, _, dx, dy in near:
            dist = math.sqrt(dist2)
            weight = (P.d_s + P.zone - dist) / P.zone
            if weight <= 0:
                break
            ux, uy = -dx / dist, -dy / dist  # towards the other robot
            toward = qx * ux + qy * uy
            if toward > 0:
                weight = min(weight, 1.0)
                # the tangent on q's side of the other robot; nearly head-on, the right one
                tx, ty = uy, -ux  # u turned by -90 degrees: the right tangent
                if qx * tx + qy * ty < -P.head_on * toward:
                    tx, ty = -tx, -ty
                if detour:  # the deadlock rule: the other side
                    tx, ty = -tx, -ty
                # q += w (q . u)(t - u)
                qx += weight * toward * (tx - ux)
                qy += weight * toward * (ty - uy)
        v_nom = c * qx + s * qy  # e . q: the speed of point a
        lateral = -s * qx + c * qy  # n . q = h omega
        lo, hi = -P.v_max, P.v_max
        lo_r, hi_r = -math.inf, math.inf  # the bounds the other robots set
        blockers: list[int] = []
        closest = math.sqrt(near[0][0]) if near else math.inf
        d2 = P.d_s * P.d_s
        for dist2, j, dx, dy in near:
            proj = dx * c + dy * s  # Delta . e
            # (Delta . e) v >= -(gamma / 4) h_ij
            # ... with the drift: (Delta . e) v >= -(gamma / 4) h_ij - Delta . d
            bound = -0.25 * P.gamma * (dist2 - d2) - (dx * dx_drift + dy * dy_drift)
            if proj > 1e-9:
                low = bound / proj
                if low > lo_r:
                    lo_r = low
                if low > v_nom:
                    blockers.append(j)
            elif proj < -1e-9:
                high = bound / proj
                if high < hi_r:
                    hi_r = high
                if high < v_nom:
                    blockers.append(j)
        lo, hi = max(lo, lo_r), min(hi, hi_r)
        # walls: -(e . n_w) v >= -gamma s per wall, point a's clearance s to it
        half_w, half_h = P.arena[0] / 2, P.arena[1] / 2
        keep = BODY_RADIUS_M + P.wall_gap
        wall = False
        for clearance, e_out in (
            (half_w - keep - ax, c),
            (half_w - keep + ax, -c),
            (half_h - keep - ay, s),
            (half_h - keep + ay, -s),
        ):
            if e_out > 1e-9:  # heading towards this wall: v e_out <= gamma clearance
                limit = P.gamma * clearance / e_out
                if limit < hi:
                    hi = limit
                    wall = wall or limit < v_nom
            elif e_out < -1e-9:
                limit = P.gamma * clearance / e_out
                if limit > lo:
                    lo = limit
                    wall = wall or limit > v_nom
        v = 0.0 if lo > hi else min(max(v_nom, lo), hi)  # infeasible: turn in place
        out = np.array([c * v - s * lateral, s * v + c * lateral])
        if dt > 0:
            self._pass_side(dt, bool(blockers))
        return SafeCommand(out, v_nom, v, tuple(blockers), wall, closest)

    def accelerate(
        self,
        a,
        theta: float,
        p_dot,
        acc,
        others: Iterable[tuple[int, object]],
        a_dot=None,
        dt=0.0,
        horizon: float = ACCEL_HORIZON_S,
    ) -> SafeAcceleration:
        """Filter the commanded acceleration ``acc`` of point p, moving at ``p_dot``, through
        the velocity barriers (module doc: the voltage laws' cascade, horizon T)."""
        p_dot = np.asarray(p_dot, dtype=float)
        acc = np.asarray(acc, dtype=float)
        reach = p_dot + horizon * acc
        safe = self.filter(a, theta, reach, others, a_dot, dt)
        if np.allclose(safe.q, reach, rtol=0.0, atol=1e-9):
            return SafeAcceleration(acc, False, safe)
        return SafeAcceleration((safe.q - p_dot) / horizon, True, safe)
