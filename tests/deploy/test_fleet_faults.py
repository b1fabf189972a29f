"""``deploy/launch fleet --faults FILE`` on the simulated clock: the six-robot hexagon under
the fleet's fault file (``deploy/faults/fleet.toml``: r05's fiducial occluded for 2 s from
30 s, controller@r03 killed at 20 s, 10 % loss on the camera stream and on every wheel
link). The occluded robot stops (its estimate goes stale), its neighbours hold, the killed
controller restarts and the robot rejoins: the formation forms with no contact."""

from __future__ import annotations

import json

from support import REPO, one_line_error, run_launcher

from components.clock import SIM_EPOCH_NS

FAULTS = REPO / "deploy" / "faults" / "fleet.toml"


def launch(*args: str):
    return run_launcher(*args, timeout=600)


def test_the_hexagon_survives_the_fleet_faults_on_the_simulated_clock(tmp_path):
    out, rec = tmp_path / "f.json", tmp_path / "rec.jsonl"
    p = launch(
        "fleet", "--robots", "6", "--formation", "hexagon", "--clock", "sim", "--seed", "1",
        "--faults", str(FAULTS), "--summary", str(out), "--record", str(rec),
        "--run-dir", str(tmp_path / "run"),
    )  # fmt: skip
    assert p.returncode == 0, p.stderr[-2000:]
    s = json.loads(out.read_text())
    assert s["converged"] and s["contacts"] == 0
    assert s["min_distance_m"] >= 0.34
    assert s["formation_error_m"]["final"] <= 0.01
    assert s["per_robot"]["r03"]["restarts"] == 1
    assert sum(r["restarts"] for r in s["per_robot"].values()) == 1
    # 10 % loss on each link, every robot: 1800 camera frames and about as many wheel packets
    for rid, r in s["per_robot"].items():
        for link in ("camera", "wheels"):
            sent, got = r["links"][link]["sent"], r["links"][link]["received"]
            assert 0.85 < got / sent < 0.95, (rid, link, sent, got)
    stopped: dict[str, list[bool]] = {"r05": [], "r04": []}
    r03_after: list[float] = []
    for line in rec.read_text().splitlines():
        m = json.loads(line)
        rid, _, topic = m["key"].removeprefix("ddr/").partition("/")
        if topic != "cmd/wheels":
            continue
        t = (m["msg"]["t"] - SIM_EPOCH_NS) / 1e9
        if rid in stopped and 30.5 <= t < 31.9:  # inside the occlusion, past its first frames
            stopped[rid].append(m["msg"]["stopped"])
        if rid == "r03" and t > 20.0 and not m["msg"]["stopped"]:
            r03_after.append(t)
    # the occluded robot stops: every command it sends is a stop
    assert stopped["r05"] and all(stopped["r05"])
    # its neighbour r04 holds while r05's estimate is stale
    assert any(stopped["r04"])
    # the killed controller commands again within a second of its kill
    assert r03_after and min(r03_after) < 21.0


def test_an_occlusion_of_a_robot_outside_the_fleet_is_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[[occlusion]]\nat_s = 1.0\nfor_s = 1.0\nrobot = "r07"\n')
    p = launch("fleet", "--robots", "6", "--clock", "sim", "--duration", "1", "--faults", str(bad))
    error = one_line_error(p)
    assert "occlusion[0].robot = 'r07': must be a robot of the fleet (r01..r06)" in error


def test_an_occlusion_of_a_robot_on_the_single_robot_profile_is_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[[occlusion]]\nat_s = 1.0\nfor_s = 1.0\nrobot = "r01"\n')
    p = launch("sim", "--clock", "sim", "--duration", "1", "--faults", str(bad))
    assert "films one robot and does not pass {occlude_robot} on" in one_line_error(p)


def test_fleet_faults_on_the_wall_clock_are_refused_with_one_line():
    p = launch("fleet", "--robots", "2", "--duration", "1", "--faults", str(FAULTS))
    assert "a fleet's faults run on the simulated clock (--clock sim)" in one_line_error(p)
