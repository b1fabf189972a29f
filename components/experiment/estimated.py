"""Estimated velocities in the offline relative-degree-2 simulation (thesis fig. 4.6).

The thesis's chapter 4 controllers need p' (e2 = p' - p_d', eq. 4.14), which on the robot is
estimated from the camera's positions (section 3.5). ``precision --estimator`` replaces the
simulator's exact p' by an estimate from the sampled position, one update per controller
sample tau (:func:`components.core.simulate.simulate`'s ``estimator``):

* ``exact``: the true p' (today's tables 3.1 and 4.1);
* ``levant``: Levant's second-order differentiator (eq. 3.51) on p;
* ``kalman``: the discrete Kalman filter of eq. 3.53-3.54 on each of p_x, p_y.

The positions are exact samples (no camera noise): what is measured is what the estimator's
own lag and discretisation do to the orders. The tunings are this project's choices (the
thesis prints none): Levant's L = 5 m/s^3 bounds |p'''| of the closed loop's transients;
the Kalman filter trusts the exact samples (0.1 mm deviation) with a = 1 m^2/s^3.
"""

from __future__ import annotations

import numpy as np

from components.core.estimation import LevantDifferentiator, LevantParams, kf_step

__all__ = ["ESTIMATORS", "make_estimator"]

ESTIMATORS = ("exact", "levant", "kalman")
LEVANT_L = 100.0  # m/s^3
KALMAN_A = 100.0  # m^2/s^3
KALMAN_R = 1.0e-8  # m^2


class _Levant:
    def __init__(self, L: float) -> None:
        self.diff = LevantDifferentiator(LevantParams(L=L))

    def __call__(self, dt: float, px: float, py: float) -> tuple[float, float]:
        _, z1, _ = self.diff.update(dt, (px, py))
        return float(z1[0]), float(z1[1])


class _Kalman:
    def __init__(self, a: float, r: float) -> None:
        self.a, self.r = a, r
        self.state: list | None = None

    def __call__(self, dt: float, px: float, py: float) -> tuple[float, float]:
        if self.state is None:  # first sample: position measured, velocity 0 (variance 1)
            P0 = np.diag([self.r, 1.0])
            self.state = [(np.array([px, 0.0]), P0), (np.array([py, 0.0]), P0.copy())]
        else:
            self.state = [
                kf_step(x, P, z, dt, self.a, self.r)
                for (x, P), z in zip(self.state, (px, py), strict=True)
            ]
        return float(self.state[0][0][1]), float(self.state[1][0][1])


def make_estimator(name: str):
    """A fresh estimator for one run, or None for ``exact``."""
    if name == "exact":
        return None
    if name == "levant":
        return _Levant(LEVANT_L)
    if name == "kalman":
        return _Kalman(KALMAN_A, KALMAN_R)
    raise ValueError(f"unknown estimator {name!r}; choose from {', '.join(ESTIMATORS)}")
