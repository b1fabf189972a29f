"""Property-based tests (hypothesis, derandomized) of the ESPino's datagram handling.

Any datagram bytes from any source: the MD25 speed registers change only through an exactly
2-byte datagram from an allowed source (default policy, not ``compat``), and then hold exactly
its two bytes; every datagram is counted once, as accepted or under one rejection reason.
"""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_sim.body import World
from firmware_sim.config import MD25Config, SimConfig
from firmware_sim.espino import EspinoFirmware

GATEWAY = ("127.0.0.1", 40000)
SOURCES = [GATEWAY, ("127.0.0.1", 40001), ("10.0.0.7", 40000), ("192.168.1.20", 8888), None]
ALLOW = frozenset({(GATEWAY[0], GATEWAY[1])})

datagram = st.one_of(
    st.binary(min_size=2, max_size=2),  # the shape the gateway sends, any byte values
    st.binary(max_size=3),
    st.binary(min_size=4, max_size=2048),
)
traffic = st.lists(st.tuples(datagram, st.sampled_from(SOURCES)), max_size=60)


def firmware(allow=None) -> tuple[World, EspinoFirmware]:
    world = World(SimConfig())
    fw = EspinoFirmware(world.bus, allow=allow)
    fw.setup(MD25Config())
    fw.counters.clear()  # count the datagrams only
    return world, fw


def check(world: World, fw: EspinoFirmware, sent: list, allowed) -> None:
    expected_accepted = 0
    for data, source in sent:
        before = list(world.md25.speed)
        ok = fw.handle_datagram(data, source)
        good = len(data) == 2 and allowed(source)
        assert ok == good
        if good:
            expected_accepted += 1
            assert world.md25.speed == [data[0], data[1]]
        else:
            assert world.md25.speed == before  # the last good command stands
    c = fw.counters
    assert c["datagrams"] == len(sent)
    assert c["accepted"] == expected_accepted
    assert c["accepted"] + c["rejected"] + c["write_failed"] == c["datagrams"]
    assert c["write_failed"] == 0 and c["i2c_errors"] == 0
    assert c["rejected"] == c["rejected.source"] + c["rejected.length"]
    assert c["rejected.length"] == c["rejected.empty"] + c["rejected.short"] + c["rejected.long"]
    assert c["rejected.source"] == sum(1 for _, s in sent if not allowed(s))
    assert c["rejected.long"] == sum(1 for d, s in sent if allowed(s) and len(d) > 2)


@settings(derandomize=True, max_examples=300, deadline=None)
@given(traffic)
def test_only_two_byte_datagrams_from_the_allowed_source_reach_the_md25(sent):
    world, fw = firmware(ALLOW)
    check(world, fw, sent, lambda s: s is not None and (s[0], s[1]) in ALLOW)


@settings(derandomize=True, max_examples=300, deadline=None)
@given(traffic)
def test_default_any_source_only_two_byte_datagrams_reach_the_md25(sent):
    world, fw = firmware()
    check(world, fw, sent, lambda s: True)


@settings(derandomize=True, max_examples=200, deadline=None)
@given(st.lists(st.tuples(datagram, st.sampled_from(SOURCES)), max_size=30))
def test_host_only_entry_admits_every_port_of_that_host(sent):
    allow = frozenset({("127.0.0.1", None)})
    world, fw = firmware(allow)
    check(world, fw, sent, lambda s: s is not None and s[0] == "127.0.0.1")
