"""Simulator (eq. 3.11, 4.5/4.10): closed-form plant checks and agreement with the controller."""

import math
import subprocess
import sys

import numpy as np
import pytest

from components.core.laws import make_law
from components.core.robot import D, RobotParams
from components.core.simulate import (
    DEFAULT_VELOCITY_DISTURBANCE,
    Disturbance,
    SimulationError,
    axis_peak,
    compiled_available,
    simulate,
)
from components.core.tracking import TrackingController
from components.core.trajectories import make_trajectory

P = RobotParams()


def _still(x, y):
    return make_trajectory("regulation", bx=x, by=y)


def _drift(dist, dt, t_end, initial, law=None):
    """The robot under disturbance ``dist`` alone: zero gains (no feedback) held at the
    origin, from pose ``initial``."""
    law = make_law("sgn", k1=0.0) if law is None else law
    return simulate(law, _still(0.0, 0.0), dt, t_end, initial=initial, disturbance=dist)


def test_constant_wheel_disturbance_drives_straight_exactly():
    # nu = 0 (zero gain) and p_d' = 0 -> u = 0; both wheels slip forward at 0.5 rad/s
    dist = Disturbance(offset=(0.5, 0.5))
    th0 = 0.3
    res = _drift(dist, 0.01, 2.0, (0.0, 0.0, th0))
    # v = a1 (0.5 + 0.5) = 0.025 m/s; after the last step t = 2.0 - 0.01 is sampled
    t = res.t[-1]
    assert res.p[:, -1] == pytest.approx([0.025 * t * math.cos(th0), 0.025 * t * math.sin(th0)])
    assert res.theta == pytest.approx(np.full_like(res.t, th0))


def test_opposite_wheel_disturbance_spins_about_point_a():
    dist = Disturbance(offset=(0.5, -0.5))
    res = _drift(dist, 0.01, 1.0, (P.h, 0.0, 0.0))
    assert res.theta == pytest.approx(P.a2 * 1.0 * res.t)  # theta' = a2 (0.5 + 0.5)
    assert res.a == pytest.approx(np.zeros_like(res.a), abs=1e-15)


def test_sinusoidal_disturbance_integrated_accurately():
    # rotation only: theta(t) = theta0 + a2 * int (rho_r - rho_l) in closed form
    dist = Disturbance(right=((0.4, 3.0, 0.2),), left=((-0.4, 3.0, 0.2),))
    res = _drift(dist, 0.02, 2.0, (P.h, 0.0, 0.0))
    expected = P.a2 * 2 * 0.4 / 3.0 * (np.cos(0.2) - np.cos(3.0 * res.t + 0.2))
    assert res.theta == pytest.approx(expected, abs=1e-12)


def test_constant_acceleration_disturbance_relative_degree_2():
    # V = 0 (zero gains, regulation, no rotation) and w' = 1 rad/s^2 on both wheels
    dist = Disturbance(offset=(1.0, 1.0))
    res = _drift(dist, 0.01, 1.0, (0.0, 0.0, 0.0), law=make_law("twa", k1=0.0, k2=0.0))
    # x = a1 * (w_r + w_l) integrated = a1 t^2
    assert res.p[0] == pytest.approx(P.a1 * res.t**2)
    assert res.wheel_speed[0] == pytest.approx(res.t)
    assert res.e2 is not None and res.kind == "voltage"


def test_disturbance_integrals_match_quadrature():
    d = DEFAULT_VELOCITY_DISTURBANCE
    t = np.array([0.3, 5.0])
    s = 0.25
    val, i1, i2 = d._parts(0, t, s)
    grid = np.linspace(0, s, 20001)
    rho = np.array([d(ti + grid)[0] for ti in t])
    assert val == pytest.approx(rho[:, -1])
    assert i1 == pytest.approx(np.trapezoid(rho, grid, axis=1), rel=1e-8)
    steps = (rho[:, 1:] + rho[:, :-1]) / 2 * np.diff(grid)
    cum = np.concatenate([np.zeros((2, 1)), np.cumsum(steps, axis=1)], axis=1)
    assert i2 == pytest.approx(np.trapezoid(cum, grid, axis=1), rel=1e-6)
    assert d.lipschitz()[0] == pytest.approx(0.4 * 0.5 + 0.15 * 1.3)


@pytest.mark.parametrize("name", ["sta", "cta"])
def test_first_command_equals_the_tracking_controller(name):
    traj = make_trajectory("circle")
    res = simulate(make_law(name), traj, 1e-3, 0.01, initial=(-0.7, 0.7, 0.0))
    ctl = TrackingController(make_law(name), traj)
    cmd = ctl.update(0.0, 1e-3, [-0.7, 0.7], 0.0, p_dot=[0.0, 0.0], theta_dot=0.0)
    assert res.control[:, 0] == pytest.approx([cmd.right, cmd.left])
    # the recorded theta' is the zero dynamics state
    assert res.theta_dot.shape == res.t.shape


@pytest.mark.parametrize("name", ["sgn", "ber"])
def test_every_command_equals_the_tracking_controller_for_memoryless_laws(name):
    traj = make_trajectory("lemniscate")
    res = simulate(make_law(name), traj, 1e-3, 3.0, record_every=97)
    ctl = TrackingController(make_law(name), traj)
    for k in range(len(res.t)):
        th = res.theta[k]
        p_dot = D(th, P) @ res.wheel_speed[:, k]
        cmd = ctl.update(res.t[k], 1e-3, res.p[:, k], th, p_dot=p_dot, theta_dot=res.theta_dot[k])
        assert res.control[:, k] == pytest.approx([cmd.right, cmd.left], rel=1e-9, abs=1e-12)
        assert res.nu[:, k] == pytest.approx(cmd.nu, rel=1e-9, abs=1e-12)


def test_sta_converges_on_the_circle_and_records_decimated():
    res = simulate(make_law("sta"), make_trajectory("circle"), 1e-3, 20.0, record_every=10)
    assert len(res.t) == 2000
    assert res.e1_peak < 1e-5
    assert res.e2_peak is None
    # the peak is over every sample of the second half, the recorded ones are a subset
    assert res.e1_peak >= axis_peak(res.e1)


def test_bad_arguments_are_rejected():
    with pytest.raises(SimulationError):
        simulate(make_law("sta"), _still(0, 0), 0.0, 1.0)
    with pytest.raises(SimulationError):
        simulate(make_law("sta"), _still(0, 0), 1e-3, 1.0, record_every=0)
    with pytest.raises(SimulationError):
        Disturbance(right=((1.0, -1.0, 0.0),))


def test_axis_peak_is_the_largest_component_of_the_second_half():
    e = np.array([[5.0, 0.1, -0.3, 0.2], [-9.0, 0.2, 0.1, -0.25]])
    assert axis_peak(e) == 0.3  # samples 2 and 3: max(|-0.3|, 0.2, 0.1, |-0.25|)
    assert axis_peak(e, 0.0) == 9.0


# ---------------------------------------------------------------- compiled loop

_FIELDS = ("t", "p", "a", "theta", "theta_dot", "p_d", "e1", "e2", "control", "wheel_speed", "nu")
needs_numba = pytest.mark.skipif(not compiled_available(), reason="numba not importable")


@needs_numba
@pytest.mark.parametrize("name", ["sta", "sgn", "lin", "cta", "twa", "ber"])
def test_compiled_loop_follows_the_law_objects(name):
    # 1 s of the thesis circle at tau = 1e-3 with non-default gains (L scaling) and an
    # initial pose off the path: the compiled kernel against the law classes' own _step
    traj = make_trajectory("circle")
    runs = [
        simulate(
            make_law(name, L=1.3),
            traj,
            1e-3,
            1.0,
            initial=(-0.6, 0.8, 0.2),
            record_every=3,
            compiled=compiled,
        )
        for compiled in (True, False)
    ]
    fast, ref = runs
    assert fast.info["compiled"] and not ref.info["compiled"]
    for key in _FIELDS:
        want, have = getattr(ref, key), getattr(fast, key)
        if want is None:
            assert have is None, key
            continue
        assert have.shape == want.shape, key
        assert np.max(np.abs(have - want)) <= 1e-9, key
    assert fast.e1_peak == pytest.approx(ref.e1_peak, abs=1e-9)
    # the law moved: a zero command would leave e1 at the initial offset's size
    assert np.max(np.abs(ref.nu)) > 0.01


@needs_numba
def test_compiled_loop_refuses_an_estimator():
    from components.experiment.estimated import make_estimator

    with pytest.raises(SimulationError):
        simulate(
            make_law("cta"),
            _still(0, 0),
            1e-3,
            0.1,
            estimator=make_estimator("levant"),
            compiled=True,
        )


def test_without_numba_the_plain_loop_runs_and_says_so_once(tmp_path):
    code = (
        "import sys, warnings\n"
        "sys.modules['numba'] = None\n"
        "warnings.simplefilter('always')\n"
        "from components.core.laws import make_law\n"
        "from components.core.simulate import simulate\n"
        "from components.core.trajectories import make_trajectory\n"
        "with warnings.catch_warnings(record=True) as seen:\n"
        "    warnings.simplefilter('always')\n"
        "    runs = [simulate(make_law(n), make_trajectory('circle'), 1e-3, 0.05)\n"
        "            for n in ('sta', 'cta')]\n"
        "print(len(seen), [r.info['compiled'] for r in runs], str(seen[0].message))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    ).stdout
    assert out.startswith("1 [False, False] numba is not importable"), out


def test_a_law_without_a_kernel_runs_in_the_plain_loop():
    from components.core.laws import STA

    class HalfSTA(STA):
        """STA with half its output: a kernel would miss the change."""

        def _step(self, dt, ex, ey, vx, vy):
            nux, nuy = super()._step(dt, ex, ey, vx, vy)
            return 0.5 * nux, 0.5 * nuy

    traj = make_trajectory("circle")
    res = simulate(HalfSTA(), traj, 1e-3, 0.05)
    full = simulate(make_law("sta"), traj, 1e-3, 0.05, compiled=False)
    assert not res.info["compiled"]
    assert res.nu[:, 0] == pytest.approx(0.5 * full.nu[:, 0])
    with pytest.raises(SimulationError):
        simulate(HalfSTA(), traj, 1e-3, 0.05, compiled=True)
