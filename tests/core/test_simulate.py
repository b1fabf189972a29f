"""Simulator (eq. 3.11, 4.5/4.10): closed-form plant checks and agreement with the controller."""

import math

import numpy as np
import pytest

from components.core.laws import make_law
from components.core.robot import D, RobotParams
from components.core.simulate import (
    DEFAULT_ACCEL_DISTURBANCE,
    DEFAULT_VELOCITY_DISTURBANCE,
    Disturbance,
    SimulationError,
    simulate,
    simulate_batch,
)
from components.core.tracking import TrackingController
from components.core.trajectories import make_trajectory

P = RobotParams()


def _still(x, y):
    return make_trajectory("regulation", bx=x, by=y)


def test_constant_wheel_disturbance_drives_straight_exactly():
    # nu = 0 (zero gain) and p_d' = 0 -> u = 0; both wheels slip forward at 0.5 rad/s
    dist = Disturbance(offset=(0.5, 0.5))
    th0 = 0.3
    res = simulate(
        make_law("sgn", k1=0.0),
        _still(0.0, 0.0),
        0.01,
        2.0,
        initial=(0.0, 0.0, th0),
        disturbance=dist,
    )
    # v = a1 (0.5 + 0.5) = 0.025 m/s; after the last step t = 2.0 - 0.01 is sampled
    t = res.t[-1]
    assert res.p[:, -1] == pytest.approx([0.025 * t * math.cos(th0), 0.025 * t * math.sin(th0)])
    assert res.theta == pytest.approx(np.full_like(res.t, th0))


def test_opposite_wheel_disturbance_spins_about_point_a():
    dist = Disturbance(offset=(0.5, -0.5))
    res = simulate(
        make_law("sgn", k1=0.0),
        _still(0.0, 0.0),
        0.01,
        1.0,
        initial=(P.h, 0.0, 0.0),
        disturbance=dist,
    )
    assert res.theta == pytest.approx(P.a2 * 1.0 * res.t)  # theta' = a2 (0.5 + 0.5)
    assert res.a == pytest.approx(np.zeros_like(res.a), abs=1e-15)


def test_sinusoidal_disturbance_integrated_accurately():
    # rotation only: theta(t) = theta0 + a2 * int (rho_r - rho_l) in closed form
    dist = Disturbance(right=((0.4, 3.0, 0.2),), left=((-0.4, 3.0, 0.2),))
    res = simulate(
        make_law("sgn", k1=0.0),
        _still(0.0, 0.0),
        0.02,
        2.0,
        initial=(P.h, 0.0, 0.0),
        disturbance=dist,
    )
    expected = P.a2 * 2 * 0.4 / 3.0 * (np.cos(0.2) - np.cos(3.0 * res.t + 0.2))
    assert res.theta == pytest.approx(expected, abs=1e-12)


def test_constant_acceleration_disturbance_relative_degree_2():
    # V = 0 (zero gains, regulation, no rotation) and w' = 1 rad/s^2 on both wheels
    dist = Disturbance(offset=(1.0, 1.0))
    res = simulate(
        make_law("twa", k1=0.0, k2=0.0),
        _still(0.0, 0.0),
        0.01,
        1.0,
        initial=(0.0, 0.0, 0.0),
        disturbance=dist,
    )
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
    assert res.info["e1_max_half"] < 1e-5
    assert res.info["e2_max_half"] is None


def test_bad_arguments_are_rejected():
    with pytest.raises(SimulationError):
        simulate(make_law("sta"), _still(0, 0), 0.0, 1.0)
    with pytest.raises(SimulationError):
        simulate(make_law("sta"), _still(0, 0), 1e-3, 1.0, record_every=0)
    with pytest.raises(SimulationError):
        Disturbance(right=((1.0, -1.0, 0.0),))


# ---------------------------------------------------------------- batch of scenarios

_FIELDS = ("t", "p", "a", "theta", "theta_dot", "p_d", "e1", "e2", "control", "wheel_speed", "nu")


def _batch_case(name):
    """Three scenarios: gains (L scaling), initial pose and disturbance all differ."""
    base = DEFAULT_VELOCITY_DISTURBANCE if name in ("sta", "sgn", "lin") else None
    base = DEFAULT_ACCEL_DISTURBANCE if base is None else base
    dists = [
        base,
        Disturbance(right=((0.3, 0.9, 0.5),), offset=(0.1, 0.0)),  # fewer terms: padded
        Disturbance(right=base.right, left=(*base.left, (0.1, 2.0, 0.3)), offset=(0.0, 0.2)),
    ]
    initial = np.array([[-0.7, -0.6, -0.5], [0.7, 0.6, 0.8], [0.0, 0.2, -0.3]])
    return [1.0, 1.3, 1.6], initial, dists


@pytest.mark.parametrize("name", ["sta", "sgn", "lin", "cta", "twa", "ber"])
def test_batch_scenario_equals_the_scalar_simulation(name):
    # 2 s at tau = 1e-3 on the circle: the transient (|e1| ~ 0.1 m), before the chattering
    # regime where the last-bit differences of numpy's pow against math's can grow to the
    # chattering amplitude (see the next test)
    traj = make_trajectory("circle")
    Ls, initial, dists = _batch_case(name)
    laws = [make_law(name, L=L) for L in Ls]
    batch = simulate_batch(
        laws, traj, 1e-3, 2.0, initial=initial, disturbance=dists, record_every=7, chunk=333
    )
    assert batch.size == 3 and batch.p.shape == (2, 3, len(batch.t))
    for i, L in enumerate(Ls):
        ref = simulate(
            make_law(name, L=L),
            traj,
            1e-3,
            2.0,
            initial=initial[:, i],
            disturbance=dists[i],
            record_every=7,
        )
        got = batch.scenario(i)
        for key in _FIELDS:
            want, have = getattr(ref, key), getattr(got, key)
            if want is None:
                assert have is None, key
                continue
            assert have.shape == want.shape, key
            assert np.max(np.abs(have - want)) <= 1e-12 * max(1.0, np.max(np.abs(want))), key
        for key in ("e1_max_half", "e2_max_half"):
            if ref.info[key] is None:
                assert got.info[key] is None, key
            else:
                assert got.info[key] == pytest.approx(ref.info[key], rel=1e-9, abs=1e-15), key
        assert got.info["disturbance"] == dists[i].description
    # the given law objects are not the ones run (a copy carries the per-scenario gains)
    assert all(law.state == make_law(name).state for law in laws)


@pytest.mark.parametrize("name", ["sta", "cta"])
def test_batch_shared_settings_and_converged_precision(name):
    traj = make_trajectory("circle")
    batch = simulate_batch(make_law(name), traj, 1e-3, 10.0, size=2, record_every=100)
    ref = simulate(make_law(name), traj, 1e-3, 10.0, record_every=100)
    assert batch.e1.shape == (2, 2, 100)
    # identical scenarios; the second-half maxima agree with the scalar run to the chattering
    np.testing.assert_array_equal(batch.e1_max_half[0], batch.e1_max_half[1])
    assert batch.e1_max_half[0] == pytest.approx(ref.info["e1_max_half"], rel=0.1)


def test_batch_bad_arguments_are_rejected():
    traj = _still(0, 0)
    with pytest.raises(SimulationError):
        simulate_batch([make_law("sta"), make_law("sgn")], traj, 1e-3, 0.1)
    with pytest.raises(SimulationError):
        simulate_batch([make_law("sta")] * 2, traj, 1e-3, 0.1, initial=np.zeros((3, 3)))
    with pytest.raises(SimulationError):
        simulate_batch(make_law("sta"), traj, 1e-3, 0.1, disturbance=[Disturbance()] * 2, size=3)
    with pytest.raises(SimulationError):
        simulate_batch(make_law("sta"), traj, 1e-3, 0.1, initial=(0.0, 0.0))
    with pytest.raises(SimulationError):
        simulate_batch([], traj, 1e-3, 0.1)
