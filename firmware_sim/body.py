"""The robot body and its world: battery, MD25, two EMG30s, wheels, rigid body, pose.

Wheel dynamics with the body's mass m and yaw inertia I reflected on the wheels (no slip at the
contacts, centre of mass at point a, wheel forces F_r, F_l)::

    m v_dot = F_r + F_l,   I omega_dot = (F_r - F_l) d / 2,   J w_dot_k = T_k - r F_k
    => [J + m r^2/4 + I r^2/d^2,  m r^2/4 - I r^2/d^2] [w_dot_r]   [T_r]
       [m r^2/4 - I r^2/d^2,  J + m r^2/4 + I r^2/d^2] [w_dot_l] = [T_l]

Point a kinematics (thesis eq. 2.1-2.3, d the full distance between the wheels)::

    v = r (w_r + w_l) / 2,   omega = r (w_r - w_l) / d,   x_dot = v cos(theta), y_dot = v sin(theta)

integrated along the arc of one step. Wheel speeds are in the robot's sense (positive rolls the
robot forward); motor k turns ``polarity[k]`` times the wheel (default -1: MD25 "reverse" drives
the robot forward; the thesis does not state its mounting, this is this project's inference from
eq. A.1, see docs/DESIGN.md section 4).

Disturbances that change over time (drift, slope, slip patch, push, payload, torque; declared in
a fault file's ``[[disturbance]]`` tables) come from :mod:`firmware_sim.disturbance`.

Not modelled: wheel traction limits and lateral skid (slip is a kinematic ratio), the caster,
a centre of mass away from point a, gearbox backlash, motor heating, H-bridge dead time and
current limit (stall 2.5 A < 2.8 A), I2C electrical faults.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence

from firmware_sim.config import BatteryParams, SimConfig
from firmware_sim.disturbance import Disturbance, Disturbances
from firmware_sim.emg30 import EMG30, accelerations
from firmware_sim.i2c import I2CBus
from firmware_sim.md25 import MD25


class Battery:
    """12 V sealed lead-acid: constant ``nominal_v`` without sag; with sag, open-circuit volts
    linear in the state of charge minus the internal resistance drop."""

    def __init__(self, params: BatteryParams | None = None) -> None:
        self.params = params or BatteryParams()
        self.soc = self.params.state_of_charge
        self.voltage = self.open_circuit()
        self.current = 0.0

    def open_circuit(self) -> float:
        p = self.params
        if not p.sag:
            return p.nominal_v
        return p.v_empty + (p.v_full - p.v_empty) * self.soc

    def step(self, load_current: float, dt: float) -> float:
        """Draw ``load_current`` (A, motors through the H-bridges) for dt; return terminal volts."""
        p = self.params
        if not p.sag:
            self.current = load_current
            self.voltage = p.nominal_v
            return self.voltage
        i = load_current + p.logic_current
        self.current = i
        self.soc = max(0.0, self.soc - i * dt / (3600.0 * p.capacity_ah))
        self.voltage = max(0.0, self.open_circuit() - p.r_internal * i)
        return self.voltage


class World:
    """The emulated robot, stepped with an explicit dt (no clock inside).

    ``lock`` serialises the physics step with the firmware's I2C transactions when they run in
    different threads. ``bus`` is the I2C bus with the MD25 on it; its clock is the sim time.
    ``disturbances`` act over time (:mod:`firmware_sim.disturbance`; times are ``self.t``).
    """

    def __init__(
        self, config: SimConfig | None = None, disturbances: Sequence[Disturbance] = ()
    ) -> None:
        cfg = config or SimConfig()
        self.config = cfg
        self.dt = 1.0 / cfg.physics_hz
        self.lock = threading.RLock()
        self.t = 0.0
        self.steps = 0
        b = cfg.body
        self.r, self.d = b.r, b.d
        self.polarity = b.polarity
        self.motors = (
            EMG30(cfg.motor.scaled(cfg.motor_scale[0])),
            EMG30(cfg.motor.scaled(cfg.motor_scale[1])),
        )
        self.battery = Battery(cfg.battery)
        self.md25 = MD25(cfg.md25)
        self.bus = I2CBus(lambda: self.t, cfg.espino.i2c_hz)
        self.bus.attach(self.md25)
        self.x, self.y, self.theta = cfg.x, cfg.y, cfg.theta
        self.w = [0.0, 0.0]  # wheel speeds, robot sense, rad/s
        self.wheel_angle = [0.0, 0.0]  # rad, robot sense
        self._inertias(1.0)
        dist = cfg.disturbance
        self._load = dist.load_torque
        self._coulomb = (
            self.motors[0].params.Tc + dist.rolling_resistance[0],
            self.motors[1].params.Tc + dist.rolling_resistance[1],
        )
        self._grip = (1.0 - dist.slip[0], 1.0 - dist.slip[1])
        self.disturb = Disturbances(disturbances, b.mass, b.r) if disturbances else None
        self.md25.read_encoders_from(self.encoder_edges)

    def _inertias(self, payload: float) -> None:
        """The wheels' inertia matrix with the body's mass and yaw inertia times ``payload``."""
        b = self.config.body
        m, inertia, r, d = b.mass * payload, b.inertia * payload, b.r, b.d
        common = m * r * r / 4
        yaw = inertia * r * r / (d * d)
        self._m11 = self.motors[0].params.J + common + yaw
        self._m22 = self.motors[1].params.J + common + yaw
        self._m12 = common - yaw
        self.payload = payload

    # --------------------------------------------------------------- state views
    def motor_angle(self, k: int) -> float:
        return self.polarity[k] * self.wheel_angle[k]

    def encoder_edges(self) -> tuple[int, int]:
        """Both motors' absolute encoder edges (:meth:`EMG30.counts` of the motor angles)."""
        (m1, m2), (pol0, pol1), angle = self.motors, self.polarity, self.wheel_angle
        return m1.counts(pol0 * angle[0]), m2.counts(pol1 * angle[1])

    def point_p(self) -> tuple[float, float]:
        h = self.config.body.h
        return self.x + h * math.cos(self.theta), self.y + h * math.sin(self.theta)

    # --------------------------------------------------------------- physics
    def step(self, dt: float | None = None) -> None:
        """One physics step of ``dt`` seconds (default 1 / physics_hz).

        The reference of the arena's compiled step (:mod:`firmware_sim.batch`, the same
        operations; the arena runs this one for a robot with disturbances or battery sag, or
        everywhere when numba cannot be imported). The EMG30s' armature step
        (:meth:`EMG30.electrical_step`), the shafts' accelerations when both wheels turn
        (:func:`accelerations`' first branch) and the Euler step that stops at zero
        (:func:`integrate_speed`) are written out here with the same operations in the same
        order, so the floats are those of the calls (this project's choice: the calls were a
        third of the step's cost, bench/bench_simclock.py); ``tests/firmware_sim/test_body.py``
        holds the step to them. The encoder edges are counted when the MD25 reads them
        (:meth:`encoder_edges`, :meth:`MD25.read_encoders_from`).
        """
        dt = self.dt if dt is None else dt
        md, (m1, m2) = self.md25, self.motors
        pol0, pol1 = self.polarity
        p1, p2 = m1.params, m2.params
        with self.lock:
            load, grip, drift = self._load, self._grip, None
            if self.disturb is not None:
                load, grip, drift = self._disturbed(self.disturb)
            c1, c2 = m1.current, m2.current
            duty1, duty2 = md.sense_and_step(self.battery.voltage, c1, c2, dt, self.t)
            v_bat = self.battery.step(duty1 * c1 + duty2 * c2, dt)
            w_r, w_l = self.w
            # armature: i(t+dt) = i_ss + (i - i_ss) exp(-R dt / L), motor speed = polarity * w
            volt1, volt2 = duty1 * v_bat, duty2 * v_bat
            i_ss = (volt1 - p1.Ke * (pol0 * w_r)) / p1.R
            i1 = m1.current = i_ss + (c1 - i_ss) * m1.decay(dt)
            i_ss = (volt2 - p2.Ke * (pol1 * w_l)) / p2.R
            i2 = m2.current = i_ss + (c2 - i_ss) * m2.decay(dt)
            m1.voltage, m2.voltage = volt1, volt2
            t_r = pol0 * p1.Kt * i1 - p1.b * w_r + load[0]
            t_l = pol1 * p2.Kt * i2 - p2.b * w_l + load[1]
            m11, m12, m22 = self._m11, self._m12, self._m22
            c_r, c_l = self._coulomb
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
            self.w[0], self.w[1] = w_r, w_l
            angle = self.wheel_angle
            angle[0] += w_r * dt
            angle[1] += w_l * dt
            g_r, g_l = grip[0] * w_r, grip[1] * w_l
            r = self.r
            v = r * (g_r + g_l) / 2
            omega = r * (g_r - g_l) / self.d
            mid = self.theta + omega * dt / 2
            self.x += v * dt * math.cos(mid)
            self.y += v * dt * math.sin(mid)
            if drift is not None:
                self.x += drift[0] * dt
                self.y += drift[1] * dt
            self.theta += omega * dt
            self.t += dt
            self.steps += 1

    def _disturbed(
        self, dist: Disturbances
    ) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
        """At the start of a step: apply a payload change and the pushes due; the wheels' load
        torques, grip (1 - slip) and the ground's drift velocity for this step."""
        t = self.t
        k = dist.payload(t)
        if k != self.payload:
            self._inertias(k)
        push = dist.pushes(t, self.theta)
        if push:  # M dw = [r P / 2, r P / 2]: the impulse along the heading, through the wheels
            m11, m12, m22 = self._m11, self._m12, self._m22
            j = self.r * push / 2
            det = m11 * m22 - m12 * m12
            self.w[0] += (m22 - m12) * j / det
            self.w[1] += (m11 - m12) * j / det
        extra = dist.wheel_torques(t, self.theta, self.config.body.mass * k)
        load = (self._load[0] + extra[0], self._load[1] + extra[1])
        slip = dist.slip(t, self.x, self.y)
        grip = self._grip if slip is None else (1.0 - slip[0], 1.0 - slip[1])
        return load, grip, dist.drift(t)

    def run_for(self, seconds: float) -> None:
        """Step until sim time advanced by ``seconds`` (rounded to whole steps)."""
        for _ in range(round(seconds / self.dt)):
            self.step()

    def truth(self, t_ns: int) -> dict:
        """The ``sim/truth`` message (DESIGN.md section 3) stamped ``t_ns``."""
        with self.lock:
            m1, m2 = self.motors
            pol = self.polarity
            px, py = self.point_p()
            return {
                "t": int(t_ns),
                "x": self.x,
                "y": self.y,
                "theta": self.theta,
                "p": [px, py],
                "wheel_speed": [self.w[0], self.w[1]],
                "current": [pol[0] * m1.current, pol[1] * m2.current],
                "voltage": [pol[0] * m1.voltage, pol[1] * m2.voltage],
                "encoder": list(self.md25.encoders()),
                "md25": self.md25.snapshot(),
                "sim_time": self.t,
            }
