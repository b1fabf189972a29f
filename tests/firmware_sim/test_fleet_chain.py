"""The fleet's world side end to end on the simulated clock, built from the command lines a
fleet profile gives (each module's own ``build(argv)``): one arena of three robots, one camera,
one bridge. Robot i's wheel packets on UDP base + i move robot i only, and each robot's
``vision/pose`` (its fiducial, through the camera's one stream and the bridge's mapping)
agrees with its own ``sim/truth``."""

from __future__ import annotations

import math

import pytest

from components.bus import Node
from components.clock import SimClock
from components.contract import FLEET, POSE, TRUTH, fleet_robot_ids
from components.restart import RestartPolicy
from components.runtime import SimRuntime
from components.simbus import MemoryBus, SimNetwork
from components.vision_bridge import main as bridge
from firmware_sim import camera_main
from firmware_sim import main as firmware

STARTS = [(-1.0, 0.5, 0.0), (0.0, 0.0, math.pi / 2), (2.0, -1.5, -1.0)]
VIEW = ["--px-per-m", "100", "--h-a", "320", "--k-a", "240"]
COMMON = ["--robot", FLEET, "--robots", "3", "--log-level", "WARNING"]


def test_three_robots_each_driven_on_its_port_and_seen_on_its_own_pose_key():
    clock = SimClock()
    rt = SimRuntime(clock, MemoryBus(clock), SimNetwork(clock))
    starts = ";".join(",".join(f"{v:g}" for v in pose) for pose in STARTS)
    argv = {
        "firmware_sim": [*COMMON, f"--starts={starts}", "--udp-port", "8888"],
        "camera_sim": [*COMMON, "--preset", "ideal", "--fps", "60", *VIEW, "--port", "3333"],
        "vision_bridge": [*COMMON, *VIEW, "--udp-port", "3333"],
    }
    builds = {"firmware_sim": firmware.build, "camera_sim": camera_main.build,
              "vision_bridge": bridge.build}  # fmt: skip
    for name, build in builds.items():
        rt.add(name, lambda build=build, name=name: build(argv[name]), RestartPolicy())
        rt.start(name)
    ids = fleet_robot_ids(3)
    probe = Node("probe", rt.bus.transport(), clock=clock)
    truth: dict[str, dict] = {}
    poses: dict[str, dict] = {}
    for rid in ids:
        probe.subscribe(TRUTH, lambda m, rid=rid: truth.__setitem__(rid, m), robot=rid)
        probe.subscribe(POSE, lambda m, rid=rid: poses.__setitem__(rid, m), robot=rid)
    gateway = rt.net.socket(("127.0.0.1", 0))
    for k in range(30):  # r02 (UDP 8889) forward at +50 rpm (eq. A.1 byte 96) for 3 s
        clock.call_at(0.1 * k, gateway.sendto, bytes([96, 96]), ("127.0.0.1", 8889))
    clock.run(until=3.0)
    assert set(truth) == set(poses) == set(ids)
    moved = {rid: math.hypot(truth[rid]["x"] - x, truth[rid]["y"] - y)
             for rid, (x, y, _) in zip(ids, STARTS, strict=True)}  # fmt: skip
    assert moved["r01"] < 1e-6 and moved["r03"] < 1e-6
    assert moved["r02"] > 0.3  # 50 rpm is 0.26 m/s with r = 0.05 m
    assert truth["r02"]["y"] > STARTS[1][1] + 0.3  # along its heading, +y
    for rid in ids:  # the ideal camera: the pose is the truth to a frame's motion (4.4 mm)
        pose, tru = poses[rid], truth[rid]
        assert pose["valid"]
        assert pose["x"] == pytest.approx(tru["x"], abs=0.006)
        assert pose["y"] == pytest.approx(tru["y"], abs=0.006)
        assert math.remainder(pose["theta"] - tru["theta"], math.tau) == pytest.approx(
            0.0, abs=1e-3
        )
    status = rt.component("firmware_sim").status()
    assert status["robots"]["r02"]["espino"]["accepted"] == 30
    assert status["robots"]["r01"]["espino"].get("datagrams", 0) == 0
    assert status["contacts"] == 0
    probe.close()
