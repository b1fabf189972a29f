"""What the controller takes besides estimates: teleop (``cmd/vel``), goals and plans
(``cmd/plan``), the mode switch (``cmd/mode``); and the curve it publishes (``reference/path``).

Teleop is a law of its own (``--law teleop`` starts in it): a forward speed v [m/s] and a yaw
rate w [rad/s] of point a become the wheel speeds through thesis eq. 2.2 inverted,
[w_r, w_l] = M^-1 [v, w] (w_r = (v + w d / 2) / r, w_l = (v - w d / 2) / r). The last
command is repeated at ``teleop_rate_hz`` while it is fresh; once no command has arrived
for ``teleop_timeout_ms`` (default 500 ms, ros2_controllers' ``diff_drive_controller``
``cmd_vel_timeout``), judged on the controller's own monotonic receive clock, stop commands
follow at ``stop_rate_hz``. A stamp from another host is never compared with this clock
(DESIGN.md section 3, "Stamps across hosts").
"""

from __future__ import annotations

import numpy as np

from components import contract
from components.core.robot import M, RobotParams
from components.core.trajectories import Circle, Lemniscate, Line, Polyline, Regulation, Trajectory

#: Points of a closed curve's ``reference/path`` (one period).
CURVE_POINTS = 200
#: Length of a line's ``reference/path`` [s of the reference].
LINE_SPAN_S = 60.0


class Teleop:
    """``cmd/vel`` -> wheel-speed commands, stopped when stale."""

    def __init__(
        self, robot: RobotParams, timeout_s: float, rate_hz: float, stop_hz: float
    ) -> None:
        self._M_inv = np.linalg.inv(M(robot))
        self.timeout_s = timeout_s
        self._period = 1.0 / rate_hz
        self._stop_period = 1.0 / stop_hz
        self.v = self.w = 0.0
        self._t_in = 0  # the cmd/vel's t (the bridge's stamp)
        self._received: float | None = None
        self._last_out: float | None = None
        self._driving = False  # the last command out drove the wheels
        self.commands = 0

    def on_cmd(self, msg: dict, mono: float) -> None:
        self.v, self.w = float(msg["v"]), float(msg["omega"])
        self._t_in = int(msg["t"])
        self._received = mono
        self._last_out = None  # drive at once
        self.commands += 1

    def fresh(self, mono: float) -> bool:
        return self._received is not None and mono - self._received <= self.timeout_s

    def reset(self) -> None:
        self._received = None
        self._last_out = None
        self._driving = False

    def on_tick(self, mono: float, seq: int) -> dict | None:
        """A command body (without ``t``) if one is due at ``mono``."""
        fresh = self.fresh(mono)
        period = self._period if fresh else self._stop_period
        due = self._last_out is None or mono - self._last_out >= period
        if not due and fresh == self._driving:  # gone stale: the first stop at once
            return None
        self._last_out = mono
        self._driving = fresh
        if fresh:
            # eq. 2.2: [v, w] = M [w_r, w_l]
            right, left = (float(u) for u in self._M_inv @ (self.v, self.w))
            reason = ""
        else:
            right = left = 0.0
            age = "no cmd_vel yet" if self._received is None else "cmd_vel older than"
            reason = f"teleop: {age} {self.timeout_s * 1e3:.0f} ms"
        body = {
            "seq": seq,
            "t_capture": self._t_in,
            "kind": "velocity",
            "right": right,
            "left": left,
            "law": contract.TELEOP.name,
            "e1": None,
            "e2": None,
            "stopped": not fresh,
        }
        if not fresh:
            body["reason"] = reason
        return body

    def next_deadline(self, mono: float) -> float:
        if self._last_out is None:
            return mono
        fresh_until = None if self._received is None else self._received + self.timeout_s
        nxt = self._last_out + (self._period if self.fresh(mono) else self._stop_period)
        if fresh_until is not None and mono <= fresh_until:
            nxt = min(nxt, fresh_until + 1e-6)  # the first stop right after it goes stale
        return nxt


def plan_trajectory(msg: dict) -> Trajectory:
    """A ``cmd/plan``: a goal is a regulation point for p; a plan is a timed polyline."""
    if msg["kind"] == "goal":
        return Regulation(msg["x"][-1], msg["y"][-1])
    return Polyline(tuple(msg["x"]), tuple(msg["y"]), msg["speed"])


def curve(traj: Trajectory) -> tuple[list[float], list[float]]:
    """Points of the whole reference curve (``reference/path``)."""
    if isinstance(traj, Polyline):
        return list(traj.xs), list(traj.ys)
    if isinstance(traj, Regulation):
        return [traj.bx], [traj.by]
    if isinstance(traj, Circle | Lemniscate):
        t = np.linspace(0.0, traj.period, CURVE_POINTS + 1) + traj.t0
    elif isinstance(traj, Line):
        t = np.array([traj.t0, traj.t0 + LINE_SPAN_S])
    else:
        t = np.linspace(0.0, LINE_SPAN_S, CURVE_POINTS + 1)
    p = traj(t).p
    return [float(v) for v in p[0]], [float(v) for v in p[1]]
