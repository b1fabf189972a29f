"""The arena's physics step for all its robots at once: their states in rows of one array.

:func:`step_rows` is :meth:`firmware_sim.body.World.step` for every robot of an arena whose
MD25's timeout is not due and who has no disturbance and no battery sag, on a state array and
a parameter array (one row per robot each), with the same operations in the same order, so the
floats are the reference's bit for bit (``tests/firmware_sim/test_batch.py``). The MD25's
acceleration ramp and speed regulator (:meth:`MD25.step` while its timeout does not fire) run
in the kernel too (:func:`board_step`: the board's demand, integrals, measured rates and
encoder history are columns of the row). It lists the robots it left: a robot whose timeout
fires runs :meth:`MD25.step` in Python, then its physics in :func:`step_listed`; one with
disturbances or sag runs the reference step. :func:`advance_rows` takes many steps in one call
while no robot needs Python and no contact check is due. :mod:`firmware_sim.compiled`
compiles them with numba; this module is their plain Python source.

:class:`Rows` copies a robot between its :class:`~firmware_sim.body.World` (with its MD25,
EMG30s and battery) and its row. The rows hold the latest state of the robots the kernel
steps; a world handed out by :meth:`Rows.world` is brought up to date first and holds the
latest state until the next kernel call copies it back (so a caller may read or change it:
contacts, tests); one handed out by :meth:`Rows.observe` is brought up to date to be read
(truth, status) or to take I2C transactions (:meth:`Rows.board_changed` then copies the MD25's
registers, timers and regulator to the row). This project's choice, measured by
``bench/bench_against.py`` (its ``physics`` and ``sim50`` workloads) and
``bench/bench_fleet.py``.
"""

from __future__ import annotations

import functools
import math
import threading
from collections.abc import Callable, Sequence

import numpy as np

from firmware_sim.body import World
from firmware_sim.emg30 import TWO_PI, accelerations
from firmware_sim.md25 import RAMP_STEP_S

# State columns: pose, wheel speeds and angles (robot sense), motor currents and volts (motor
# sense), the MD25's averaged currents and battery reading, the battery's current, time, steps;
# then the MD25's duties and timers; then its ramp (demand, target, accel), its regulator
# (on/off, integrals, measured rates), its encoder offsets and the regulator's encoder history
# (HIST_N pairs of counts from column HIST on, the oldest first). Parameter columns: fixed for
# a robot the kernel steps.
(X, Y, TH, WR, WL, AR, AL, I1, I2, V1, V2, AVG1, AVG2, MDB, BATI, T, STEPS) = range(17)
(DUTY1, DUTY2, REG_NEXT, RAMP_NEXT, LAST_TRAFFIC, TIMEOUT_ON) = range(17, 23)
(DEMAND1, DEMAND2, TARGET1, TARGET2, ACCEL, REGULATE, INT1, INT2) = range(23, 31)
(RATE1, RATE2, OFF1, OFF2, HIST_N, HIST) = range(31, 37)
(VBAT, KE1, R1, KT1, B1, DEC1, KE2, R2, KT2, B2, DEC2, POL0, POL1) = range(13)
(M11, M12, M22, CR, CL, LOADR, LOADL, GRIPR, GRIPL, RAD, TRACK, AVGA, TOUT, DT) = range(13, 27)
(CPT1, CPT2, KP, KI, REG_PERIOD, FULL, HIST_MAX) = range(27, 34)


def due(row, q):
    """Whether the robot of ``row`` (its parameters ``q``) needs the MD25's register logic in
    Python in this step: its timeout fires (:meth:`MD25.step`'s first test)."""
    return row[TIMEOUT_ON] != 0.0 and row[T] - row[LAST_TRAFFIC] > q[TOUT]


def board_step(row, q):
    """:meth:`MD25.step` of the robot of ``row`` at its time, its timeout not due: the ramp
    (:meth:`MD25._ramp`) and the regulator (:meth:`MD25._regulate`) when their timers are."""
    t = row[T]
    if t >= row[RAMP_NEXT] - 1e-12:
        accel = row[ACCEL]
        while t >= row[RAMP_NEXT] - 1e-12:
            for k in range(2):
                delta = row[TARGET1 + k] - row[DEMAND1 + k]
                step = delta if delta < accel else accel  # max(-accel, min(accel, delta))
                row[DEMAND1 + k] += step if step > -accel else -accel
            if row[DEMAND1] == row[TARGET1] and row[DEMAND2] == row[TARGET2]:
                row[RAMP_NEXT] = math.inf
            else:
                row[RAMP_NEXT] += RAMP_STEP_S
    if t >= row[REG_NEXT]:
        later = row[REG_NEXT] + q[REG_PERIOD]
        row[REG_NEXT] = t if t > later else later  # max(reg_next + period, t)
        regulate(row, q)


def regulate(row, q):
    """:meth:`MD25._regulate` on the row: the encoders into the history, then each motor's
    duty."""
    n = int(row[HIST_N])
    if n == int(q[HIST_MAX]):  # the deque is full: its oldest pair goes
        for j in range(HIST, HIST + 2 * (n - 1)):
            row[j] = row[j + 2]
    else:
        n += 1
        row[HIST_N] = n
    last = HIST + 2 * (n - 1)
    for k in range(2):  # MD25.encoders: edges less offset, as a signed 32-bit count
        edges = math.floor(q[POL0 + k] * row[AR + k] * q[CPT1 + k] / TWO_PI + 1e-9)
        v = (edges - int(row[OFF1 + k])) & 0xFFFFFFFF
        row[last + k] = v - 4294967296 if v >= 2147483648 else v
    period = q[REG_PERIOD]
    for k in range(2):
        if n > 1:
            rate = (row[last + k] - row[HIST + k]) / ((n - 1) * period)  # counts/s
            row[RATE1 + k] = rate * 2 * math.pi / 360
        demand = row[DEMAND1 + k]
        ff = demand / 128
        if row[REGULATE] == 0.0:
            row[DUTY1 + k] = ff
            continue
        if demand == 0.0:
            row[INT1 + k] = 0.0
            row[DUTY1 + k] = 0.0
            continue
        err = ff * q[FULL] - row[RATE1 + k]
        i_new = row[INT1 + k] + q[KI] * err * period
        duty = ff + q[KP] * err + i_new
        if -1.0 <= duty <= 1.0 and demand == row[TARGET1 + k]:
            row[INT1 + k] = i_new  # anti-windup: only when not saturated and not ramping
        duty = duty if duty < 1.0 else 1.0  # max(-1.0, min(1.0, duty))
        row[DUTY1 + k] = duty if duty > -1.0 else -1.0


def step_row(row, q):
    """:meth:`World.step` of the robot of ``row`` (its MD25's timeout not due, no disturbance,
    no sag); returns the move of point a, |dx| + |dy|."""
    t = row[T]
    dt = q[DT]
    # MD25.sense_and_step: the analogue readings, then the board's timers
    c1, c2 = row[I1], row[I2]
    row[MDB] = q[VBAT]
    a = q[AVGA]
    row[AVG1] += a * (abs(c1) - row[AVG1])
    row[AVG2] += a * (abs(c2) - row[AVG2])
    if t >= row[REG_NEXT] or t >= row[RAMP_NEXT] - 1e-12:
        board_step(row, q)
    duty1, duty2 = row[DUTY1], row[DUTY2]
    row[BATI] = duty1 * c1 + duty2 * c2  # Battery.step without sag
    v_bat = q[VBAT]
    w_r, w_l = row[WR], row[WL]
    # armature: i(t+dt) = i_ss + (i - i_ss) exp(-R dt / L), motor speed = polarity * w
    volt1, volt2 = duty1 * v_bat, duty2 * v_bat
    i_ss = (volt1 - q[KE1] * (q[POL0] * w_r)) / q[R1]
    i1 = i_ss + (c1 - i_ss) * q[DEC1]
    i_ss = (volt2 - q[KE2] * (q[POL1] * w_l)) / q[R2]
    i2 = i_ss + (c2 - i_ss) * q[DEC2]
    row[I1], row[I2], row[V1], row[V2] = i1, i2, volt1, volt2
    t_r = q[POL0] * q[KT1] * i1 - q[B1] * w_r + q[LOADR]
    t_l = q[POL1] * q[KT2] * i2 - q[B2] * w_l + q[LOADL]
    m11, m12, m22 = q[M11], q[M12], q[M22]
    c_r, c_l = q[CR], q[CL]
    if (w_r > 0.0 or w_r < 0.0) and (w_l > 0.0 or w_l < 0.0):
        # both wheels turning: M [a_r, a_l] = T - c sign(w)
        r1, r2 = t_r - (c_r if w_r > 0.0 else -c_r), t_l - (c_l if w_l > 0.0 else -c_l)
        det = m11 * m22 - m12 * m12
        a_r, a_l = (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det
    else:  # a wheel at rest: stiction
        a_r, a_l = accelerations(m11, m12, m22, t_r, t_l, w_r, w_l, c_r, c_l)
    # Euler, stopping at zero rather than crossing it under friction
    w_new = w_r + a_r * dt
    w_r = 0.0 if w_r != 0.0 and w_new * w_r < 0.0 else w_new
    w_new = w_l + a_l * dt
    w_l = 0.0 if w_l != 0.0 and w_new * w_l < 0.0 else w_new
    row[WR], row[WL] = w_r, w_l
    row[AR] += w_r * dt
    row[AL] += w_l * dt
    g_r, g_l = q[GRIPR] * w_r, q[GRIPL] * w_l
    r = q[RAD]
    v = r * (g_r + g_l) / 2
    omega = r * (g_r - g_l) / q[TRACK]
    x, y, theta = row[X], row[Y], row[TH]
    mid = theta + omega * dt / 2
    row[X] = x + v * dt * math.cos(mid)
    row[Y] = y + v * dt * math.sin(mid)
    row[TH] = theta + omega * dt
    row[T] = t + dt
    row[STEPS] += 1.0
    return abs(row[X] - x) + abs(row[Y] - y)


def step_rows(s, p, python, left):
    """One physics step of every robot of ``s`` (rows) not flagged in ``python`` and not
    :func:`due`; the others' indices go to ``left``. Returns ``(len(left), largest move)``,
    a move being |dx| + |dy| of point a over the step (the arena's contact margin)."""
    n_left = 0
    moved = 0.0
    for i in range(s.shape[0]):
        if python[i] or due(s[i], p[i]):
            left[n_left] = i
            n_left += 1
            continue
        d = step_row(s[i], p[i])
        if d > moved:
            moved = d
    return n_left, moved


def step_listed(s, p, listed, n):
    """:func:`step_row` of the robots ``listed[:n]``; the largest move."""
    moved = 0.0
    for k in range(n):
        i = listed[k]
        d = step_row(s[i], p[i])
        if d > moved:
            moved = d
    return moved


def advance_rows(s, p, n, moved_sum, flagged, margins):
    """Up to ``n`` physics steps of every robot (none flagged Python), as many calls of
    :func:`step_rows` with nothing left and the arena's test after each of them.

    The arena's test (:meth:`firmware_sim.arena.Arena.step`): with one robot, ``margins`` =
    (cx, cy) the box where point a has no wall to resolve; with several, ``moved_sum`` is the
    largest moves summed since the last check and ``margins`` = (pair margin, wall margin);
    ``flagged``: a contact is on (the arena resolves after every step). Returns ``(steps done,
    moved_sum, why)``: ``why`` 0 for all ``n``, 1 when the next step has a robot :func:`due`
    (not taken), 2 when the arena must resolve after the last step."""
    one = s.shape[0] == 1
    for k in range(n):
        for i in range(s.shape[0]):
            if due(s[i], p[i]):
                return k, moved_sum, 1
        moved = 0.0
        for i in range(s.shape[0]):
            d = step_row(s[i], p[i])
            if d > moved:
                moved = d
        if one:
            x, y = s[0, X], s[0, Y]
            if flagged or not (-margins[0] < x < margins[0] and -margins[1] < y < margins[1]):
                return k + 1, moved_sum, 2
            continue
        moved_sum += moved
        total = moved_sum + 1e-9  # rounding slack
        if flagged or not (2 * total < margins[0] and total < margins[1]):
            return k + 1, moved_sum, 2
    return n, moved_sum, 0


def _params(w: World) -> list[float]:
    """``w``'s row of parameters (columns VBAT ... DT)."""
    (m1, m2), md = w.motors, w.md25
    p1, p2 = m1.params, m2.params
    return [
        w.battery.voltage,
        *(p1.Ke, p1.R, p1.Kt, p1.b, m1.decay(w.dt)),
        *(p2.Ke, p2.R, p2.Kt, p2.b, m2.decay(w.dt)),
        *w.polarity,
        *(w._m11, w._m12, w._m22),
        *w._coulomb,
        *w._load,
        *w._grip,
        w.r,
        w.d,
        min(1.0, w.dt / md.config.current_tau_s),  # as MD25.sense_and_step
        md.config.timeout_s,
        w.dt,
        *(p1.counts_per_turn, p2.counts_per_turn),
        *(md.config.kp, md.config.ki, md.config.reg_period_s),
        md.config.full_rpm * 2 * math.pi / 60,  # as MD25._regulate
        md.config.reg_window + 1,
    ]


class Rows:
    """The worlds of an arena and their rows, stepped by ``kernels``: (:func:`step_rows`,
    :func:`step_listed`, :func:`advance_rows`) or their compiled forms. A world with
    disturbances or battery sag always runs the reference step; a robot whose MD25's timeout
    fires runs :meth:`MD25.step` in Python (its encoders read from the row), then its physics
    in the kernel."""

    def __init__(
        self, worlds: Sequence[World], kernels: tuple[Callable, Callable, Callable]
    ) -> None:
        self.worlds = tuple(worlds)
        n = len(self.worlds)
        self.kernel, self._listed, self._advance = kernels
        self.python = np.array(
            [w.disturb is not None or w.battery.params.sag for w in self.worlds], np.bool_
        )
        self._python = {i for i in range(n) if self.python[i]}
        hist = max(w.md25.config.reg_window + 1 for w in self.worlds)
        self.s = np.zeros((n, HIST + 2 * hist))
        self._m = memoryview(self.s)  # its items as Python floats, faster than numpy's
        self.p = np.array([_params(w) for w in self.worlds], dtype=float)
        self._left = np.zeros(n, np.int64)
        self._due = np.zeros(n, np.int64)
        self._held = set(range(n))  # worlds that hold the latest state (their rows are stale)
        self.lock = threading.RLock()  # a world handed out on another thread (tests, status)
        for i, w in enumerate(self.worlds):
            if not self.python[i]:
                w.md25.read_encoders_from(functools.partial(self._edges, i))

    def _edges(self, i: int) -> tuple[int, int]:
        """Robot ``i``'s encoder edges (:meth:`World.encoder_edges`) from its latest angles."""
        w = self.worlds[i]
        if i in self._held:
            return w.encoder_edges()
        (m1, m2), (pol0, pol1), m = w.motors, w.polarity, self._m
        return m1.counts(pol0 * m[i, AR]), m2.counts(pol1 * m[i, AL])

    def world(self, i: int) -> World:
        """Robot ``i``'s world with its latest state (its row copied back at the next step)."""
        with self.lock:
            if i not in self._held:
                self._pull(i)
                self._held.add(i)
            return self.worlds[i]

    def observe(self, i: int, board: bool = True) -> World:
        """Robot ``i``'s world with its latest state, to read (its row stays the latest: a
        change to the world is lost, except the MD25's, kept by :meth:`board_changed`).
        ``board`` False leaves out what only the kernel changes of its MD25 (duties, timers,
        ramp, regulator), for a reader of the rest: its ``sim/truth``."""
        with self.lock:
            if i not in self._held:
                self._pull(i, board)
            return self.worlds[i]

    def board_changed(self, i: int) -> None:
        """Robot ``i``'s MD25 took I2C transactions: its registers, timers and regulator to
        its row (the rest of its state in the row is unchanged by them)."""
        with self.lock:
            if i not in self._held:
                self._board_to_row(i)

    def _board_to_row(self, i: int) -> None:
        """Robot ``i``'s MD25: what the kernel reads and changes of it, to its row."""
        md, m = self.worlds[i].md25, self._m
        m[i, DUTY1], m[i, DUTY2] = md.duty
        m[i, REG_NEXT], m[i, RAMP_NEXT], m[i, LAST_TRAFFIC], m[i, TIMEOUT_ON] = md.timers()
        m[i, DEMAND1], m[i, DEMAND2] = md.demand
        m[i, TARGET1], m[i, TARGET2] = md.target
        m[i, ACCEL], m[i, REGULATE] = md.accel, 1.0 if md.regulation else 0.0
        m[i, INT1], m[i, INT2] = md._integral
        m[i, RATE1], m[i, RATE2] = md.measured_rate
        m[i, OFF1], m[i, OFF2] = md._enc_offset
        hist = md._reg_hist
        m[i, HIST_N] = len(hist)
        for j, (c1, c2) in enumerate(hist):
            m[i, HIST + 2 * j], m[i, HIST + 2 * j + 1] = c1, c2

    def _board_from_row(self, i: int) -> None:
        """What the kernel changes of robot ``i``'s MD25 (its ramp, regulator and timers),
        from its row."""
        md = self.worlds[i].md25
        n = int(self._m[i, HIST_N])
        (duty1, duty2, reg_next, ramp_next, _, _, demand1, demand2, _, _, _, _, int1, int2,
         rate1, rate2, _, _, _, *hist) = self.s[i, DUTY1 : HIST + 2 * n].tolist()  # fmt: skip
        md.duty[0], md.duty[1] = duty1, duty2
        md._reg_next, md._ramp_next = reg_next, ramp_next
        md.demand[0], md.demand[1] = int(demand1), int(demand2)
        md._integral[0], md._integral[1] = int1, int2
        md.measured_rate[0], md.measured_rate[1] = rate1, rate2
        md._reg_hist.clear()
        md._reg_hist.extend(zip(map(int, hist[::2]), map(int, hist[1::2]), strict=True))

    def xy(self, i: int) -> tuple[float, float]:
        """Robot ``i``'s point a now (without handing its world out)."""
        if i in self._held:
            w = self.worlds[i]
            return w.x, w.y
        return self._m[i, X], self._m[i, Y]

    def positions(self) -> tuple[np.ndarray, np.ndarray]:
        """Every robot's point a now: the x and the y of each (without handing out worlds)."""
        xs, ys = self.s[:, X].copy(), self.s[:, Y].copy()
        for i in self._held:
            w = self.worlds[i]
            xs[i], ys[i] = w.x, w.y
        return xs, ys

    def time(self, i: int) -> float:
        """Robot ``i``'s sim time now (without handing its world out)."""
        return self.worlds[i].t if i in self._held else self._m[i, T]

    def step(self) -> float:
        """One physics step of every world; the largest move of point a (|dx| + |dy|)."""
        with self.lock:
            self._push_held()
            s, m, n_due = self.s, self._m, 0
            n, moved = self.kernel(s, self.p, self.python, self._left)
            for i in self._left[:n].tolist():
                if i in self._python:
                    w = self.worlds[i]
                    x, y = w.x, w.y
                    w.step()
                    d = abs(w.x - x) + abs(w.y - y)
                else:  # MD25.sense_and_step's call of the board's step, then the physics
                    self._board_from_row(i)
                    self.worlds[i].md25.step(m[i, T])
                    self._board_to_row(i)
                    self._due[n_due] = i
                    n_due += 1
                    continue
                if d > moved:
                    moved = d
            if n_due:
                moved = max(moved, self._listed(s, self.p, self._due, n_due))
            return moved

    def advance(
        self, n: int, moved_sum: float, flagged: bool, margins: tuple[float, float]
    ) -> tuple[int, float, int]:
        """:func:`advance_rows` (none runs it while a world runs the reference step)."""
        if self._python:
            return 0, moved_sum, 1
        with self.lock:
            self._push_held()
            return self._advance(self.s, self.p, n, moved_sum, flagged, margins)

    def _push_held(self) -> None:
        held = self._held
        if len(held) > len(self._python):
            for i in held - self._python:
                self._push(i)
            held.intersection_update(self._python)

    def _push(self, i: int) -> None:
        w = self.worlds[i]
        (m1, m2), md, (w_r, w_l), (a_r, a_l) = w.motors, w.md25, w.w, w.wheel_angle
        avg1, avg2 = md._current_avg
        self.s[i, :DUTY1] = (
            *(w.x, w.y, w.theta, w_r, w_l, a_r, a_l),
            *(m1.current, m2.current, m1.voltage, m2.voltage, avg1, avg2, md.battery_v),
            *(w.battery.current, w.t, w.steps),
        )
        self._board_to_row(i)

    def _pull(self, i: int, board: bool = True) -> None:
        w = self.worlds[i]
        (x, y, th, w_r, w_l, a_r, a_l, i1, i2, v1, v2, avg1, avg2, mdb, bat_i, t, steps) = self.s[
            i, :DUTY1
        ].tolist()
        (m1, m2), md = w.motors, w.md25
        w.x, w.y, w.theta, w.t, w.steps = x, y, th, t, int(steps)
        w.w[0], w.w[1], w.wheel_angle[0], w.wheel_angle[1] = w_r, w_l, a_r, a_l
        m1.current, m2.current, m1.voltage, m2.voltage = i1, i2, v1, v2
        md._current_avg[0], md._current_avg[1], md.battery_v = avg1, avg2, mdb
        w.battery.current = bat_i
        if board:
            self._board_from_row(i)
