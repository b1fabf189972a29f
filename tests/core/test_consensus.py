"""The formation law: e_i against a hand computation, the target point, the command."""

from __future__ import annotations

import numpy as np
import pytest

from components.core.consensus import (
    FormationLaw,
    Governor,
    Neighbour,
    formation_errors,
    leader_hops,
)
from components.core.formation import Formation, named_formation
from components.core.laws import make_law
from components.core.robot import D
from components.core.trajectories import Reference

# robots 0 - 1 - 2 in a chain, robot 0 leads
CHAIN = Formation(((0.0, 0.5), (0.5, -0.25), (-0.5, -0.25)), ((0, 1), (1, 2)), (0,), "static")
P = np.array([[1.0, 0.0], [0.0, 1.0], [2.0, 2.0]])
P_D = np.array([0.2, 0.1])
REF = Reference(P_D, np.array([0.05, 0.0]), np.zeros(2))
#: e_i = sum_j a_ij ((p_i - p_j) - (c_i - c_j)) + b_i (p_i - p_d - c_i), by hand with b_0 = 1:
#: e_0 = ((1, -1) - (-0.5, 0.75)) + ((1, 0) - (0.2, 0.1) - (0, 0.5)) = (2.3, -2.35)
#: e_1 = ((-1, 1) - (0.5, -0.75)) + ((-2, -1) - (1, 0)) = (-4.5, 0.75)
#: e_2 = (2, 1) - (-1, 0) = (3, 1)
E_HAND = np.array([[2.3, -2.35], [-4.5, 0.75], [3.0, 1.0]])


def neighbours(p_dot=((0.1, 0.0), (0.0, 0.0), (0.0, 0.2))):
    return {j: Neighbour(tuple(P[j]), p_dot[j]) for j in range(3)}


def test_the_formation_error_is_the_hand_computed_one():
    np.testing.assert_allclose(formation_errors(P, CHAIN, P_D, pinning=1.0), E_HAND, atol=1e-12)


@pytest.mark.parametrize("i", range(3))
def test_each_robot_computes_its_own_error_from_its_neighbours(i):
    law = FormationLaw(CHAIN, i, make_law("sta"), pinning=1.0)
    step = law.velocity(0.01, P[i], neighbours(), REF)
    np.testing.assert_allclose(step.e, E_HAND[i], atol=1e-12)
    np.testing.assert_allclose(step.e1, E_HAND[i] / law.weight, atol=1e-12)


def test_the_target_is_the_point_the_neighbours_imply():
    law = FormationLaw(CHAIN, 1, make_law("sta"))
    target = law.target(neighbours(), REF)
    # r_1 = ((p_0 + c_1 - c_0) + (p_2 + c_1 - c_2)) / 2 = ((1.5, -0.75) + (3, 2)) / 2
    np.testing.assert_allclose(target.p, [2.25, 0.625])
    # r_1' = kappa (p_0' + p_2') / 2 with kappa = 0.5
    np.testing.assert_allclose(target.p_dot, [0.025, 0.05])


def test_a_leader_is_pinned_to_the_reference_with_its_gain():
    law = FormationLaw(CHAIN, 0, make_law("sta"), pinning=3.0)
    target = law.target(neighbours(), REF)
    # r_0 = ((p_1 + c_0 - c_1) + 3 (p_d + c_0)) / 4 = ((-0.5, 1.75) + 3 (0.2, 0.6)) / 4
    np.testing.assert_allclose(target.p, [0.025, 0.8875])
    # r_0' = (0.5 p_1' + 3 p_d') / 4
    np.testing.assert_allclose(target.p_dot, [0.0375, 0.0])


def test_the_sta_command_moves_point_p_by_nu_plus_the_target_velocity():
    law = FormationLaw(CHAIN, 1, make_law("sta", k1=1.0, k2=0.0))
    step = law.velocity(0.01, P[1], neighbours(), REF)
    # e1 = p_1 - r_1 = (-2.25, 0.375); nu = -k1 [e1]^(1/2) (eq. 3.17, eta = 0 at start)
    nu = np.array([1.5, -np.sqrt(0.375)])
    np.testing.assert_allclose(step.nu, nu)
    np.testing.assert_allclose(step.q, nu + np.array([0.025, 0.05]))
    # the wheels realise q: D(theta) u = q (eq. 3.5)
    theta = 0.7
    u = law.wheels(step.q, theta)
    np.testing.assert_allclose(D(theta, law.robot) @ np.array(u), step.q, atol=1e-12)


def test_the_voltage_laws_track_the_governed_point():
    law = FormationLaw(CHAIN, 2, make_law("cta"))
    dt = 0.01
    vr, vl, step = law.voltage(dt, P[2], 0.0, (0.0, 0.2), 0.0, neighbours(), REF)
    # robot 2's only neighbour is robot 1, at rest: r_2 = p_1 + c_2 - c_1 = (-1, 1), r_2' = 0.
    # The governed point starts at p_2 = (2, 2) and closes on r_2 at 0.1 m/s:
    g_dot = 0.1 * np.array([-3.0, -1.0]) / np.sqrt(10.0)
    np.testing.assert_allclose(step.target.p, P[2] + dt * g_dot)
    np.testing.assert_allclose(step.e1, -dt * g_dot, atol=1e-15)  # p_2 - g
    np.testing.assert_allclose(step.e2, np.array([0.0, 0.2]) - g_dot)  # p_2' - g'
    np.testing.assert_allclose(step.e, E_HAND[2])  # the formation's own error, e_2
    assert step.q is None
    assert np.isfinite(vr) and np.isfinite(vl) and vr != vl


def test_the_governor_closes_at_its_speed_then_moves_with_its_target():
    gov = Governor(speed=0.1)
    target = Reference(np.array([0.3, 0.4]), np.array([0.0, 0.0]), np.zeros(2))
    out = gov.step(0.5, (0.0, 0.0), target)  # 0.5 m away: 0.05 m closer after 0.5 s
    np.testing.assert_allclose(out.p, [0.03, 0.04])
    np.testing.assert_allclose(out.p_dot, [0.06, 0.08])
    for _ in range(9):  # 0.45 m left at 0.05 m a step: reached, then captured
        out = gov.step(0.5, (9.0, 9.0), target)  # the robot's point matters only at the start
    np.testing.assert_allclose(out.p, [0.3, 0.4], atol=1e-12)
    moving = Reference(np.array([0.31, 0.4]), np.array([0.02, 0.0]), np.zeros(2))
    assert gov.step(0.5, (9.0, 9.0), moving) is moving  # captured: the target itself
    gov.reset()
    # released: from the robot's point, r' plus 0.1 m/s towards r: (0.02, -0.1) for 0.1 s
    np.testing.assert_allclose(gov.step(0.1, (0.31, 0.5), moving).p, [0.312, 0.49])


def test_a_governor_speed_must_be_positive():
    with pytest.raises(ValueError, match="governor speed must be a finite number > 0"):
        Governor(speed=0.0)


def test_a_missing_neighbour_is_refused():
    law = FormationLaw(CHAIN, 1, make_law("sta"))
    with pytest.raises(ValueError, match=r"no estimate of neighbour\(s\) \[2\]"):
        law.velocity(0.01, P[1], {0: neighbours()[0]}, REF)


def test_hops_count_the_edges_to_the_nearest_leader():
    hexagon = named_formation("hexagon", 6)
    assert leader_hops(CHAIN) == (0, 1, 2)
    assert leader_hops(named_formation("wedge", 4)) == (0, 1, 1, 2)
    # the ring 0-1-2-3-4-5 with the diagonals 0-3, 1-4, 2-5, robot 0 leading
    assert leader_hops(hexagon) == (0, 1, 2, 1, 2, 1)
    assert leader_hops(Formation(CHAIN.offsets, CHAIN.edges, (), "static")) == (0, 0, 0)


def test_a_neighbour_farther_from_the_leader_weighs_child_weight():
    law = FormationLaw(CHAIN, 1, make_law("sta"), child_weight=0.5)
    assert law.a == {0: 1.0, 2: 0.5} and law.weight == 1.5
    target = law.target(neighbours(), REF)
    # r_1 = ((p_0 + c_1 - c_0) + 0.5 (p_2 + c_1 - c_2)) / 1.5 = ((1.5, -0.75) + (1.5, 1)) / 1.5
    np.testing.assert_allclose(target.p, [2.0, 0.25 / 1.5])
    # r_1' = kappa (p_0' + 0.5 p_2') / 1.5 with kappa = 0.5
    np.testing.assert_allclose(target.p_dot, [0.05 / 1.5, 0.05 / 1.5])


def test_with_child_weight_0_each_robot_follows_its_parent_and_the_leader_the_reference():
    follower = FormationLaw(CHAIN, 1, make_law("sta"), child_weight=0.0, feedforward=1.0)
    target = follower.target(neighbours(), REF)
    np.testing.assert_allclose(target.p, P[0] + np.array(CHAIN.offsets[1]) - CHAIN.offsets[0])
    np.testing.assert_allclose(target.p_dot, [0.1, 0.0])  # its parent's whole velocity
    leader = FormationLaw(CHAIN, 0, make_law("sta"), pinning=3.0, child_weight=0.0)
    target = leader.target(neighbours(), REF)
    np.testing.assert_allclose(target.p, P_D + np.array(CHAIN.offsets[0]))
    np.testing.assert_allclose(target.p_dot, REF.p_dot)


def test_a_leaderless_formation_keeps_every_weight():
    ring = Formation(CHAIN.offsets, CHAIN.edges, (), "static")
    law = FormationLaw(ring, 1, make_law("sta"), child_weight=0.0)
    assert law.a == {0: 1.0, 2: 1.0}


def test_a_child_weight_outside_0_1_is_refused():
    with pytest.raises(ValueError, match=r"child_weight must be in \[0, 1\]"):
        FormationLaw(CHAIN, 1, make_law("sta"), child_weight=1.5)
