"""The zero dynamics of thesis section 3.3.3 (eqs. 3.23-3.46) measured on the offline simulator.

Tracking x and y leaves theta uncontrolled; once the sliding mode is reached theta follows the
constraint of eq. 3.24, ``h theta' = -sin(theta) x_d' + cos(theta) y_d'``. Its closed forms:

* regulation (eq. 3.25-3.26): ``theta' = 0``, theta stays where convergence left it;
* a straight line of slope (m_x, m_y) (eq. 3.27-3.28): ``theta -> 2 atan((c2 - m_x) / m_y)
  = atan2(m_y, m_x)`` with c2 = |m|, at the rate c2 / h;
* a circle of radius R at angular rate w: with eps = theta - theta_d (eq. 3.37, theta_d the
  path's tangent angle of eq. 3.31) eq. 3.39, ``h eps' = -f_d sin(eps) - h theta_d'``, has the
  rest point ``sin(eps) = -h theta_d' / f_d = -h / R`` (f_d = R w, theta_d' = w): the
  offset ``-asin(h / R)``, for h < R only. The thesis's series eq. 3.45-3.46 gives
  ``h eps_1 + h^2 eps_2 = -h / R`` (eps_2 = 0 at constant speed), its first-order term.

Solving eq. 3.39 for its rest point is this project's step (the thesis plots theta against
its series approximations, fig. 3.3); so is the default law (STA) and the duration.
"""

from __future__ import annotations

import math

import numpy as np

from components.core.laws import make_law
from components.core.robot import RobotParams
from components.core.simulate import simulate, thesis_initial
from components.core.trajectories import make_trajectory

__all__ = ["circle_offset", "format_report", "report", "zero_dynamics_case"]


def _wrap(x):
    return (np.asarray(x) + np.pi) % (2 * np.pi) - np.pi


def _run(law: str, trajectory, name: str, tau: float, duration: float, robot=None):
    return simulate(
        make_law(law),
        trajectory,
        tau,
        duration,
        robot=robot,
        initial=thesis_initial(name),
        record_every=max(1, round(0.01 / tau)),
    )


def zero_dynamics_case(ratio: float, tau: float, duration: float, law: str = "sta") -> dict:
    """Track the thesis circle at h = ratio * R; theta against eq. 3.45-3.46."""
    traj = make_trajectory("circle")
    robot = RobotParams(h=ratio * traj.radius)
    res = _run(law, traj, "circle", tau, duration, robot)
    ref = traj(res.t)
    (xd, yd), (xdd, ydd) = ref.p_dot, ref.p_ddot
    f = np.hypot(xd, yd)  # f_d of eq. 3.35 (>= 0)
    theta_d = np.unwrap(np.arctan2(yd, xd))  # eq. 3.31
    theta_d += 2 * np.pi * np.round((res.theta[-1] - theta_d[-1]) / (2 * np.pi))
    th_d_dot = (xd * ydd - yd * xdd) / f**2
    th_d_ddot = np.gradient(th_d_dot, res.t)
    f_dot = (xd * xdd + yd * ydd) / f
    eps1 = -th_d_dot / f  # eq. 3.44
    eps2 = (f * th_d_ddot - f_dot * th_d_dot) / f**3
    h = robot.h
    return {
        "t": res.t,
        "theta": res.theta,
        "theta_d": theta_d,
        "theta_1": theta_d + h * eps1,
        "theta_2": theta_d + h * eps1 + h**2 * eps2,  # eq. 3.46
        "p": res.p,
        "a": res.a,
        "p_d": res.p_d,
        "R": traj.radius,
        "h": h,
    }


def circle_offset(h: float, radius: float) -> float | None:
    """Rest point of eq. 3.39 on a counter-clockwise circle: -asin(h / R); None for h >= R."""
    return -math.asin(h / radius) if h < radius else None


def report(law: str, tau: float, duration: float, ratios) -> tuple[dict, dict]:
    """Measured against predicted theta for regulation, the line and the circle at each h/R
    (second half of each run, the circle's last quarter); and the circle cases for the figures."""
    reg = _run(law, make_trajectory("regulation"), "regulation", tau, duration)
    k0 = len(reg.t) // 2
    drift = float(np.max(np.abs(reg.theta[k0:] - reg.theta[k0])))
    line_traj = make_trajectory("line")
    line = _run(law, line_traj, "line", tau, duration)
    predicted = math.atan2(line_traj.my, line_traj.mx)  # eq. 3.28, t -> infinity
    doc = {
        "law": law,
        "tau": tau,
        "duration": duration,
        "regulation": {
            "theta_drift_rad": drift,
            "theta_rad": float(reg.theta[-1]),
            "predicted_drift_rad": 0.0,
            "equation": "3.26",
        },
        "line": {
            "m": [line_traj.mx, line_traj.my],
            "theta_rad": float(_wrap(line.theta[-1])),
            "predicted_rad": predicted,
            "error_rad": float(abs(_wrap(line.theta[-1] - predicted))),
            "equation": "3.28",
        },
        "circle": [],
    }
    cases = {}
    for ratio in ratios:
        c = zero_dynamics_case(ratio, tau, duration, law)
        cases[ratio] = c
        k0 = 3 * len(c["t"]) // 4  # the last quarter: theta settles at the rate f_d / h
        eps = _wrap(c["theta"][k0:] - c["theta_d"][k0:])
        doc["circle"].append(
            {
                "h_over_r": ratio,
                "h": c["h"],
                "R": c["R"],
                "offset_rad": float(np.mean(eps)),
                "offset_spread_rad": float(np.max(eps) - np.min(eps)),
                "predicted_rad": circle_offset(c["h"], c["R"]),
                "series_rad": float(np.mean(c["theta_2"][k0:] - c["theta_d"][k0:])),
                "equation": "3.39 (rest point); series 3.46",
            }
        )
    return doc, cases


def format_report(doc: dict) -> str:
    """The report as lines of text."""
    reg, line = doc["regulation"], doc["line"]
    lines = [
        f"regulation: theta drift after convergence {reg['theta_drift_rad']:.2e} rad "
        "(eq. 3.26 predicts 0)",
        f"line m = ({line['m'][0]:g}, {line['m'][1]:g}): theta {line['theta_rad']:.5f} rad, "
        f"eq. 3.28 predicts atan2(m_y, m_x) = {line['predicted_rad']:.5f} rad",
    ]
    for c in doc["circle"]:
        pred = "none (h >= R)" if c["predicted_rad"] is None else f"{c['predicted_rad']:.5f} rad"
        lines.append(
            f"circle h/R = {c['h_over_r']:g}: theta - theta_d {c['offset_rad']:.5f} rad "
            f"(spread {c['offset_spread_rad']:.1e}); eq. 3.39 predicts {pred}, "
            f"series eq. 3.46 {c['series_rad']:.5f} rad"
        )
    return "\n".join(lines)
