"""Devantech MD25 dual motor driver at register level, as an I2C device (MD25 documentation).

Everything the documentation states is reproduced: the 17 registers, modes 0-3 with turn mode,
the acceleration ramp (register 14: the demand moves by ``accel`` every 25 ms, so
``steps = ceil(|new - current| / accel)`` and ``time = steps * 25 ms``), speed regulation on/off,
the 2 s timeout, encoders as signed 32-bit big-endian with capture on reading the high byte,
battery volts (10 x V), motor currents (~10 x A), the software revision, the commands 0x20 and
0x30-0x33 and the four-transaction address change (0xA0, 0xAA, 0xA5, new; >= 5 ms apart).

This project's choices where the MD25 documentation is silent:

* power-up speed registers hold 128 (stop in mode 0); accel 5, mode 0, regulation and timeout on;
* a write to register 14 outside 1..10 or to register 15 outside 0..3 is ignored (ACKed,
  counted); writes to read-only registers are ignored (ACKed); writes auto-increment like the
  24C04 the docs compare it with; a pointer beyond register 16 is NACKed (Wire code 3); reads
  beyond 16 return 0; register 16 reads back the last command byte;
* the ramp runs on a 25 ms tick that starts when a new target arrives while the ramp is idle
  (so a ramp of n steps takes exactly n * 25 ms) and is not restarted by writes during a ramp;
  the ramp acts on each motor's demand after the mode/turn mixing;
* the timeout is reset by any transaction addressed to the board (reads too: "no I2C
  communications"); when it fires the outputs stop at once (no ramp) and the speed registers
  are set to the mode's stop value (128 or 0), so a read shows why the robot stopped;
* speed regulation on: every ``reg_period_s`` the encoder rate over ``reg_window`` periods is
  compared with ``target = demand / 128 * full_rpm`` and duty = demand/128 + PI(error)
  (anti-windup clamp); demand 0 gives duty 0; off: duty = demand / 128. Motor volts = duty x
  battery volts (average PWM model; 0 duty shorts the motor, i.e. brakes);
* encoders count in the MD25's motor sense (positive for a positive demand).
"""

from __future__ import annotations

import math
from collections import Counter, deque
from collections.abc import Callable

from firmware_sim.config import MD25Config

N_REGISTERS = 17
REG_SPEED1, REG_SPEED2 = 0, 1
REG_ENC1A, REG_ENC2A = 2, 6
REG_BATTERY, REG_CURRENT1, REG_CURRENT2, REG_REVISION = 10, 11, 12, 13
REG_ACCEL, REG_MODE, REG_COMMAND = 14, 15, 16
CMD_RESET_ENCODERS = 0x20
CMD_REGULATION_OFF, CMD_REGULATION_ON = 0x30, 0x31
CMD_TIMEOUT_OFF, CMD_TIMEOUT_ON = 0x32, 0x33
ADDRESS_SEQUENCE = (0xA0, 0xAA, 0xA5)
RAMP_STEP_S = 0.025  # MD25 documentation, acceleration register
ADDRESS_GAP_S = 0.005  # MD25 documentation, changing the address
_INF = math.inf


def ramp_steps(new: int, current: int, accel: int) -> int:
    """Documented step count: ``ceil(|new - current| / accel)`` (MD25 acceleration table)."""
    return -(-abs(new - current) // accel)


def _signed8(v: int) -> int:
    return v - 256 if v >= 128 else v


def _mix_turn(speed: int, turn: int) -> tuple[int, int]:
    """Turn mode (modes 2, 3): forward m1 = speed - turn, m2 = speed + turn; reverse
    m1 = speed + turn, m2 = speed - turn; a motor beyond range shifts the other one to keep
    the difference (MD25 documentation, turn mode)."""
    if speed >= 0:
        m1, m2 = speed - turn, speed + turn
    else:
        m1, m2 = speed + turn, speed - turn
    for _ in range(2):
        for hi in (m1, m2):
            if hi > 127:
                m1, m2 = m1 - (hi - 127), m2 - (hi - 127)
            elif hi < -128:
                m1, m2 = m1 + (-128 - hi), m2 + (-128 - hi)
    return max(-128, min(127, m1)), max(-128, min(127, m2))


class MD25:
    """The board. The world calls :meth:`sense_and_step` with the battery's and the motors'
    state every physics step (it returns the two motor duties), and gives the motors' encoder
    edges through :meth:`read_encoders_from` (or, for a board on its own, sets them with
    :meth:`update_encoders`); :meth:`step` alone advances the timers of a board without
    motors."""

    def __init__(self, config: MD25Config | None = None) -> None:
        cfg = config or MD25Config()
        self.config = cfg
        self.address = cfg.address
        self.counters: Counter[str] = Counter()
        self.speed = [128, 128]
        self.accel = cfg.accel
        self.mode = cfg.mode
        self.regulation = cfg.regulation
        self.timeout_enabled = cfg.timeout
        self.revision = cfg.revision
        self.last_command = 0
        self._enc_raw = (0, 0)  # absolute edge counts from the motors (motor sense)
        self._edges: Callable[[], tuple[int, int]] | None = None  # or read them from here
        self._enc_offset = [0, 0]
        self._latch = [0, 0]
        self.battery_v = 12.0
        self._current_avg = [0.0, 0.0]
        self.target = [0, 0]  # demand from the registers after mode mixing, -128..127
        self.demand = [0, 0]  # ramped demand
        self._ramp_next = _INF
        self._pointer = 0
        self._write_index = 0  # bytes written in the current transaction
        self._reading = False
        self.last_traffic = 0.0
        self.timed_out = False
        self._addr_seq = 0
        self._addr_seq_t = -_INF
        self._reg_next = 0.0
        self._reg_hist: deque[tuple[int, int]] = deque(maxlen=cfg.reg_window + 1)
        self._integral = [0.0, 0.0]
        self.duty = [0.0, 0.0]
        self.measured_rate = [0.0, 0.0]  # rad/s from the encoder, motor sense
        if self.mode in (1, 3):
            self.speed = [0, 0]
        self._retarget(0.0)

    # ------------------------------------------------------------------ sensing from the world
    def update_encoders(self, counts: tuple[int, int]) -> None:
        """Absolute encoder edge counts of motor 1 and 2 (motor sense, ints)."""
        self._enc_raw = (counts[0], counts[1])

    def read_encoders_from(self, edges: Callable[[], tuple[int, int]]) -> None:
        """Read the absolute edge counts from ``edges()`` whenever the board looks at them
        (a register read, the regulator, a snapshot): the world's encoders, a function of the
        wheels' angles now, so they are counted when read rather than at every physics step
        (the same integers; this project's choice, measured by ``bench/bench_fleet.py``)."""
        self._edges = edges

    def _raw_edges(self) -> tuple[int, int]:
        return self._enc_raw if self._edges is None else self._edges()

    def sense_and_step(
        self, battery_v: float, current1: float, current2: float, dt: float, t: float
    ) -> tuple[float, float]:
        """One physics step of the board: the battery's terminal volts and the motors' currents
        (A) for the analogue registers (the currents averaged over ``current_tau_s``), then
        :meth:`step` to time ``t``, whose duties it returns. One call at the physics rate,
        :meth:`step` only when one of its timers is due (the same tests as its own)."""
        self.battery_v = battery_v
        a = min(1.0, dt / self.config.current_tau_s)
        avg = self._current_avg  # both motors unrolled: this runs at the physics rate
        avg[0] += a * (abs(current1) - avg[0])
        avg[1] += a * (abs(current2) - avg[1])
        if (
            t >= self._reg_next
            or t >= self._ramp_next - 1e-12
            or (
                self.timeout_enabled
                and not self.timed_out
                and t - self.last_traffic > self.config.timeout_s
            )
        ):
            return self.step(t)
        return self.duty[0], self.duty[1]

    def timers(self) -> tuple[float, float, float, float]:
        """What :meth:`sense_and_step` tests: the next regulation and ramp instants (s; inf:
        no ramp), the last traffic (s), and 1.0 while the timeout can fire (else 0.0)."""
        armed = self.timeout_enabled and not self.timed_out
        return self._reg_next, self._ramp_next, self.last_traffic, 1.0 if armed else 0.0

    def encoder(self, k: int) -> int:
        """Live signed 32-bit count of motor k (0 = motor 1)."""
        v = (self._raw_edges()[k] - self._enc_offset[k]) & 0xFFFFFFFF
        return v - (1 << 32) if v >= 1 << 31 else v

    def encoders(self) -> tuple[int, int]:
        """:meth:`encoder` of both motors, their edges read once."""
        raw, off = self._raw_edges(), self._enc_offset
        v1, v2 = (raw[0] - off[0]) & 0xFFFFFFFF, (raw[1] - off[1]) & 0xFFFFFFFF
        return v1 - (1 << 32) if v1 >= 1 << 31 else v1, v2 - (1 << 32) if v2 >= 1 << 31 else v2

    # ------------------------------------------------------------------ registers
    def register(self, reg: int) -> int:
        """Value a read of ``reg`` returns now (without side effects, for snapshots)."""
        if reg in (REG_SPEED1, REG_SPEED2):
            return self.speed[reg]
        if 2 <= reg <= 9:
            k = 0 if reg < 6 else 1
            byte = (reg - 2) % 4
            return (self._latch[k] & 0xFFFFFFFF) >> (8 * (3 - byte)) & 0xFF
        if reg == REG_BATTERY:
            return max(0, min(255, round(10 * self.battery_v)))
        if reg in (REG_CURRENT1, REG_CURRENT2):
            return max(0, min(255, round(10 * self._current_avg[reg - REG_CURRENT1])))
        if reg == REG_REVISION:
            return self.revision
        if reg == REG_ACCEL:
            return self.accel
        if reg == REG_MODE:
            return self.mode
        if reg == REG_COMMAND:
            return self.last_command
        return 0

    def snapshot(self) -> list[int]:
        """The 17 registers as a read would see them (latches as they are; no capture).

        :meth:`register` for each of them, in one pass (it goes into every ``sim/truth``
        message, 200 times a second: this project's choice, measured by
        ``bench/bench_simclock.py``); a test holds the two to each other."""
        e1, e2 = self._latch[0] & 0xFFFFFFFF, self._latch[1] & 0xFFFFFFFF
        c1, c2 = self._current_avg
        return [
            self.speed[0],
            self.speed[1],
            e1 >> 24 & 0xFF,
            e1 >> 16 & 0xFF,
            e1 >> 8 & 0xFF,
            e1 & 0xFF,
            e2 >> 24 & 0xFF,
            e2 >> 16 & 0xFF,
            e2 >> 8 & 0xFF,
            e2 & 0xFF,
            max(0, min(255, round(10 * self.battery_v))),
            max(0, min(255, round(10 * c1))),
            max(0, min(255, round(10 * c2))),
            self.revision,
            self.accel,
            self.mode,
            self.last_command,
        ]

    # ------------------------------------------------------------------ I2C device protocol
    def i2c_start(self, read: bool, t: float) -> bool:
        self.last_traffic = t
        self._reading = read
        self._write_index = 0
        return True

    def i2c_write(self, byte: int, t: float) -> bool:
        self.last_traffic = t
        if self._write_index == 0:
            self._write_index = 1
            if byte >= N_REGISTERS:
                self.counters["nack_pointer"] += 1
                return False
            self._pointer = byte
            return True
        self._write_index += 1
        reg = self._pointer
        if reg >= N_REGISTERS:
            self.counters["nack_write_past_end"] += 1
            return False
        self._write_register(reg, byte, t)
        self._pointer += 1
        return True

    def i2c_read(self, t: float) -> int:
        self.last_traffic = t
        reg = self._pointer
        if reg == REG_ENC1A:
            self._latch[0] = self.encoder(0)
        elif reg == REG_ENC2A:
            self._latch[1] = self.encoder(1)
        value = self.register(reg) if reg < N_REGISTERS else 0
        self._pointer += 1
        return value

    def i2c_stop(self, t: float) -> None:
        self.last_traffic = t

    def _write_register(self, reg: int, byte: int, t: float) -> None:
        self.counters["register_writes"] += 1
        if reg in (REG_SPEED1, REG_SPEED2):
            self.speed[reg] = byte
            self.timed_out = False
            self._retarget(t)
        elif reg == REG_ACCEL:
            if 1 <= byte <= 10:
                self.accel = byte
            else:
                self.counters["ignored_accel"] += 1
        elif reg == REG_MODE:
            if byte <= 3:
                self.mode = byte
                self._retarget(t)
            else:
                self.counters["ignored_mode"] += 1
        elif reg == REG_COMMAND:
            self._command(byte, t)
        else:
            self.counters["ignored_read_only"] += 1

    def _command(self, byte: int, t: float) -> None:
        self.last_command = byte
        seq = self._addr_seq
        spaced = t - self._addr_seq_t >= ADDRESS_GAP_S
        if byte == ADDRESS_SEQUENCE[0]:
            self._addr_seq, self._addr_seq_t = 1, t
            return
        if seq in (1, 2):
            if byte == ADDRESS_SEQUENCE[seq] and spaced:
                self._addr_seq, self._addr_seq_t = seq + 1, t
                return
            self.counters["address_sequence_aborted"] += 1
            self._addr_seq = 0
        elif seq == 3:
            self._addr_seq = 0
            if spaced and 0xB0 <= byte <= 0xBE and byte % 2 == 0:
                self.address = byte >> 1
                self.counters["address_changed"] += 1
                return
            self.counters["address_sequence_aborted"] += 1
        if byte == CMD_RESET_ENCODERS:
            self._enc_offset = list(self._raw_edges())
        elif byte == CMD_REGULATION_OFF:
            self.regulation = False
        elif byte == CMD_REGULATION_ON:
            self.regulation = True
            self._integral = [0.0, 0.0]
        elif byte == CMD_TIMEOUT_OFF:
            self.timeout_enabled = False
        elif byte == CMD_TIMEOUT_ON:
            self.timeout_enabled = True
        else:
            self.counters["unknown_command"] += 1

    # ------------------------------------------------------------------ motor control
    def _targets_from_registers(self) -> tuple[int, int]:
        s1, s2 = self.speed
        if self.mode == 0:
            return s1 - 128, s2 - 128
        if self.mode == 1:
            return _signed8(s1), _signed8(s2)
        if self.mode == 2:
            return _mix_turn(s1 - 128, s2 - 128)
        return _mix_turn(_signed8(s1), _signed8(s2))

    def _retarget(self, t: float) -> None:
        self.target = list(self._targets_from_registers())
        if self.demand != self.target and self._ramp_next == _INF:
            self._ramp_next = t + RAMP_STEP_S

    def _ramp(self, t: float) -> None:
        while t >= self._ramp_next - 1e-12:  # (step() calls it when one is due)
            for k in (0, 1):
                delta = self.target[k] - self.demand[k]
                step = max(-self.accel, min(self.accel, delta))
                self.demand[k] += step
            if self.demand == self.target:
                self._ramp_next = _INF
            else:
                self._ramp_next += RAMP_STEP_S

    def _stop_outputs(self) -> None:
        stop = 128 if self.mode in (0, 2) else 0
        self.speed = [stop, stop]
        self.target = [0, 0]
        self.demand = [0, 0]
        self._ramp_next = _INF
        self._integral = [0.0, 0.0]
        self.duty = [0.0, 0.0]

    def step(self, t: float) -> tuple[float, float]:
        """Advance the board's timers to time ``t`` (s); return the duties (-1..1) of motor 1, 2."""
        cfg = self.config
        if self.timeout_enabled and not self.timed_out and t - self.last_traffic > cfg.timeout_s:
            self.timed_out = True
            self.counters["timeouts"] += 1
            self._stop_outputs()
        if t >= self._ramp_next - 1e-12:
            self._ramp(t)
        if t >= self._reg_next:
            self._reg_next = max(self._reg_next + cfg.reg_period_s, t)
            self._regulate()
        return self.duty[0], self.duty[1]

    def _regulate(self) -> None:
        cfg = self.config
        counts = self.encoders()
        self._reg_hist.append(counts)
        n = len(self._reg_hist) - 1
        full = cfg.full_rpm * 2 * math.pi / 60
        for k in (0, 1):
            if n > 0:
                old = self._reg_hist[0][k]
                rate = (counts[k] - old) / (n * cfg.reg_period_s)  # counts/s
                self.measured_rate[k] = rate * 2 * math.pi / 360
            ff = self.demand[k] / 128
            if not self.regulation:
                self.duty[k] = ff
                continue
            if self.demand[k] == 0:
                self._integral[k] = 0.0
                self.duty[k] = 0.0
                continue
            err = ff * full - self.measured_rate[k]
            i_new = self._integral[k] + cfg.ki * err * cfg.reg_period_s
            duty = ff + cfg.kp * err + i_new
            if -1.0 <= duty <= 1.0 and self.demand[k] == self.target[k]:
                # anti-windup: integrate only when not saturated and not ramping
                self._integral[k] = i_new
            self.duty[k] = max(-1.0, min(1.0, duty))
