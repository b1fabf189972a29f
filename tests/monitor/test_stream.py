"""The summary and the plots' data computed as the messages arrive: the same figures as from
the whole list of messages, in memory that does not grow with the run's messages."""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest

from components.core import metrics
from components.monitor.collect import Collector
from components.monitor.plots import PLOT_POINTS, Decimated, PlotSeries
from components.monitor.summary import RunStream, latency_ms, summarize

S = 1_000_000_000
MS = 1_000_000


def messages(seconds: float, t0: int = 100 * S):
    """``(t_recv, topic, msg)`` of a run on the circle: reference and camera at 30 Hz, truth
    at 200 Hz (a few mm off, noisy), gateway packets with a 33-35 ms latency."""
    rng = np.random.default_rng(7)
    w = 2 * math.pi / 60
    n_truth = int(seconds * 200)
    for k in range(n_truth):
        t = t0 + k * S // 200
        s = (t - t0) / S
        p = [0.7 * math.cos(w * s) + rng.normal(0, 0.002), 0.7 * math.sin(w * s) + 0.003]
        yield t + MS, "sim/truth", {"t": t, "p": p, "theta": w * s}
        if k % 7 == 0:  # ~30 Hz
            pd = [0.7 * math.cos(w * s), 0.7 * math.sin(w * s)]
            yield t + MS, "reference", {"t": t, "p_d": pd, "trajectory": "circle"}
            lat = 33 * MS + int(rng.integers(0, 2 * MS))
            sent = {"t": t + lat, "t_capture": t, "stopped": k % 70 == 0, "bytes": [100, 150]}
            yield t + lat + MS, "gateway/sent", sent


def test_the_stream_gives_the_figures_of_the_whole_message_list_bit_for_bit():
    entries = list(messages(120.0))
    stream = RunStream()
    for t_recv, topic, msg in entries:
        stream.add(t_recv, topic, msg)
    # the positions before the window were forgotten on the way (the first 60 s, less 10 s)
    kept = len(stream.positions["sim/truth"])
    assert 60 * 200 < kept < 80 * 200
    s = stream.summary(
        law="sta", trajectory="circle", duration=120.0, clock_offsets=stream.offsets()
    )
    # the other route: the definitions on the full lists
    refs = [m for _, t, m in entries if t == "reference"]
    truth = [m for _, t, m in entries if t == "sim/truth"]
    sent = [m for _, t, m in entries if t == "gateway/sent"]
    err = metrics.tracking_error_of(refs, truth).figures()
    assert (s["e_rms"], s["e_max"], s["samples"]) == (err["e_rms"], err["e_max"], err["samples"])
    assert s["latency_ms"] == latency_ms(sent)
    assert s == summarize(  # every position kept: no receive times
        [(t, m) for _, t, m in entries],
        law="sta",
        trajectory="circle",
        duration=120.0,
        clock_offsets=stream.offsets(),
        converge_bound_m=None,
    )
    judged = stream.summary(law="", trajectory="", duration=1.0, converge_bound_m=0.2)
    assert "the robot moved 1.40 m" in judged["reason"]  # across the circle, forgotten or not
    assert s["clocks"]["offsets_ms"] == {"firmware_sim": 1.0, "gateway": 1.0}


def test_memory_per_message_is_a_few_dozen_bytes_not_the_message():
    collector = Collector("ddr1")
    first = list(messages(10.0))
    later = list(messages(60.0, t0=200 * S))
    for e in first:
        collector.add(*e)
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    for e in later:
        collector.add(*e)
    grown = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    # 60 s: 12000 truth + 1715 references (24 B) + 1715 latencies (8 B) in typed arrays,
    # plus the plots' bounded series; the messages themselves are ~1 kB each
    per = grown / len(later)
    assert per < 64, f"{per:.0f} bytes per message"
    assert len(later) * 24 < grown  # the figures' own numbers are kept: exact, not sampled


def test_decimated_keeps_fewer_than_its_limit_evenly_spread():
    d = Decimated(limit=100)
    for i in range(50):
        d.add((i,))
    assert [r[0] for r in d.rows] == list(range(50))  # a short stream is kept whole
    for i in range(50, 100_000):
        d.add((i,))
    kept = [r[0] for r in d.rows]
    assert 50 <= len(kept) < 100
    assert kept == list(range(0, 100_000, d.stride))[: len(kept)]
    assert kept[-1] >= 100_000 - d.stride  # up to the end of the stream


def test_plot_series_of_an_hour_stay_within_the_plot_points():
    series = PlotSeries()
    for _, topic, msg in messages(60.0):  # one minute of everything
        series.add(topic, msg)
    for k in range(720_000):  # an hour of truth at 200 Hz
        series.add("sim/truth", {"t": k * S // 200, "p": [0.0, 0.0], "theta": 0.0})
    arrays = series.arrays()
    t, values = arrays["sim/truth"]
    assert t.size < PLOT_POINTS and values.shape == (t.size, 3)
    assert np.all(np.diff(t) >= 0)
    assert arrays["reference"][0].size == pytest.approx(60 * 200 / 7, abs=1)  # all kept


def test_a_long_run_folds_its_settled_errors_and_keeps_the_figures():
    # A run set to last 1200 s: the truth samples after 600 s + the margin are folded into
    # sums as their references come; the figures are the whole list's (the rms within
    # rounding: the squares are summed in another order), and no position is stored after.
    entries = list(messages(1200.0))
    stream = RunStream(expect_s=1200.0)
    kept_at = {}
    for t_recv, topic, msg in entries:
        stream.add(t_recv, topic, msg)
        if topic == "sim/truth" and msg["t"] in (100 * S + 700 * S, 100 * S + 1190 * S):
            kept_at[msg["t"]] = len(stream.positions["sim/truth"])
    s = stream.summary(
        law="sta", trajectory="circle", duration=1200.0, clock_offsets=stream.offsets()
    )
    refs = [m for _, t, m in entries if t == "reference"]
    truth = [m for _, t, m in entries if t == "sim/truth"]
    err = metrics.tracking_error_of(refs, truth).figures()
    assert s["samples"] == err["samples"] and s["e_max"] == err["e_max"]
    assert s["e_rms"] == pytest.approx(err["e_rms"], rel=1e-12)
    assert "folded" not in s["clocks"]["note"]
    # the stored positions stopped growing once the samples settled
    assert kept_at[100 * S + 1190 * S] == kept_at[100 * S + 700 * S]
    # a run set to last long that stops at half its length: the window moved earlier, and
    # the folded samples are still inside it, so the figures hold too
    half = [e for e in entries if e[2]["t"] < 100 * S + 700 * S]
    short = RunStream(expect_s=1200.0)
    for t_recv, topic, msg in half:
        short.add(t_recv, topic, msg)
    s = short.summary(law="sta", trajectory="circle", duration=600.0, clock_offsets=None)
    err = metrics.tracking_error_of(
        [m for _, t, m in half if t == "reference"], [m for _, t, m in half if t == "sim/truth"]
    ).figures()
    assert s["samples"] == err["samples"] and s["e_max"] == err["e_max"]
