"""A component's context: it gets no bus node, its steps (handlers and ticks) never overlap
whatever thread their input arrives on, in the order each source sent them, and its settings
are the status's config, read-only."""

from __future__ import annotations

import socket
import sys
import threading

import pytest
from support import velocity_command, wait_until

from components import bus
from components.contract import CMD_WHEELS
from components.runtime import Reactive, WallThread

N = 200


class Listener(Reactive):
    """Counts how many of its steps run at once; each step does a little work, so that two
    steps on two threads would overlap if the runtime let them."""

    name = "listener"

    def start(self, ctx) -> None:
        self.ctx = ctx
        self.inside = 0
        self.most = 0
        self.threads: set[str] = set()
        self.commands: list[int] = []
        self.datagrams: list[int] = []
        self.ticks = 0
        ctx.subscribe(CMD_WHEELS, lambda msg: self._step(self.commands, msg["seq"]))
        sock = ctx.udp(bind=("127.0.0.1", 0), on_receive=self._datagram)
        self.port = sock.getsockname()[1]

    def _datagram(self, data: bytes, _source) -> None:
        self._step(self.datagrams, int(data))

    def _step(self, seen: list[int], value: int) -> None:
        self.inside += 1
        self.most = max(self.most, self.inside)
        self.threads.add(threading.current_thread().name)
        sum(range(2000))
        seen.append(value)
        self.inside -= 1

    def tick(self, mono: float) -> float:
        self.inside += 1
        self.most = max(self.most, self.inside)
        self.ticks += 1
        self.inside -= 1
        return mono + 0.001  # the loop's deadlines run between the handlers too


def test_steps_never_overlap_and_keep_each_sources_order(zenoh_port):
    switch = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # threads interleave as often as they can
    ep = f"tcp/127.0.0.1:{zenoh_port}"
    config = {"period_s": 1.0}
    node = bus.open_node("listener", bus.BusOptions(robot="rc", listen=(ep,)), config)
    listener = Listener()
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        with (
            WallThread(listener, node),
            bus.open_node("talker", bus.BusOptions(robot="rc", connect=(ep,))) as talker,
        ):
            pub = talker.publisher(CMD_WHEELS)
            assert wait_until(lambda: talker.matched(CMD_WHEELS), 10)
            for i in range(N):
                pub.put(velocity_command(i, 1.0))
                tx.sendto(str(i).encode(), ("127.0.0.1", listener.port))
            assert wait_until(
                lambda: len(listener.commands) == N and len(listener.datagrams) == N, 10
            )
    finally:
        sys.setswitchinterval(switch)
        tx.close()
        node.close()
    assert listener.most == 1
    assert listener.commands == list(range(N)) and listener.datagrams == list(range(N))
    # the steps ran where their input arrived: zenoh's thread and the socket's reader (or
    # after a step running there); a tick after every handler, and at the deadlines
    assert "udp-reader" in listener.threads and len(listener.threads) >= 2
    assert listener.ticks > 2 * N
    ctx = listener.ctx
    assert not hasattr(ctx, "node") and not hasattr(ctx, "transport")
    assert dict(ctx.settings) == config
    with pytest.raises(TypeError):
        ctx.settings["period_s"] = 2.0


class Faulty(Reactive):
    name = "faulty"

    def start(self, ctx) -> None:
        self.closed = False
        sock = ctx.udp(bind=("127.0.0.1", 0), on_receive=self._datagram)
        self.port = sock.getsockname()[1]

    def _datagram(self, data: bytes, _source) -> None:
        raise RuntimeError(f"bad datagram {data!r}")

    def close(self) -> None:
        self.closed = True


def test_an_exception_in_a_step_on_another_thread_ends_the_run_with_it():
    # The handler runs on the socket's reader thread; the run still dies of its exception
    # (as the process would), after the component's close.
    faulty = Faulty()
    host = WallThread(faulty).start()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        tx.sendto(b"x", ("127.0.0.1", faulty.port))
    assert wait_until(lambda: not host._thread.is_alive(), 5)
    with pytest.raises(RuntimeError, match="bad datagram b'x'"):
        host.stop()
    assert faulty.closed
