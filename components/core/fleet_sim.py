"""Offline fleet simulation: N kinematic thesis robots, each with its own formation law and
barrier filter, seeing the others through a delay. Pure (no clock, no I/O), seeded.

Each robot is the thesis's kinematic model (eq. 2.1-2.2: a' = v [cos, sin], theta' = omega,
[v, omega] = M u), its wheel speeds held for one control period ``dt`` (a zero-order hold, as
the MD25 holds a speed) and integrated exactly along the arc; wheel speeds beyond
``wheel_max`` are scaled together (as the gateway keeps the curvature). Every robot's law
sees the poses and velocities of ``delay_steps`` periods ago (the camera's latency, this
project's stand-in for the emulated camera and estimator of the live stack), plus optional
seeded Gaussian noise on the points. ``drift`` adds a constant velocity [m/s] to each robot's
point a (a bounded disturbance: a slope, a slipping wheel).

A contact is a pair of bodies (discs of :data:`~components.core.formation.BODY_RADIUS_M`
around points a) that overlap, or a body past a wall, counted once each time it begins.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from components.core.consensus import ETA_MAX, FormationLaw, Neighbour
from components.core.fleet_metrics import FleetMetrics
from components.core.formation import BODY_RADIUS_M, CONTACT_M, Formation, centre_trajectory
from components.core.laws import make_law
from components.core.robot import RobotParams
from components.core.safety import SafetyFilter, SafetyParams

__all__ = ["FleetRun", "simulate_fleet"]


@dataclass(frozen=True)
class FleetRun:
    """What an offline fleet run gives: the sampled states and the figures.

    ``t`` (T,) [s]; ``a`` (T, N, 2) points a; ``p`` (T, N, 2) points p; ``theta`` (T, N);
    ``contacts``: contact events [(t, i, j)] (j = -1: a wall); ``figures``: the
    :class:`~components.core.fleet_metrics.FleetMetrics` figures of point p and point a;
    ``blocked``: samples at which some robot's safety filter cut its speed.
    """

    t: np.ndarray
    a: np.ndarray
    p: np.ndarray
    theta: np.ndarray
    contacts: list[tuple[float, int, int]]
    figures: dict
    blocked: int


def simulate_fleet(
    formation: Formation,
    poses: np.ndarray,
    *,
    law: str = "sta",
    gains: dict | None = None,
    duration: float = 60.0,
    dt: float = 1.0 / 30.0,
    delay_steps: int = 2,
    safety: SafetyParams | None = None,
    use_safety: bool = True,
    noise_m: float = 0.0,
    drift: np.ndarray | None = None,
    wheel_max: float = 17.8,
    seed: int = 0,
    robot: RobotParams | None = None,
) -> FleetRun:
    """Run the fleet from ``poses`` (n, 3: x_a, y_a, theta) for ``duration`` s (module doc).

    ``law``/``gains``: a relative-degree-1 law of :mod:`components.core.laws` for every robot
    (default STA with the live stack's gains, ``deploy/config/controller-sim-sta.toml``).
    ``wheel_max``: the EMG30's 170 rpm = 17.8 rad/s.
    """
    n = formation.n
    robot = RobotParams() if robot is None else robot
    params = SafetyParams(arena=formation.arena) if safety is None else safety
    if gains is None:
        gains = {"k1": 0.2, "k2": 0.024} if law == "sta" else {}
    eta_max = ETA_MAX if law == "sta" else None
    laws = [
        FormationLaw(formation, i, make_law(law, eta_max=eta_max, **gains), robot) for i in range(n)
    ]
    if laws and laws[0].kind != "velocity":
        raise ValueError(f"the offline fleet runs wheel-speed laws, not {law!r}")
    filters = [SafetyFilter(params, robot.h) for _ in range(n)]
    ref_traj = centre_trajectory(formation.trajectory)
    rng = np.random.default_rng(seed)
    drift = np.zeros((n, 2)) if drift is None else np.asarray(drift, float).reshape(n, 2)

    state = np.asarray(poses, dtype=float).copy()  # x_a, y_a, theta
    steps = round(duration / dt)
    hist_a, hist_p, hist_th, hist_pd, hist_ad = [], [], [], [], []
    metrics = FleetMetrics(formation)
    contacts: list[tuple[float, int, int]] = []
    touching: set[tuple[int, int]] = set()
    blocked = 0
    p_dot = np.zeros((n, 2))
    a_dot = np.zeros((n, 2))
    half = np.array(formation.arena) / 2 - BODY_RADIUS_M
    h = robot.h
    for k in range(steps + 1):
        t = k * dt
        th = state[:, 2]
        a = state[:, :2].copy()
        p = a + h * np.column_stack([np.cos(th), np.sin(th)])
        hist_a.append(a)
        hist_p.append(p)
        hist_th.append(th.copy())
        hist_pd.append(p_dot.copy())
        hist_ad.append(a_dot.copy())
        metrics.add(t, p, a)
        # contacts: pairs and walls, counted when they begin
        diff = a[:, None, :] - a[None, :, :]
        dist = np.hypot(diff[..., 0], diff[..., 1])
        now = {(i, j) for i in range(n) for j in range(i + 1, n) if dist[i, j] < CONTACT_M}
        now |= {(i, -1) for i in range(n) if np.any(np.abs(a[i]) > half)}
        contacts += [(t, i, j) for i, j in sorted(now - touching)]
        touching = now
        if k == steps:
            break
        # what the laws see: the state delay_steps ago
        m = max(0, k - delay_steps)
        a_m, p_m, th_m, pd_m = hist_a[m], hist_p[m], hist_th[m], hist_pd[m]
        ad_m = hist_ad[m]
        if noise_m > 0:
            p_m = p_m + rng.normal(0.0, noise_m, p_m.shape)
        ref = ref_traj(max(0.0, t - delay_steps * dt))
        u = np.zeros((n, 2))
        any_blocked = False
        for i in range(n):
            fl = laws[i]
            nbrs = {j: Neighbour(tuple(p_m[j]), tuple(pd_m[j])) for j in fl.neighbours}
            step = fl.velocity(dt, p_m[i], nbrs, ref)
            q = step.q
            if use_safety:
                others = [(j, a_m[j]) for j in range(n) if j != i]
                safe = filters[i].filter(a_m[i], th_m[i], q, others, ad_m[i], dt=dt)
                q = safe.q
                any_blocked = any_blocked or bool(safe.blocked_by)
            u[i] = fl.wheels(q, th_m[i])
        blocked += any_blocked
        # saturate together (keep the curvature), then integrate exactly along the arc
        peak = np.max(np.abs(u), axis=1)
        scale = np.where(peak > wheel_max, wheel_max / np.maximum(peak, 1e-12), 1.0)
        u *= scale[:, None]
        v = robot.a1 * (u[:, 0] + u[:, 1])
        om = robot.a2 * (u[:, 0] - u[:, 1])
        th0 = state[:, 2]
        th1 = th0 + om * dt
        turning = np.abs(om) > 1e-9
        safe_om = np.where(turning, om, 1.0)
        dx = np.where(turning, v / safe_om * (np.sin(th1) - np.sin(th0)), v * np.cos(th0) * dt)
        dy = np.where(turning, -v / safe_om * (np.cos(th1) - np.cos(th0)), v * np.sin(th0) * dt)
        state[:, 0] += dx + drift[:, 0] * dt
        state[:, 1] += dy + drift[:, 1] * dt
        state[:, 2] = th1
        # p' over the period (what an estimator would report at its end)
        p_next = state[:, :2] + h * np.column_stack([np.cos(th1), np.sin(th1)])
        p_dot = (p_next - p) / dt
        a_dot = (state[:, :2] - a) / dt
    return FleetRun(
        t=np.arange(len(hist_a)) * dt,
        a=np.asarray(hist_a),
        p=np.asarray(hist_p),
        theta=np.asarray(hist_th),
        contacts=contacts,
        figures=metrics.figures(),
        blocked=int(blocked),
    )
