"""The bus seam: real zenoh sessions on loopback, multicast off."""

from __future__ import annotations

import argparse
import json
import time

import msgpack
import pytest
from support import velocity_command, wait_until

from components import bus, zenoh_transport
from components.core import messages


def _pair(port: int, robot: str = "ddr1"):
    ep = f"tcp/127.0.0.1:{port}"
    a = bus.open_node("gateway", bus.BusOptions(robot=robot, listen=(ep,)), {"watchdog_ms": 200})
    b = bus.open_node("controller", bus.BusOptions(robot=robot, connect=(ep,)))
    return a, b


def _cmd(**over):
    return {**velocity_command(1, 1.5), "left": -1.5, **over}


def test_flags_build_options():
    parser = argparse.ArgumentParser()
    bus.add_bus_args(parser)
    args = parser.parse_args(["--robot", "r7", "-e", "tcp/127.0.0.1:1", "-e", "tcp/127.0.0.1:2"])
    opts = bus.BusOptions.from_args(args)
    assert opts == bus.BusOptions(robot="r7", connect=("tcp/127.0.0.1:1", "tcp/127.0.0.1:2"))
    assert bus.key("r7", bus.CMD_WHEELS) == "ddr/r7/cmd/wheels"


@pytest.mark.parametrize(
    "bad",
    [dict(robot="a/b"), dict(robot="*"), dict(mode="broker"), dict(connect=("127.0.0.1:7447",))],
)
def test_bad_options_are_refused(bad):
    with pytest.raises(bus.BusError):
        bus.BusOptions(**bad)


def test_valid_messages_arrive_and_bad_ones_are_counted(zenoh_port):
    a, b = _pair(zenoh_port)
    with a, b:
        inbox = a.inbox(bus.CMD_WHEELS)
        pub = b.publisher(bus.CMD_WHEELS)
        raw = b.transport.session.declare_publisher(bus.key("ddr1", bus.CMD_WHEELS))
        # Wait for the route, then send one good message between two bad ones.
        assert wait_until(lambda: (pub.put(_cmd()), not inbox.empty())[1], 10.0)
        raw.put(b"\xc1garbage")
        raw.put(msgpack.packb(_cmd(right=float("nan"))))
        pub.put(_cmd(seq=2))
        got = []
        while not got or got[-1][1]["seq"] != 2:
            got.append(inbox.get(timeout=5.0))
        assert {(topic, msg["right"]) for topic, msg in got} == {(bus.CMD_WHEELS, 1.5)}
        assert wait_until(lambda: a.counters["rejected"] == 2, 5.0)
        assert a.counters["rejected.msgpack"] == 1 and a.counters["rejected.nan"] == 1


def test_publisher_refuses_a_message_that_breaks_the_schema(zenoh_port):
    a, b = _pair(zenoh_port)
    with a, b:
        pub = b.publisher(bus.CMD_WHEELS)
        with pytest.raises(messages.MessageError):
            pub.put(_cmd(kind="torque"))
        assert b.counters["published"] == 0


def test_status_and_liveliness(zenoh_port):
    a, b = _pair(zenoh_port)
    seen: list[tuple[str, bool]] = []
    with b:
        b.watch_alive(lambda comp, alive: seen.append((comp, alive)))
        with a:
            assert bus.wait_alive(b, ["gateway", "controller"], timeout=10.0)
            a.count("received", 3)
            status = bus.query_status(b, "gateway", timeout=5.0)
            assert status["counters"]["received"] == 3
            assert status["config"] == {"watchdog_ms": 200}
        assert wait_until(lambda: ("gateway", False) in seen, 5.0)
        assert ("gateway", True) in seen
        assert bus.query_status(b, "gateway", timeout=0.5) is None


def test_inbox_keeps_the_newest_when_full(zenoh_port):
    a, b = _pair(zenoh_port)
    with a, b:
        inbox = a.inbox(bus.CMD_WHEELS, maxsize=2)
        pub = b.publisher(bus.CMD_WHEELS)
        assert wait_until(lambda: (pub.put(_cmd(seq=0)), not inbox.empty())[1], 10.0)
        for seq in range(1, 11):
            pub.put(_cmd(seq=seq))
        assert wait_until(lambda: a.counters["received"] >= 11, 5.0)
        time.sleep(0.05)
        seqs = [inbox.get_nowait()[1]["seq"] for _ in range(inbox.qsize())]
        assert seqs[-1] == 10 and len(seqs) <= 2
        assert a.counters["dropped"] >= 8


def test_config_file_keeps_its_mode_unless_the_flag_overrides(tmp_path):
    path = tmp_path / "client.json5"
    path.write_text(
        '{ mode: "client", connect: { endpoints: ["tcp/127.0.0.1:9"] },'
        " scouting: { multicast: { enabled: false } } }"
    )
    from_file = zenoh_transport.zenoh_config(bus.BusOptions(zenoh_config=str(path)))
    assert json.loads(from_file.get_json("mode")) == "client"
    # one attempt of CLIENT_RETRY_S, then ZenohTransport retries and says so in the log
    assert (
        json.loads(from_file.get_json("connect/timeout_ms"))
        == zenoh_transport.CLIENT_RETRY_S * 1000
    )
    forced = zenoh_transport.zenoh_config(bus.BusOptions(zenoh_config=str(path), mode="peer"))
    assert json.loads(forced.get_json("mode")) == "peer"


def test_default_session_listens_only_where_told():
    cfg = zenoh_transport.zenoh_config(bus.BusOptions())
    assert json.loads(cfg.get_json("listen/endpoints")) == []
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
