"""A sample with several subscribers on the simulated bus is decoded once: every subscriber
gets its own map with the same content as a decode of its own, and a bad sample is rejected
and counted by each of them."""

from __future__ import annotations

import msgpack
import numpy as np
import pytest
from support import VISION_POSE as POSE
from support import estimate

from components.bus import Node
from components.clock import SimClock
from components.core import messages
from components.simbus import MemoryBus

KEY = "ddr/ddr1/vision/pose"


def test_shared_payload_decodes_once_and_gives_each_receiver_its_own_map():
    payload = messages.SharedPayload(messages.encode("vision/pose", POSE))
    first = messages.decode("vision/pose", payload)
    kept = payload.decoded
    second = messages.decode("vision/pose", payload)
    assert first == second == messages.decode("vision/pose", bytes(payload)) == POSE
    assert first is not second  # a receiver may add keys to its map without the other seeing
    assert payload.decoded is kept  # the second one did not unpack again


def test_shared_payload_decoded_for_another_topic_is_checked_against_that_topic():
    payload = messages.SharedPayload(messages.encode("vision/pose", POSE))
    messages.decode("vision/pose", payload)
    with pytest.raises(messages.MessageError) as err:
        messages.decode("estimate", payload)
    assert err.value.reason == "missing"


def test_every_subscriber_gets_an_equal_map_of_one_sample():
    clock = SimClock()
    bus = MemoryBus(clock)
    sender = Node("bridge", bus.transport(), clock=clock)
    a = Node("estimator", bus.transport(), clock=clock)
    b = Node("monitor", bus.transport(), clock=clock)
    got_a: list[dict] = []
    got_b: list[dict] = []
    raw: list[bytes] = []
    a.subscribe("vision/pose", got_a.append)
    b.subscribe("vision/pose", got_b.append)
    b.subscribe_raw("ddr/ddr1/**", lambda key, payload, t: raw.append(payload))
    sender.publisher("vision/pose").put(POSE)
    clock.run()
    assert got_a == got_b == [POSE] and got_a[0] is not got_b[0]
    assert type(raw[0]) is messages.SharedPayload and msgpack.unpackb(raw[0]) == POSE


def test_a_bad_sample_is_rejected_and_counted_by_every_subscriber():
    clock = SimClock()
    bus = MemoryBus(clock)
    a = Node("estimator", bus.transport(), clock=clock)
    b = Node("monitor", bus.transport(), clock=clock)
    got: list[dict] = []
    a.subscribe("vision/pose", got.append)
    b.subscribe("vision/pose", got.append)
    bus.put(KEY, msgpack.packb({**POSE, "x": float("nan")}))
    clock.run()
    assert got == []
    for node in (a, b):
        counters = node.status()["counters"]
        assert counters["rejected.nan"] == 1 and counters["received.vision/pose"] == 1


def _types(msg: dict) -> dict:
    return {k: [type(x) for x in v] if type(v) is list else type(v) for k, v in msg.items()}


def test_a_published_map_travels_with_its_bytes_and_decodes_as_they_would():
    msg = dict(estimate(7, 1_000_000_000), extra_note="kept", extra_list=[1, 2.5, None])
    payload = messages.encode_shared("estimate", msg)
    assert type(payload) is messages.SharedPayload
    assert bytes(payload) == messages.encode("estimate", msg)  # the same bytes on the wire
    unpacked = messages.decode("estimate", bytes(payload))  # unpacked and checked
    got = messages.decode("estimate", payload)  # neither
    assert got == unpacked == msg and _types(got) == _types(unpacked)
    msg["p"][0] = 99.0  # the publisher reuses its list: what was sent stays as sent
    assert messages.decode("estimate", payload)["p"] == unpacked["p"]


@pytest.mark.parametrize(
    "change",
    [
        {"extra": (1.0, 2.0)},  # a tuple comes back as a list
        {"extra": [[1.0]]},  # nested: not copied here
        {"extra": np.float64(0.5)},  # a float subclass comes back as a float
        {"theta": 1},  # an int in a float field: packed as the checked 1.0
        {"extra": "x" * messages.MAX_PAYLOAD},  # too large: its receivers reject it
    ],
)
def test_a_map_the_bytes_would_not_give_back_travels_as_plain_bytes(change):
    msg = {**estimate(7, 1_000_000_000), **change}
    payload = messages.encode_shared("estimate", msg)
    assert type(payload) is bytes and payload == messages.encode("estimate", msg)


def test_the_simulated_bus_hands_one_subscriber_the_published_map_without_unpacking():
    clock = SimClock()
    bus = MemoryBus(clock)
    sender = Node("estimator", bus.transport(), clock=clock)
    receiver = Node("controller", bus.transport(), clock=clock)
    got: list[dict] = []
    receiver.subscribe("estimate", got.append)
    msg = estimate(3, 2_000_000_000)
    sender.publisher("estimate").put(msg)
    clock.run()
    assert got == [msg] and got[0] is not msg and got[0]["p"] is not msg["p"]
    assert receiver.counters["received"] == 1 and sender.counters["published"] == 1
