"""The controller's decisions, without the bus: estimate -> command + reference, stale -> stop.

Time base (DESIGN.md section 7): the reference time ``t_ref`` [s] starts at 0 with the first
fresh estimate and runs with the estimates' camera times ``t_capture`` (not with the arrival
times, so bus jitter does not enter the reference). It only runs while tracking. When tracking
stops (stale estimate) and restarts, the law's integrators are reset and ``t_ref`` either
continues from where it stopped (``recovery = "resume"``) or restarts at 0 (``"restart"``).
A controller that starts on a running mission (restarted by its supervisor) takes ``t_ref``
from the mission's epoch (:meth:`ControllerLogic.resume_at`, :mod:`components.mission`).

Actuator watch: once the ``actuator`` component's (the gateway's) liveliness token has been
seen, its loss stops tracking until it returns; a controller that kept tracking a robot
nobody drives would wind its integrators up on an error that grows with the reference.

Delay compensation (``predict_ms`` > 0, wheel-speed laws): the command for the frame captured
at t acts at t + tau, so the law is given the pose predicted for t + tau
(:class:`~components.core.prediction.DelayPredictor`) and the reference p_d(t_ref + tau).

Wall-clock stamps: the ``reference`` message's ``t`` is the wall time at which the robot should
be at ``p_d``: the ``t_capture`` of the estimate it was computed for, plus tau; compare it with
the truth at that time.
"""

from __future__ import annotations

import logging
from typing import Any

from components.controller.config import ControllerConfig
from components.core.prediction import DelayPredictor
from components.core.tracking import TrackingError
from components.core.trajectories import Trajectory

log = logging.getLogger("ddr.controller")


class EstimateError(ValueError):
    """An estimate the controller cannot use; ``reason`` is the counter tag."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


class ControllerLogic:
    """Tracking state machine: ``waiting`` -> ``tracking`` <-> ``stopped``.

    ``on_estimate(msg, mono)`` returns ``(cmd, reference)`` message bodies (without ``t``
    for the command, which the shell stamps at publication) or None; ``on_tick(mono)`` returns
    a stop command when one is due.
    """

    def __init__(self, config: ControllerConfig) -> None:
        self.config = config
        self.tracker = config.make_tracker()
        self.kind = self.tracker.kind
        self.predictor = DelayPredictor(config.predict_ms / 1000.0, self.tracker.robot)
        self._predict_ns = int(config.predict_ms * 1e6)
        self._stale_s = config.stale_ms / 1000.0
        self._stop_period = 1.0 / config.stop_rate_hz
        self._first_dt = config.first_dt_ms / 1000.0
        self.tracking = False
        self.starts = 0  # number of tracking (re)starts
        self.t_ref = 0.0  # reference time of the last command [s]
        self._t_ref_base = 0.0
        self._tcap_origin = 0
        self._last_tcap = 0
        self._last_fresh: float | None = None
        self._last_stop: float | None = None
        self.last_seq = 0
        self.stop_reason = "waiting for the first estimate"
        self.actuator_down = False
        self.trajectory_name = config.trajectory
        self._restart_ref = False
        self._epoch_ns: int | None = None

    # ------------------------------------------------------------------ actuator
    def on_alive(self, component: str, alive: bool, mono: float) -> None:
        """Liveliness change of ``component``; only the configured actuator matters."""
        if not self.config.actuator or component != self.config.actuator:
            return
        if alive:
            if self.actuator_down:
                log.info(
                    "controller: %s is back; tracking resumes with the next estimate", component
                )
            self.actuator_down = False
        else:
            self.actuator_down = True
            self._stop(mono, f"{component} is not alive (no one drives the wheels)")

    def resume_at(self, epoch_ns: int | None) -> None:
        """Place the first start on a running mission: ``t_ref`` of the first estimate is its
        camera time less ``epoch_ns`` (:mod:`components.mission`); None: from 0."""
        self._epoch_ns = epoch_ns

    # ------------------------------------------------------------------ estimates
    def on_estimate(self, msg: dict, mono: float) -> tuple[dict, dict] | None:
        """Command and reference for one ``estimate`` message (None if it cannot be used)."""
        admitted = self._admit(msg, mono)
        if admitted is None:
            return None
        tcap, dt = admitted
        t_ref = self._t_ref_base + (tcap - self._tcap_origin) / 1e9
        # the pose when this command will act (the measured one without delay compensation)
        px, py, theta = self.predictor.predict(t_ref, msg["p"], msg["theta"])
        t_act = t_ref + self.predictor.delay
        p_dot = msg["p_dot"]
        if not (type(p_dot) is list or type(p_dot) is tuple) or len(p_dot) != 2:
            raise EstimateError("tracking", f"p_dot must be 2 numbers, got {p_dot!r}")
        try:
            right, left, e1, e2, target, _ = self.tracker.step(
                t_act, dt, px, py, theta, p_dot[0], p_dot[1], msg["theta_dot"]
            )
        except TrackingError as exc:
            raise EstimateError("tracking", str(exc)) from None
        return self._emit(msg, mono, tcap, t_ref, theta, self.kind, (right, left), e1, e2, target)

    @property
    def law_name(self) -> str:
        """The law its commands name (``cmd/wheels.law``)."""
        return self.tracker.law.name

    def _emit(
        self,
        msg: dict,
        mono: float,
        tcap: int,
        t_ref: float,
        theta: float,
        kind: str,
        wheels: tuple[float, float],
        e1: Any,
        e2: Any,
        target: Any,
    ) -> tuple[dict, dict]:
        """Note a command computed for estimate ``msg`` (captured at ``tcap``, reference time
        ``t_ref``) and give its ``cmd/wheels`` body and the ``reference`` of ``target`` (its
        ``p``, ``p_dot``, ``p_ddot``: pairs of floats or arrays), due at ``tcap`` plus the
        prediction horizon."""
        right, left = wheels
        self.predictor.record(t_ref, right, left, theta)  # no-op without prediction
        self._last_tcap = tcap
        self._last_fresh = mono
        self.t_ref = t_ref
        self.last_seq = int(msg["seq"])
        command = {
            "seq": self.last_seq,
            "t_capture": tcap,
            "kind": kind,
            "right": right,
            "left": left,
            "law": self.law_name,
            "e1": [float(v) for v in e1],
            "e2": None if e2 is None else [float(v) for v in e2],
            "stopped": False,
        }
        reference = {
            "t": tcap + self._predict_ns,
            "p_d": [float(v) for v in target.p],
            "p_d_dot": [float(v) for v in target.p_dot],
            "p_d_ddot": [float(v) for v in target.p_ddot],
            "trajectory": self.trajectory_name,
            "t_ref": t_ref + self.predictor.delay,
        }
        return command, reference

    def _admit(self, msg: dict, mono: float) -> tuple[int, float] | None:
        """The estimate's camera time and the step since the last one; None when it cannot be
        used now (flagged stale, the actuator down, or :meth:`_hold`). The first fresh one
        (re)starts tracking."""
        if msg.get("stale", False):
            self._stop(mono, f"estimator reports a stale estimate (seq {msg['seq']})")
            return None
        if self.actuator_down:
            return None
        why = self._hold(mono)
        if why is not None:
            self._stop(mono, why)
            return None
        tcap = int(msg["t_capture"])
        if not self.tracking:
            self._start(tcap)
            return tcap, self._first_dt
        dt = (tcap - self._last_tcap) / 1e9
        if dt <= 0:
            raise EstimateError(
                "order",
                f"estimate seq {msg['seq']} is not newer than the last one "
                f"(dt = {dt * 1e3:.3f} ms)",
            )
        return tcap, dt

    def _hold(self, mono: float) -> str | None:
        """Why the wheels must be held before this estimate, or None (a lone robot: never)."""
        return None

    def _start(self, tcap: int) -> None:
        self.tracker.reset()  # integrators restart at 0
        self.predictor.reset()
        if self.starts == 0 and self._epoch_ns is not None:
            self._t_ref_base = max(0.0, (tcap - self._epoch_ns) / 1e9)
        elif self.starts == 0 or self.config.recovery == "restart" or self._restart_ref:
            self._t_ref_base = 0.0
            self._restart_ref = False
        else:
            self._t_ref_base = self.t_ref
        self._tcap_origin = tcap
        self.tracking = True
        self.starts += 1
        log.info(
            "controller: tracking %s (start %d, t_ref from %.3f s, integrators reset)",
            "started" if self.starts == 1 else "restarted",
            self.starts,
            self._t_ref_base,
        )

    # ------------------------------------------------------------------ reference and mode
    def retarget(self, trajectory: Trajectory, mono: float) -> None:
        """Track ``trajectory`` from the next estimate on, its time from 0 (a goal, a plan)."""
        self.tracker.trajectory = trajectory
        self.trajectory_name = trajectory.name
        self._restart_ref = True
        self._stop(mono, f"new reference: {trajectory.name}")

    def suspend(self, mono: float, reason: str) -> None:
        """Stop tracking (teleop takes the wheels); the next estimate after resumes it."""
        self._stop(mono, reason)

    # ------------------------------------------------------------------ watchdog
    def _stop(self, mono: float, reason: str) -> None:
        if self.tracking:
            log.warning("controller: stopping the wheels: %s", reason)
            self._last_stop = None  # send the first stop at once
        self.tracking = False
        self.stop_reason = reason

    def on_tick(self, mono: float) -> dict | None:
        """A stop command body if one is due at ``mono`` (without ``t``), else None."""
        if self.tracking and self._last_fresh is not None:
            age = mono - self._last_fresh
            if age > self._stale_s:
                self._stop(
                    mono,
                    f"no fresh estimate for {age * 1e3:.0f} ms (stale_ms {self.config.stale_ms:g})",
                )
        if self.tracking:
            return None
        if self._last_stop is not None and mono - self._last_stop < self._stop_period:
            return None
        self._last_stop = mono
        return {
            "seq": self.last_seq,
            "t_capture": 0,
            "kind": self.kind,
            "right": 0.0,
            "left": 0.0,
            "law": self.tracker.law.name,
            "e1": None,
            "e2": None,
            "stopped": True,
            "reason": self.stop_reason,
        }

    def next_deadline(self, mono: float) -> float:
        """Monotonic time of the next possible :meth:`on_tick` action."""
        if self.tracking and self._last_fresh is not None:
            return self._last_fresh + self._stale_s
        if self._last_stop is None:
            return mono
        return self._last_stop + self._stop_period
