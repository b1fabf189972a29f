"""Geometry of the DDR (eq. 2.2, 3.1-3.2, 3.6): hand-derived values."""

import math

import numpy as np
import pytest

from components.core import robot
from components.core.robot import RobotParamError, RobotParams

P = RobotParams()


def test_thesis_defaults_and_a1_a2():
    assert (P.r, P.d, P.h) == (0.05, 0.272, 0.1)
    assert P.a1 == pytest.approx(0.025)
    assert P.a2 == pytest.approx(0.05 / 0.272)


@pytest.mark.parametrize("h", [0.0, -0.1, math.nan, math.inf])
def test_non_positive_h_is_rejected(h):
    with pytest.raises(RobotParamError, match="h"):
        RobotParams(h=h)
    with pytest.raises(ValueError):
        robot.point_p([0.0, 0.0], 0.0, h)


def test_M_matches_eq_2_2_and_its_determinant():
    m = robot.M(P)
    assert m == pytest.approx(np.array([[0.025, 0.025], [P.a2, -P.a2]]))
    assert np.linalg.det(m) == pytest.approx(-2 * P.a1 * P.a2)


@pytest.mark.parametrize("theta", [0.0, 0.3, 2.0, -2.5])
def test_D_times_D_inv_is_identity_and_det_is_minus_2_a1_a2_h(theta):
    d = robot.D(theta, P)
    assert d @ robot.D_inv(theta, P) == pytest.approx(np.eye(2), abs=1e-12)
    assert np.linalg.det(d) == pytest.approx(-2 * P.a1 * P.a2 * P.h)


def test_D_at_zero_by_hand():
    # eq. 3.6 at theta = 0: [[a1, a1], [h a2, -h a2]]
    ha2 = 0.1 * 0.05 / 0.272
    assert robot.D(0.0, P) == pytest.approx(np.array([[0.025, 0.025], [ha2, -ha2]]))


def test_D_is_batched_with_leading_axes():
    th = np.array([[0.1, 0.2, 0.3], [1.0, 2.0, 3.0]])
    d = robot.D(th, P)
    assert d.shape == (2, 3, 2, 2)
    assert d[1, 2] == pytest.approx(robot.D(3.0, P))
    assert robot.D_dot(th, 0.5, P).shape == (2, 3, 2, 2)


def test_D_dot_is_the_time_derivative_of_D():
    th, w, dt = 0.7, 1.3, 1e-6
    fd = (robot.D(th + w * dt, P) - robot.D(th - w * dt, P)) / (2 * dt)
    assert robot.D_dot(th, w, P) == pytest.approx(fd, rel=1e-6, abs=1e-9)


def test_point_a_and_p_round_trip_and_p_dot():
    a, th, h = np.array([0.2, -0.3]), 0.5, 0.1
    p = robot.point_p(a, th, h)
    assert p == pytest.approx([0.2 + 0.1 * math.cos(0.5), -0.3 + 0.1 * math.sin(0.5)])
    assert robot.point_a(p, th, h) == pytest.approx(a)
    # eq. 3.2: pure rotation at 2 rad/s about a gives p' = 2 h [-sin, cos]
    assert robot.p_dot([0.0, 0.0], th, 2.0, h) == pytest.approx(
        [-0.2 * math.sin(0.5), 0.2 * math.cos(0.5)]
    )


def test_wheel_speeds_are_D_inv_p_dot_and_keep_the_sign():
    th = 0.4
    u = np.array([-3.0, -2.0])  # both wheels backwards
    pd = robot.D(th, P) @ u
    assert robot.wheel_speeds(pd, th, P) == pytest.approx(u)
    # forward at 0.1 m/s along theta = 0 with no rotation: both wheels 0.1 / r = 2 rad/s
    assert robot.wheel_speeds([0.1, 0.0], 0.0, P) == pytest.approx([2.0, 2.0])
    # backwards: eq. 4.2's square root would give +2; D^-1 gives -2
    assert robot.wheel_speeds([-0.1, 0.0], 0.0, P) == pytest.approx([-2.0, -2.0])


def test_wheel_speeds_batched_trailing_axis():
    th = np.array([0.0, 1.0, 2.0])
    pd = np.array([[0.1, 0.0, -0.05], [0.0, 0.1, 0.02]])
    w = robot.wheel_speeds(pd, th, P)
    for k in range(3):
        assert w[:, k] == pytest.approx(robot.D_inv(th[k], P) @ pd[:, k])


def test_drift_is_D_dot_D_inv_p_dot():
    th, pd, w = 0.9, np.array([0.05, -0.02]), 0.3
    f = robot.drift(pd, th, P, theta_dot=w)
    assert f == pytest.approx(robot.D_dot(th, w, P) @ robot.D_inv(th, P) @ pd)


def test_wheel_positions_right_wheel_on_the_right():
    right, left = robot.wheel_positions([0.0, 0.0], 0.0, 0.272)
    assert right == pytest.approx([0.0, -0.136])
    assert left == pytest.approx([0.0, 0.136])
    right, _ = robot.wheel_positions([1.0, 2.0], math.pi / 2, 0.272)
    assert right == pytest.approx([1.136, 2.0])
