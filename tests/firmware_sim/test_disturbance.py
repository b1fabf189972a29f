"""Disturbances of the emulated world (firmware_sim/disturbance.py), each measured against its
own physics: the figures are derived by hand from the EMG30 and body parameters of
firmware_sim/config.py (R 4.8 ohm, Ke 0.515 V s/rad, Kt 0.3824 N m/A, b 5.05e-4 N m s/rad,
Tc 0.0463 N m, J 3.65e-4 kg m^2; r 0.05 m, m 2.5 kg).

An unpowered robot is the MD25 at its power-up stop (speed registers 128: duty 0, the motor
shorted through its H-bridge): each motor brakes with ``Kt Ke / R`` N m s/rad of back-EMF drag.
"""

from __future__ import annotations

import math

import pytest

from firmware_sim.body import World
from firmware_sim.config import EMG30Params, MD25Config, SimConfig
from firmware_sim.disturbance import GRAVITY, Disturbance

ADDR = 0x58
P = EMG30Params()
M, R_W = 2.5, 0.05
#: Output-shaft drag of a shorted motor plus its viscous friction, N m s/rad.
DRAG = P.Kt * P.Ke / P.R + P.b
#: Inertia one wheel sees when both wheels turn alike: J + m r^2 / 2 (the yaw part cancels).
J_EFF = P.J + M * R_W**2 / 2


def world(*items: Disturbance, **cfg) -> World:
    return World(SimConfig(md25=MD25Config(timeout=False), **cfg), items)


def drive(w: World, byte: int, seconds: float) -> None:
    w.bus.write_register(ADDR, 0, byte)
    w.bus.write_register(ADDR, 1, byte)
    w.run_for(seconds)


def test_without_disturbances_the_world_has_no_disturbance_model():
    assert World(SimConfig()).disturb is None


def test_an_unpowered_robot_on_a_drift_moves_at_the_drift_speed():
    w = world(Disturbance("drift", at_s=0.5, for_s=2.0, speed_mps=0.1, direction_deg=30.0))
    w.run_for(0.5)
    assert (w.x, w.y) == (0.0, 0.0)
    w.run_for(1.0)
    assert math.hypot(w.x, w.y) / 1.0 == pytest.approx(0.1, rel=1e-9)
    w.run_for(2.0)  # the drift ends at 2.5 s
    assert w.x == pytest.approx(0.2 * math.cos(math.radians(30)), rel=1e-9)
    assert w.y == pytest.approx(0.2 * math.sin(math.radians(30)), rel=1e-9)
    assert w.w == [0.0, 0.0] and w.theta == 0.0  # the wheels do not feel it


def test_a_periodic_drift_moves_by_the_integral_of_its_sine():
    # speed 0.1 sin(2 pi 0.25 (t - 1)) for 2 s: integral 0.1 (1 - cos(pi)) / (pi / 2) = 0.4 / pi
    w = world(Disturbance("drift", at_s=1.0, for_s=2.0, speed_mps=0.1, frequency_hz=0.25))
    w.run_for(4.0)
    assert w.x == pytest.approx(0.4 / math.pi, rel=2e-3)
    assert abs(w.y) < 1e-12


def _slope_torque(angle_deg: float, mass: float = M) -> float:
    return R_W * mass * GRAVITY * math.sin(math.radians(angle_deg)) / 2


def test_on_a_slope_the_body_starts_at_g_sin_alpha_less_the_friction():
    # the first step from rest: no back-EMF yet; per wheel (T - Tc) / (J + m r^2 / 2)
    w = world(Disturbance("slope", at_s=0.0, angle_deg=10.0))
    w.step()
    a = (_slope_torque(10.0) - P.Tc) / J_EFF
    assert w.w[0] == pytest.approx(a * w.dt, rel=1e-9)
    assert w.w[1] == pytest.approx(a * w.dt, rel=1e-9)
    # body acceleration: g sin(alpha) m r^2 / 2 / J_eff less Tc r / J_eff, about 2.7 m/s^2
    body = GRAVITY * math.sin(math.radians(10)) * M * R_W**2 / 2 / J_EFF - P.Tc * R_W / J_EFF
    assert R_W * w.w[0] / w.dt == pytest.approx(body, rel=1e-9)


def test_on_a_slope_the_back_emf_drag_sets_the_rolling_speed():
    # terminal speed: T_slope = Tc + (Kt Ke / R + b) w  ->  w = (T - Tc) / drag, 1.45 rad/s
    w = world(Disturbance("slope", at_s=0.0, angle_deg=10.0))
    w.run_for(1.5)  # about 18 time constants J_eff / drag = 84 ms
    expect = (_slope_torque(10.0) - P.Tc) / DRAG
    assert w.w[0] == pytest.approx(expect, rel=5e-3)
    assert w.x > 0.05 and abs(w.y) < 1e-9


def test_the_slopes_direction_is_downhill_and_across_the_heading_it_is_held():
    down = world(Disturbance("slope", at_s=0.0, angle_deg=10.0, direction_deg=180.0))
    across = world(Disturbance("slope", at_s=0.0, angle_deg=10.0, direction_deg=90.0))
    down.run_for(1.0)
    across.run_for(1.0)
    assert down.x < -0.05
    assert across.w == [0.0, 0.0] and across.x == 0.0  # cos 90 deg: only the lateral part


def test_a_gentle_slope_stays_within_the_motors_friction():
    # 5 deg: 0.0534 N m per wheel against Tc 0.0463 N m breaks away; 4 deg (0.0428) does not
    held = world(Disturbance("slope", at_s=0.0, angle_deg=4.0))
    held.run_for(1.0)
    assert _slope_torque(4.0) < P.Tc and held.w == [0.0, 0.0]


def test_on_a_slip_patch_the_ground_speed_is_one_minus_s_of_the_wheels():
    w = world(Disturbance("slip_patch", at_s=0.0, region=(0.1, -1.0, 10.0, 1.0), slip=(0.5, 0.5)))
    drive(w, 100, 1.0)
    x0, a0 = w.x, w.wheel_angle[0]
    assert x0 > 0.1  # inside the patch
    drive(w, 100, 0.5)
    assert (w.x - x0) / (w.wheel_angle[0] - a0) == pytest.approx(0.5 * R_W, rel=1e-6)


def test_outside_the_slip_patch_the_wheels_grip():
    w = world(Disturbance("slip_patch", at_s=0.0, region=(5.0, 5.0, 6.0, 6.0), slip=(0.5, 0.5)))
    drive(w, 100, 1.0)
    assert w.x == pytest.approx(R_W * w.wheel_angle[0], rel=1e-6)


def test_a_slip_patch_on_one_wheel_turns_the_robot():
    # omega = r ((1 - s_r) w_r - w_l) / d: the right wheel slipping turns it clockwise
    w = world(Disturbance("slip_patch", at_s=0.0, region=(-1.0, -1.0, 1.0, 1.0), slip=(0.3, 0.0)))
    drive(w, 100, 1.0)
    th0, wr, wl = w.theta, w.w[0], w.w[1]
    w.run_for(0.01)
    assert (w.theta - th0) / 0.01 == pytest.approx(R_W * (0.7 * wr - wl) / 0.275, rel=1e-2)


def _after_push(dw: float, dt: float) -> float:
    # the step of the push: the wheel at dw, its current from 0 towards -Ke dw / R over dt,
    # then braked by Kt i + b dw + Tc through J_eff
    i = -P.Ke * dw / P.R * (1 - math.exp(-P.R * dt / P.L))
    return dw + dt * (P.Kt * i - P.b * dw - P.Tc) / J_EFF


def test_a_push_changes_the_speed_by_the_impulse_over_the_mass_the_wheels_feel():
    # v = P / (m + 2 J / r^2) along the heading: 1 N s gives 0.358 m/s
    w = world(Disturbance("push", at_s=0.1, impulse_ns=1.0))
    w.run_for(0.1)
    assert w.w == [0.0, 0.0]
    w.step()
    dw = R_W * 1.0 / 2 / J_EFF
    assert R_W * dw == pytest.approx(1.0 / (M + 2 * P.J / R_W**2), rel=1e-12)
    assert w.w[0] == pytest.approx(_after_push(dw, w.dt), rel=1e-9)
    w.run_for(2.0)
    assert w.w == [0.0, 0.0] and w.x > 0.01  # pushed once, braked to rest


def test_a_push_across_the_heading_is_held_by_the_wheels():
    w = world(Disturbance("push", at_s=0.0, impulse_ns=1.0, direction_deg=90.0))
    w.run_for(0.5)
    assert w.w == [0.0, 0.0] and w.x == 0.0 and w.y == 0.0


def test_a_payload_scales_the_mass_the_slope_pulls_and_the_wheels_carry():
    k = 2.0
    w = world(
        Disturbance("slope", at_s=0.0, angle_deg=10.0),
        Disturbance("payload", at_s=0.0, for_s=2.0, factor=k),
    )
    w.step()
    j_k = P.J + k * M * R_W**2 / 2
    assert w.w[0] == pytest.approx((_slope_torque(10.0, k * M) - P.Tc) / j_k * w.dt, rel=1e-9)
    w.run_for(1.5)
    assert w.w[0] == pytest.approx((_slope_torque(10.0, k * M) - P.Tc) / DRAG, rel=5e-3)
    w.run_for(1.5)  # the payload is gone at 2 s: the nominal rolling speed again
    assert w.payload == 1.0
    assert w.w[0] == pytest.approx((_slope_torque(10.0) - P.Tc) / DRAG, rel=5e-3)


def test_without_regulation_a_load_torque_slows_the_wheel_by_torque_over_drag():
    # same duty, so the speed drops by T / (Kt Ke / R + b) (the Coulomb term does not change)
    cfg = {"md25": MD25Config(timeout=False, regulation=False)}
    free = World(SimConfig(**cfg))
    loaded = World(SimConfig(**cfg), [Disturbance("torque", at_s=0.0, torque_nm=(-0.05, -0.05))])
    for w in (free, loaded):
        drive(w, 100, 2.0)
    assert free.w[0] - loaded.w[0] == pytest.approx(0.05 / DRAG, rel=1e-2)


def test_the_md25_regulator_fights_the_load_torque():
    free, loaded = world(), world(Disturbance("torque", at_s=0.0, torque_nm=(-0.05, -0.05)))
    for w in (free, loaded):
        drive(w, 100, 3.0)
    open_loop_drop = 0.05 / DRAG  # 1.2 rad/s without regulation
    assert abs(free.w[0] - loaded.w[0]) < 0.1 * open_loop_drop
    assert loaded.md25.duty[0] < free.md25.duty[0] < 0  # more duty (reverse drives forward)


def test_a_periodic_torque_shakes_the_wheel_as_a_first_order_lag():
    # w' = (T sin(2 pi f t) - drag w) / J_eff: amplitude T / drag / sqrt(1 + (2 pi f tau)^2)
    f, amp = 1.0, 0.05
    cfg = {"md25": MD25Config(timeout=False, regulation=False)}
    w = World(
        SimConfig(**cfg), [Disturbance("torque", at_s=2.0, torque_nm=(amp, amp), frequency_hz=f)]
    )
    drive(w, 100, 2.0)
    base = w.w[0]
    w.run_for(3.0)  # transient gone (tau 84 ms)
    peak = 0.0
    for _ in range(1000):
        w.step()
        peak = max(peak, abs(w.w[0] - base))
    tau = J_EFF / DRAG
    assert peak == pytest.approx(amp / DRAG / math.sqrt(1 + (2 * math.pi * f * tau) ** 2), rel=3e-2)
