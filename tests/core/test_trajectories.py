"""Reference trajectories (eq. 3.25, 3.27, 3.50/4.34, 3.55): values and derivatives."""

import math

import numpy as np
import pytest

from components.core.trajectories import TrajectoryError, make_trajectory

NAMES = ["regulation", "line", "circle", "lemniscate"]


@pytest.mark.parametrize("name", NAMES)
def test_derivatives_match_finite_differences(name):
    traj = make_trajectory(name)
    t, dt = np.linspace(0.0, 70.0, 57), 1e-4
    ref, plus, minus = traj(t), traj(t + dt), traj(t - dt)
    assert ref.p_dot == pytest.approx((plus.p - minus.p) / (2 * dt), abs=1e-8)
    assert ref.p_ddot == pytest.approx((plus.p_dot - minus.p_dot) / (2 * dt), abs=1e-8)


def test_shapes_scalar_and_array():
    traj = make_trajectory("circle")
    assert traj(1.0).p.shape == (2,)
    assert traj(np.arange(5.0)).p_ddot.shape == (2, 5)
    assert make_trajectory("regulation")(np.arange(3.0)).p.shape == (2, 3)


def test_thesis_values_by_hand():
    c = make_trajectory("circle")
    w = 2 * math.pi / 60
    ref = c(15.0)  # quarter period
    assert ref.p == pytest.approx([0.0, 0.7], abs=1e-12)
    assert ref.p_dot == pytest.approx([-0.7 * w, 0.0], abs=1e-12)
    assert ref.p_ddot == pytest.approx([0.0, -0.7 * w * w], abs=1e-12)
    assert make_trajectory("regulation")(3.0).p == pytest.approx([0.7, -0.35])
    assert make_trajectory("line")(10.0).p == pytest.approx([0.8, 0.8])
    lem = make_trajectory("lemniscate")(15.0)
    assert lem.p == pytest.approx([0.0, 0.0], abs=1e-12)
    assert lem.p_dot == pytest.approx([-0.7 * w, -0.7 * w], abs=1e-12)


def test_parameters_centre_radius_period_start_time():
    c = make_trajectory("circle", radius=2.0, period=10.0, center=(1.0, -1.0), t0=2.5)
    assert c(2.5).p == pytest.approx([3.0, -1.0])
    assert c(5.0).p == pytest.approx([1.0, 1.0], abs=1e-12)


def test_composition_sum_and_offset():
    a, b = make_trajectory("circle"), make_trajectory("line", mx=0.1, my=0.0, bx=0.0, by=0.0)
    s = a + b
    t = np.array([1.0, 7.0])
    for field in range(3):
        assert s(t)[field] == pytest.approx(a(t)[field] + b(t)[field])
    o = a.offset(0.5, -0.25)
    assert o(0.0).p == pytest.approx([1.2, -0.25])
    assert o(0.0).p_dot == pytest.approx(a(0.0).p_dot)


def test_unknown_name_or_parameter_is_an_error():
    with pytest.raises(TrajectoryError, match="unknown trajectory"):
        make_trajectory("spiral")
    with pytest.raises(TrajectoryError, match="radius"):
        make_trajectory("line", radius=1.0)
    with pytest.raises(TrajectoryError):
        make_trajectory("circle", radius=-1.0)
    with pytest.raises(TrajectoryError):
        make_trajectory("circle", period=math.nan)


@pytest.mark.parametrize("name", NAMES)
def test_at_is_call_at_one_instant(name):
    # the plain-float form a controller's step uses, held to the array form: within 1e-12
    # (math's and numpy's cos and sin may round apart; on most machines they are equal)
    kwargs = {} if name in ("regulation", "line") else {"center": (0.3, -0.2), "t0": 1.5}
    traj = make_trajectory(name, **kwargs)
    for t in np.linspace(-3.0, 130.0, 401):
        got, ref = traj.at(float(t)), traj(float(t))
        for pair, arr in zip(got, ref, strict=True):
            assert all(type(v) is float for v in pair)
            assert pair == pytest.approx(arr.tolist(), rel=1e-12, abs=1e-12)
    offset = traj.offset(0.1, -0.4)  # Sum: the general route through __call__
    assert offset.at(2.0).p == pytest.approx(np.add(traj(2.0).p, (0.1, -0.4)).tolist(), abs=1e-12)
