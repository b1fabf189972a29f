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
    "FEEDFORWARD",
    "FormationLaw",
    "FormationStep",
    "Neighbour",
    "formation_errors",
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
    ) -> None:
        if not 0 <= index < formation.n:
            raise ValueError(f"robot index {index} is not in a formation of {formation.n}")
        if not 0.0 <= feedforward <= 1.0:
            raise ValueError(f"feedforward must be in [0, 1], got {feedforward!r}")
        if not (math.isfinite(pinning) and pinning > 0):
            raise ValueError(f"pinning must be a finite number > 0, got {pinning!r}")
        self.formation, self.index, self.law = formation, index, law
        self.robot = RobotParams() if robot is None else robot
        self.motor = MotorParams() if motor is None else motor
        self.feedforward = float(feedforward)
        self.neighbours = formation.neighbours(index)
        self.leader = index in formation.leaders
        self.b = float(pinning) if self.leader else 0.0
        self.offset = np.asarray(formation.offsets[index], dtype=float)
        self._offsets = {j: np.asarray(formation.offsets[j], dtype=float) for j in self.neighbours}
        self.weight = len(self.neighbours) + self.b
        self.kind = "velocity" if law.relative_degree == 1 else "voltage"

    def reset(self) -> None:
        """Restart the law's integrators."""
        self.law.reset()

    def target(self, neighbours: Mapping[int, Neighbour], ref: Reference) -> Reference:
        """r_i, r_i', r_i'' (module doc) from every neighbour's point and velocity."""
        missing = [j for j in self.neighbours if j not in neighbours]
        if missing:
            raise ValueError(f"robot {self.index} has no estimate of neighbour(s) {missing}")
        r = np.zeros(2)
        r_dot = np.zeros(2)
        r_ddot = np.zeros(2)
        for j in self.neighbours:
            nb = neighbours[j]
            # a_ij (p_j + c_i - c_j), a_ij p_j'
            r += np.asarray(nb.p, float) + self.offset - self._offsets[j]
            r_dot += self.feedforward * np.asarray(nb.p_dot, float)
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
        """A relative-degree-2 law's sample: voltages (right, left) [V] of eq. 4.16-4.17."""
        target = self.target(neighbours, ref)
        e1 = np.asarray(p, float) - target.p
        e2 = np.asarray(p_dot, float) - target.p_dot
        nux, nuy = self.law.step(dt, float(e1[0]), float(e1[1]), float(e2[0]), float(e2[1]))
        r, m = self.robot, self.motor
        vr, vl = voltage_transform(
            nux,
            nuy,
            target.p_ddot[0],
            target.p_ddot[1],
            float(p_dot[0]),
            float(p_dot[1]),
            math.cos(theta),
            math.sin(theta),
            theta_dot,
            r.a1,
            r.a2,
            r.h,
            m.d_right,
            m.d_left,
        )
        nu = np.array([float(nux), float(nuy)])
        return float(vr), float(vl), FormationStep(target, e1 * self.weight, e1, e2, nu, None)
