"""Robot body: point-a kinematics (thesis eq. 2.1-2.3), motor polarity, disturbances."""

from __future__ import annotations

import math

import pytest

from firmware_sim.body import World
from firmware_sim.config import BodyParams, DisturbanceParams, MD25Config, SimConfig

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
