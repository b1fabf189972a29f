"""multihost across three network stacks: each host group in its own namespace."""

from __future__ import annotations

from pathlib import Path

from netns import Network, run_profile_on_hosts
from support import truth_hz


def test_multihost_tracks_across_three_network_stacks(network: Network, tmp_path: Path):
    run = run_profile_on_hosts(network, tmp_path, "multihost", duration=6)
    assert run.returncodes == {"control": 0, "vision": 0, "emulators": 0}, run.outputs
    s = run.summary
    assert s["converged"] is True, s["reason"]
    assert s["messages"]["sim/truth"] > 0.8 * truth_hz() * 6 and s["messages"]["gateway/sent"] > 100
    # STA on the circle with the realistic camera, as on sim (README figures: 3-5 mm).
    assert s["e_max"] <= 0.020, s
