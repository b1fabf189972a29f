"""The fault proxy as a process on real loopback UDP sockets."""

from __future__ import annotations

import itertools
import json
import math
import signal
import socket
import subprocess
import sys
import time

import pytest
from support import REPO, UdpSink, wait_until


class SeqSink(UdpSink):
    """Records (arrival time, seq) of the ``SEQ:payload`` datagrams :func:`_send` sends."""

    def receive(self) -> tuple[float, int]:
        t, data = super().receive()
        return t, int(data.split(b":")[0])


def _proxy_argv(forward_port: int, *extra: str) -> list[str]:
    """The fault proxy on a free loopback port, forwarding to ``forward_port``."""
    return [
        sys.executable,
        "-m",
        "deploy.faultproxy",
        "--listen",
        "127.0.0.1:0",
        "--forward",
        f"127.0.0.1:{forward_port}",
        *extra,
    ]


def _start_proxy(forward_port: int, *extra: str) -> tuple[subprocess.Popen, int]:
    proc = subprocess.Popen(
        _proxy_argv(forward_port, *extra),
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    line = proc.stdout.readline()
    assert line.startswith("faultproxy listening"), (line, proc.stderr.read())
    port = int(line.split()[2].rsplit(":", 1)[1])
    return proc, port


def _stop_proxy(proc: subprocess.Popen) -> dict:
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    return json.loads(out.strip().splitlines()[-1])["faultproxy"]


@pytest.fixture
def sink():
    s = SeqSink(rcvbuf=4 << 20)
    yield s
    s.close()


def _send(port: int, n: int, gap: float) -> dict[int, float]:
    sent = {}
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        for i in range(n):
            sent[i] = time.monotonic()
            tx.sendto(f"{i}:".encode() + b"x" * 12, ("127.0.0.1", port))
            time.sleep(gap)
    return sent


def test_loss_and_duplication_rates_on_loopback(sink):
    n, p_loss, p_dup = 2000, 0.10, 0.05
    proc, port = _start_proxy(sink.port, "--loss", str(p_loss), "--dup", str(p_dup), "--seed", "1")
    try:
        _send(port, n, gap=0.0005)
        wait_until(lambda: len(sink.snapshot()) >= n * 0.8, timeout=10.0)
        time.sleep(0.2)
    finally:
        stats = _stop_proxy(proc)
    seqs = [s for _, s in sink.snapshot()]
    distinct = set(seqs)
    lost = n - len(distinct)
    dups = len(seqs) - len(distinct)
    print(
        f"\nloss {lost}/{n} = {lost / n:.3f} (set {p_loss}), dup {dups}/{n - lost} "
        f"= {dups / (n - lost):.3f} (set {p_dup}), proxy counters {stats}"
    )
    # Binomial 4-sigma bounds: loss 200 +- 54; dup of the 1800 survivors: 90 +- 37.
    assert abs(lost - n * p_loss) <= 4 * math.sqrt(n * p_loss * (1 - p_loss))
    m = n - lost
    assert abs(dups - m * p_dup) <= 4 * math.sqrt(m * p_dup * (1 - p_dup))
    assert stats["received"] == n
    assert stats["dropped"] == lost
    assert stats["duplicated"] == dups
    assert stats["forwarded"] == len(seqs)


def test_reordering_is_observed_on_loopback(sink):
    n = 500
    proc, port = _start_proxy(sink.port, "--reorder", "0.2", "--seed", "2")
    try:
        _send(port, n, gap=0.001)
        wait_until(lambda: len(sink.snapshot()) >= n, timeout=10.0)
    finally:
        stats = _stop_proxy(proc)
    seqs = [s for _, s in sink.snapshot()]
    inversions = sum(1 for a, b in itertools.pairwise(seqs) if a > b)
    print(f"\nreordered {stats['reordered']}, inversions seen {inversions}")
    assert sorted(seqs) == list(range(n))
    assert inversions >= 0.5 * stats["reordered"] > 0


def test_delay_is_honoured_on_loopback(sink):
    n, delay = 40, 0.080
    proc, port = _start_proxy(sink.port, "--delay-ms", str(delay * 1000))
    try:
        sent = _send(port, n, gap=0.01)
        wait_until(lambda: len(sink.snapshot()) >= n, timeout=10.0)
    finally:
        stats = _stop_proxy(proc)
    lat = sorted(t - sent[s] for t, s in sink.snapshot())
    print(
        f"\ndelay set {delay * 1e3:.0f} ms: min {lat[0] * 1e3:.1f} ms, "
        f"median {lat[len(lat) // 2] * 1e3:.1f} ms"
    )
    assert len(lat) == n
    assert lat[0] >= delay - 0.002  # never early (clock granularity allowance)
    assert lat[len(lat) // 2] < delay + 0.5  # loose: the machine is shared
    assert stats["delayed"] == n


def test_schedule_file_switches_loss_on(sink, tmp_path):
    sched = tmp_path / "s.toml"
    sched.write_text("[[phase]]\nstart_s = 0.0\nstop_s = 600.0\nloss = 1.0\n")
    proc, port = _start_proxy(sink.port, "--schedule", str(sched))
    try:
        _send(port, 20, gap=0.002)
        time.sleep(0.3)
    finally:
        stats = _stop_proxy(proc)
    assert sink.snapshot() == []
    assert stats["dropped"] == 20


def test_bad_option_exits_2_with_a_reason():
    r = subprocess.run(
        _proxy_argv(9, "--loss", "2"),
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2
    assert "loss" in r.stderr
