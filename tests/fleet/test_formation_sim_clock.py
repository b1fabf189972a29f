"""Six real controllers in formation mode on the simulated clock and the in-memory bus, each
driving a kinematic robot that reports its own estimate: the hexagon forms, no contact.

The robots here are this test's (a unicycle per robot, thesis eq. 2.1-2.2, its wheels held
between commands, its estimate the truth 30 times a second); the emulated hardware of the
fleet (firmware_sim) is the launcher's. What runs for real: each controller's ``build`` from
its command line, its subscriptions to its neighbours' ``estimate`` keys and to those of
the robots near it, found from this test's fleet camera frames (``ddr/fleet/vision/poses``,
as the vision bridge sends), the bus's encoding and validation, the watchdogs on the
simulated clock.
"""

from __future__ import annotations

import math
from itertools import combinations

import numpy as np

from components import bus, contract
from components.bus_options import BusOptions
from components.clock import SimClock
from components.controller.formation import HEAR_M
from components.controller.main import build
from components.core.fleet_metrics import edge_errors
from components.core.formation import CONTACT_M, D_S, named_formation, start_poses
from components.restart import RestartPolicy
from components.runtime import SimRuntime, Spec
from components.simbus import MemoryBus, SimNetwork

R, D, H = 0.05, 0.272, 0.1  # the thesis robot (section 3.4)
FRAME_S = 1 / 30
STEP_S = 0.002


class Unicycle:
    """One robot: wheel commands in, its estimate out every frame (module doc)."""

    name = "estimator"

    def __init__(self, pose, log) -> None:
        self.x, self.y, self.theta = (float(v) for v in pose)
        self.u = (0.0, 0.0)
        self.seq = 0
        self.log = log

    def start(self, ctx) -> None:
        self.ctx, self.clock = ctx, ctx.clock
        self.pub = ctx.publisher(bus.ESTIMATE)
        ctx.subscribe(bus.CMD_WHEELS, self.on_cmd)
        self.t = self.clock.monotonic()
        self.next_frame = self.t

    def on_cmd(self, msg) -> None:
        self.u = (msg["right"], msg["left"])

    def tick(self, mono: float) -> float:
        while self.t + STEP_S <= mono:
            wr, wl = (max(-17.8, min(17.8, w)) for w in self.u)
            v, om = R / 2 * (wr + wl), R / D * (wr - wl)  # eq. 2.2
            self.x += STEP_S * v * math.cos(self.theta)  # eq. 2.1
            self.y += STEP_S * v * math.sin(self.theta)
            self.theta += STEP_S * om
            self.t += STEP_S
        if mono >= self.next_frame:
            self.next_frame += FRAME_S
            wr, wl = self.u
            v, om = R / 2 * (wr + wl), R / D * (wr - wl)
            c, s = math.cos(self.theta), math.sin(self.theta)
            now = self.clock.now_ns()
            self.seq += 1
            self.pub.put(
                {
                    "seq": self.seq,
                    "t_capture": now,
                    "t": now,
                    "a": [self.x, self.y],
                    "theta": self.theta,
                    "a_dot": [v * c, v * s],
                    "theta_dot": om,
                    "p": [self.x + H * c, self.y + H * s],
                    "p_dot": [v * c - H * om * s, v * s + H * om * c],
                    "method": "truth",
                }
            )
            self.log.append((mono, self.x, self.y, self.theta))
        return min(self.next_frame, self.t + STEP_S)

    def close(self) -> None:
        pass


class FleetCamera:
    """Every robot's point a in one ``ddr/fleet/vision/poses`` per frame (module doc)."""

    name = "vision_bridge"

    def __init__(self, robots: dict[str, Unicycle]) -> None:
        self.robots = robots
        self.seq = 0

    def start(self, ctx) -> None:
        self.clock = ctx.clock
        self.pub = ctx.publisher(contract.FLEET_POSES, robot=contract.FLEET)
        self.next_frame = self.clock.monotonic()

    def tick(self, mono: float) -> float:
        if mono >= self.next_frame:
            self.next_frame += FRAME_S
            self.seq += 1
            now = self.clock.now_ns()
            bots = self.robots.values()
            self.pub.put(
                {
                    "seq": self.seq,
                    "t_capture": now,
                    "t": now,
                    "robots": list(self.robots),
                    "x": [r.x for r in bots],
                    "y": [r.y for r in bots],
                    "theta": [r.theta for r in bots],
                }
            )
        return self.next_frame

    def close(self) -> None:
        pass


def test_six_controllers_form_the_hexagon_on_the_simulated_clock():
    formation = named_formation("hexagon", 6)
    poses = start_poses(formation, 1)
    ids = contract.fleet_robot_ids(6)
    clock = SimClock()
    rt = SimRuntime(clock, MemoryBus(clock), SimNetwork(clock))
    logs: dict[str, list] = {rid: [] for rid in ids}
    robots: dict[str, Unicycle] = {}
    for rid, pose in zip(ids, poses, strict=True):
        argv = ["--formation", "hexagon", "--robots", "6", "--robot", rid, "--actuator", ""]
        argv += ["--gain", "k1=0.2", "--gain", "k2=0.024"]
        rt.add(f"{rid}/controller", lambda argv=argv: build(argv), RestartPolicy())
        robot = robots[rid] = Unicycle(pose, logs[rid])
        rt.add(
            f"{rid}/robot", lambda r=robot, rid=rid: Spec(r, BusOptions(robot=rid)), RestartPolicy()
        )
    camera = FleetCamera(robots)
    rt.add("camera", lambda: Spec(camera, BusOptions(robot=contract.FLEET)), RestartPolicy())
    for name in rt.processes:
        rt.start(name)
    clock.run(until=60.0)
    n = min(len(log) for log in logs.values())
    a = np.array([[log[k][1:3] for log in logs.values()] for k in range(n)])  # (T, 6, 2)
    theta = np.array([[log[k][3] for log in logs.values()] for k in range(n)])
    p = a + H * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    closest = min(
        float(np.hypot(*(a[:, i] - a[:, j]).T).min()) for i, j in combinations(range(6), 2)
    )
    assert closest > CONTACT_M  # no contact, ever
    assert closest >= D_S - 0.01  # the filter's distance, to the camera-free loop's lag
    final = max(edge_errors(p[k], formation).max() for k in range(n - 150, n))  # last 5 s
    assert final <= 0.01
    assert np.allclose(p[-1].mean(axis=0), [0.0, 0.0], atol=0.02)  # the arena's centre
    for rid in ids:
        status = rt.component(f"{rid}/controller").logic.status()["formation"]
        assert status["holding"] is None
    # the start has robots farther apart than a controller hears: each came to be heard as it
    # neared (and the safety filter above kept every pair apart with what was heard)
    start = np.array([pose[:2] for pose in poses])
    assert max(np.hypot(*(start[i] - start[j])) for i, j in combinations(range(6), 2)) > HEAR_M
    changed = [
        rt.processes[f"{rid}/controller"].current.node.counters["hearing.changed"] for rid in ids
    ]
    assert sum(changed) > 0
