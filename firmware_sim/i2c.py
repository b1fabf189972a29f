"""Emulated I2C bus, byte by byte, with the ESP8266 ``Wire`` return codes.

A transaction is START, the 7-bit address + R/W bit (ACK or NACK from a device), then data
bytes (each ACKed or NACKed by the receiver), then STOP. Writes and reads of a register device
follow the 24C04 EEPROM pattern the MD25 documentation describes: write [register] to set
the pointer, then a repeated START and a read of one or more bytes from the pointer, which
auto-increments. Bus time: 9 clocks per byte (8 data + ACK) plus 1 for START and 1 for STOP (a
repeated START counts 1) at the bus clock (100 kHz default). The devices get the time at which
each transaction ends, so register effects and the MD25's timers see bus time.
"""

from __future__ import annotations

from collections import Counter
from typing import Protocol

from firmware_sim.errors import I2CError

OK = 0  # Wire endTransmission(): success
NACK_ADDRESS = 2  # address not acknowledged
NACK_DATA = 3  # a data byte not acknowledged
BUSY = 4  # line busy (not produced by this emulation)


class I2CDevice(Protocol):
    """What a device on the emulated bus implements."""

    address: int  # 7-bit, may change at run time (MD25 address change)

    def i2c_start(self, read: bool, t: float) -> bool:
        """Address matched with R/W; return True to ACK."""

    def i2c_write(self, byte: int, t: float) -> bool:
        """One data byte written by the master; return True to ACK."""

    def i2c_read(self, t: float) -> int:
        """One data byte read by the master."""

    def i2c_stop(self, t: float) -> None:
        """End of the transaction."""


class I2CBus:
    """The bus with its master-side API shaped like Arduino ``Wire``.

    ``clock`` is a callable returning the current time in seconds (the emulation's clock);
    ``hz`` the SCL frequency. ``busy_s`` accumulates the bus time used.
    """

    def __init__(self, clock, hz: float = 100_000.0) -> None:
        if not hz > 0:
            raise I2CError(f"bus clock must be > 0 Hz, got {hz!r}")
        self._clock = clock
        self.hz = float(hz)
        self._devices: list[I2CDevice] = []
        self.busy_s = 0.0
        self._free_at = 0.0
        self.counters: Counter[str] = Counter()

    def attach(self, device: I2CDevice) -> None:
        self._devices.append(device)

    def _find(self, address: int) -> I2CDevice | None:
        for dev in self._devices:
            if dev.address == address:
                return dev
        return None

    def _begin(self) -> float:
        t = max(self._clock(), self._free_at)
        return t

    def _finish(self, t0: float, clocks: int) -> float:
        dt = clocks / self.hz
        self.busy_s += dt
        self._free_at = t0 + dt
        return t0 + dt

    @staticmethod
    def transaction_time(n_bytes: int, hz: float, starts: int = 1) -> float:
        """Seconds on the bus for ``n_bytes`` (address bytes included) with ``starts`` STARTs."""
        return (9 * n_bytes + starts + 1) / hz

    def write(self, address: int, data: bytes | list[int]) -> int:
        """``Wire.beginTransmission(address); Wire.write(data); Wire.endTransmission()``.

        Returns 0 (ok), 2 (address NACK) or 3 (data NACK; the rest is not sent)."""
        self._check_address(address)
        t0 = self._begin()
        dev = self._find(address)
        self.counters["transactions"] += 1
        if dev is None or not dev.i2c_start(False, t0):
            t = self._finish(t0, 9 + 2)
            self.counters["nack_address"] += 1
            return NACK_ADDRESS
        sent = 1
        code = OK
        for b in bytes(data):
            sent += 1
            t = t0 + (9 * sent + 1) / self.hz
            if not dev.i2c_write(b, t):
                code = NACK_DATA
                self.counters["nack_data"] += 1
                break
        t = self._finish(t0, 9 * sent + 2)
        dev.i2c_stop(t)
        return code

    def read(self, address: int, n: int) -> bytes:
        """``Wire.requestFrom(address, n)`` then ``Wire.read()`` n times; b"" on address NACK."""
        self._check_address(address)
        if not (isinstance(n, int) and 1 <= n <= 128):
            raise I2CError(f"read length must be 1..128 (Wire buffer), got {n!r}")
        t0 = self._begin()
        dev = self._find(address)
        self.counters["transactions"] += 1
        if dev is None or not dev.i2c_start(True, t0):
            self._finish(t0, 9 + 2)
            self.counters["nack_address"] += 1
            return b""
        out = bytearray()
        for k in range(n):
            out.append(dev.i2c_read(t0 + (9 * (k + 2) + 1) / self.hz) & 0xFF)
        t = self._finish(t0, 9 * (n + 1) + 2)
        dev.i2c_stop(t)
        return bytes(out)

    def read_registers(self, address: int, register: int, n: int) -> bytes:
        """Set the register pointer (write, STOP) then read ``n`` bytes (as Wire code does:
        ``endTransmission()`` then ``requestFrom``). b"" if either part is NACKed."""
        if self.write(address, [register]) != OK:
            return b""
        return self.read(address, n)

    def write_register(self, address: int, register: int, value: int) -> int:
        """One register write in its own transaction (what every public MD25 driver does)."""
        return self.write(address, [register, value & 0xFF])

    @staticmethod
    def _check_address(address: int) -> None:
        if not (isinstance(address, int) and 0 <= address <= 0x7F):
            raise I2CError(f"7-bit I2C address expected, got {address!r}")
