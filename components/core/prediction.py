"""Loop-delay compensation: the pose at the time a command will act (a Smith predictor on the
kinematics).

A command computed from the frame captured at t acts on the wheels only at t + tau: tau is the
camera's latency, the bus, and the motor driver's lag. On the emulated robot the MD25 alone
takes 59 ms to reach 63 % of a speed step (its 25 ms ramp tick, its regulator and the inertia;
``firmware_sim``). A sliding-mode law that compares the pose at t with p_d(t) then acts on an
error that is tau old, and it chatters in a limit cycle whose amplitude grows with tau.

:class:`DelayPredictor` removes most of that delay from the loop. The commands the controller
issued for the frames in (t - tau, t] have not acted yet at t; they are what moves the robot
during (t, t + tau]. So the pose at t + tau is the measured pose at t moved on by those
commands, through the kinematics of eq. 2.1-2.3 and 3.2 (the motors' own dynamics are folded
into the delay):

    p(t + tau) = p(t) + integral over (t - tau, t] of p'_cmd(s) ds,
    theta(t + tau) = theta(t) + integral over (t - tau, t] of theta'_cmd(s) ds,

with p'_cmd = D(theta) u (eq. 3.11) for the wheel-speed command u held from its frame to the
next. The controller then tracks p_d(t + tau) from the predicted pose. ``tau = 0`` gives back
the thesis's controller. The wheel-speed laws (sta, sgn, lin) only: a voltage command does not
determine the velocity without a model of the motors.

Times are the reference times of the frames [s]; pure Python on floats (no I/O, no numpy).
"""

from __future__ import annotations

import itertools
import math
from collections import deque

from components.core.robot import RobotParams


class DelayPredictor:
    """Predicts the pose of point p at ``t + delay`` from the pose at t and the recent commands.

    Parameters
    ----------
    delay : float
        Capture-to-action delay tau [s], >= 0.
    robot : RobotParams
        The controller's robot model (r, d, h).
    """

    def __init__(self, delay: float, robot: RobotParams) -> None:
        if not (isinstance(delay, int | float) and math.isfinite(delay) and delay >= 0):
            raise ValueError(f"delay must be a finite number >= 0, got {delay!r}")
        self.delay = float(delay)
        self.robot = robot
        # (t, p'_x, p'_y, theta') of each command, oldest first
        self._history: deque[tuple[float, float, float, float]] = deque()

    def reset(self) -> None:
        """Forget the commands (tracking restarts)."""
        self._history.clear()

    def record(self, t: float, right: float, left: float, theta: float) -> None:
        """The wheel-speed command [rad/s] issued for the frame of time ``t`` at heading theta.

        Kept only while it can still act within the window of a later :meth:`predict`; with
        no delay nothing is kept.
        """
        if self.delay == 0.0:
            return
        r = self.robot
        v = r.a1 * (right + left)  # eq. 2.2: forward speed of point a
        om = r.a2 * (right - left)  # and the rate of theta
        c, s = math.cos(theta), math.sin(theta)
        # eq. 3.2: p' = a' + h theta' [-sin, cos]
        self._history.append((t, c * v - r.h * om * s, s * v + r.h * om * c, om))

    def predict(self, t: float, p: tuple[float, float], theta: float) -> tuple[float, float, float]:
        """(p_x, p_y, theta) at ``t + delay`` from the measured p, theta at ``t``."""
        px, py = float(p[0]), float(p[1])
        theta = float(theta)
        if self.delay == 0.0:
            return px, py, theta
        lo = t - self.delay
        h = self._history
        while len(h) > 1 and h[1][0] <= lo:  # commands wholly before the window
            h.popleft()
        if not h:
            return px, py, theta
        # Each command is held from its time to the next one's, the last to t; the span of
        # each within the window (lo, t] (conditional expressions rather than min() and max():
        # the same operands, without two calls per command, this project's choice; at 500 Hz a
        # 60 ms window holds 30 commands).
        it = iter(h)
        tk, vx, vy, om = next(it)
        for nxt in itertools.chain(it, ((t, 0.0, 0.0, 0.0),)):
            t_end = nxt[0]
            span = (t if t < t_end else t_end) - (lo if lo > tk else tk)
            if span > 0:
                px += vx * span
                py += vy * span
                theta += om * span
            tk, vx, vy, om = nxt
        return px, py, theta
