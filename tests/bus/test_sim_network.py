"""The simulated network's datagrams on a link without faults (released at once, without the
fault model's calls) against the same link through its fault model (a phase of zero faults
keeps it there): the same arrival times, order and counters."""

from __future__ import annotations

import math

from components.clock import SimClock
from components.core.faults import FaultParams, FaultSchedule, Phase
from components.simbus import SimNetwork


def _arrivals(schedule: FaultSchedule | None) -> tuple[bool, list, dict, dict]:
    clock = SimClock()
    net = SimNetwork(clock, seed=7)
    link = net.link("camera", schedule)
    got: list[tuple[int, bytes]] = []
    rx = net.socket(("127.0.0.1", 3333))
    rx.on_receive = lambda data, source: got.append((clock.now_ns(), data))
    tx = net.socket(link="camera")
    for k in range(40):  # bursts closer than the link's jitter, so order is kept by its rule
        clock.call_at(0.0002 * k + 0.01 * (k // 10), tx.sendto, bytes([k]), ("127.0.0.1", 3333))
    clock.run()
    return link.faultless, got, dict(link.model.counters), dict(net.counters)


def test_a_faultless_link_releases_datagrams_as_its_fault_model_would():
    plain = _arrivals(None)
    zero = FaultSchedule(FaultParams(), [Phase(0.0, math.inf, FaultParams())])
    modelled = _arrivals(zero)
    assert plain[0] is True and modelled[0] is False
    assert plain[1:] == modelled[1:]
    assert [data for _, data in plain[1]] == [bytes([k]) for k in range(40)]
    assert plain[2] == {"received": 40, "forwarded": 40}
    assert plain[3] == {"sent": 40, "delivered": 40, "unreachable": 0}
    # the link's delay, 0.1 ms plus up to 0.4 ms, after each send, never out of order
    times = [t for t, _ in plain[1]]
    assert times == sorted(times) and len(set(times)) > 30


def test_a_link_with_a_fault_is_not_faultless():
    clock = SimClock()
    net = SimNetwork(clock)
    assert not net.link("wheels", FaultParams(loss=0.1)).faultless
    assert not net.link("camera", FaultParams(jitter_ms=1.0)).faultless
    assert net.link("other").faultless
