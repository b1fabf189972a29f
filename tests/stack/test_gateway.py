"""ddr-gateway: exact eq. A.1 bytes on a plain UDP socket, watchdog stop, rejections, halt.

Hand-derived bytes (eq. A.1, W_SAT = 100 rpm, full scale 200 rpm, halves away from zero):
  +100 rpm -> 128 - 128*100/200 = 64;  -100 rpm -> 128 + 127*100/200 = 191.5 -> 192;
  +50 rpm -> 128 - 32 = 96;  -25 rpm -> 128 + 15.875 -> 144;  +-150 rpm saturate to 64 / 192.
Voltage map, V_FULL = 12 V: +12 V -> 0; -12 V -> 255; +3 V -> 96; -6 V -> 128 + 63.5 -> 192.
"""

from __future__ import annotations

import math
import signal
import time

import msgpack
import pytest
from support import first_match, wait_until

from components import bus
from components.gateway.config import GatewayConfig
from components.gateway.logic import CommandError, GatewayLogic
from components.settings import ConfigError

RPM = 2 * math.pi / 60  # rad/s per rpm
MODULE = "components.gateway.main"


def _cmd(seq, right, left, kind="velocity", **over):
    msg = dict(
        seq=seq,
        t_capture=time.time_ns(),
        t=time.time_ns(),
        kind=kind,
        right=right,
        left=left,
        law="sta",
        e1=[0.0, 0.0],
        e2=None,
    )
    msg.update(over)
    return msg


CASES = [
    # (kind, right, left) -> (byte right, byte left, saturated)
    (("velocity", 100 * RPM, -100 * RPM), (64, 192, False)),
    (("velocity", 0.0, 0.0), (128, 128, False)),
    (("velocity", 50 * RPM, -25 * RPM), (96, 144, False)),
    (("velocity", 150 * RPM, -150 * RPM), (64, 192, True)),
    (("voltage", 12.0, -12.0), (0, 255, False)),
    (("voltage", 3.0, -6.0), (96, 192, False)),
    (("voltage", 20.0, 0.0), (0, 128, True)),
]


@pytest.mark.parametrize(("command", "expected"), CASES)
def test_logic_maps_commands_by_eq_a1(command, expected):
    logic = GatewayLogic(GatewayConfig())
    kind, right, left = command
    pkt = logic.on_command(_cmd(1, right, left, kind), 0.0)
    assert (pkt.right, pkt.left, pkt.saturated) == expected
    assert not pkt.stopped


@pytest.mark.parametrize(
    ("saturation", "command", "expected"),
    [
        # right 30 rad/s, left 15 rad/s, W_SAT = 100 rpm: distances from 128 are 2:1 / equal
        ("scale", ("velocity", 30.0, 15.0), (64, 96, True)),
        ("clip", ("velocity", 30.0, 15.0), (64, 64, True)),
        ("scale", ("voltage", 24.0, -12.0), (0, 192, True)),  # 12, -6 V
        ("clip", ("voltage", 24.0, -12.0), (0, 255, True)),
        ("scale", ("velocity", 50 * RPM, -25 * RPM), (96, 144, False)),
        ("clip", ("velocity", 50 * RPM, -25 * RPM), (96, 144, False)),
    ],
)
def test_logic_saturation_modes(saturation, command, expected):
    logic = GatewayLogic(GatewayConfig(saturation=saturation))
    kind, right, left = command
    pkt = logic.on_command(_cmd(1, right, left, kind), 0.0)
    assert (pkt.right, pkt.left, pkt.saturated) == expected


def test_saturation_from_toml_and_flag(tmp_path):
    from components.gateway import main as gateway_main

    def config(*argv):
        return gateway_main.SHELL.config(gateway_main.SHELL.parse(list(argv)))

    assert config().saturation == "scale"
    path = tmp_path / "g.toml"
    path.write_text("[gateway]\nsaturation = 'clip'\n")
    assert config("--config", str(path)).saturation == "clip"
    assert config("--config", str(path), "--saturation", "scale").saturation == "scale"


def test_logic_watchdog_schedule():
    logic = GatewayLogic(GatewayConfig(watchdog_ms=200, stop_rate_hz=10))
    assert logic.on_tick(0.0).stopped  # nothing yet: stop at once
    assert logic.on_tick(0.05) is None  # then at 10 Hz
    assert logic.on_tick(0.101) is not None
    logic.on_command(_cmd(1, 1.0, 1.0), 1.0)
    assert logic.on_tick(1.199) is None  # fresh for 200 ms
    assert logic.next_deadline(1.1) == pytest.approx(1.2)
    stop = logic.on_tick(1.201)  # stale: stop at once
    assert (stop.right, stop.left, stop.stopped, stop.t_capture) == (128, 128, True, 0)
    assert logic.on_tick(1.25) is None
    assert logic.on_tick(1.302) is not None


@pytest.mark.parametrize(
    ("over", "reason"),
    [
        (dict(right=float("nan")), "nan"),
        (dict(left=float("inf")), "nan"),
        (dict(kind="torque"), "kind"),
        (dict(right="1"), "type"),
        (dict(t=time.time_ns() - 5 * 10**9), "stale"),
    ],
)
def test_logic_rejects_bad_commands(over, reason):
    logic = GatewayLogic(GatewayConfig())
    logic.on_command(_cmd(0, 0.0, 0.0), 0.0)  # the age floor: a command delivered at once
    logic.reset()
    with pytest.raises(CommandError) as err:
        logic.on_command({**_cmd(1, 1.0, 1.0), **over}, 0.0)
    assert err.value.reason == reason
    assert logic.stale  # a bad command is not fresh


@pytest.mark.parametrize(
    "bad",
    [
        dict(watchdog_ms=0),
        dict(espino="localhost:99999"),
        dict(w_sat_rpm=300.0),
        dict(stop_rate_hz=float("nan")),
        dict(saturation="bogus"),
        dict(saturation=None),
    ],
)
def test_bad_config_is_refused(bad):
    with pytest.raises(ConfigError):
        GatewayConfig(**bad)


def _sent_inbox(hub):
    return hub.inbox(bus.GATEWAY_SENT, maxsize=1000)


def _wait_sent(inbox, seq, timeout=5.0):
    _, item = first_match(inbox, lambda i: i[1]["seq"] == seq and not i[1]["stopped"], timeout)
    return None if item is None else item[1]


def test_gateway_process_sends_exact_bytes_and_brakes(hub, procs, udp_sink):
    p = procs(
        "gateway",
        MODULE,
        *hub.args,
        "--espino",
        f"127.0.0.1:{udp_sink.port}",
        "--watchdog-ms",
        "200",
        "--stop-rate-hz",
        "10",
    )
    assert bus.wait_alive(hub, ["gateway"], 20.0), "gateway did not come up"
    # Before any command the gateway holds the wheels with stop packets.
    assert wait_until(lambda: udp_sink.snapshot(), 5.0)
    assert udp_sink.snapshot()[0][1] == b"\x80\x80"

    sent = _sent_inbox(hub)
    pub = hub.publisher(bus.CMD_WHEELS)
    # The first command is repeated until the route through zenoh exists.
    assert wait_until(lambda: (pub.put(_cmd(1, 0.0, 0.0)), _wait_sent(sent, 1, 0.2))[1], 10.0)
    for i, ((kind, right, left), (b1, b2, sat)) in enumerate(CASES, start=2):
        pub.put(_cmd(i, right, left, kind))
        msg = _wait_sent(sent, i)
        assert msg is not None, f"no gateway/sent for seq {i}"
        assert (msg["bytes"], msg["saturated"]) == ([b1, b2], sat)
        assert wait_until(
            lambda b=bytes((b1, b2)): any(d == b for _, d in udp_sink.snapshot()), 2.0
        )
    # Every datagram is exactly two bytes.
    assert {len(d) for _, d in udp_sink.snapshot()} == {2}

    # Commands cease: the first stop arrives within the watchdog time (+ scheduling slack).
    last = CASES[-1][1][:2]
    t_last = max(t for t, d in udp_sink.snapshot() if d == bytes(last))
    assert wait_until(
        lambda: any(t > t_last and d == b"\x80\x80" for t, d in udp_sink.snapshot()), 2.0
    )
    t_stop = min(t for t, d in udp_sink.snapshot() if t > t_last and d == b"\x80\x80")
    assert 0.15 <= t_stop - t_last <= 0.45, t_stop - t_last
    # ... and keeps coming at about 10 Hz while stale.
    time.sleep(1.0)
    n = sum(1 for t, d in udp_sink.snapshot() if t_stop < t <= t_stop + 1.0 and d == b"\x80\x80")
    assert 6 <= n <= 13, n

    # Bad commands are counted and never reach the motors.
    raw = hub.transport.session.declare_publisher(bus.key("ddr1", bus.CMD_WHEELS))
    before = len(udp_sink.snapshot())
    raw.put(msgpack.packb(_cmd(90, float("nan"), 1.0)))
    raw.put(msgpack.packb(_cmd(91, 1.0, 1.0, kind="torque")))
    pub.put(_cmd(92, 1.0, 1.0, t=time.time_ns() - 10**10))  # stamped 10 s ago
    assert wait_until(
        lambda: (
            (bus.query_status(hub, "gateway") or {}).get("counters", {}).get("rejected", 0) >= 3
        ),
        5.0,
    )
    counters = bus.query_status(hub, "gateway")["counters"]
    assert counters["rejected.nan"] == 1
    assert counters["rejected.range"] == 1  # kind outside the schema
    assert counters["rejected.stale"] == 1
    assert all(d == b"\x80\x80" for _, d in udp_sink.snapshot()[before:])

    # SIGTERM: a last stop packet, then a clean exit.
    pub.put(_cmd(93, 100 * RPM, 100 * RPM))
    assert wait_until(lambda: udp_sink.snapshot()[-1][1] == bytes((64, 64)), 5.0)
    t_term = time.monotonic()
    p.send_signal(signal.SIGTERM)
    assert p.wait(timeout=10) == 0
    assert wait_until(
        lambda: any(t > t_term and d == b"\x80\x80" for t, d in udp_sink.snapshot()), 2.0
    )
    assert udp_sink.snapshot()[-1][1] == b"\x80\x80"


def test_a_failing_send_is_counted_each_time_and_logged_once(hub, procs):
    """Sending to the broadcast address without SO_BROADCAST fails (EACCES) on every stop
    packet the watchdog sends at 20 Hz: each failure is counted, the log says it once."""
    procs(
        "gateway", MODULE, *hub.args, "--espino", "255.255.255.255:8888", "--stop-rate-hz", "20"
    )  # fmt: skip
    assert bus.wait_alive(hub, ["gateway"], 20.0), "gateway did not come up"

    def errors() -> int:
        return (bus.query_status(hub, "gateway") or {}).get("counters", {}).get("send_error", 0)

    assert wait_until(lambda: errors() >= 10, 5.0), errors()
    log = (procs.logs / "gateway.log").read_text()
    assert log.count("cannot send wheel packets to 255.255.255.255:8888") == 1, log
