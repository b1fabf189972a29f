"""The ESPino (ESP8266) firmware of the thesis's robot (appendix A.2.3), emulated.

The real loop, as Arduino code::

    setup(): Wire.begin(); Udp.begin(8888); configure the MD25 (mode, accel, regulation, timeout)
    loop():  if (Udp.parsePacket()) { Udp.read(buf, 2);
                 write(MD25, SPEED1, buf[0]); write(MD25, SPEED2, buf[1]); }

:class:`EspinoFirmware` is that logic over the emulated I2C bus (one register per transaction,
as every public MD25 driver does); :class:`firmware_sim.main.FirmwareSim` gives it its UDP
port (a real socket on the wall clock, an in-memory one on the simulated clock).

Datagrams that are not 2 bytes (ESP8266 Arduino core WiFiUDP). Default (safe) policy: count
them under ``rejected.length`` (and ``rejected.empty``/``short``/``long``) and drop them, the
MD25 keeps its last speeds. ``compat=True`` reproduces a typical ``read(buf, 2)`` firmware: a longer
datagram uses its first 2 bytes (counted ``truncated``), a 1-byte datagram overwrites buf[0]
and reuses a stale buf[1] (counted ``stale_byte``), an empty one is ignored because
``parsePacket()`` returns 0 (counted ``rejected.empty``).

Sources: ``allow`` (from ``--allow-from HOST[:PORT]``, resolved by :func:`resolve_sources`)
lists the senders whose datagrams are handled; any other sender's datagram is counted under
``rejected.source`` and dropped before it is read, so it never reaches the MD25. Empty (the
default) accepts any sender, as the real firmware does. Counters add up:
``datagrams = accepted + rejected + write_failed``.
"""

from __future__ import annotations

import contextlib
import logging
import socket
import threading
from collections import Counter

from components.settings import ConfigError, parse_hostport
from firmware_sim.config import MD25Config
from firmware_sim.i2c import OK, I2CBus
from firmware_sim.md25 import (
    CMD_REGULATION_OFF,
    CMD_REGULATION_ON,
    CMD_TIMEOUT_OFF,
    CMD_TIMEOUT_ON,
    REG_ACCEL,
    REG_COMMAND,
    REG_MODE,
    REG_REVISION,
    REG_SPEED1,
    REG_SPEED2,
)

log = logging.getLogger(__name__)

#: Resolved allow-list: (IPv4 address, port or None for any port).
Sources = frozenset[tuple[str, int | None]]


def resolve_sources(items: tuple[str, ...] | list[str]) -> Sources:
    """``"HOST[:PORT]"`` strings -> the IPv4 (address, port) pairs they name.

    A host that does not resolve is a :class:`ConfigError` naming it."""
    out: set[tuple[str, int | None]] = set()
    for i, item in enumerate(items):
        key = f"allow_from[{i}]"
        try:
            host, port = parse_hostport(item)
        except ConfigError as exc:
            raise ConfigError(exc.detail, key=key, where="espino") from None
        try:
            infos = socket.getaddrinfo(host, None, socket.AF_INET, socket.SOCK_DGRAM)
        except (OSError, UnicodeError) as exc:
            raise ConfigError(
                f"= {item!r}: cannot resolve {host!r}: {exc}", key=key, where="espino"
            ) from None
        out.update((info[4][0], port) for info in infos)
    return frozenset(out)


class EspinoFirmware:
    """Firmware logic: boot configuration and one datagram -> two register writes.

    ``lock`` (optional) is held around every bus access, to serialise with the physics thread.
    """

    def __init__(
        self,
        bus: I2CBus,
        address: int = 0x58,
        compat: bool = False,
        lock: threading.RLock | None = None,
        allow: Sources | None = None,
    ) -> None:
        self.bus = bus
        self.allow: Sources = frozenset(allow or ())
        self.address = address
        self.compat = compat
        self._lock = lock or contextlib.nullcontext()
        self.buf = bytearray([128, 128])  # packetBuffer, initialised to stop
        self.counters: Counter[str] = Counter()
        self.revision: int | None = None
        self.last_bytes: tuple[int, int] | None = None

    def _write(self, reg: int, value: int) -> int:
        code = self.bus.write_register(self.address, reg, value)
        if code != OK:
            self.counters["i2c_errors"] += 1
            self.counters[f"i2c_error.{code}"] += 1
        return code

    def setup(self, boot: MD25Config) -> bool:
        """Configure the MD25 as the firmware's setup() does; True if the board answered."""
        with self._lock:
            rev = self.bus.read_registers(self.address, REG_REVISION, 1)
            self.revision = rev[0] if rev else None
            if not rev:
                self.counters["i2c_errors"] += 1
                log.warning("MD25 at 0x%02X does not answer", self.address)
            self._write(REG_MODE, boot.mode)
            stop = 128 if boot.mode in (0, 2) else 0
            self._write(REG_SPEED1, stop)
            self._write(REG_SPEED2, stop)
            self.buf[:] = bytes([stop, stop])
            self._write(REG_ACCEL, boot.accel)
            self._write(REG_COMMAND, CMD_REGULATION_ON if boot.regulation else CMD_REGULATION_OFF)
            self._write(REG_COMMAND, CMD_TIMEOUT_ON if boot.timeout else CMD_TIMEOUT_OFF)
        return rev != b""

    def allowed(self, source: tuple[str, int] | None) -> bool:
        """True if datagrams from ``source`` (address, port) are handled."""
        if not self.allow:
            return True
        if source is None:
            return False
        host, port = source[0], source[1]
        return (host, port) in self.allow or (host, None) in self.allow

    def handle_datagram(self, data: bytes, source: tuple[str, int] | None = None) -> bool:
        """One received datagram from ``source``; True if speeds were written to the MD25."""
        self.counters["datagrams"] += 1
        if not self.allowed(source):
            self._reject("source", f"from {source[0]}:{source[1]}" if source else "")
            return False
        n = len(data)
        if n == 0:
            self._reject("empty")
            return False
        if n != 2:
            if not self.compat:
                self._reject("short" if n < 2 else "long")
                return False
            if n > 2:
                self.counters["truncated"] += 1
                self.buf[0], self.buf[1] = data[0], data[1]
            else:
                self.counters["stale_byte"] += 1
                self.buf[0] = data[0]
        else:
            self.buf[0], self.buf[1] = data[0], data[1]
        with self._lock:
            c1 = self._write(REG_SPEED1, self.buf[0])
            c2 = self._write(REG_SPEED2, self.buf[1])
        self.last_bytes = (self.buf[0], self.buf[1])
        if c1 == OK and c2 == OK:
            self.counters["accepted"] += 1
            return True
        self.counters["write_failed"] += 1
        return False

    def _reject(self, why: str, detail: str = "") -> None:
        self.counters["rejected"] += 1
        if why != "source":
            self.counters["rejected.length"] += 1
        self.counters[f"rejected.{why}"] += 1
        n = self.counters[f"rejected.{why}"]
        if n <= 5 or n % 100 == 0:
            log.warning(
                "ESPino dropped a datagram (%s%s, #%d)", why, f" {detail}" if detail else "", n
            )
