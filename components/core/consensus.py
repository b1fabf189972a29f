"""Formation control of point p over a graph (thesis section 5.3), with the thesis's laws.

Point p of each robot is a holonomic integrator, p' = D(theta) u (eq. 3.5), so the
displacement-based formation error of point masses applies to each robot i:

    e_i = sum_j a_ij ((p_i - p_j) - (c_i - c_j)) + b_i (p_i - p_d - c_i)

(a_ij the graph's adjacency, c_i the offsets, p_d the centre's reference, b_i the pinning
gain: 0 for a follower, :data:`PINNING` = 3 for a leader, this project's choice: with b_i = 1
a leader with three neighbours answers the reference with a quarter of its weight, and the
whole formation's centre swung about p_d for tens of seconds in the offline runs of
:mod:`components.core.fleet_sim`; b_i = 3 gives it half). Divided by its weight
w_i = sum_j a_ij + b_i it is ``p_i - r_i``: the distance of p_i from the point its neighbours
(and, for a leader, the reference) imply,

    r_i = (sum_j a_ij (p_j + c_i - c_j) + b_i (p_d + c_i)) / w_i,

and r_i' = (kappa sum_j a_ij p_j' + b_i p_d') / w_i (kappa below). So each robot tracks r_i
exactly as the single robot tracks p_d (:mod:`components.core.tracking`): e1 = p_i - r_i =
e_i / w_i takes the place of the tracking error, the law (STA, eq. 3.17; LIN, eq. 3.48; any of
:mod:`components.core.laws`) gives nu, and the wheel speeds are u = D^-1(theta) (nu + r_i')
(eq. 3.15), or the voltages of eq. 4.16-4.17 with r_i'' = b_i p_d'' / w_i (the neighbours'
accelerations are not measured; they are part of the disturbance the law rejects).

The neighbours' velocities enter r_i' scaled by ``feedforward`` (kappa, this project's
choice, 0.5 by default): with kappa = 1 every robot feeds back the others' measured velocity,
and a common velocity of a leaderless fleet (an eigenvalue 1 of the graph's averaging
matrix), or an alternating one on a bipartite graph (eigenvalue -1), would never decay. With
kappa < 1 both decay; the rest of the neighbours' velocity, (1 - kappa) sum_j a_ij p_j' / w_i,
is a bounded disturbance with a bounded derivative, the kind the STA's integral term rejects
(eq. 3.17).

With leaders, a_ij of a neighbour j farther from the leaders than i (more edges to the nearest
one, :func:`leader_hops`) is ``child_weight`` (this project's choice; 1 by default, the
undirected graph). At 0 each robot follows only its neighbours nearer a leader and a leader
the reference alone: the graph becomes a tree of followers, no velocity loop closes through
it, so kappa = 1 is safe there, and a follower's lag no longer pulls back the robot it
follows. With kappa = 1 on the undirected graph the four-robot wedge's chain (robots 1 and 3,
each feeding the other's velocity forward) decayed for 50 s on the emulated stack.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from components.core.formation import Formation
from components.core.laws import Law
from components.core.robot import RobotParams
from components.core.tracking import MotorParams, velocity_transform, voltage_transform
from components.core.trajectories import Reference

__all__ = [
    "ETA_MAX_CTA",
    "FEEDFORWARD",
    "GOVERNOR_SPEED",
    "FormationLaw",
    "FormationStep",
    "Governor",
    "Neighbour",
    "formation_errors",
    "leader_hops",
]

#: The share kappa of the neighbours' velocities fed forward (module doc).
FEEDFORWARD = 0.5
#: A leader's pinning gain b_i (module doc).
PINNING = 3.0
#: The bound of the STA's integral in formation mode [m/s] (:class:`~components.core.laws.STA`,
#: this project's choice): above the disturbances the formation rejects (the neighbours'
#: velocity not fed forward, (1 - kappa) x a formation speed of 0.1 m/s; a drift of a few
#: cm/s), well below the 0.5 m/s a wheel at its 11 rad/s under load gives point p. Without it
#: a leader 3 m from its place winds eta up by k2 = 0.024 m/s^2 for 25 s, to 0.6 m/s, and
#: overshoots its place by metres on the emulated stack.
ETA_MAX = 0.1

#: The bound of the CTA's integral in formation mode [m/s^2 of eq. 4.5's model] (this
#: project's choice, the voltage laws' counterpart of :data:`ETA_MAX`): through D_m = 187
#: rad/s^2/V and a1 = r/2 (eq. 4.16) 5 m/s^2 is about 1 V a motor, above the EMG30's 0.58 V
#: breakaway plus the 0.5 V a 0.05 N m load asks (deploy/config/README.md).
ETA_MAX_CTA = 5.0
#: The speed [m/s] at which the point a voltage law tracks closes on r_i (:class:`Governor`,
#: this project's choice: the thesis circle's own speed, 2 pi 0.5 m / 30 s).
GOVERNOR_SPEED = 0.1


def leader_hops(formation: Formation) -> tuple[int, ...]:
    """Each robot's number of edges to the nearest leader (breadth first from the leaders; all
    0 for a leaderless formation, whose graph is connected)."""
    if formation.leaderless:
        return (0,) * formation.n
    hops = {i: 0 for i in formation.leaders}
    frontier = list(formation.leaders)
    while frontier:
        nxt = []
        for i in frontier:
            for j in formation.neighbours(i):
                if j not in hops:
                    hops[j] = hops[i] + 1
                    nxt.append(j)
        frontier = nxt
    return tuple(hops[i] for i in range(formation.n))


def formation_errors(p, formation: Formation, p_d, pinning: float = PINNING) -> np.ndarray:
    """e_i of every robot (module doc) from the points p, shape (n, 2): shape (n, 2) [m]."""
    p = np.asarray(p, dtype=float)
    c = np.asarray(formation.offsets, dtype=float)
    adj, b = formation.adjacency(), pinning * formation.pinning()
    lap = np.diag(adj.sum(axis=1)) - adj
    # e = (L (x) I)(p - c) + B (p - p_d - c)
    return lap @ (p - c) + b[:, None] * (p - np.asarray(p_d, dtype=float) - c)


@dataclass(frozen=True)
class Neighbour:
    """What robot i knows of neighbour j: its point p [m] and velocity p' [m/s]."""

    p: tuple[float, float]
    p_dot: tuple[float, float]


@dataclass(frozen=True)
class FormationStep:
    """One sample of robot i's formation law.

    ``target``: r_i, r_i', r_i'' (module doc); ``e`` the formation error e_i [m]; ``e1`` =
    p_i - r_i = e_i / w_i [m]; ``e2`` = p_i' - r_i' (voltage laws, else None); ``nu`` the law's
    output; ``q`` the commanded velocity of point p, nu + r_i' [m/s] (velocity laws; the
    safety filter takes it before the wheels, :mod:`components.core.safety`).
    """

    target: Reference
    e: np.ndarray
    e1: np.ndarray
    e2: np.ndarray | None
    nu: np.ndarray
    q: np.ndarray | None


class Governor:
    """The point a voltage law tracks: it starts at the robot's own point p and closes on r_i
    at a bounded speed, then moves with it (this project's choice, a reference governor).

    A voltage law commands an acceleration, and the motors' back-EMF damps every speed the
    law has not asked for through its feedforward (the voltage laws' motor compensation at
    the reference's speed, deploy/config/README.md; at the measured speed it closes a positive
    feedback through the camera's delay). A formation's first seconds ask metres at once of
    a point r_i at rest, and the law alone would push against that damping with its
    integral. The governed point g moves with

        g' = r_i' + speed (r_i - g) / |r_i - g|,   g(0) = p_i,

    and is captured once within ``speed`` dt of r_i: from then on g = r_i and g' = r_i', the
    law's reference of the module doc. So the law tracks a point that moves at most ``speed``
    faster than r_i, whose speed the compensation knows, and the governor adds no lag once
    captured; a jump of r_i by more than ``speed`` dt (a neighbour's estimate after a hold)
    releases it until it closes again.
    """

    def __init__(self, speed: float = GOVERNOR_SPEED) -> None:
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"governor speed must be a finite number > 0, got {speed!r}")
        self.speed = float(speed)
        self.reset()

    def reset(self) -> None:
        """Start again from the robot's point at the next step."""
        self.g: np.ndarray | None = None

    def step(self, dt: float, p, target: Reference) -> Reference:
        """The governed point, its velocity and r_i'' after ``dt`` [s], the robot at ``p``."""
        g = np.asarray(p, dtype=float) if self.g is None else self.g
        gap = target.p - g
        dist = math.hypot(gap[0], gap[1])
        if dist <= self.speed * dt:  # captured: r_i itself
            self.g = np.array(target.p, dtype=float)
            return target
        g_dot = target.p_dot + (self.speed / dist) * gap
        self.g = g + dt * g_dot
        return Reference(self.g.copy(), g_dot, target.p_ddot)


class FormationLaw:
    """Robot ``index``'s formation law: its neighbours' points in, a velocity or voltages out.

    Parameters
    ----------
    formation : Formation
        The graph, the offsets and the leaders.
    index : int
        This robot's index in the formation.
    law : Law
        Any law of :mod:`components.core.laws`; relative degree 1 gives :meth:`velocity`,
        relative degree 2 :meth:`voltage`.
    robot, motor : optional
        The controller's model (defaults: the thesis robot and motors).
    feedforward : float
        kappa, the share of the neighbours' velocities fed forward (module doc), in [0, 1].
    """

    def __init__(
        self,
        formation: Formation,
        index: int,
        law: Law,
        robot: RobotParams | None = None,
        motor: MotorParams | None = None,
        feedforward: float = FEEDFORWARD,
        pinning: float = PINNING,
        child_weight: float = 1.0,
    ) -> None:
        if not 0 <= index < formation.n:
            raise ValueError(f"robot index {index} is not in a formation of {formation.n}")
        if not 0.0 <= feedforward <= 1.0:
            raise ValueError(f"feedforward must be in [0, 1], got {feedforward!r}")
        if not (math.isfinite(pinning) and pinning > 0):
            raise ValueError(f"pinning must be a finite number > 0, got {pinning!r}")
        if not 0.0 <= child_weight <= 1.0:
            raise ValueError(f"child_weight must be in [0, 1], got {child_weight!r}")
        self.formation, self.index, self.law = formation, index, law
        self.robot = RobotParams() if robot is None else robot
        self.motor = MotorParams() if motor is None else motor
        self.feedforward = float(feedforward)
        self.neighbours = formation.neighbours(index)
        self.leader = index in formation.leaders
        self.b = float(pinning) if self.leader else 0.0
        self.offset = np.asarray(formation.offsets[index], dtype=float)
        self._offsets = {j: np.asarray(formation.offsets[j], dtype=float) for j in self.neighbours}
        hops = leader_hops(formation)
        #: a_ij of each neighbour j: ``child_weight`` for one farther from the leaders (module doc)
        self.a = {j: child_weight if hops[j] > hops[index] else 1.0 for j in self.neighbours}
        self.weight = sum(self.a.values()) + self.b
        self.kind = "velocity" if law.relative_degree == 1 else "voltage"
        self.governor = Governor() if self.kind == "voltage" else None

    def reset(self) -> None:
        """Restart the law's integrators (and a voltage law's governor)."""
        self.law.reset()
        if self.governor is not None:
            self.governor.reset()

    def target(self, neighbours: Mapping[int, Neighbour], ref: Reference) -> Reference:
        """r_i, r_i', r_i'' (module doc) from every neighbour's point and velocity."""
        missing = [j for j in self.neighbours if j not in neighbours]
        if missing:
            raise ValueError(f"robot {self.index} has no estimate of neighbour(s) {missing}")
        r = np.zeros(2)
        r_dot = np.zeros(2)
        r_ddot = np.zeros(2)
        for j in self.neighbours:
            nb, a = neighbours[j], self.a[j]
            # a_ij (p_j + c_i - c_j), kappa a_ij p_j'
            r += a * (np.asarray(nb.p, float) + self.offset - self._offsets[j])
            r_dot += a * self.feedforward * np.asarray(nb.p_dot, float)
        if self.leader:
            # b_i (p_d + c_i), b_i p_d', b_i p_d''
            r += self.b * (np.asarray(ref.p, float) + self.offset)
            r_dot += self.b * np.asarray(ref.p_dot, float)
            r_ddot += self.b * np.asarray(ref.p_ddot, float)
        return Reference(r / self.weight, r_dot / self.weight, r_ddot / self.weight)

    def velocity(
        self, dt: float, p, neighbours: Mapping[int, Neighbour], ref: Reference
    ) -> FormationStep:
        """A relative-degree-1 law's sample: q = nu + r_i' with nu = law(p_i - r_i)."""
        target = self.target(neighbours, ref)
        e1 = np.asarray(p, float) - target.p
        # the law on e1 = e_i / w_i (eq. 3.17 or 3.48 with e_i in place of p - p_d)
        nux, nuy = self.law.step(dt, float(e1[0]), float(e1[1]))
        nu = np.array([float(nux), float(nuy)])
        return FormationStep(target, e1 * self.weight, e1, None, nu, nu + target.p_dot)

    def wheels(self, q, theta: float) -> tuple[float, float]:
        """Wheel speeds u = D^-1(theta) q (eq. 3.15) [rad/s] (right, left)."""
        r = self.robot
        right, left = velocity_transform(
            float(q[0]), float(q[1]), math.cos(theta), math.sin(theta), r.a1, r.a2, r.h
        )
        return float(right), float(left)

    def voltage_step(
        self, dt: float, p, p_dot, neighbours: Mapping[int, Neighbour], ref: Reference
    ) -> FormationStep:
        """A relative-degree-2 law's sample, the law on the governed point (:class:`Governor`)
        in place of r_i: its nu, and p'' = nu + r_i'' (eq. 4.17) the acceleration it asks."""
        r_i = self.target(neighbours, ref)
        target = self.governor.step(dt, p, r_i)
        e1 = np.asarray(p, float) - target.p
        e2 = np.asarray(p_dot, float) - target.p_dot
        nux, nuy = self.law.step(dt, float(e1[0]), float(e1[1]), float(e2[0]), float(e2[1]))
        nu = np.array([float(nux), float(nuy)])
        e = (np.asarray(p, float) - r_i.p) * self.weight  # e_i: the formation's own error
        return FormationStep(target, e, e1, e2, nu, None)

    def voltages(self, acc, theta: float, p_dot, theta_dot: float, hold) -> tuple[float, float]:
        """The voltages (right, left) [V] that give point p the acceleration ``acc`` (eq.
        4.16-4.17 with p'' = acc), plus the motor compensation
        (:meth:`~components.core.tracking.MotorParams.compensate`) at the wheel speeds that
        move p at ``hold``."""
        r, m = self.robot, self.motor
        vr, vl = voltage_transform(
            float(acc[0]), float(acc[1]), 0.0, 0.0, float(p_dot[0]), float(p_dot[1]),
            math.cos(theta), math.sin(theta), float(theta_dot), r.a1, r.a2, r.h,
            m.d_right, m.d_left,
        )  # fmt: skip
        if m.emf or m.coulomb_v:
            vr, vl = m.compensate(vr, vl, *self.wheels(hold, theta))
        return float(vr), float(vl)

    def voltage(
        self,
        dt: float,
        p,
        theta: float,
        p_dot,
        theta_dot: float,
        neighbours: Mapping[int, Neighbour],
        ref: Reference,
    ) -> tuple[float, float, FormationStep]:
        """:meth:`voltage_step` and the :meth:`voltages` of the law's own acceleration, the
        compensation at the governed point's velocity."""
        step = self.voltage_step(dt, p, p_dot, neighbours, ref)
        acc = step.nu + step.target.p_ddot
        return (*self.voltages(acc, theta, p_dot, theta_dot, step.target.p_dot), step)
