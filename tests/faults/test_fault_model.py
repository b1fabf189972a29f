"""The pure fault model (components.core.faults) of the UDP fault proxy and the simulated
links: seeded decisions, hand-derived bounds."""

from __future__ import annotations

import itertools
import math

import pytest

from components.core.faults import (
    FaultConfigError,
    FaultModel,
    FaultParams,
    FaultSchedule,
    Phase,
)
from components.settings import ConfigError, parse_hostport
from deploy.faultproxy import load_schedule


def _run(model: FaultModel, n: int, gap: float = 0.01) -> list[int]:
    """Feed n numbered datagrams ``gap`` s apart; return the numbers in release order."""
    out: list[int] = []
    t = 0.0
    for i in range(n):
        t = i * gap
        out += [int(d) for d in model.due(t)]
        model.on_packet(t, str(i).encode())
    out += [int(d) for d in model.due(t + 10.0)]
    return out


def _faulty(n: int, seed: int, **params: float) -> tuple[FaultModel, list[int]]:
    """A model of ``FaultParams(**params)`` seeded ``seed``, fed ``n`` datagrams: the model and
    the numbers it released, in order."""
    model = FaultModel(FaultParams(**params), seed=seed)
    return model, _run(model, n)


def _within(count: int, n: int, p: float, k: float = 4.0) -> bool:
    """count within k binomial standard deviations of n*p."""
    return abs(count - n * p) <= k * math.sqrt(n * p * (1.0 - p))


def test_no_faults_forwards_everything_in_order():
    model, out = _faulty(100, 1)
    assert out == list(range(100))
    assert model.counters["forwarded"] == 100
    assert model.counters["dropped"] == 0


def test_loss_rate_is_binomial_for_a_seeded_run():
    n, p = 10_000, 0.10
    model, out = _faulty(n, 7, loss=p)
    dropped = model.counters["dropped"]
    # sd = sqrt(10000 * 0.1 * 0.9) = 30: 4 sd = 120 around 1000.
    assert 880 <= dropped <= 1120
    assert len(out) == n - dropped
    assert out == sorted(out)


def test_total_loss_drops_everything():
    model, out = _faulty(50, 0, loss=1.0)
    assert out == []
    assert model.counters["dropped"] == 50


def test_duplication_sends_copies():
    n, p = 10_000, 0.05
    model, out = _faulty(n, 3, dup=p)
    dup = model.counters["duplicated"]
    assert _within(dup, n, p)  # 500 +- 87
    assert len(out) == n + dup
    assert len(set(out)) == n


def test_reordering_swaps_with_the_next_datagram():
    model, out = _faulty(6, 0, reorder=1.0)
    # Every other datagram is held and released right after its successor.
    assert out == [1, 0, 3, 2, 5, 4]
    assert model.counters["reordered"] == 3


def test_reorder_rate_and_inversions():
    n, p = 10_000, 0.10
    model, out = _faulty(n, 11, reorder=p)
    inversions = sum(1 for a, b in itertools.pairwise(out) if a > b)
    # A held datagram is held only when none is held already, so the rate is a bit under p.
    assert 0.8 * n * p <= model.counters["reordered"] <= 1.1 * n * p
    assert inversions == model.counters["reordered"]
    assert sorted(out) == list(range(n))


def test_held_datagram_is_released_after_hold_time():
    model = FaultModel(FaultParams(reorder=1.0, reorder_hold_ms=50.0), seed=0)
    model.on_packet(0.0, b"x")
    assert model.due(0.049) == []
    assert model.next_deadline() == pytest.approx(0.05)
    assert model.due(0.05) == [b"x"]


def test_delay_is_honoured_exactly_without_jitter():
    model = FaultModel(FaultParams(delay_ms=100.0), seed=0)
    model.on_packet(1.0, b"a")
    assert model.next_deadline() == pytest.approx(1.1)
    assert model.due(1.099) == []
    assert model.due(1.1) == [b"a"]


def test_jitter_stays_within_its_band():
    model = FaultModel(FaultParams(delay_ms=20.0, jitter_ms=5.0), seed=5)
    for i in range(200):
        model.on_packet(float(i), b"d")
        deadline = model.next_deadline()
        assert 15e-3 - 1e-12 <= deadline - i <= 25e-3 + 1e-12
        assert model.due(deadline) == [b"d"]


def test_same_seed_same_decisions():
    params = FaultParams(loss=0.2, dup=0.1, reorder=0.1, jitter_ms=3.0)
    a = _run(FaultModel(params, seed=42), 2000, gap=0.001)
    b = _run(FaultModel(params, seed=42), 2000, gap=0.001)
    c = _run(FaultModel(params, seed=43), 2000, gap=0.001)
    assert a == b
    assert a != c


def test_schedule_switches_faults_in_time():
    sched = FaultSchedule(FaultParams(), [Phase(1.0, 2.0, FaultParams(loss=1.0))])
    model = FaultModel(sched, seed=0)
    out = _run(model, 300, gap=0.01)  # t = 0.00 .. 2.99 s
    assert out == list(range(100)) + list(range(200, 300))
    assert model.counters["dropped"] == 100


def test_schedule_from_toml_inherits_base(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(
        "[[phase]]\nstart_s = 5.0\nstop_s = 6.0\nloss = 0.5\n\n"
        "[[phase]]\nstart_s = 10\ndelay_ms = 30\n"
    )
    sched = load_schedule(f, FaultParams(dup=0.1))
    assert sched.at(0.0) == FaultParams(dup=0.1)
    assert sched.at(5.5) == FaultParams(dup=0.1, loss=0.5)
    assert sched.at(6.0) == FaultParams(dup=0.1)
    assert sched.at(1e9) == FaultParams(dup=0.1, delay_ms=30)


def test_schedule_speaks_the_fault_files_words_and_reads_the_old_ones(tmp_path, caplog):
    f = tmp_path / "s.toml"
    f.write_text("[[phase]]\nstart_s = 5.0\nstop_s = 6.0\nduplicate = 0.5\n")
    new = load_schedule(f, FaultParams())
    assert new.at(5.5) == FaultParams(dup=0.5) and new.at(6.0) == FaultParams()
    assert not caplog.records
    f.write_text("[[phase]]\nstart_s = 5.0\nend_s = 6.0\ndup = 0.5\n")
    assert load_schedule(f, FaultParams()) == new
    words = " ".join(r.getMessage() for r in caplog.records)
    assert "'end_s' is the old word for 'stop_s'" in words
    assert "'dup' is the old word for 'duplicate'" in words


@pytest.mark.parametrize(
    "text",
    [
        "[[phase]]\nstart_s = 1\nlos = 0.5\n",
        "[[phase]]\nstop_s = 1\n",
        "[[phase]]\nstart_s = 2\nstop_s = 1\n",
        "[[phase]]\nstart_s = 0\nloss = 1.5\n",
        "phases = 3\n",
        "[[phase]\n",
    ],
)
def test_bad_schedule_is_refused_with_a_reason(tmp_path, text):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(FaultConfigError):
        load_schedule(f, FaultParams())


@pytest.mark.parametrize(
    "kw",
    [
        {"loss": -0.1},
        {"dup": 1.01},
        {"reorder": float("nan")},
        {"delay_ms": -1.0},
        {"jitter_ms": float("inf")},
        {"reorder_hold_ms": 0.0},
        {"loss": "0.1"},
    ],
)
def test_bad_params_are_refused(kw):
    with pytest.raises(FaultConfigError):
        FaultParams(**kw)


@pytest.mark.parametrize("text", ["127.0.0.1", ":80", "h:x", "h:70000"])
def test_bad_hostport_is_refused(text):
    with pytest.raises(ConfigError):
        parse_hostport(text, need_port=True)


def test_hostport_parses():
    assert parse_hostport("127.0.0.1:3333") == ("127.0.0.1", 3333)
    assert parse_hostport("127.0.0.1:0", port_zero=True) == ("127.0.0.1", 0)
    assert parse_hostport("[::1]:7", need_port=True) == ("::1", 7)
    assert parse_hostport("::1", 9) == ("::1", 9)  # IPv6 without a port: the default
