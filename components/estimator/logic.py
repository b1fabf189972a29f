"""The estimator's decisions, without the bus: pose -> estimate of a, theta, p and their rates.

Time steps are the differences of the poses' camera times ``t_capture`` (s). A pose with
``valid: true, held: false`` is a measurement; any other pose is a lost or held frame, through
which the filter predicts only (coasts) for at most ``coast_ms`` after the last measurement.
Beyond that the estimate is stale: it is published with ``stale: true`` and the last good
values (frozen, not extrapolated), and the next measurement restarts the filter from itself
(velocity 0), as a filter that coasted for long has nothing left to correct.
"""

from __future__ import annotations

import math

import numpy as np

from components.core.estimation import (
    EstimationError,
    LevantDifferentiator,
    PoseKalman,
)
from components.estimator.config import EstimatorConfig


class PoseError(ValueError):
    """A pose the estimator cannot use; ``reason`` is the counter tag."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


class _Levant:
    """Levant's differentiator on [x, y, theta] with the PoseKalman-like interface."""

    def __init__(self, config: EstimatorConfig) -> None:
        self.diff = LevantDifferentiator(config.levant)
        self.initialised = False
        self.pos = np.zeros(3)
        self.vel = np.zeros(3)

    def reset(self) -> None:
        self.diff.reset()
        self.initialised = False

    def update(self, dt: float, z) -> tuple[np.ndarray, np.ndarray]:
        z0, z1, _ = self.diff.update(dt, z)
        self.initialised = True
        self.pos, self.vel = z0, z1
        return z0, z1

    def coast(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        # No measurement: feed the differentiator its own first-order prediction.
        return self.update(dt, self.pos + dt * self.vel)


class _Kalman:
    def __init__(self, config: EstimatorConfig) -> None:
        self.kf = PoseKalman(config.kalman)

    @property
    def initialised(self) -> bool:
        return self.kf.initialised

    def reset(self) -> None:
        self.kf.reset()

    def update(self, dt: float, z) -> tuple[np.ndarray, np.ndarray]:
        est = self.kf.update(dt, z)
        return est.position, est.velocity

    def coast(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        est = self.kf.coast(dt)
        return est.position, est.velocity


class EstimatorLogic:
    """Pose stream -> estimate message bodies (without ``t``, stamped by the shell)."""

    def __init__(self, config: EstimatorConfig) -> None:
        self.config = config
        self.filter = _Kalman(config) if config.method == "kf" else _Levant(config)
        self._coast_ns = int(config.coast_ms * 1e6)
        self.stale = True
        self._last_tcap: int | None = None  # last pose processed
        self._last_meas: int | None = None  # last real measurement
        self._last: dict | None = None  # last estimate body

    def on_pose(self, msg: dict) -> tuple[dict | None, str]:
        """(estimate body or None, what happened: measured|restarted|coasted|stale|no_fix)."""
        tcap = int(msg["t_capture"])
        if self._last_tcap is not None and tcap <= self._last_tcap:
            raise PoseError("order", f"pose seq {msg['seq']} is not newer than the last one")
        dt = 0.0 if self._last_tcap is None else (tcap - self._last_tcap) / 1e9
        measured = bool(msg["valid"]) and not bool(msg["held"])
        z = (float(msg["x"]), float(msg["y"]), float(msg["theta"]))
        try:
            if measured:
                event = "measured"
                if self.stale or not self.filter.initialised:
                    self.filter.reset()
                    event = "restarted"
                pos, vel = self.filter.update(dt, z)
                self._last_meas = tcap
                self.stale = False
            elif self._last_meas is None:
                self._last_tcap = tcap
                return None, "no_fix"
            elif self.stale or tcap - self._last_meas > self._coast_ns:
                self._last_tcap = tcap
                self.stale = True
                return self._stale_body(msg), "stale"
            else:
                event = "coasted"
                pos, vel = self.filter.coast(dt)
        except EstimationError as exc:
            raise PoseError("estimation", str(exc)) from None
        self._last_tcap = tcap
        body = self._body(msg, pos, vel)
        (p0, p1), (v0, v1), isfinite = body["p"], body["p_dot"], math.isfinite
        if not (
            isfinite(p0)
            and isfinite(p1)
            and isfinite(v0)
            and isfinite(v1)
            and isfinite(body["theta_dot"])
        ):
            self.filter.reset()
            self.stale = True
            raise PoseError("estimation", "filter diverged (non-finite estimate); reset")
        self._last = body
        return body, event

    def _body(self, msg: dict, pos, vel) -> dict:
        h = self.config.h
        ax, ay, theta = float(pos[0]), float(pos[1]), float(pos[2])
        vx, vy, theta_dot = float(vel[0]), float(vel[1]), float(vel[2])
        c, s = math.cos(theta), math.sin(theta)
        # plain floats: the same expressions as robot.point_p and robot.p_dot, which
        # tests/estimator hold this body to
        return {
            "seq": int(msg["seq"]),
            "t_capture": int(msg["t_capture"]),
            "a": [ax, ay],
            "theta": theta,
            "a_dot": [vx, vy],
            "theta_dot": theta_dot,
            "p": [ax + h * c, ay + h * s],  # eq. 3.1: p = a + h [cos, sin]
            "p_dot": [vx - h * theta_dot * s, vy + h * theta_dot * c],  # eq. 3.2
            "method": self.config.method,
            "stale": False,
        }

    def _stale_body(self, msg: dict) -> dict:
        body = dict(self._last) if self._last is not None else None
        if body is None:  # pragma: no cover - _last_meas set implies _last set
            raise PoseError("estimation", "stale before any estimate")
        body.update(seq=int(msg["seq"]), t_capture=int(msg["t_capture"]), stale=True)
        return body
