"""The fleet summary's figures on hand-made truths: distances, contacts, formation error."""

from __future__ import annotations

import math

import pytest

from components.contract import CONTACT
from components.core import messages
from components.core.formation import Formation
from components.monitor.fleet import CONTACT_LOG, FleetCollector, FleetStream, fleet_summary

S = 1_000_000_000  # ns per second
#: Two robots whose points p sit 0.5 m apart along x, one edge, robot 0 leads.
PAIR = Formation(offsets=((-0.25, 0.0), (0.25, 0.0)), edges=((0, 1),), leaders=(0,))


def truth(t_s: float, x: float, y: float, p: tuple[float, float] | None = None) -> dict:
    return {"t": round(t_s * S), "x": x, "y": y, "p": list(p or (x, y))}


def head_on(stream: FleetStream, gap: callable, t_end: float = 2.0, dt: float = 0.01) -> None:
    """Two robots on the x axis, ``gap(t)`` apart, at 100 Hz (as sim/truth)."""
    for k in range(round(t_end / dt) + 1):
        t = k * dt
        g = gap(t)
        stream.add_truth("r01", truth(t, -g / 2, 0.0))
        stream.add_truth("r02", truth(t, g / 2, 0.0))


def test_head_on_pair_gives_its_closest_distance_pair_and_time():
    stream = FleetStream(("r01", "r02"))
    # 1.0 m apart closing at 0.5 m/s to 0.2 m at t = 1.6 s, then held
    head_on(stream, lambda t: max(1.0 - 0.5 * t, 0.2))
    s = stream.summary()
    assert s["robots"] == 2
    assert s["min_distance_m"] == pytest.approx(0.2, abs=1e-9)
    assert s["min_distance_pair"] == ["r01", "r02"]
    assert s["min_distance_at_s"] == pytest.approx(1.6, abs=1e-6)  # the first 20 Hz sample at it
    assert s["contacts"] == 0  # contacts are the arena's, not inferred from the truths
    assert s["formation_error_m"] is None and s["reach_time_s"] is None


def test_the_arenas_contacts_are_counted_and_logged_from_the_first_sample():
    stream = FleetStream(("r01", "r02"))
    head_on(stream, lambda t: 1.0, t_end=1.0)  # the first sample at t = 0
    for k in range(CONTACT_LOG + 5):
        stream.add_contact({"t": round((0.5 + k) * S), "a": "r01", "b": "wall", "distance": 0.1})
    s = stream.summary()
    assert s["contacts"] == CONTACT_LOG + 5
    assert len(s["contact_log"]) == CONTACT_LOG
    assert s["contact_log"][0] == {"t": 0.5, "pair": ["r01", "wall"], "distance_m": 0.1}


def test_a_malformed_contact_message_is_counted_and_dropped():
    fleet = FleetCollector(("r01", "r02"), keep=True)
    good = messages.encode(CONTACT, {"t": 5, "a": "r01", "b": "r02", "distance": 0.3})
    fleet.on_contact("ddr/fleet/sim/contact", good, 10)
    fleet.on_contact("ddr/fleet/sim/contact", b"\x81\xa1t\xa1x", 11)
    assert (fleet.fleet.n_contacts, fleet.rejected_contacts) == (1, 1)


def test_formation_error_final_rms_and_reach_time_on_a_closing_pair():
    # offsets 0.5 m apart; the pair starts 1.0 m apart and closes 0.1 m/s to 0.5 m at t = 5 s
    stream = FleetStream(("r01", "r02"), PAIR)
    head_on(stream, lambda t: max(1.0 - 0.1 * t, 0.5), t_end=12.0)
    s = stream.summary()
    err = s["formation_error_m"]
    # the last 5 s (7..12 s... up to the last sample) are all at the slot: 0
    assert err["final"] == pytest.approx(0.0, abs=1e-12)
    # second half (t >= 5.975 s of samples 0..11.95 s): all 0
    assert err["rms"] == pytest.approx(0.0, abs=1e-12)
    # error 0.5 - 0.1 t <= 0.01 from t = 4.9 s on: the first 20 Hz sample after the last above
    assert s["reach_time_s"] == pytest.approx(4.9, abs=0.051)


def test_final_is_over_the_last_5_s_and_rms_over_the_second_half():
    stream = FleetStream(("r01", "r02"), PAIR)
    # 0.1 m off the shape until 4 s, 0.02 m after, 0.03 m in the last second (from 9 s)
    head_on(stream, lambda t: 0.5 + (0.1 if t < 4.0 else 0.02 if t < 9.0 else 0.03), t_end=10.0)
    err = stream.summary()["formation_error_m"]
    # the second half (samples 0 .. 9.95 s: from 4.975 s): 80 samples at 0.02, 20 at 0.03
    assert err["rms"] == pytest.approx(math.sqrt((80 * 0.02**2 + 20 * 0.03**2) / 100), abs=1e-9)
    assert err["final"] == pytest.approx(0.03, abs=1e-9)
    assert stream.summary()["reach_time_s"] is None  # 3 cm at the end: never within 1 cm


def test_robots_not_yet_seen_are_not_sampled():
    stream = FleetStream(("r01", "r02"))
    for k in range(50):
        stream.add_truth("r01", truth(k * 0.01, 0.0, 0.0))
    s = stream.summary()
    assert len(stream.t) == 0 and s["min_distance_m"] is None and s["contacts"] == 0


def test_fleet_summary_judges_contacts_the_formation_and_every_robot():
    stream = FleetStream(("r01", "r02"), PAIR)
    head_on(stream, lambda t: 0.3, t_end=6.0)  # 0.2 m off the formation
    stream.add_contact({"t": 0, "a": "r01", "b": "r02", "distance": 0.3})
    ok = {"e_rms": 0.01, "e_max": 0.02, "converged": True, "samples": 10}
    bad = {**ok, "converged": False, "reason": "tracking diverged"}
    s = fleet_summary(stream, {"r01": ok, "r02": bad}, {"r01": 0, "r02": 2}, {"law": "sta"})
    assert s["law"] == "sta" and s["restarts"] == 2
    assert s["per_robot"]["r02"]["restarts"] == 2 and s["per_robot"]["r01"]["e_rms"] == 0.01
    assert s["converged"] is False
    assert "r02: " not in s["reason"]  # with a formation, its error judges the robots
    assert s["per_robot"]["r02"]["converged"] is False
    assert "1 contact(s), the first ['r01', 'r02'] at 0.00 s" in s["reason"]
    assert "formation not reached: final error 0.200 m" in s["reason"]
    alone = fleet_summary(FleetStream(("r01", "r02")), {"r01": ok, "r02": bad}, {}, {})
    assert alone["converged"] is False and "r02: tracking diverged" in alone["reason"]


def test_fleet_summary_converges_without_contact_when_every_robot_does():
    stream = FleetStream(("r01", "r02"))
    head_on(stream, lambda t: 1.0)
    ok = {"e_rms": 0.01, "e_max": 0.02, "converged": True, "samples": 10}
    s = fleet_summary(stream, {"r01": ok, "r02": ok}, {}, {})
    assert s["converged"] is True and s["contacts"] == 0


def test_the_formation_must_have_one_robot_per_robot():
    with pytest.raises(ValueError, match="a formation of 2 robots for 3 robots"):
        FleetStream(("r01", "r02", "r03"), PAIR)


def test_a_fleets_robots_keep_their_summary_streams_without_plot_series():
    fleet = FleetCollector(("r01", "r02"), keep=True)
    payload = messages.encode("sim/truth", {
        "t": 5 * S, "x": 0.1, "y": 0.2, "theta": 0.0, "p": [0.2, 0.2], "wheel_speed": [0.0, 0.0],
        "current": [0.0, 0.0], "voltage": [0.0, 0.0], "encoder": [0, 0], "md25": [128] * 17,
    })  # fmt: skip
    fleet.on_raw_of("r02")("ddr/r02/sim/truth", payload, 6 * S)
    robot = fleet.collectors["r02"]
    assert robot.plots is None  # the fleet's figures come from its own stream
    assert robot.stream.counts["sim/truth"] == 1 and robot.counters["sim/truth"] == 1
    assert fleet.fleet.points()[1].tolist() == [0.2, 0.2]
