"""Benchmark of the closed-loop simulator (components.core.simulate).

For each law: the 60 s thesis circle at tau = 1e-4 (600 000 samples) with the plain-float
simulator, against a straightforward per-step numpy implementation of the same loop (same
model, same Simpson step, same law objects through their array ``update``; reference and
disturbance precomputed as arrays for both), in the same process. The numpy loop is timed
over the first ``--baseline-seconds`` of simulated time (default 6 s) and extrapolated to
60 s unless ``--full`` is given; both loops must agree on the errors over that stretch.
Times are CPU seconds. Then the batched simulator (``simulate_batch``: N scenarios of one
law in one numpy loop, here with per-scenario gains, initial poses and disturbance phases)
is timed for N = 1, 64, 512 over the first ``--batch-seconds`` (default 2 s) and its
throughput in scenario-steps per second is given as a ratio to the numpy loop and to the
scalar fast loop of the table above (``--batch-sizes``, ``--skip-batch``). Then the
default ``precision`` experiment is timed end to end, wall clock (``--skip-precision``
leaves it out).

Run: ``.venv/bin/python bench/bench_simulate.py``.
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from components.core import robot as rb
from components.core.laws import LAW_NAMES, make_law
from components.core.simulate import (
    DEFAULT_ACCEL_DISTURBANCE,
    DEFAULT_VELOCITY_DISTURBANCE,
    Disturbance,
    simulate,
    simulate_batch,
)
from components.core.tracking import MotorParams
from components.core.trajectories import make_trajectory

TAU, DURATION, INITIAL = 1e-4, 60.0, (-0.7, 0.7, 0.0)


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


def batch_sweep(name, size):
    """N scenarios for the batch benchmark: gains L, initial pose and disturbance phases vary."""
    q = np.linspace(0.0, 1.0, size)
    laws = [make_law(name, L=1.0 + 0.5 * v) for v in q]
    initial = np.stack([-0.7 + 0.2 * q, 0.7 - 0.2 * q, 0.5 * q])
    base = (
        DEFAULT_ACCEL_DISTURBANCE if laws[0].relative_degree == 2 else DEFAULT_VELOCITY_DISTURBANCE
    )
    dists = [
        Disturbance(
            right=tuple((a, w, phi + 2.0 * v) for a, w, phi in base.right),
            left=tuple((a, w, phi - 1.0 * v) for a, w, phi in base.left),
            offset=base.offset,
        )
        for v in q
    ]
    return laws, initial, dists


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--laws", default=",".join(LAW_NAMES))
    parser.add_argument("--baseline-seconds", type=float, default=6.0)
    parser.add_argument("--full", action="store_true", help="run the numpy loop for 60 s too")
    parser.add_argument("--skip-precision", action="store_true")
    parser.add_argument("--skip-batch", action="store_true")
    parser.add_argument("--batch-sizes", default="1,64,512")
    parser.add_argument("--batch-seconds", type=float, default=2.0)
    args = parser.parse_args(argv)
    traj = make_trajectory("circle")
    base_s = DURATION if args.full else args.baseline_seconds
    print(
        f"circle 60 s at tau = {TAU:g} ({round(DURATION / TAU)} samples); numpy loop over "
        f"{base_s:g} s{'' if args.full else ', extrapolated'}"
    )
    print("times are CPU seconds of this process (robust to other load on the machine)")
    print(f"{'law':<5}{'fast [s]':>10}{'numpy [s]':>11}{'ratio':>8}{'max|de1|':>11}")
    ratios, rates = [], {}
    for name in args.laws.split(","):
        t0 = time.process_time()
        res = simulate(make_law(name), traj, TAU, DURATION, initial=INITIAL, record_every=1)
        fast = time.process_time() - t0
        t0 = time.process_time()
        e1 = numpy_loop(make_law(name), traj, TAU, base_s)
        slow = (time.process_time() - t0) * DURATION / base_s
        diff = float(np.max(np.abs(e1 - res.e1[:, : e1.shape[1]])))
        ratios.append(slow / fast)
        rates[name] = (round(DURATION / TAU) / fast, e1.shape[1] / (slow * base_s / DURATION))
        print(f"{name:<5}{fast:>10.2f}{slow:>11.1f}{slow / fast:>8.1f}{diff:>11.1e}", flush=True)
    print(
        f"ratio: min {min(ratios):.1f}x, geometric mean "
        f"{math.exp(sum(map(math.log, ratios)) / len(ratios)):.1f}x (goal >= 20x)"
    )
    if not args.skip_batch:
        sizes = [int(v) for v in args.batch_sizes.split(",")]
        steps = round(args.batch_seconds / TAU)
        print(
            f"batched simulate_batch over {args.batch_seconds:g} s ({steps} steps), per-scenario "
            "gains/initial pose/disturbance phases; throughput in scenario-steps/s (CPU), "
            "ratio to the numpy loop and to the scalar fast loop above"
        )
        print(f"{'law':<5}{'N':>5}{'time [s]':>10}{'steps/s':>11}{'x numpy':>9}{'x fast':>8}")
        for name in args.laws.split(","):
            fast_rate, numpy_rate = rates[name]
            for size in sizes:
                laws, initial, dists = batch_sweep(name, size)
                t0 = time.process_time()
                simulate_batch(
                    laws,
                    traj,
                    TAU,
                    args.batch_seconds,
                    initial=initial,
                    disturbance=dists,
                    record_every=steps,
                )
                dt = time.process_time() - t0
                rate = steps * size / dt
                print(
                    f"{name:<5}{size:>5}{dt:>10.2f}{rate:>11.3g}{rate / numpy_rate:>9.1f}"
                    f"{rate / fast_rate:>8.2f}",
                    flush=True,
                )
    if not args.skip_precision:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "p.json"
            t0 = time.perf_counter()
            subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "components.experiment.cli",
                    "precision",
                    "--json",
                    str(out),
                ],
                check=True,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            print(
                f"default precision experiment (12 runs, 2 taus x 6 laws, no plots): "
                f"{time.perf_counter() - t0:.1f} s wall (goal < 15 s)"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
