"""The arena of N robots: contacts between two bodies and with the wall, counted once per
start of an overlap at the right time; the bodies do not pass through each other; the
process holds one ESPino per robot on its own UDP port and publishes each robot's truth and
the contacts on zenoh; bad start poses and robot names are one-line errors."""

from __future__ import annotations

import math
import socket
import subprocess
import sys

import pytest
from support import free_port, stop_all, wait_until

from components.bus import Node
from components.clock import SimClock
from components.contract import CONTACT, FLEET, TRUTH, WALL, fleet_robot_ids
from components.restart import RestartPolicy
from components.runtime import SimRuntime, Spec
from components.settings import ConfigError
from components.simbus import MemoryBus, SimNetwork
from firmware_sim.arena import Arena
from firmware_sim.config import EspinoConfig, SimConfig
from firmware_sim.disturbance import Disturbance
from firmware_sim.main import FirmwareSim, load_disturbances
from firmware_sim.main import main as firmware_main

TOUCH_M = 0.34  # two body radii of 0.17 m


def _drift(robot: str, speed: float, direction_deg: float) -> Disturbance:
    return Disturbance("drift", robot=robot, speed_mps=speed, direction_deg=direction_deg)


def test_two_bodies_drifting_head_on_make_one_contact_at_the_hand_computed_time():
    # points a 1.0 m apart close at 0.4 m/s: they touch at 0.34 m, t = (1.0 - 0.34) / 0.4
    cfg = SimConfig(robots=2, starts=((-0.5, 0.0, 0.0), (0.5, 0.0, math.pi)))
    ids = fleet_robot_ids(2)
    arena = Arena(cfg, ids, (_drift("r01", 0.2, 0.0), _drift("r02", 0.2, 180.0)))
    gaps = []
    for _ in range(3000):  # 3 s: they keep pushing into each other for 1.35 s
        arena.step()
        a, b = arena.worlds
        gaps.append(math.hypot(b.x - a.x, b.y - a.y))
    assert len(arena.contacts) == 1
    (c,) = arena.contacts
    assert (c.a, c.b) == ("r01", "r02")
    assert c.t == pytest.approx((1.0 - TOUCH_M) / 0.4, abs=1.5e-3)  # within a 1 ms step
    assert TOUCH_M - 0.4e-3 - 1e-9 < c.distance < TOUCH_M  # one step of 0.4 mm inside
    assert min(gaps) >= TOUCH_M - 1e-9  # pushed apart every step: no penetration
    assert gaps[-1] == pytest.approx(TOUCH_M, abs=1e-9)


def test_a_contact_ends_only_once_the_bodies_part_and_a_new_one_counts_again():
    cfg = SimConfig(robots=2, starts=((-0.5, 0.0, 0.0), (0.5, 0.0, 0.0)))
    arena = Arena(cfg, fleet_robot_ids(2))
    a, b = arena.worlds
    b.x = a.x + 0.3  # overlap
    arena.resolve()
    b.x = a.x + 0.3395  # pushing on: the same contact
    arena.resolve()
    assert len(arena.contacts) == 1
    b.x = a.x + 0.5  # parted
    arena.resolve()
    b.x = a.x + 0.33  # touching again: a second contact
    arena.resolve()
    assert [(c.a, c.b) for c in arena.contacts] == [("r01", "r02")] * 2


def test_skipping_the_check_while_nothing_can_touch_finds_what_checking_every_step_finds():
    # a head-on pair that keeps pushing, a crossing robot and one driven into the wall: the
    # arena's step (which skips the pair and wall check while the margins allow it) against
    # the same arena checked after every physics step
    cfg = SimConfig(
        robots=4,
        starts=((-0.5, 0.0, 0.0), (0.5, 0.0, math.pi), (0.0, -1.2, 0.0), (2.6, 1.0, 0.0)),
    )
    drifts = (
        _drift("r01", 0.2, 0.0),
        _drift("r02", 0.25, 180.0),
        _drift("r03", 0.3, 90.0),
        _drift("r04", 0.3, 0.0),
    )
    ids = fleet_robot_ids(4)
    fast, every = Arena(cfg, ids, drifts), Arena(cfg, ids, drifts)
    skipped = 0
    for _ in range(4000):
        skipped += fast.step() == () and not fast._touching and fast._moved > 0
        for w in every.worlds:
            w.step()
        every.resolve()
        assert [(w.x, w.y, w.theta) for w in fast.worlds] == [
            (w.x, w.y, w.theta) for w in every.worlds
        ]
    assert fast.contacts == every.contacts
    assert {(c.a, c.b) for c in fast.contacts} >= {("r01", "r02"), ("r04", WALL)}
    assert skipped > 1000  # the check was skipped for most steps


def test_a_body_drifting_into_the_wall_makes_a_wall_contact_and_stays_inside():
    # the 6.4 m wide arena's wall at x = +3.2; the body touches it when point a is at 3.03 m
    cfg = SimConfig(robots=1, x=2.9)
    arena = Arena(cfg, ("r01",), (_drift("", 0.2, 0.0),))
    for _ in range(2000):
        arena.step()
    (c,) = arena.contacts
    assert (c.a, c.b) == ("r01", WALL)
    assert c.t == pytest.approx((3.2 - 0.17 - 2.9) / 0.2, abs=1.5e-3)
    assert arena.worlds[0].x == pytest.approx(3.2 - 0.17)


def _fleet_runtime(cfg: SimConfig, disturbances=()):
    clock = SimClock()
    rt = SimRuntime(clock, MemoryBus(clock, jitter_s=0.0), SimNetwork(clock, jitter_s=0.0))
    rt.add("fw", lambda: Spec(FirmwareSim(cfg, disturbances), None), RestartPolicy())
    return clock, rt, rt.start("fw")


def test_a_robot_driven_into_the_wall_by_its_espino_makes_a_wall_contact():
    cfg = SimConfig(
        robots=3,
        starts=((2.5, 0.0, 0.0), (0.0, 0.0, 0.0), (-1.0, 0.0, 0.0)),
        espino=EspinoConfig(udp_port=0),
    )
    clock, rt, fw = _fleet_runtime(cfg)
    contacts: list[dict] = []
    listener = Node("test", rt.bus.transport(), clock=clock)
    listener.subscribe(CONTACT, contacts.append, robot=FLEET)
    truths: list[dict] = []
    listener.subscribe(TRUTH, truths.append, robot="r01")
    gateway = rt.net.socket(("127.0.0.1", 0))
    for k in range(40):  # 4 s of 'forward at +100 rpm' (eq. A.1 byte 64) to robot r01 only
        clock.call_at(0.1 * k, gateway.sendto, bytes([64, 64]), ("127.0.0.1", fw.ports[0]))
    clock.run(until=4.0)
    assert [(c["a"], c["b"]) for c in contacts] == [("r01", WALL)]
    first_touch = next(t for t in truths if t["x"] >= 3.2 - 0.17 - 1e-9)
    assert contacts[0]["sim_time"] <= first_touch["sim_time"]
    assert contacts[0]["sim_time"] > first_touch["sim_time"] - 0.005  # within a truth period
    assert max(t["x"] for t in truths) <= 3.2 - 0.17 + 1e-9
    assert fw.status()["contacts"] == 1
    assert fw.status()["robots"]["r02"]["espino"].get("datagrams", 0) == 0
    assert len(set(fw.ports)) == 3
    listener.close()


def _port_pair() -> int:
    """A UDP port P with P + 1 free as well (the arena's robots on P + i)."""
    for _ in range(50):
        p = free_port(socket.SOCK_DGRAM)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(("127.0.0.1", p + 1))
            except OSError:
                continue
        return p
    raise RuntimeError("no two consecutive free UDP ports")


def test_two_robots_driven_head_on_register_one_contact_on_zenoh(tcp_port):
    from components.bus import BusOptions, open_node, query_status, wait_alive

    endpoint = f"tcp/127.0.0.1:{tcp_port}"
    udp = _port_pair()
    proc = subprocess.Popen(
        [sys.executable, "-m", "firmware_sim.main", "--listen", endpoint, "--robot", FLEET,
         "--robots", "2", f"--starts=-0.4,0,0;0.4,0,{math.pi}", "--udp-port", str(udp),
         "--log-level", "WARNING"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )  # fmt: skip
    contacts: list[dict] = []
    last: dict[str, dict] = {}
    try:
        with open_node("test_listener", BusOptions(connect=(endpoint,), robot=FLEET)) as node:
            node.subscribe(CONTACT, contacts.append)
            for rid in fleet_robot_ids(2):
                node.subscribe(TRUTH, lambda m, rid=rid: last.__setitem__(rid, m), robot=rid)
            assert wait_alive(node, ["firmware_sim"], timeout=20.0)
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:

                def drive() -> bool:  # both forward at +50 rpm (byte 96), facing each other
                    s.sendto(bytes([96, 96]), ("127.0.0.1", udp))
                    s.sendto(bytes([96, 96]), ("127.0.0.1", udp + 1))
                    return len(last) == 2 and last["r02"]["x"] - last["r01"]["x"] < 0.345

                assert wait_until(drive, timeout=30.0, interval=0.05)
                for _ in range(20):  # they keep pushing for 1 s
                    s.sendto(bytes([96, 96]), ("127.0.0.1", udp))
                    s.sendto(bytes([96, 96]), ("127.0.0.1", udp + 1))
                    wait_until(lambda: False, 0.05)
            assert wait_until(lambda: contacts, 5.0)
            assert [(c["a"], c["b"]) for c in contacts] == [("r01", "r02")]
            assert contacts[0]["distance"] < TOUCH_M
            assert last["r02"]["x"] - last["r01"]["x"] >= TOUCH_M - 1e-6  # not through
            status = query_status(node, "firmware_sim")
            assert status["contacts"] == 1
            assert status["robots"]["r02"]["udp_port"] == udp + 1
            assert status["robots"]["r02"]["espino"]["accepted"] > 0
    finally:
        stop_all([proc])
    assert proc.returncode == 0, proc.stderr.read().decode()


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--robots", "2", "--starts", "0,0,0"], "gives 1 poses for 2 robots"),
        (["--robots", "2", "--starts", "0,0,0;0.2,0,0"], "overlap"),
        (["--robots", "1", "--starts", "3.1,0,0"], "leaves the 6.4 x 4 m arena"),
        (["--robots", "2", "--starts=0,0;1,1"], "--starts"),
        (["--robots", "0"], "robots"),
        (["--arena", "6.4"], "--arena"),
    ],
)
def test_bad_fleet_flags_are_one_line_errors(args, expected, capsys):
    try:
        rc = firmware_main(["--no-bus", "--duration", "0", *args])
    except SystemExit as exc:  # a flag argparse refuses: its usage lines, then the error
        rc = exc.code
    assert rc == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert expected in last and "ddr-firmware-sim" in last


def test_a_disturbance_naming_a_robot_the_arena_does_not_hold_is_an_error(tmp_path):
    path = tmp_path / "faults.toml"
    path.write_text('[[disturbance]]\nkind = "drift"\nat_s = 0\nspeed_mps = 0.1\nrobot = "r07"\n')
    with pytest.raises(ConfigError, match="r07"):
        FirmwareSim(SimConfig(robots=2), load_disturbances(str(path)))
    path.write_text(path.read_text().replace("r07", "r02"))
    sim = FirmwareSim(SimConfig(robots=2), load_disturbances(str(path)))
    for _ in range(1000):  # 1 s of a 0.1 m/s drift, on r02 only
        sim.arena.step()
    a, b = sim.arena.worlds
    assert a.x == 0.0 and b.x == pytest.approx(0.51 + 0.1, abs=1e-6)
