"""A node hears another robot's topic (a fleet's neighbour), counted under that robot's name,
and only that robot's."""

from __future__ import annotations

from support import VISION_POSE as POSE

from components.bus import Node
from components.clock import SimClock
from components.simbus import MemoryBus


def test_a_node_hears_a_neighbours_topic_and_counts_it_by_name():
    clock = SimClock()
    mem = MemoryBus(clock)
    r01 = Node("bridge", mem.transport(), clock=clock, robot="r01")
    r03 = Node("bridge", mem.transport(), clock=clock, robot="r03")
    r02 = Node("controller", mem.transport(), clock=clock, robot="r02")
    got: list[tuple[str, dict]] = []
    r02.subscribe("vision/pose", lambda m: got.append(("r01", m)), robot="r01")
    r02.subscribe("vision/pose", lambda m: got.append(("own", m)))
    r01.publisher("vision/pose").put(POSE)
    r03.publisher("vision/pose").put({**POSE, "seq": 2})  # nobody listens to r03
    clock.run()
    assert [(who, m["seq"]) for who, m in got] == [("r01", 1)]
    counters = r02.status()["counters"]
    assert counters["received.r01/vision/pose"] == 1
    assert "received.vision/pose" not in counters
