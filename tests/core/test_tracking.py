"""Tracking transforms (eq. 3.15, 4.16-4.17) against hand values."""

import math

import numpy as np
import pytest

from components.core.laws import make_law
from components.core.robot import D, RobotParams
from components.core.tracking import MotorParams, TrackingController, TrackingError
from components.core.trajectories import make_trajectory

R, W = 0.7, 2 * math.pi / 60
P = RobotParams()


def test_velocity_command_on_the_reference_is_D_inv_p_d_dot():
    ctl = TrackingController(make_law("sta"), make_trajectory("circle"))
    cmd = ctl.update(0.0, 1e-3, [0.7, 0.0], 0.0)
    # e1 = 0 -> nu = 0; at theta = 0: v = 0, omega = R w / h -> w_r = -w_l = R w / (2 h a2)
    wr = R * W / (2 * P.h * P.a2)
    assert cmd.kind == "velocity" and cmd.e2 is None
    assert (cmd.right, cmd.left) == pytest.approx((wr, -wr))
    assert cmd.e1 == pytest.approx([0.0, 0.0])
    assert cmd.reference.p_dot == pytest.approx([0.0, R * W])


def test_velocity_command_applies_nu():
    law = make_law("sgn", k1=0.2)
    ctl = TrackingController(law, make_trajectory("regulation", bx=0.0, by=0.0))
    th = 0.6
    cmd = ctl.update(1.0, 1e-3, [0.1, -0.1], th)
    # nu = (-0.2, +0.2), p_d' = 0 -> D(theta) u = nu
    assert D(th, P) @ np.array([cmd.right, cmd.left]) == pytest.approx([-0.2, 0.2])
    assert cmd.nu == pytest.approx([-0.2, 0.2])


def test_voltage_command_on_the_reference_compensates_the_drift():
    ctl = TrackingController(make_law("cta"), make_trajectory("circle"), motor=MotorParams())
    cmd = ctl.update(0.0, 1e-3, [0.7, 0.0], 0.0, p_dot=[0.0, R * W], theta_dot=R * W / P.h)
    # f = theta' [-h omega, 0] = [-R^2 w^2 / h, 0]; u = -f + p_d'' = [R w^2 (R/h - 1), 0]
    qx = R * W * W * (R / P.h - 1)
    v = 0.5 * qx / P.a1 / 187.0
    assert cmd.kind == "voltage"
    assert (cmd.right, cmd.left) == pytest.approx((v, v))
    assert cmd.e2 == pytest.approx([0.0, 0.0])


def test_voltage_command_needs_p_dot_and_finite_input():
    ctl = TrackingController(make_law("twa"), make_trajectory("circle"))
    with pytest.raises(TrackingError, match="p_dot"):
        ctl.update(0.0, 1e-3, [0.0, 0.0], 0.0)
    with pytest.raises(TrackingError):
        ctl.update(0.0, 1e-3, [math.nan, 0.0], 0.0, p_dot=[0.0, 0.0])
    with pytest.raises(TrackingError):
        ctl.update(0.0, 0.0, [0.0, 0.0], 0.0, p_dot=[0.0, 0.0])
    with pytest.raises(TrackingError):
        MotorParams(d_right=0.0)


def test_reset_restarts_the_integrators():
    ctl = TrackingController(make_law("sta"), make_trajectory("regulation"))
    first = ctl.update(0.0, 0.1, [0.0, 0.0], 0.0)
    ctl.update(0.1, 0.1, [0.0, 0.0], 0.0)
    ctl.reset()
    again = ctl.update(0.0, 0.1, [0.0, 0.0], 0.0)
    assert (again.right, again.left) == pytest.approx((first.right, first.left))


def test_motor_compensation_adds_back_emf_and_friction_at_the_reference_wheel_speeds():
    args = (0.0, 1e-3, [0.6, 0.1], 0.5)
    kw = {"p_dot": [0.02, 0.07], "theta_dot": 0.1}
    plain = TrackingController(make_law("twa"), make_trajectory("circle")).update(*args, **kw)
    motor = MotorParams(emf=0.5, coulomb_v=0.72)
    comp = TrackingController(make_law("twa"), make_trajectory("circle"), motor=motor)
    cmd = comp.update(*args, **kw)
    # the wheel speeds that move p along the circle at t = 0: D(theta)^-1 p_d'(0) (eq. 3.15)
    w = np.linalg.solve(D(0.5, P), [0.0, R * W])
    assert w[0] > 0 > w[1]  # heading 0.5 rad, p_d' along +y: the friction signs differ
    assert cmd.right == pytest.approx(plain.right + 0.5 * w[0] + 0.72)
    assert cmd.left == pytest.approx(plain.left + 0.5 * w[1] - 0.72)
    with pytest.raises(TrackingError):
        MotorParams(emf=-0.1)
