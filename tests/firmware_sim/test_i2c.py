"""The emulated I2C bus: Wire return codes and transaction time at the bus clock."""

from __future__ import annotations

import pytest

from firmware_sim.errors import I2CError
from firmware_sim.i2c import NACK_ADDRESS, OK, I2CBus
from firmware_sim.md25 import MD25


def make(hz: float = 100_000.0):
    clock = [0.0]
    bus = I2CBus(lambda: clock[0], hz)
    md = MD25()
    bus.attach(md)
    return bus, md, clock


def test_register_write_takes_29_clocks():
    bus, md, _ = make()
    assert bus.write_register(0x58, 0, 100) == OK
    # START + 3 bytes x 9 clocks (address, register, value) + STOP = 29 clocks at 100 kHz
    assert bus.busy_s == pytest.approx(290e-6)
    assert md.last_traffic == pytest.approx(290e-6)


def test_eight_byte_encoder_read_time_at_400_khz():
    bus, _, _ = make(400_000.0)
    assert len(bus.read_registers(0x58, 2, 8)) == 8
    # pointer write: 1 + 2 x 9 + 1 = 20 clocks; read: 1 + 9 x 9 + 1 = 83 clocks
    assert bus.busy_s == pytest.approx(103 / 400_000.0)
    assert I2CBus.transaction_time(9, 400_000.0) == pytest.approx(83 / 400_000.0)


def test_transactions_queue_on_a_busy_bus():
    bus, md, _ = make()
    bus.write_register(0x58, 0, 1)
    bus.write_register(0x58, 1, 2)  # the clock has not moved: it starts when the bus is free
    assert md.last_traffic == pytest.approx(580e-6)


def test_absent_address_is_nacked_and_counted():
    bus, _, _ = make()
    assert bus.write(0x20, [0]) == NACK_ADDRESS
    assert bus.read(0x20, 1) == b""
    assert bus.read_registers(0x20, 0, 1) == b""
    assert bus.counters["nack_address"] == 3


def test_misuse_raises_typed_errors():
    bus, _, _ = make()
    with pytest.raises(I2CError):
        bus.read(0x58, 0)
    with pytest.raises(I2CError):
        bus.write(0x80, [0])
    with pytest.raises(I2CError):
        I2CBus(lambda: 0.0, 0)
