"""Fleet figures: edge errors, the closest pair, and the run's summary figures."""

from __future__ import annotations

import math

import numpy as np
import pytest

from components.core.fleet_metrics import (
    FleetMetrics,
    edge_errors,
    fleet_figures_of,
    min_pair_distance,
)
from components.core.formation import Formation

TRI = Formation(((0.0, 0.5), (0.5, -0.25), (-0.5, -0.25)), ((0, 1), (1, 2)), (0,), "static")


def test_edge_errors_by_hand():
    p = np.array([[0.0, 0.5], [0.5, -0.25], [-0.5, -0.25]]) + 1.0  # the shape, shifted
    np.testing.assert_allclose(edge_errors(p, TRI), [0.0, 0.0], atol=1e-12)
    p[2] += (0.03, -0.04)  # robot 2 off by 5 cm: only edge (1, 2) sees it
    np.testing.assert_allclose(edge_errors(p, TRI), [0.0, 0.05], atol=1e-12)


def test_the_closest_pair():
    a = np.array([[0.0, 0.0], [3.0, 4.0], [0.3, 0.4]])
    assert min_pair_distance(a) == (pytest.approx(0.5), 0, 2)
    assert min_pair_distance(a[:1]) == (math.inf, -1, -1)


def test_the_figures_of_a_run():
    m = FleetMetrics(TRI, reach_m=0.015)
    shape = np.array(TRI.offsets)
    for k in range(101):  # 10 s at 10 Hz; robot 2's error 0.1 m decays to 0 at t = 5 s
        t = 0.1 * k
        p = shape.copy()
        p[2, 0] += max(0.0, 0.1 * (1 - t / 5))
        m.add(t, p, p + (1.0 if k == 50 else 0.0) * np.array([[0, 0], [0, 0], [0.5, 0.6]]))
    fig = m.figures()
    assert fig["formation_error_m"]["final"] == pytest.approx(0.0, abs=1e-12)  # last 5 s
    assert fig["formation_error_m"]["rms"] == pytest.approx(0.0, abs=1e-12)  # second half
    # the error is 0.1 (1 - t/5) <= 0.015 from t = 4.25 s on: the sample at 4.3 s
    assert fig["reach_time_s"] == pytest.approx(4.3)
    # at t = 5 s robot 2's point a is at (0, 0.35), 0.15 m from robot 0's (0, 0.5)
    assert fig["min_distance_m"] == pytest.approx(0.15)
    assert fig["min_pair"] == [0, 2]
    assert fig["min_time_s"] == pytest.approx(5.0)


def test_the_figures_of_sim_truth_messages():
    # robot 2 reaches its place at t = 2 s; robot 1 samples at other instants than the rest
    shape = np.array(TRI.offsets)

    def truth(i, t_s):
        x, y = shape[i] + ((0.1, 0.0) if i == 2 and t_s < 2.0 else (0.0, 0.0))
        return {"t": int(1e18 + t_s * 1e9), "x": x - 0.1, "y": y, "p": [x, y]}

    truths = {
        0: [truth(0, 0.02 * k) for k in range(500)],
        1: [truth(1, 0.013 + 0.03 * k) for k in range(333)],
        2: [truth(2, 0.02 * k) for k in range(500)],
    }
    fig = fleet_figures_of(truths, TRI)
    # the grid starts at robot 1's first sample, 13 ms, every 40 ms: 2.013 s is the first
    # grid time that sees robot 2 in place (its sample of 2.0 s)
    assert fig["reach_time_s"] == pytest.approx(2.0, abs=1e-6)
    assert fig["formation_error_m"]["final"] == pytest.approx(0.0, abs=1e-12)
    # closest: robots 0 and 2 while robot 2 is 0.1 m out, (0, 0.5) - (-0.4, -0.25)
    assert fig["min_distance_m"] == pytest.approx(float(np.hypot(0.4, 0.75)), abs=1e-9)
