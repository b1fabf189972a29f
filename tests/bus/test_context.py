"""A component's context: it gets no bus node, its subscriptions run as its own steps (on its
runtime's loop, never on zenoh's threads), and its settings are the status's config, read-only."""

from __future__ import annotations

import threading

import pytest
from support import wait_until

from components import bus
from components.contract import REFERENCE
from components.runtime import Reactive, WallThread

REF = {"t": 1, "p_d": [0.5, 0.0], "p_d_dot": [0.0, 0.1], "p_d_ddot": [0.0, 0.0], "trajectory": "x"}


class Listener(Reactive):
    name = "listener"

    def start(self, ctx) -> None:
        self.ctx = ctx
        self.threads: list[str] = []
        ctx.subscribe(REFERENCE, lambda msg: self.threads.append(threading.current_thread().name))


def test_subscriptions_run_on_the_components_loop_not_on_zenohs_threads(zenoh_port):
    ep = f"tcp/127.0.0.1:{zenoh_port}"
    config = {"period_s": 1.0}
    node = bus.open_node("listener", bus.BusOptions(robot="rc", listen=(ep,)), config)
    listener = Listener()
    try:
        with (
            WallThread(listener, node),
            bus.open_node("talker", bus.BusOptions(robot="rc", connect=(ep,))) as talker,
        ):
            pub = talker.publisher(REFERENCE)
            assert wait_until(lambda: talker.matched(REFERENCE), 10)
            for _ in range(3):
                pub.put(REF)
            assert wait_until(lambda: len(listener.threads) == 3, 10)
    finally:
        node.close()
    # WallThread names its loop's thread after the component
    assert listener.threads == ["listener"] * 3
    ctx = listener.ctx
    assert not hasattr(ctx, "node") and not hasattr(ctx, "transport")
    assert dict(ctx.settings) == config
    with pytest.raises(TypeError):
        ctx.settings["period_s"] = 2.0
