"""A node hears another robot's topic (a fleet's neighbour), counted under that robot's name,
and only that robot's; a subscription ends when its call is made, on the simulated bus and on
zenoh (real sessions on loopback)."""

from __future__ import annotations

import time

from support import VISION_POSE as POSE
from support import free_port, wait_until

from components import bus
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


def test_a_subscription_ends_with_its_watch_on_the_simulated_bus():
    clock = SimClock()
    mem = MemoryBus(clock)
    r01 = Node("bridge", mem.transport(), clock=clock, robot="r01")
    r02 = Node("controller", mem.transport(), clock=clock, robot="r02")
    got: list[int] = []
    stop = r02.subscribe("vision/pose", lambda m: got.append(m["seq"]), robot="r01")
    r02.subscribe("vision/pose", lambda m: None, robot="r03")  # kept, never heard
    pub = r01.publisher("vision/pose")
    pub.put(POSE)
    clock.run()
    pub.put({**POSE, "seq": 2})  # on its way when the subscription ends: not heard
    stop()
    pub.put({**POSE, "seq": 3})
    clock.run(until=10.0)
    assert got == [1]
    r02.check_silence(10.0)  # the ended input is not watched (nor heard again by seq 2)
    assert list(r02.status()["silent"]) == ["r03/vision/pose"]
    assert r02.status()["counters"]["received.r01/vision/pose"] == 1


def test_a_subscription_ends_on_zenoh():
    ep = f"tcp/127.0.0.1:{free_port()}"
    a = bus.open_node("bridge", bus.BusOptions(robot="r01", listen=(ep,)))
    b = bus.open_node("controller", bus.BusOptions(robot="r02", connect=(ep,)))
    try:
        got: list[int] = []
        stop = b.subscribe("vision/pose", lambda m: got.append(m["seq"]), robot="r01")
        pub = a.publisher("vision/pose")
        assert wait_until(lambda: pub.put(POSE) or bool(got), timeout=10.0, interval=0.05)
        stop()
        heard = len(got)
        for seq in range(2, 12):
            pub.put({**POSE, "seq": seq})
        time.sleep(0.3)
        assert len(got) <= heard + 1  # at most one already on its way
        stop()  # twice: nothing more
    finally:
        b.close()
        a.close()


def test_the_simulated_bus_routes_follow_subscriptions_as_they_come_and_go():
    clock = SimClock()
    mem = MemoryBus(clock)
    src = Node("bridge", mem.transport(), clock=clock, robot="r01")
    pub = src.publisher("vision/pose")
    got: list[str] = []
    ends = {}
    for name, robot in (("a", "r01"), ("b", "r01"), ("c", "r02")):
        node = Node("controller", mem.transport(), clock=clock, robot="r09")
        ends[name] = node.subscribe("vision/pose", lambda m, n=name: got.append(n), robot=robot)
    pub.put(POSE)  # builds r01's route: a then b (c hears r02)
    clock.run()
    wild = mem.transport()
    wild.subscribe("ddr/*/vision/pose", lambda k, p: got.append("w"))  # joins the cached route
    ends["a"]()
    pub.put({**POSE, "seq": 2})
    clock.run()
    assert got == ["a", "b", "b", "w"]  # in subscription order, a gone
    wild.close()
    pub.put({**POSE, "seq": 3})
    clock.run()
    assert got[4:] == ["b"]
