"""``deploy/launch fleet --robots N --clock sim``: N robots' stacks in one simulated run.

Each robot's estimates and commands flow on its own keys (its links counted in the summary),
the fleet's figures judge the run (a contact exits 1), and bad fleet options exit 2 with one
line naming them.
"""

from __future__ import annotations

import json
import re
import socket

import pytest
from proc_util import pid_alive
from support import free_port, one_line_error, run_launcher, wait_until


def test_three_robots_each_close_their_loop_on_the_simulated_clock(tmp_path):
    out = tmp_path / "s.json"
    p = run_launcher(
        "fleet", "--robots", "3", "--clock", "sim", "--duration", "5", "--summary", str(out),
        "--plots", str(tmp_path / "plots"), "--run-dir", str(tmp_path / "run"),
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    s = json.loads(out.read_text())
    assert (s["robots"], s["clock"], s["duration"], s["contacts"]) == (3, "sim", 5.0, 0)
    assert sorted(s["per_robot"]) == ["r01", "r02", "r03"]
    for rid, row in s["per_robot"].items():
        links = row["links"]
        # 5 s of a 30 fps camera: ~150 frames; each one an estimate, a command, a packet
        assert links["camera"]["received"] > 100, (rid, links)
        assert links["wheels"]["received"] > 100, (rid, links)
        assert links["bus"]["controller"]["estimate"] > 100, (rid, links)
        assert links["bus"]["gateway"]["cmd/wheels"] > 100, (rid, links)
        assert row["converged"] is True and row["restarts"] == 0
    # every goal is its start moved 0.2 m along x: the 0.6 m grid keeps its spacing
    assert s["min_distance_m"] == pytest.approx(0.6, abs=0.05)
    assert s["converged"] is True
    assert {f.name for f in (tmp_path / "plots").glob("*.png")} == {
        "fleet_paths.png",
        "fleet_distance.png",
    }


def test_same_seed_same_fleet_summary(tmp_path):
    files = []
    for run in ("a", "b"):
        out = tmp_path / f"{run}.json"
        p = run_launcher(
            "fleet", "--robots", "3", "--clock", "sim", "--duration", "3", "--seed", "4",
            "--summary", str(out), "--run-dir", str(tmp_path / run),
        )  # fmt: skip
        assert p.returncode == 0, p.stderr
        files.append(out.read_bytes())
    assert files[0] == files[1]


def test_record_holds_every_robots_topics(tmp_path):
    rec = tmp_path / "rec.jsonl"
    p = run_launcher(
        "fleet", "--robots", "2", "--clock", "sim", "--duration", "2", "--record", str(rec),
        "--run-dir", str(tmp_path / "run"),
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    keys = [json.loads(line)["key"] for line in rec.read_text().splitlines()]
    for rid in ("r01", "r02"):
        for topic in ("sim/truth", "vision/pose", "estimate", "cmd/wheels", "gateway/sent"):
            assert f"ddr/{rid}/{topic}" in keys, (rid, topic)


def test_an_mcap_recording_holds_every_robots_channels_and_messages(tmp_path):
    # the same seeded run recorded twice, as MCAP and as JSON Lines: the MCAP file has each
    # robot's channels and, per robot and topic, as many messages as the lines
    from mcap.reader import make_reader

    from components.recording.mcap_file import read_contents

    recs = {ext: tmp_path / f"fleet.{ext}" for ext in ("mcap", "jsonl")}
    for ext, rec in recs.items():
        p = run_launcher(
            "fleet", "--robots", "3", "--formation", "line", "--clock", "sim",
            "--duration", "3", "--seed", "4", "--record", str(rec),
            "--run-dir", str(tmp_path / ext),
        )  # fmt: skip
        assert p.returncode in (0, 1), p.stderr  # 3 s: the line is not formed yet (exit 1)
    lines: dict[tuple[str, str], int] = {}
    for line in recs["jsonl"].read_text().splitlines():
        _, rid, topic = json.loads(line)["key"].split("/", 2)
        lines[(rid, topic)] = lines.get((rid, topic), 0) + 1
    contents = read_contents(recs["mcap"])
    assert contents.robots == ["r01", "r02", "r03"] and not contents.unfinished
    counted = {
        pair: contents.counts.get(cid, 0)
        for cid, pair in contents.topics.items()
        if contents.counts.get(cid, 0)
    }
    assert counted == lines and len({rid for rid, _ in lines}) == 3
    with open(recs["mcap"], "rb") as f:
        reader = make_reader(f)  # the mcap library's seeking reader
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        channels = {c.topic for c in reader.get_summary().channels.values()}
        graph = [
            json.loads(m.data)
            for _, ch, m in reader.iter_messages(topics=["ddr/fleet/view/graph"])
            if ch.topic == "ddr/fleet/view/graph"
        ]
    assert meta["ddr.run"]["robots"] == "r01,r02,r03"
    for rid in ("r01", "r02", "r03"):
        assert f"ddr/{rid}/view/scene" in channels  # each robot's views for the 3D panel
    # the formation's graph, twice a second: the line's two edges between the points p
    assert len(graph) >= 5
    (line,) = graph[-1]["entities"][0]["lines"]
    assert line["type"] == 2 and len(line["points"]) == 4


def test_cta_holds_the_wedge_on_voltages_without_contact_but_not_to_a_centimetre(tmp_path):
    # CTA in formation mode (motor voltages, the MD25's regulation off): four robots from
    # seed 3's starts (with the wheel-speed laws' 1 s low-pass on the neighbours' velocities
    # this seed ended 1.19 m off with 4 contacts; without it 40 mm). Its bound is this
    # project's: 0.1 m, the single robot's own CTA holding a point (`deploy/launch sim
    # --clock sim --set law=cta --set trajectory=regulation`: e_max 77 mm); at rest the
    # EMG30's breakaway and the camera's delay keep it from the fleet's 1 cm, so the run says
    # so and exits 1.
    out = tmp_path / "s.json"
    p = run_launcher(
        "fleet", "--robots", "4", "--formation", "wedge", "--set", "law=cta", "--clock", "sim",
        "--duration", "60", "--seed", "3", "--summary", str(out),
        "--run-dir", str(tmp_path / "run"),
    )  # fmt: skip
    s = json.loads(out.read_text())
    assert s["contacts"] == 0 and s["min_distance_m"] >= 0.34, s
    assert s["formation_error_m"]["final"] <= 0.1, s
    if s["formation_error_m"]["final"] > 0.01:
        assert p.returncode == 1 and "formation not reached" in s["reason"], s


def test_two_robots_swapping_places_collide_and_the_run_exits_1(tmp_path):
    out = tmp_path / "s.json"
    p = run_launcher(
        "fleet", "--robots", "2", "--clock", "sim", "--duration", "12", "--summary", str(out),
        "--set", "starts=-0.6,0,0;0.6,0,3.14159", "--set", "anchors=0.7,0;-0.7,0",
        "--run-dir", str(tmp_path / "run"),
    )  # fmt: skip
    assert p.returncode == 1, p.stderr
    s = json.loads(out.read_text())
    assert s["contacts"] >= 1 and s["min_distance_m"] < 0.34
    assert s["contact_log"][0]["pair"] == ["r01", "r02"]
    assert s["converged"] is False and "contact" in s["reason"]


def test_six_formation_controllers_close_in_on_the_hexagon_without_contact(tmp_path):
    out = tmp_path / "s.json"
    p = run_launcher(
        "fleet", "--robots", "6", "--formation", "hexagon", "--clock", "sim", "--duration", "30",
        "--seed", "1", "--summary", str(out), "--plots", str(tmp_path / "plots"),
        "--run-dir", str(tmp_path / "run"),
    )  # fmt: skip
    assert p.returncode in (0, 1), p.stderr  # 1: the formation not yet within 1 cm
    s = json.loads(out.read_text())
    assert s["contacts"] == 0 and s["min_distance_m"] >= 0.34
    # seed 1 starts the robots metres off the hexagon: over 25..30 s the edges are within 10 cm
    assert s["formation_error_m"]["final"] < 0.1
    # each controller hears every robot's estimate (its neighbours' for the law, all the
    # others' for the safety filter) over the bus
    for rid, row in s["per_robot"].items():
        heard = row["links"]["bus"]["controller"]
        others = {f"{r}/estimate" for r in s["per_robot"] if r != rid}
        assert others <= set(heard) and min(heard[k] for k in others) > 500, (rid, heard)
    assert (tmp_path / "plots" / "formation_error.png").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["fleet", "--robots", "0"], "--robots must be >= 1, got 0"),
        (["sim", "--robots", "3"], "--robots 3: profile 'sim' runs one robot"),
        (["sim", "--formation", "hexagon"], "--formation needs a fleet profile"),
        (["fleet", "--live"], "--foxglove and --live take one robot's topics"),
        (["fleet", "--robot", "ddr1"], "--robot ddr1: a fleet's robot ids follow the naming rule"),
        (
            ["fleet", "--robots", "5", "--formation", "deploy/formations/hexagon.toml"],
            "hexagon.toml",
        ),
        (["fleet", "--robots", "2", "--set", "starts=0,0,0"], "starts: 1 poses for 2 robots"),
    ],
)
def test_bad_fleet_options_exit_2_with_one_line(tmp_path, args, message):
    p = run_launcher(*args, "--clock", "sim", "--duration", "1", "--run-dir", str(tmp_path))
    assert message in one_line_error(p)


def free_udp_range(n: int) -> int:
    """A base port with ``n`` consecutive free UDP ports on 127.0.0.1 (base .. base + n - 1)."""
    for _ in range(50):
        base = free_port(socket.SOCK_DGRAM)
        socks = []
        try:
            for i in range(n):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", base + i))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError(f"no {n} consecutive free UDP ports")


def test_two_robots_as_processes_on_the_wall_clock(tmp_path):
    out = tmp_path / "s.json"
    p = run_launcher(
        "fleet", "--robots", "2", "--duration", "6", "--port", str(free_port()),
        "--set", f"tuio_port={free_port(socket.SOCK_DGRAM)}",
        "--set", f"espino_port={free_udp_range(2)}",
        "--summary", str(out), "--run-dir", str(tmp_path / "run"),
    )  # fmt: skip
    pids = [int(v) for v in re.findall(r"started pid (\d+)", p.stderr)]
    # the arena, the camera and the bridge; per robot: estimator, controller, gateway
    assert len(pids) == 3 + 2 * 3
    assert wait_until(lambda: not any(pid_alive(v) for v in pids), 10), "a process survived"
    assert p.returncode == 0, p.stderr
    assert {"controller@r01: ready", "controller@r02: ready", "firmware-sim: ready"} <= set(
        re.findall(r"\S+: ready", p.stderr)
    )
    s = json.loads(out.read_text())
    assert (s["robots"], s["clock"], s["contacts"], s["converged"]) == (2, "wall", 0, True)
    for rid, row in s["per_robot"].items():
        # 6 s of the 30 fps camera; the machine is shared: loose counts
        assert row["links"]["camera"]["received"] > 60, (rid, row["links"])
        assert row["links"]["wheels"]["received"] > 60, (rid, row["links"])
        assert row["e_max"] < 0.2, (rid, row)


@pytest.mark.slow
def test_four_robot_wedge_on_the_circle_on_the_wall_clock_within_a_centimetre(tmp_path):
    # the fleet's done-when command on the wall clock (15 processes, the profile's 60 s)
    out = tmp_path / "s.json"
    p = run_launcher(
        "fleet", "--robots", "4", "--formation", "wedge", "--set", "trajectory=circle",
        "--port", str(free_port()), "--set", f"tuio_port={free_port(socket.SOCK_DGRAM)}",
        "--set", f"espino_port={free_udp_range(4)}",
        "--summary", str(out), "--run-dir", str(tmp_path / "run"),
    )  # fmt: skip
    pids = [int(v) for v in re.findall(r"started pid (\d+)", p.stderr)]
    assert len(pids) == 3 + 4 * 3
    assert wait_until(lambda: not any(pid_alive(v) for v in pids), 10), "a process survived"
    s = json.loads(out.read_text())
    assert (s["robots"], s["clock"], s["contacts"]) == (4, "wall", 0), s["contact_log"]
    assert s["min_distance_m"] >= 0.34, s
    assert s["formation_error_m"]["final"] <= 0.01, s["formation_error_m"]
    assert p.returncode == 0, p.stderr
