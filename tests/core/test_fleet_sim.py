"""The offline fleet: the hexagon forms from drawn starts, led and leaderless, with no
contact, the bodies D_s apart; and what sliding modes buy against a drift."""

from __future__ import annotations

import numpy as np
import pytest

from components.core.fleet_sim import simulate_fleet
from components.core.formation import CONTACT_M, D_S, named_formation, start_poses
from components.core.safety import V_MAX

#: What D_s covers (components.core.formation): the filter keeps D_s on what it sees, 2 frames
#: (67 ms) old here, so the true points a can close by up to 2 V_MAX x 67 ms more.
DELAY_S = 2 / 30


def hexagon_run(seed, leaders=(0,), duration=60.0, **kw):
    f = named_formation("hexagon", 6, leaders=leaders)
    return simulate_fleet(f, start_poses(f, seed), duration=duration, **kw)


def check(run):
    fig = run.figures
    assert run.contacts == []
    assert fig["min_distance_m"] >= D_S - 2 * V_MAX * DELAY_S > CONTACT_M
    assert fig["formation_error_m"]["final"] <= 0.01
    assert fig["reach_time_s"] is not None


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_led_hexagon_forms_at_the_arena_centre(seed):
    run = hexagon_run(seed)
    check(run)
    # the centre is the reference's: the arena's centre
    np.testing.assert_allclose(run.p[-1].mean(axis=0), [0.0, 0.0], atol=0.01)


@pytest.mark.parametrize("seed", [1, 3])
def test_the_leaderless_hexagon_forms_where_the_robots_meet(seed):
    run = hexagon_run(seed, leaders=(), duration=80.0)
    check(run)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(1, 21))
def test_the_hexagon_forms_for_every_seed_of_the_done_when_set(seed):
    check(hexagon_run(seed))


def test_without_the_filter_the_same_start_collides():
    # the law alone, seed 1: bodies run through each other on the way (the filter's reason)
    run = hexagon_run(1, use_safety=False)
    assert run.contacts
    assert run.figures["formation_error_m"]["final"] <= 0.01


#: The linear baseline: LIN (eq. 3.48) as the proportional consensus law, k2 = k3 = 0 (with
#: the integral, k2 = 0.02, the fleet's integrators swing the formation by 0.12 m offline).
P_LIN = {"k1": 0.5, "k2": 0.0, "k3": 0.0}


def test_lin_the_linear_baseline_forms_it_too():
    check(hexagon_run(2, law="lin", gains=P_LIN))


def test_sta_holds_the_formation_under_a_drift_where_the_linear_law_keeps_an_offset():
    # a few cm/s on each robot's point a (a slope, a slipping wheel)
    f = named_formation("hexagon", 6)
    poses = np.column_stack([np.array(f.offsets), np.zeros(6)])
    poses[:, 0] -= 0.1  # points a 0.1 m behind the offsets: points p on them
    drift = 0.03 * np.random.default_rng(7).normal(size=(6, 2))
    sta = simulate_fleet(f, poses, law="sta", duration=40.0, drift=drift)
    lin = simulate_fleet(f, poses, law="lin", gains=P_LIN, duration=40.0, drift=drift)
    e_sta = sta.figures["formation_error_m"]["final"]
    e_lin = lin.figures["formation_error_m"]["final"]
    assert e_sta <= 0.01
    assert e_lin > 3 * e_sta
