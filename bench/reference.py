"""The reference workload of the benches: a plain per-step numpy loop of the offline model.

Each bench that gives a speed or a real-time figure times this fixed workload in the same run
(this machine's speed varies up to 3x from hour to hour) and prints its figures raw and scaled
to the workload's quiet time: ``scaled = raw * QUIET_STEP_S / measured step``.
:func:`numpy_loop` is also the baseline of ``bench_simulate.py``: the same model as
``components.core.simulate`` (closed-form wheel and heading integrals, Simpson for point a),
written as a straightforward numpy loop with one array operation per term, calling the law
objects' array ``update``.
"""

from __future__ import annotations

import time

import numpy as np

from components.core import robot as rb
from components.core.laws import make_law
from components.core.simulate import DEFAULT_ACCEL_DISTURBANCE, DEFAULT_VELOCITY_DISTURBANCE
from components.core.tracking import MotorParams
from components.core.trajectories import make_trajectory

__all__ = ["QUIET_STEP_S", "REFERENCE", "numpy_loop", "reference_step"]

INITIAL = (-0.7, 0.7, 0.0)
#: CPU seconds per CTA step of :func:`reference_step` on this 2-core machine when quiet: the
#: best of ten calls, 2026-12-18 08:14 UTC, nothing else running (162 us; the other nine
#: 163-213). The value before it, 31.4 us (20.7 s for the 660 000 steps of the 60 s circle,
#: 2026-12-15), was an earlier loop's: this one never ran near it, so every scaled figure read
#: about five times too good.
QUIET_STEP_S = 162e-6
#: The reference workload: CTA on the circle at tau 1e-4 for this many simulated seconds.
REFERENCE = 1.0


def numpy_loop(law, traj, tau, duration, params=None, motor=None):
    """Straightforward per-step numpy version of the simulator loop; returns e1 (2, n)."""
    params = rb.RobotParams() if params is None else params
    motor = MotorParams() if motor is None else motor
    rd2 = law.relative_degree == 2
    dist = DEFAULT_ACCEL_DISTURBANCE if rd2 else DEFAULT_VELOCITY_DISTURBANCE
    n = round(duration / tau)
    law.reset()
    dm = np.array([motor.d_right, motor.d_left])
    phi = np.array([params.a2, -params.a2])
    th = INITIAL[2]
    a = rb.point_a(np.array(INITIAL[:2]), th, params.h)
    w = np.zeros(2)
    e1s = np.empty((2, n))
    # reference and disturbance integrals precomputed as in the fast path: only the loop differs
    tt = np.arange(n) * tau
    R = traj(tt)
    # P[j] = (rho, I1, I2) at s = 0, tau/2, tau, each of shape (2 wheels, n)
    P = [
        tuple(np.stack([dist._parts(m, tt, s)[q] for m in (0, 1)]) for q in range(3))
        for s in (0.0, tau / 2, tau)
    ]
    for k in range(n):
        ref = type(R)(R.p[:, k], R.p_dot[:, k], R.p_ddot[:, k])
        p = rb.point_p(a, th, params.h)
        e1 = p - ref.p
        e1s[:, k] = e1
        if rd2:
            pdot = rb.D(th, params) @ w
            theta_dot = phi @ w
            nu = law.update(tau, e1, pdot - ref.p_dot)
            f = rb.D_dot(th, theta_dot, params) @ rb.D_inv(th, params) @ pdot
            V = (rb.D_inv(th, params) @ (-f + nu + ref.p_ddot)) / dm
            acc = dm * V
        else:
            nu = law.update(tau, e1)
            u = rb.D_inv(th, params) @ (nu + ref.p_dot)
        # wheel speeds at 0, tau/2, tau and theta at tau/2, tau (closed form), then Simpson
        ws, ths = [], [th]
        for j, s in enumerate((0.0, tau / 2, tau)):
            rho, i1, i2 = P[j][0][:, k], P[j][1][:, k], P[j][2][:, k]
            if rd2:
                ws.append(w + acc * s + i1)
                ths.append(th + phi @ (w * s + acc * s * s / 2 + i2))
            else:
                ws.append(u + rho)
                ths.append(th + phi @ (u * s + i1))
        ths = ths[1:]
        vel = [
            params.a1 * ws[j].sum() * np.array([np.cos(ths[j]), np.sin(ths[j])]) for j in range(3)
        ]
        a = a + tau / 6.0 * (vel[0] + 4.0 * vel[1] + vel[2])
        th = ths[2]
        if rd2:
            w = ws[2]
    return e1s


def reference_step() -> float:
    """CPU seconds per step of the reference workload, measured now (about 0.5 s quiet)."""
    steps = round(REFERENCE / 1e-4)
    t0 = time.process_time()
    numpy_loop(make_law("cta"), make_trajectory("circle"), 1e-4, REFERENCE)
    return (time.process_time() - t0) / steps
