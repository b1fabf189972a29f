"""The barrier filter: the closed form on one step, and pairs that keep D_s offline."""

from __future__ import annotations

import math

import numpy as np
import pytest

from components.core.fleet_sim import simulate_fleet
from components.core.formation import CONTACT_M, D_S, Formation
from components.core.safety import ACCEL_HORIZON_S, SafetyFilter, SafetyParams


def test_nobody_near_leaves_the_command_alone():
    f = SafetyFilter()
    out = f.filter((0.0, 0.0), 0.3, (0.1, 0.05), [(1, (2.0, 0.0))])
    np.testing.assert_allclose(out.q, [0.1, 0.05], atol=1e-15)
    assert not out.active


def test_a_robot_at_d_s_ahead_may_turn_but_not_advance():
    f = SafetyFilter()
    out = f.filter((0.0, 0.0), 0.0, (0.2, 0.0), [(4, (D_S, 0.0))])
    # straight at it: the approach part of q turned to the right tangent (-y), and the
    # barrier leaves v = 0 at h = 0: only turning in place
    assert out.v == pytest.approx(0.0, abs=1e-12)
    assert out.q[1] < 0  # lateral part: turning right (clockwise)
    assert out.blocked_by == (4,)


def test_the_bound_is_the_barrier_condition():
    gamma, d = 4.0, 0.5
    f = SafetyFilter(SafetyParams(gamma=gamma, zone=1e-6))
    out = f.filter((0.0, 0.0), 0.0, (0.3, 0.0), [(1, (d, 0.0))])
    # (Delta . e) v >= -(gamma / 4)(|Delta|^2 - D_s^2) with Delta . e = -d
    assert out.v == pytest.approx(gamma / 4 * (d * d - D_S * D_S) / d)


def test_an_acceleration_that_stays_safe_is_the_laws():
    f = SafetyFilter()
    out = f.accelerate((0.0, 0.0), 0.3, (0.05, 0.0), (0.4, -0.2), [(1, (2.0, 0.0))])
    np.testing.assert_allclose(out.acc, [0.4, -0.2], atol=1e-15)
    assert not out.overridden


def test_an_acceleration_past_the_barrier_brakes_to_the_bound_within_the_horizon():
    gamma, d = 4.0, 0.5
    f = SafetyFilter(SafetyParams(gamma=gamma, zone=1e-6))
    # point a moving at 0.3 m/s towards a robot d ahead, the law still pushing forwards
    out = f.accelerate((0.0, 0.0), 0.0, (0.3, 0.0), (0.5, 0.0), [(1, (d, 0.0))])
    v_bound = gamma / 4 * (d * d - D_S * D_S) / d  # the velocity barrier: 0.18 m/s
    assert out.overridden and out.command.blocked_by == (1,)
    # the acceleration that reaches the bound in the horizon: (0.18 - 0.3) / T
    np.testing.assert_allclose(out.acc, [(v_bound - 0.3) / ACCEL_HORIZON_S, 0.0], atol=1e-12)


def test_a_wall_ahead_bounds_the_speed():
    f = SafetyFilter(SafetyParams(arena=(2.0, 2.0)))
    out = f.filter((0.7, 0.0), 0.0, (0.3, 0.0), [])
    # clearance 1.0 - 0.17 - 0.05 - 0.7 = 0.08 m: v <= gamma 0.08 = 0.32, so v_max = 0.3 binds
    assert out.v == pytest.approx(0.3)
    out = f.filter((0.78, 0.0), 0.0, (0.3, 0.0), [])
    assert out.v == pytest.approx(0.0, abs=1e-12)  # no clearance left
    assert out.wall


def pair(offsets, poses, delay_steps):
    f = Formation(offsets, (), (0, 1), "static")
    run = simulate_fleet(f, np.array(poses), duration=40.0, delay_steps=delay_steps)
    dist = np.hypot(*(run.a[:, 0] - run.a[:, 1]).T)
    reached = np.hypot(*(run.p[-1] - np.array(offsets)).T).max()
    return dist.min(), reached, run.contacts


HEAD_ON = (((1.0, 0.0), (-1.0, 0.0)), [[-1.0, 0.0, 0.0], [1.0, 0.0, math.pi]])
CROSSING = (((1.5, 0.0), (0.0, 1.5)), [[-1.5, 0.0, 0.0], [0.0, -1.5, math.pi / 2]])


@pytest.mark.parametrize("case", [HEAD_ON, CROSSING], ids=["head-on", "crossing"])
def test_a_pair_keeps_d_s_and_passes(case):
    # 2 periods of 33 ms of delay: the camera's latency the filter is designed for
    closest, reached, contacts = pair(*case, delay_steps=2)
    assert closest >= D_S
    assert reached < 0.005  # both got through to their goals: no deadlock
    assert contacts == []


def test_twice_the_latency_still_keeps_the_bodies_apart():
    closest, reached, contacts = pair(*HEAD_ON, delay_steps=4)
    assert closest >= CONTACT_M + 0.05
    assert reached < 0.005
    assert contacts == []


def test_a_robot_blocked_for_stuck_s_passes_on_the_other_side_for_detour_s():
    # robot at the origin heading +x, asked straight at a robot D_s ahead: the right-hand
    # rule turns it right (q_y < 0) while the barrier holds v = 0
    f = SafetyFilter(SafetyParams(stuck_s=1.0, detour_s=0.5))
    step = 0.125  # exact in binary: the counts below are the sample's
    ahead = [(4, (D_S, 0.0))]
    sides = []
    for _ in range(16):
        out = f.filter((0.0, 0.0), 0.0, (0.2, 0.0), ahead, dt=step)
        sides.append(math.copysign(1.0, out.q[1]))
    # 1.0 s blocked (samples 0..7), then 0.5 s on the left (8..11), then right again
    assert sides[:8] == [-1.0] * 8
    assert sides[8:12] == [1.0] * 4
    assert sides[12] == -1.0
    assert f.detours == 1
    # without dt the filter keeps no time: the right-hand rule only
    g = SafetyFilter(SafetyParams(stuck_s=1.0, detour_s=0.5))
    assert all(g.filter((0.0, 0.0), 0.0, (0.2, 0.0), ahead).q[1] < 0 for _ in range(30))
    assert g.detours == 0
