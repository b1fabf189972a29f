"""The summary across hosts whose clocks disagree: offsets from receive times, aligned figures,
no negative latency reported as a measurement."""

from __future__ import annotations

import pytest

from components.monitor.summary import CLOCK_TOLERANCE_MS, clock_offsets, summarize

S = 1_000_000_000
MS = 1_000_000
LATENCY = 33 * MS  # capture -> wheel packet


def _run(skew_bridge_s: float, skew_gateway_s: float) -> list[tuple[int, str, dict]]:
    """(receive ns, topic, msg) of 20 s of a robot tracking p_d(t) = (0.1 t, 0) with a 2 mm
    error, each publisher stamping with its own clock; delivery 0.3-1.3 ms."""
    b, g = round(skew_bridge_s * S), round(skew_gateway_s * S)
    out = []
    for k in range(600):
        t = k * S // 30  # true capture time
        delay = (3 + k % 11) * MS // 10
        pose = {"seq": k, "t_capture": t + b, "t": t + MS + b, "x": 0.0, "y": 0.0, "theta": 0.0}
        out.append((t + MS + delay, "vision/pose", pose))
        ref = {"t": t + b, "p_d": [0.1 * t / S, 0.0], "trajectory": "line"}
        out.append((t + 2 * MS + delay, "reference", ref))
        sent = {"seq": k, "t_capture": t + b, "t": t + LATENCY + g, "stopped": False}
        out.append((t + LATENCY + delay, "gateway/sent", sent))
        # sim/truth on the collector's clock (the emulators' host), 2 mm off the reference
        out.append((t + delay, "sim/truth", {"t": t, "p": [0.1 * t / S, 0.002]}))
    return out


def _summary(entries, offsets):
    msgs = [(topic, msg) for _, topic, msg in entries]
    return summarize(msgs, law="sta", trajectory="line", duration=20.0, clock_offsets=offsets)


@pytest.mark.parametrize(("bridge", "gateway"), [(3.0, 0.0), (-3.0, 0.0), (0.0, 3.0), (3.0, -3.0)])
def test_skewed_clocks_are_aligned_by_their_estimated_offsets(bridge, gateway):
    entries = _run(bridge, gateway)
    offsets = clock_offsets(entries)
    assert offsets["vision_bridge"] == pytest.approx(-bridge * S + 0.3 * MS, abs=1)
    s = _summary(entries, offsets)
    assert s["clocks"]["agree"] is False and s["clocks"]["aligned"] is True
    assert s["e_max"] == pytest.approx(0.002, abs=1e-4)  # as on one clock
    # the offsets' error is the difference of the fastest deliveries: 0 here
    assert s["latency_ms"]["p50"] == pytest.approx(LATENCY / MS, abs=0.01)


def test_one_clock_is_left_alone():
    entries = _run(0.0, 0.0)
    offsets = clock_offsets(entries)
    assert all(0 < v <= CLOCK_TOLERANCE_MS * MS for v in offsets.values())
    s = _summary(entries, offsets)
    assert s["clocks"]["agree"] is True and s["clocks"]["aligned"] is False
    assert s["e_max"] == pytest.approx(0.002, abs=1e-9)
    assert s["latency_ms"]["p50"] == pytest.approx(33.0)


def test_without_receive_times_a_negative_latency_is_not_reported():
    """The measured failure: the bridge's clock 3 s ahead of the gateway's gave "-2967 ms"."""
    s = _summary(_run(3.0, 0.0), None)
    assert s["clocks"]["agree"] is None
    assert "not shown to agree" in s["clocks"]["note"]
    assert s["latency_ms"] == {"p50": None, "p99": None, "max": None}
    assert "negative" in s["clocks"]["note"]
