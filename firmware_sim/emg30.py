"""EMG30 gear motor: armature circuit and the friction of motor + 30:1 gearbox, output referred.

Electrical (exact over one step with the speed held, so it is stable for L/R < dt)::

    L di/dt = V - R i - Ke w          i(t+dt) = i_ss + (i - i_ss) exp(-R dt / L)

Mechanical, at the output shaft (solved by :func:`accelerations` with the load's inertia)::

    J dw/dt = Kt i - b w - Tc sign(w) - T_load        (stiction: |drive| <= Tc keeps w = 0)

The encoder gives ``counts_per_turn`` (360) edges per output turn.
"""

from __future__ import annotations

import math

from firmware_sim.config import EMG30Params

TWO_PI = 2 * math.pi


class EMG30:
    """State of one motor in its own (MD25) sense: current (A), speed (rad/s), angle (rad)."""

    def __init__(self, params: EMG30Params | None = None) -> None:
        self.params = params or EMG30Params()
        self.current = 0.0
        self.voltage = 0.0
        self._dt = -1.0
        self._decay = 0.0

    def electrical_step(self, voltage: float, omega: float, dt: float) -> float:
        """Advance the armature current over ``dt`` with terminal ``voltage`` and speed ``omega``
        held; returns the new current."""
        p = self.params
        i_ss = (voltage - p.Ke * omega) / p.R
        self.current = i_ss + (self.current - i_ss) * self.decay(dt)
        self.voltage = voltage
        return self.current

    def decay(self, dt: float) -> float:
        """The current's decay over ``dt`` with the speed held, exp(-R dt / L) (kept for the
        last dt: the physics step is fixed)."""
        if dt != self._dt:
            self._dt = dt
            self._decay = math.exp(-self.params.R * dt / self.params.L)
        return self._decay

    def torque(self) -> float:
        """Electromagnetic torque at the output shaft (N m), motor sense."""
        return self.params.Kt * self.current

    def counts(self, angle: float) -> int:
        """Encoder edges for an output-shaft angle (rad): floor(angle / 2 pi * counts_per_turn)."""
        return math.floor(angle * self.params.counts_per_turn / TWO_PI + 1e-9)


def _sign(x: float) -> float:
    return 1.0 if x > 0 else (-1.0 if x < 0 else 0.0)


def accelerations(
    m11: float,
    m12: float,
    m22: float,
    t1: float,
    t2: float,
    w1: float,
    w2: float,
    c1: float,
    c2: float,
) -> tuple[float, float]:
    """Accelerations of two coupled shafts with Coulomb friction and stiction.

    ``M [a1, a2] = [t1, t2] - friction`` with the symmetric inertia matrix M = [[m11, m12],
    [m12, m22]], ``t`` the torques without Coulomb friction, ``c`` the Coulomb levels. A moving
    shaft gets ``c sign(w)``; a shaft at rest stays at rest while the friction needed to hold it
    is within ``c``, otherwise it breaks away with kinetic friction opposing the drive. For a
    single shaft pass m12 = 0.
    """
    if (w1 > 0.0 or w1 < 0.0) and (w2 > 0.0 or w2 < 0.0):
        # both shafts moving, the common case: the loop's first pass below without its calls
        # (c sign(w) is +-c exactly), a third of its cost in the arena's 1 kHz step
        r1, r2 = t1 - (c1 if w1 > 0.0 else -c1), t2 - (c2 if w2 > 0.0 else -c2)
        det = m11 * m22 - m12 * m12
        return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det
    stuck1, stuck2 = w1 == 0.0, w2 == 0.0
    f1 = c1 * _sign(w1)
    f2 = c2 * _sign(w2)
    a1 = a2 = 0.0
    for _ in range(3):
        if not stuck1 and not stuck2:
            det = m11 * m22 - m12 * m12
            r1, r2 = t1 - f1, t2 - f2
            a1 = (m22 * r1 - m12 * r2) / det
            a2 = (m11 * r2 - m12 * r1) / det
            return a1, a2
        if stuck1 and stuck2:
            a1 = a2 = 0.0
            need1, need2 = t1, t2
        elif stuck1:
            a2 = (t2 - f2) / m22
            a1 = 0.0
            need1, need2 = t1 - m12 * a2, 0.0
        else:
            a1 = (t1 - f1) / m11
            a2 = 0.0
            need1, need2 = 0.0, t2 - m12 * a1
        released = False
        if stuck1 and abs(need1) > c1:
            stuck1, f1, released = False, c1 * _sign(need1), True
        if stuck2 and abs(need2) > c2:
            stuck2, f2, released = False, c2 * _sign(need2), True
        if not released:
            return a1, a2
    return a1, a2  # pragma: no cover - at most two releases


def integrate_speed(w: float, a: float, dt: float) -> float:
    """Euler step of a shaft speed that stops (w = 0) instead of crossing zero under friction."""
    w_new = w + a * dt
    if w != 0.0 and w_new * w < 0.0:
        return 0.0
    return w_new


class MotorRig:
    """One EMG30 on a test bench: its own inertia plus ``extra_inertia``, a constant load torque
    opposing the motion (``load``, N m) and a terminal voltage. For datasheet checks."""

    def __init__(self, params: EMG30Params | None = None, extra_inertia: float = 0.0) -> None:
        self.motor = EMG30(params)
        self.inertia = self.motor.params.J + extra_inertia
        self.omega = 0.0
        self.angle = 0.0

    def step(self, voltage: float, dt: float, load: float = 0.0) -> None:
        p = self.motor.params
        i = self.motor.electrical_step(voltage, self.omega, dt)
        drive = p.Kt * i - p.b * self.omega
        a, _ = accelerations(self.inertia, 0.0, 1.0, drive, 0.0, self.omega, 0.0, p.Tc + load, 0.0)
        self.omega = integrate_speed(self.omega, a, dt)
        self.angle += self.omega * dt
