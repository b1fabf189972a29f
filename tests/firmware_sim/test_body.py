"""Robot body: point-a kinematics (thesis eq. 2.1-2.3), motor polarity, disturbances."""

from __future__ import annotations

import math

import pytest

from firmware_sim.body import World
from firmware_sim.config import BodyParams, DisturbanceParams, MD25Config, SimConfig
from firmware_sim.emg30 import accelerations, integrate_speed

ADDR = 0x58


def drive(world: World, b1: int, b2: int, seconds: float) -> None:
    for _ in range(max(1, round(seconds / 0.5))):
        world.bus.write_register(ADDR, 0, b1)
        world.bus.write_register(ADDR, 1, b2)
        world.run_for(min(0.5, seconds))


def test_eq_a1_bytes_below_128_drive_the_robot_forward():
    world = World(SimConfig())
    drive(world, 100, 100, 1.0)
    assert world.x > 0.05
    assert abs(world.y) < 1e-9 and abs(world.theta) < 1e-9
    assert world.w[0] > 0 and world.w[1] > 0


def test_polarity_plus_one_reverses_the_robot():
    world = World(SimConfig(body=BodyParams(polarity=(1, 1))))
    drive(world, 100, 100, 1.0)
    assert world.x < -0.05


def test_straight_line_distance_is_r_times_wheel_angle():
    world = World(SimConfig(theta=math.pi / 2))
    drive(world, 64, 64, 1.5)
    assert world.y == pytest.approx(0.05 * world.wheel_angle[0], rel=1e-6)
    assert abs(world.x) < 1e-9


def test_spin_in_place_yaw_rate_is_r_delta_w_over_full_track():
    world = World(SimConfig())
    drive(world, 64, 192, 1.5)  # right forward, left backward
    th0, w = world.theta, list(world.w)
    world.run_for(0.1)
    rate = (world.theta - th0) / 0.1
    assert rate == pytest.approx(0.05 * (w[0] - w[1]) / 0.275, rel=0.01)
    assert math.hypot(world.x, world.y) < 2e-3  # point a barely moves (regulators differ)


def test_truth_message_fields():
    world = World(SimConfig(x=-0.7, y=0.7, theta=0.0))
    drive(world, 64, 64, 0.5)
    msg = world.truth(123)
    assert msg["t"] == 123
    assert msg["p"] == pytest.approx(
        [msg["x"] + 0.1 * math.cos(msg["theta"]), msg["y"] + 0.1 * math.sin(msg["theta"])]
    )
    assert len(msg["md25"]) == 17 and all(0 <= v <= 255 for v in msg["md25"])
    assert msg["encoder"][0] < 0 < msg["wheel_speed"][0]  # MD25 counts vs robot sense
    assert msg["current"][0] > 0  # robot sense


def test_slip_shortens_the_distance():
    world = World(SimConfig(disturbance=DisturbanceParams(slip=(0.2, 0.2))))
    drive(world, 64, 64, 1.0)
    assert world.x == pytest.approx(0.8 * 0.05 * world.wheel_angle[0], rel=1e-6)


def test_unequal_motors_curve_without_regulation_and_less_with_it():
    scale = (1.0, 0.9)
    off = World(SimConfig(motor_scale=scale, md25=MD25Config(regulation=False)))
    on = World(SimConfig(motor_scale=scale))
    drive(off, 64, 64, 2.0)
    drive(on, 64, 64, 2.0)
    assert abs(off.theta) > 0.05
    assert abs(on.theta) < abs(off.theta) / 3


def _reference_step(world: World) -> None:
    """World.step as the composition of the parts' own calls (no disturbances): the readable
    form that the written-out hot path must reproduce float for float."""
    dt, md, (m1, m2), pol = world.dt, world.md25, world.motors, world.polarity
    duty1, duty2 = md.sense_and_step(world.battery.voltage, m1.current, m2.current, dt, world.t)
    v_bat = world.battery.step(duty1 * m1.current + duty2 * m2.current, dt)
    w_r, w_l = world.w
    i1 = m1.electrical_step(duty1 * v_bat, pol[0] * w_r, dt)
    i2 = m2.electrical_step(duty2 * v_bat, pol[1] * w_l, dt)
    p1, p2 = m1.params, m2.params
    t_r = pol[0] * p1.Kt * i1 - p1.b * w_r + world._load[0]
    t_l = pol[1] * p2.Kt * i2 - p2.b * w_l + world._load[1]
    a_r, a_l = accelerations(
        world._m11, world._m12, world._m22, t_r, t_l, w_r, w_l, *world._coulomb
    )
    w_r, w_l = integrate_speed(w_r, a_r, dt), integrate_speed(w_l, a_l, dt)
    world.w = [w_r, w_l]
    world.wheel_angle[0] += w_r * dt
    world.wheel_angle[1] += w_l * dt
    g_r, g_l = world._grip[0] * w_r, world._grip[1] * w_l
    v = world.r * (g_r + g_l) / 2
    omega = world.r * (g_r - g_l) / world.d
    mid = world.theta + omega * dt / 2
    world.x += v * dt * math.cos(mid)
    world.y += v * dt * math.sin(mid)
    world.theta += omega * dt
    world.t += dt
    world.steps += 1


def _state(world: World) -> tuple:
    m1, m2 = world.motors
    return (
        world.x, world.y, world.theta, *world.w, *world.wheel_angle, m1.current, m2.current,
        m1.voltage, world.battery.voltage, world.md25.encoder(0), world.md25.encoder(1),
        *world.md25.duty, *world.md25.snapshot(),
    )  # fmt: skip


@pytest.mark.parametrize("regulation", [True, False])
def test_step_is_float_for_float_the_parts_calls(regulation):
    # from rest (stiction), ramps both ways, a reversal through zero, a spin, the timeout
    config = SimConfig(
        md25=MD25Config(regulation=regulation),
        disturbance=DisturbanceParams(slip=(0.1, 0.0), rolling_resistance=(0.02, 0.0)),
    )
    fast, ref = World(config), World(config)
    for b1, b2, seconds in ((100, 90, 0.6), (160, 200, 0.7), (60, 200, 0.5), (128, 128, 2.6)):
        for world in (fast, ref):
            world.bus.write_register(ADDR, 0, b1)
            world.bus.write_register(ADDR, 1, b2)
        for _ in range(round(seconds / fast.dt)):
            fast.step()
            _reference_step(ref)
            assert _state(fast) == _state(ref)
    assert fast.md25.counters["timeouts"] == 1 and fast.w == [0.0, 0.0]


def test_md25_snapshot_is_each_register_as_read():
    world = World(SimConfig(md25=MD25Config(regulation=False)))
    drive(world, 30, 220, 1.0)  # encoders of both signs, currents, a mode-0 pair
    world.bus.read_registers(ADDR, 2, 8)  # capture both encoders into the latches
    world.bus.write_register(ADDR, 16, 0x31)
    md = world.md25
    assert md.snapshot() == [md.register(r) for r in range(17)]
    assert md.snapshot()[2] == 0xFF and md.snapshot()[6] == 0x00  # negative, positive count
