"""The fleet split over two network stacks: robots r01, r03 (and the arena, the camera and
the bridge) in host a's namespace, r02 and r04 in host b's, on the wall clock."""

from __future__ import annotations

from pathlib import Path

import pytest
from netns import Network, run_fleet_on_hosts

pytestmark = pytest.mark.hosts


def test_four_robot_wedge_forms_over_two_network_stacks(fleet_network: Network, tmp_path: Path):
    run = run_fleet_on_hosts(fleet_network, tmp_path, 60, ["--robots", "4", "--formation", "wedge"])
    assert run.returncodes == {"a": 0, "b": 0}, run.outputs
    s = run.summary
    e = s["formation_error_m"]
    print(
        f"\nfleet over two hosts: final {e['final'] * 1000:.1f} mm, rms {e['rms'] * 1000:.1f} mm, "
        f"reach {s['reach_time_s']} s, min distance {s['min_distance_m']:.3f} m, "
        f"contacts {s['contacts']}"
    )
    assert s["robots"] == 4 and s["clock"] == "wall", s
    # Robots on b close their loops through b's gateways to the arena's ESPinos on a.
    for rid in ("r02", "r04"):
        assert s["per_robot"][rid]["links"]["wheels"]["received"] > 600, s["per_robot"][rid]
    assert s["contacts"] == 0, s
    assert s["min_distance_m"] >= 0.34, s
    assert s["formation_error_m"]["final"] <= 0.01, s
    assert s["converged"] is True, s["reason"]
