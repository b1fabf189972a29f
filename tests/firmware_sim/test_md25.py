"""MD25 emulation against its documentation (Devantech/Robot Electronics), through the I2C bus."""

from __future__ import annotations

import math
import struct

import pytest

from firmware_sim.body import World
from firmware_sim.config import BatteryParams, DisturbanceParams, MD25Config, SimConfig
from firmware_sim.i2c import NACK_ADDRESS, NACK_DATA, OK, I2CBus
from firmware_sim.md25 import MD25, ramp_steps

ADDR = 0x58
RPM = math.pi / 30


class Board:
    """A bare MD25 on a bus with a hand-driven clock, stepped every millisecond."""

    def __init__(self, config: MD25Config | None = None) -> None:
        self.t = 0.0
        self.md25 = MD25(config)
        self.bus = I2CBus(lambda: self.t)
        self.bus.attach(self.md25)

    def advance(self, seconds: float, dt: float = 1e-3) -> None:
        for _ in range(round(seconds / dt)):
            self.t += dt
            self.md25.step(self.t)

    def write(self, reg: int, value: int) -> int:
        return self.bus.write_register(ADDR, reg, value)

    def read(self, reg: int, n: int = 1) -> bytes:
        return self.bus.read_registers(ADDR, reg, n)


def drive(world: World, b1: int, b2: int, seconds: float, refresh: float = 0.5) -> None:
    """Write speeds and keep the I2C traffic alive (as the gateway's packets would)."""
    n = max(1, round(seconds / refresh))
    for _ in range(n):
        assert world.bus.write_register(ADDR, 0, b1) == OK
        assert world.bus.write_register(ADDR, 1, b2) == OK
        world.run_for(seconds / n)


# ----------------------------------------------------------------------------- acceleration
TABLE = [  # accel, from, to, steps, time (s): the MD25 documentation's acceleration table
    (1, 0, 255, 255, 6.375),
    (2, 127, 255, 64, 1.6),
    (3, 80, 0, 27, 0.675),
    (5, 0, 255, 51, 1.275),
    (10, 255, 0, 26, 0.65),
]


@pytest.mark.parametrize(("accel", "start", "end", "steps", "seconds"), TABLE)
def test_acceleration_table_steps_and_times(accel, start, end, steps, seconds):
    assert ramp_steps(end, start, accel) == steps
    assert steps * 0.025 == pytest.approx(seconds)
    board = Board(MD25Config(timeout=False))
    assert board.write(14, 10) == OK
    board.write(0, start)
    board.advance(1.0)
    assert board.md25.demand[0] == start - 128
    assert board.write(14, accel) == OK
    assert board.read(14) == bytes([accel])
    assert board.write(0, end) == OK
    t_write = board.t
    changes, last, reached = 0, board.md25.demand[0], None
    while reached is None:
        board.advance(1e-3)
        if board.md25.demand[0] != last:
            changes, last = changes + 1, board.md25.demand[0]
        if last == end - 128:
            reached = board.t - t_write
    assert changes == steps
    assert reached == pytest.approx(seconds, abs=1.5e-3)


def test_acceleration_outside_1_to_10_is_ignored():
    board = Board()
    for bad in (0, 11, 255):
        assert board.write(14, bad) == OK
    assert board.read(14) == bytes([5])
    assert board.md25.counters["ignored_accel"] == 3


# ----------------------------------------------------------------------------- modes
def test_mode_0_unsigned_and_mode_1_signed():
    board = Board()
    assert board.read(15) == b"\x00"
    board.write(0, 200)
    board.write(1, 28)
    assert board.md25.target == [72, -100]
    board.write(15, 1)
    board.write(0, 0xC0)  # -64 signed
    board.write(1, 0x7F)
    assert board.read(15) == b"\x01"
    assert board.md25.target == [-64, 127]


def test_turn_modes_2_and_3():
    board = Board()
    board.write(15, 2)
    board.write(0, 128 + 50)  # forward: m1 = speed - turn, m2 = speed + turn
    board.write(1, 128 + 10)
    assert board.md25.target == [40, 60]
    board.write(0, 128 - 50)  # reverse: m1 = speed + turn, m2 = speed - turn
    assert board.md25.target == [-40, -60]
    board.write(15, 3)
    board.write(0, 100)
    board.write(1, 50)  # m2 = 150 is beyond 127: both shift by 23, difference kept
    assert board.md25.target == [27, 127]


def test_mode_outside_0_to_3_is_ignored():
    board = Board()
    board.write(15, 4)
    assert board.read(15) == b"\x00"


# ----------------------------------------------------------------------------- regulation
def test_regulation_on_settles_to_the_commanded_speed_under_the_robot_load():
    world = World(SimConfig())
    drive(world, 64, 64, 1.5)  # demand -64 -> -100 rpm MD25 sense = +100 rpm wheel (polarity)
    for k in (0, 1):
        assert world.w[k] == pytest.approx(100 * RPM, rel=0.02)
        assert world.md25.measured_rate[k] == pytest.approx(-100 * RPM, rel=0.05)


def test_regulation_on_rejects_a_load_torque_that_regulation_off_does_not():
    load = DisturbanceParams(load_torque=(-0.1, -0.1))  # pushes the wheels backwards
    on = World(SimConfig(disturbance=load))
    drive(on, 64, 64, 1.5)
    off = World(SimConfig(disturbance=load, md25=MD25Config(regulation=False)))
    drive(off, 64, 64, 1.5)
    assert on.w[0] == pytest.approx(100 * RPM, rel=0.02)
    assert off.w[0] < 0.85 * 100 * RPM


def test_regulation_off_gives_duty_times_battery_voltage():
    world = World(SimConfig(md25=MD25Config(regulation=False)))
    drive(world, 64, 192, 0.5)
    # duty = (v - 128) / 128: 64 -> -0.5, 192 -> +0.5; battery 12 V
    assert world.md25.duty == [-0.5, 0.5]
    assert world.motors[0].voltage == pytest.approx(-6.0)
    assert world.motors[1].voltage == pytest.approx(6.0)
    truth = world.truth(0)
    assert truth["voltage"] == pytest.approx([6.0, -6.0])  # robot sense (polarity -1)


def test_commands_0x30_0x31_switch_regulation():
    board = Board()
    board.write(16, 0x30)
    assert board.md25.regulation is False
    board.write(16, 0x31)
    assert board.md25.regulation is True
    assert board.read(16) == b"\x31"


# ----------------------------------------------------------------------------- timeout
def test_motors_stop_after_2_s_without_i2c_traffic():
    world = World(SimConfig())
    drive(world, 64, 64, 1.0, refresh=1.0)
    world.run_for(0.95)  # 1.95 s since the last write: still driving
    assert world.md25.timed_out is False
    assert world.md25.duty[0] != 0.0
    world.run_for(0.1)
    assert world.md25.timed_out is True
    assert world.md25.duty == [0.0, 0.0]
    assert world.md25.snapshot()[:2] == [128, 128]  # our documented choice
    world.run_for(1.0)
    assert world.w == [0.0, 0.0]


def test_reads_keep_the_timeout_from_firing():
    world = World(SimConfig())
    drive(world, 64, 64, 0.5, refresh=0.5)
    for _ in range(4):
        world.run_for(1.0)
        assert world.bus.read_registers(ADDR, 10, 1) != b""
    assert world.md25.timed_out is False


def test_commands_0x32_0x33_disable_and_enable_the_timeout():
    board = Board()
    board.write(0, 64)
    board.write(16, 0x32)
    board.advance(3.0)
    assert board.md25.timed_out is False and board.md25.target[0] == -64
    board.write(16, 0x33)
    board.advance(2.1)
    assert board.md25.timed_out is True and board.md25.target[0] == 0


# ----------------------------------------------------------------------------- encoders
def _encoder(data: bytes) -> int:
    return struct.unpack(">i", data)[0]


def test_encoders_count_360_per_turn_signed_big_endian():
    world = World(SimConfig())
    drive(world, 64, 64, 1.0)
    raw = world.bus.read_registers(ADDR, 2, 8)  # both encoders in one read (ozoid driver)
    enc1, enc2 = _encoder(raw[:4]), _encoder(raw[4:])
    # polarity -1: the wheel turns forward, the motor (MD25 sense) backwards -> negative counts
    expected1 = math.floor(-world.wheel_angle[0] * 360 / (2 * math.pi) + 1e-9)
    assert enc1 == expected1
    assert enc1 < -300  # ~100 rpm for ~0.8 s: more than 300 counts
    assert abs(enc2 - enc1) <= 2
    assert raw[0] == 0xFF  # negative: two's complement high byte


def test_encoder_is_captured_when_the_high_byte_is_read():
    board = Board()
    board.md25.update_encoders((0x01020304, -2))
    assert board.read(2) == b"\x01"  # capture
    board.md25.update_encoders((0x0A0B0C0D, -5))
    assert board.read(3, 3) == b"\x02\x03\x04"  # lower bytes hold the captured value
    assert board.read(2, 4) == b"\x0a\x0b\x0c\x0d"  # a new capture
    assert board.read(6, 4) == b"\xff\xff\xff\xfb"  # -5


def test_command_0x20_resets_the_encoders():
    board = Board()
    board.md25.update_encoders((1000, -1000))
    board.write(16, 0x20)
    assert board.read(2, 8) == bytes(8)
    board.md25.update_encoders((1010, -1003))
    assert _encoder(board.read(2, 4)) == 10
    assert _encoder(board.read(6, 4)) == -3


# ----------------------------------------------------------------------------- analogue, info
def test_battery_and_current_registers():
    world = World(
        SimConfig(
            md25=MD25Config(regulation=False),
            disturbance=DisturbanceParams(rolling_resistance=(5.0, 5.0)),
        )
    )
    drive(world, 0, 255, 1.5)  # full power against a torque the motors cannot beat: stall
    assert world.w == [0.0, 0.0]
    raw = world.bus.read_registers(ADDR, 10, 4)
    assert raw[0] == 120  # 10 x 12.0 V
    assert raw[1] == 25 and raw[2] == 25  # ~10 x 2.5 A stall
    assert raw[3] == 4  # software revision


def test_battery_sag_lowers_the_battery_register():
    sag = BatteryParams(sag=True, state_of_charge=0.5)
    world = World(
        SimConfig(
            battery=sag,
            md25=MD25Config(regulation=False),
            disturbance=DisturbanceParams(rolling_resistance=(5.0, 5.0)),
        )
    )
    drive(world, 0, 255, 1.5)
    # open circuit 11.8 + 0.9 * 0.5 = 12.25 V, minus 0.05 ohm x (2 x 2.5 A + 0.1 A) = 12.0 V
    assert world.battery.voltage == pytest.approx(12.25 - 0.05 * 5.1, abs=0.02)
    assert world.bus.read_registers(ADDR, 10, 1)[0] == round(10 * world.battery.voltage)


def test_idle_registers_read_as_documented():
    board = Board()
    regs = board.read(0, 17)
    assert regs[0] == regs[1] == 128
    assert regs[13] == 4 and regs[14] == 5 and regs[15] == 0


# ----------------------------------------------------------------------------- address, bus
def _sequence(board: Board, values, gap: float) -> list[int]:
    codes = []
    for v in values:
        codes.append(board.write(16, v))
        board.advance(gap)
    return codes


def test_address_change_sequence_moves_the_board():
    board = Board()
    assert _sequence(board, (0xA0, 0xAA, 0xA5, 0xB4), gap=0.006) == [OK] * 4
    assert board.md25.address == 0x5A
    assert board.bus.write_register(ADDR, 0, 128) == NACK_ADDRESS
    assert board.bus.read(ADDR, 1) == b""
    assert board.bus.read_registers(0x5A, 13, 1) == b"\x04"


def test_address_change_needs_5_ms_between_transactions():
    board = Board()
    _sequence(board, (0xA0, 0xAA, 0xA5, 0xB4), gap=0.002)
    assert board.md25.address == ADDR
    assert board.md25.counters["address_sequence_aborted"] >= 1


def test_address_change_is_aborted_by_another_command():
    board = Board()
    _sequence(board, (0xA0, 0xAA, 0x20, 0xA5, 0xB4), gap=0.006)
    assert board.md25.address == ADDR


def test_absent_address_and_bad_register_are_nacked():
    board = Board()
    assert board.bus.write(0x59, [0, 128]) == NACK_ADDRESS
    assert board.bus.write(ADDR, [17]) == NACK_DATA
    assert board.bus.write(ADDR, [16, 0x31, 0]) == NACK_DATA  # auto-increment past 16


def test_writes_auto_increment():
    board = Board()
    assert board.bus.write(ADDR, [0, 100, 150]) == OK
    assert board.read(0, 2) == bytes([100, 150])


def test_both_encoders_read_together_are_each_read_alone():
    board = Board()
    for counts in ((0x01020304, -2), (-(1 << 31), (1 << 31) - 1), (5, 0)):
        board.md25.update_encoders(counts)
        assert board.md25.encoders() == (board.md25.encoder(0), board.md25.encoder(1))
    board.write(16, 0x20)  # reset: the offsets apply to both
    board.md25.update_encoders((7, -9))
    assert board.md25.encoders() == (2, -9)
