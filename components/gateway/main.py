"""``ddr-gateway``: ``cmd/wheels`` -> one 2-byte UDP wheel packet per command to the ESPino.

It is the only process that talks to the robot. Eq. A.1 for ``kind: velocity`` (rad/s),
the voltage map for ``kind: voltage`` (V); motor 1 = right wheel. A watchdog sends stop
(128, 128) when no valid command arrived within ``--watchdog-ms`` and keeps sending it at
``--stop-rate-hz`` while commands stay away; a bad command (NaN/inf, wrong kind, stale stamp)
is counted under ``rejected.<reason>`` and never reaches the motors; stop is sent at start and
on shutdown. Every packet sent is published on ``gateway/sent``.
"""

from __future__ import annotations

import argparse
import logging
import queue
import socket
import sys
import threading
from collections.abc import Sequence

from components import bus
from components.clock import WallClock
from components.core import wire
from components.gateway.config import GatewayConfig
from components.gateway.logic import CommandError, GatewayLogic, Packet
from components.shell import ConfigError, build, load_table, shell_main

log = logging.getLogger("ddr.gateway")

COMPONENT = "gateway"
#: Longest wait on the inbox, so a stop request is seen promptly.
_POLL_S = 0.05


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="ddr-gateway", description=__doc__.splitlines()[0])
    bus.add_bus_args(p)
    p.add_argument("--config", metavar="FILE", help="TOML file ([gateway] table or top level)")
    p.add_argument(
        "--espino", metavar="HOST:PORT", help="wheel-packet destination (default 127.0.0.1:8888)"
    )
    p.add_argument(
        "--watchdog-ms", type=float, help="stop after this long without a command (default 200)"
    )
    p.add_argument("--stop-rate-hz", type=float, help="stop packet rate while stale (default 10)")
    p.add_argument(
        "--max-age-ms",
        type=float,
        help="reject commands stamped older than this, 0 = off (default 1000)",
    )
    p.add_argument("--log-level", default="INFO", help="logging level (default INFO)")
    return p.parse_args(argv)


def make_config(args: argparse.Namespace) -> GatewayConfig:
    return build(
        GatewayConfig,
        load_table(args.config, COMPONENT),
        "gateway",
        espino=args.espino,
        watchdog_ms=args.watchdog_ms,
        stop_rate_hz=args.stop_rate_hz,
        max_age_ms=args.max_age_ms,
    )


def resolve_espino(config: GatewayConfig) -> tuple[str, int]:
    """The ESPino's IPv4 (address, port), looked up once at start: a host that does not
    resolve is a :class:`ConfigError` naming it (exit 2), not a traceback inside the loop."""
    host, port = config.address
    try:
        return socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)[0][4][:2]
    except (OSError, UnicodeError) as exc:  # socket.gaierror is an OSError
        raise ConfigError(f"gateway: espino host {host!r} does not resolve: {exc}") from None


def _send(
    node: bus.Node,
    sock: socket.socket,
    addr: tuple,
    pub: bus.Publisher,
    pkt: Packet,
    clock: WallClock,
) -> None:
    data = wire.encode_wheel_packet(pkt.right, pkt.left)
    try:
        sock.sendto(data, addr)
    except OSError as exc:
        node.count("send_error")
        log.warning("cannot send wheel packet to %s:%s: %s", addr[0], addr[1], exc)
        return
    node.count("sent")
    if pkt.stopped:
        node.count("stopped")
    if pkt.saturated:
        node.count("saturated")
    msg = {
        "seq": pkt.seq,
        "t_capture": pkt.t_capture,
        "t": clock.now_ns(),
        "bytes": [pkt.right, pkt.left],
        "saturated": pkt.saturated,
        "stopped": pkt.stopped,
    }
    if pkt.reason:
        msg["reason"] = pkt.reason
    pub.put(msg)


def run(
    node: bus.Node,
    config: GatewayConfig,
    stop: threading.Event,
    clock: WallClock | None = None,
    sock: socket.socket | None = None,
    addr: tuple[str, int] | None = None,
) -> int:
    """Forward commands until ``stop`` is set; always ends by sending stop (128, 128).

    ``addr`` is the resolved ESPino address (:func:`resolve_espino` when None)."""
    clock = clock or WallClock()
    logic = GatewayLogic(config)
    addr = addr or resolve_espino(config)
    own_sock = sock is None
    sock = sock or socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    inbox = node.inbox(bus.CMD_WHEELS, maxsize=64)
    pub = node.publisher(bus.GATEWAY_SENT)
    node.add_status(lambda: {"stale": logic.stale, "espino": f"{addr[0]}:{addr[1]}"})
    log.info(
        "gateway: cmd/wheels -> udp %s:%d, watchdog %g ms", addr[0], addr[1], config.watchdog_ms
    )
    was_stale = True
    try:
        while not stop.is_set():
            mono = clock.monotonic()
            timeout = min(max(logic.next_deadline(mono) - mono, 0.0), _POLL_S)
            try:
                _, msg = inbox.get(timeout=timeout)
            except queue.Empty:
                msg = None
            if msg is not None:
                try:
                    pkt = logic.on_command(msg, clock.now_ns(), clock.monotonic())
                except CommandError as exc:
                    node.reject(exc.reason, str(exc))
                else:
                    if was_stale:
                        log.info("gateway: commands flowing (seq %d)", pkt.seq)
                    was_stale = False
                    _send(node, sock, addr, pub, pkt, clock)
            pkt = logic.on_tick(clock.monotonic())
            if pkt is not None:
                if not was_stale:
                    log.warning("gateway: %s -> stop (128, 128)", pkt.reason)
                    node.count("watchdog")
                was_stale = True
                _send(node, sock, addr, pub, pkt, clock)
    finally:
        _send(node, sock, addr, pub, logic.stop_packet("shutdown"), clock)
        log.info("gateway: shutdown, sent stop (128, 128)")
        if own_sock:
            sock.close()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    return shell_main(
        "ddr-gateway",
        COMPONENT,
        argv,
        parse_args,
        make_config,
        run,
        prepare=lambda config, _stack: {"addr": resolve_espino(config)},
    )


if __name__ == "__main__":
    sys.exit(main())
