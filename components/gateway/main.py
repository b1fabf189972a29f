"""``ddr-gateway``: ``cmd/wheels`` -> one 2-byte UDP wheel packet per command to the ESPino.

It is the only process that talks to the robot. Eq. A.1 for ``kind: velocity`` (rad/s),
the voltage map for ``kind: voltage`` (V); motor 1 = right wheel. A pair beyond W_SAT (V_SAT)
is scaled together by default (``--saturation scale``, this project's choice: the ratio of the
wheels and so the path's curvature is kept) or clipped per wheel as eq. A.1 does
(``--saturation clip``). A watchdog sends stop (128, 128) when no valid command arrived within
``--watchdog-ms`` and keeps sending it at ``--stop-rate-hz`` while commands stay away; a bad
command (NaN/inf, wrong kind, stale stamp) is counted under ``rejected.<reason>`` and never
reaches the motors; stop is sent at start and on shutdown. Every packet sent is published on
``gateway/sent``.
"""

from __future__ import annotations

import logging
import socket
import sys

from components import bus
from components.core import wire
from components.gateway.config import GatewayConfig
from components.gateway.logic import CommandError, GatewayLogic, Packet
from components.runtime import Context
from components.settings import ConfigError, Shell
from components.shell import entry_points

log = logging.getLogger("ddr.gateway")

COMPONENT = "gateway"


SHELL = Shell("ddr-gateway", __doc__.splitlines()[0], GatewayConfig, COMPONENT)


def resolve_espino(config: GatewayConfig) -> tuple[str, int]:
    """The ESPino's IPv4 (address, port), looked up once at start: a host that does not
    resolve is a :class:`ConfigError` naming it (exit 2), not a traceback inside the loop."""
    host, port = config.address
    try:
        return socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)[0][4][:2]
    except (OSError, UnicodeError) as exc:  # socket.gaierror is an OSError
        raise ConfigError(
            f"host {host!r} does not resolve: {exc}", key="espino", where=COMPONENT
        ) from None


class Gateway:
    """The gateway's steps: each command -> one wheel packet; the watchdog's deadlines."""

    name = COMPONENT

    def __init__(self, config: GatewayConfig, addr: tuple[str, int]) -> None:
        self.config = config
        self.addr = addr
        self.logic = GatewayLogic(config)
        self._was_stale = True
        self._send_errors = 0  # consecutive failed sends: logged once, then when they end

    def start(self, ctx: Context) -> None:
        self.clock, self.ctx = ctx.clock, ctx
        self.sock = ctx.udp(link="wheels")
        self.pub = ctx.publisher(bus.GATEWAY_SENT)
        addr, logic = self.addr, self.logic
        ctx.add_status(lambda: {"stale": logic.stale, "espino": f"{addr[0]}:{addr[1]}"})
        log.info(
            "gateway: cmd/wheels -> udp %s:%d, watchdog %g ms, saturation %s",
            addr[0],
            addr[1],
            self.config.watchdog_ms,
            self.config.saturation,
        )
        ctx.subscribe(bus.CMD_WHEELS, self.on_command)

    def on_command(self, msg: dict) -> None:
        try:
            pkt = self.logic.on_command(msg, self.clock.monotonic())
        except CommandError as exc:
            self.ctx.reject(exc.reason, str(exc))
            return
        if self._was_stale:
            log.info("gateway: commands flowing (seq %d)", pkt.seq)
        self._was_stale = False
        self._send(pkt)

    def tick(self, mono: float) -> float:
        pkt = self.logic.on_tick(mono)
        if pkt is not None:
            if not self._was_stale:
                log.warning("gateway: %s -> stop (128, 128)", pkt.reason)
                self.ctx.count("watchdog")
            self._was_stale = True
            self._send(pkt)
        return self.logic.next_deadline(mono)

    def close(self) -> None:
        """Always ends by sending stop (128, 128)."""
        self._send(self.logic.stop_packet("shutdown"))
        log.info("gateway: shutdown, sent stop (128, 128)")

    def _send(self, pkt: Packet) -> None:
        ctx = self.ctx
        data = wire.encode_wheel_packet(pkt.right, pkt.left)
        try:
            self.sock.sendto(data, self.addr)
        except OSError as exc:
            ctx.count("send_error")
            if not self._send_errors:
                log.warning("cannot send wheel packets to %s:%s: %s", *self.addr, exc)
            self._send_errors += 1
            return
        if self._send_errors:
            log.info("wheel packets reach %s:%s again (%d failed)", *self.addr, self._send_errors)
            self._send_errors = 0
        ctx.count("sent")
        if pkt.stopped:
            ctx.count("stopped")
        if pkt.saturated:
            ctx.count("saturated")
        msg = {
            "seq": pkt.seq,
            "t_capture": pkt.t_capture,
            "t": self.clock.now_ns(),
            "bytes": [pkt.right, pkt.left],
            "saturated": pkt.saturated,
            "stopped": pkt.stopped,
        }
        if pkt.reason:
            msg["reason"] = pkt.reason
        self.pub.put(msg)


build, main = entry_points(SHELL, lambda c: Gateway(c, resolve_espino(c)))


if __name__ == "__main__":
    sys.exit(main())
