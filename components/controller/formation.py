"""The controller's formation mode, without the bus: estimates of the fleet -> one robot's
command, through its formation law and its safety filter.

``ddr-controller --formation NAME|FILE --robots N --robot rXX`` (DESIGN.md section 5):

* robot ``rXX`` is index i of the fleet (:func:`components.contract.fleet_robot_ids`); its
  neighbours, offset and leadership come from the formation
  (:func:`components.formation_file.load_formation`);
* it hears the ``estimate`` of its neighbours (the formation law needs their points p and
  velocities) and, with ``safety_peers = "nearby"`` (default), of the other robots near it:
  the vision bridge's ``ddr/fleet/vision/poses`` (every marker of a camera frame) tells it
  which robots are within :data:`HEAR_M` of its own marker; it subscribes to their
  estimates, and ends a subscription when the robot is beyond :data:`HEAR_M` plus
  :data:`HEAR_HYSTERESIS_M` (:meth:`FormationLogic.on_frame`). The safety filter uses those
  within 1.5 m (:attr:`~components.core.safety.SafetyParams.radius`), so a robot is heard
  0.5 m before the filter needs it: two robots closing at 2 v_max (0.6 m/s) take 0.83 s to
  cover that, against a frame, a subscription and an estimate (about 0.1 s) to hear it
  (this project's choice). A controller hears its neighbours and about the robots within
  2 m rather than every robot of the fleet: its cost per robot no longer grows with N
  (``bench/bench_fleet_control.py``). ``"all"`` hears every robot; ``"neighbours"`` the
  neighbours only (no guard against the others);
* each neighbour's velocity p' goes through a first-order low-pass of time constant
  ``neighbour_velocity_tau_ms`` (1 s by default; 0 uses each estimate's own), stepped by the
  capture times. This project's choice: the Kalman velocity of one 30 fps camera frame is
  noisy (about 14 mm/s rms on the emulated realistic camera), and the law feeds it forward
  (kappa of it, :mod:`components.core.consensus`) and moves the neighbour with it; a moving
  formation's velocity turns slowly (the circle's centre at 0.1 rad/s), so a 1 s lag costs
  about a tenth of it, a disturbance the STA rejects, while the raw noise went straight into
  the commands. On the simulated clock this brought the four-robot wedge on the circle from
  12.2 to 8.5 mm (median of the 5 s max edge error over the last 50 s of a 90 s run). The
  wheel-speed laws only: a voltage law (CTA, TWA, BER) takes each estimate's own velocity,
  since with the 1 s lag its governed point and its neighbours' moved points ran behind the
  robots it damps against (the four-robot wedge with CTA, seeds 1 and 3: 0.81 m off and
  1.19 m off with 4 contacts, against 92 and 40 mm with no contact without it);
* on each own estimate: the neighbours' points p and a are moved forward to this robot's
  capture time plus the prediction horizon (p with that velocity; a, the safety filter's, with
  the estimate's own, which does not lag a robot that starts towards this one; every capture
  stamp comes from the one vision bridge, so they compare); the formation law
  (:class:`~components.core.consensus.FormationLaw`) gives q, the filter
  (:class:`~components.core.safety.SafetyFilter`) makes it safe, the wheels realise it;
* a leader tracks the formation centre's reference
  (:func:`~components.core.formation.centre_trajectory`) from the mission's time origin
  (``epoch_ns`` when given, so that several leaders and a restarted controller agree; else
  from the first estimate, as the single robot);
* a neighbour without a fresh estimate (none received for ``neighbour_stale_ms``, 300 ms by
  default, on this process's own receive clock, or one flagged stale) holds the robot: stop
  commands whose ``reason`` names the neighbour, until it is fresh again (the law's
  integrators then restart, as after a stale own estimate);
* the ``reference`` published is the point the neighbours imply, r_i (for a leader with no
  neighbour: p_d + c_i), and its velocity.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from components import contract
from components.controller.config import ControllerConfig
from components.controller.logic import ControllerLogic, EstimateError
from components.core.consensus import FormationLaw, Neighbour
from components.core.formation import centre_trajectory
from components.core.laws import make_law
from components.core.safety import SafetyFilter, SafetyParams
from components.formation_file import load_formation
from components.settings import ConfigError

log = logging.getLogger("ddr.controller")

#: The most a neighbour's estimate is moved forward in time with its velocity [s].
MAX_EXTRAPOLATION_S = 0.3
#: ``safety_peers = "nearby"``: a robot whose marker is this close to this robot's is heard
#: (the safety filter's 1.5 m radius plus 0.5 m; module doc) [m].
HEAR_M = 2.0
#: ... and heard until it is this much farther than :data:`HEAR_M` (no subscription flapping
#: on a robot at the edge) [m].
HEAR_HYSTERESIS_M = 0.25


class FormationLogic(ControllerLogic):
    """Robot ``robot``'s formation controller (module doc); the stop machinery, the actuator
    watch and the prediction are :class:`~components.controller.logic.ControllerLogic`'s."""

    def __init__(self, config: ControllerConfig, robot: str) -> None:
        super().__init__(config)
        ids = contract.fleet_robot_ids(config.robots)
        if robot not in ids:
            raise ConfigError(
                f"must be a robot of the {config.robots}-robot fleet ({ids[0]}..{ids[-1]}) in "
                f"formation mode, got {robot!r}",
                key="--robot",
            )
        self.robot_id = robot
        self.ids = ids
        self.index = ids.index(robot)
        self.formation = load_formation(
            config.formation, config.robots, trajectory=config.formation_trajectory or None
        )
        tuning = config.formation_tuning(self.formation.trajectory)
        gains = {k: tuple(v) if isinstance(v, list) else v for k, v in tuning.gains.items()}
        self.law = FormationLaw(
            self.formation,
            self.index,
            make_law(
                config.tracking_law,
                L=config.L,
                eta_max={"sta": config.eta_max, "cta": config.eta_max_cta}.get(config.tracking_law),
                **gains,
            ),
            self.tracker.robot,
            self.tracker.motor,
            feedforward=tuning.feedforward,
            pinning=config.pinning,
            child_weight=tuning.child_weight,
        )
        self.filter = SafetyFilter(
            SafetyParams(
                d_s=config.d_s,
                gamma=config.safety_gamma,
                v_max=config.v_max,
                arena=self.formation.arena,
            ),
            self.tracker.robot.h,
        )
        self.centre = centre_trajectory(self.formation.trajectory)
        self.trajectory_name = f"formation:{self.formation.trajectory}"
        self.neighbour_ids = tuple(ids[j] for j in self.law.neighbours)
        self._index = {rid: j for j, rid in enumerate(ids)}
        others = [j for j in range(config.robots) if j != self.index]
        peers = others if config.safety_peers == "all" else sorted(self.law.neighbours)
        #: The robots whose estimates this controller subscribes to from the start, in index
        #: order (``"nearby"`` adds and drops the others as :meth:`on_frame` says).
        self.peer_ids = tuple(ids[j] for j in peers)
        self.nearby = config.safety_peers == "nearby"
        #: The robots heard now: :attr:`peer_ids` and, with ``"nearby"``, those near.
        self.hearing: set[int] = set(peers)
        self._neighbour_stale_s = config.neighbour_stale_ms / 1000.0
        self._peers: dict[int, dict] = {}  # index -> last estimate
        velocity_law = self.law.kind == "velocity"  # the low-pass's laws (module doc)
        self._v_tau_s = config.neighbour_velocity_tau_ms / 1000.0 if velocity_law else 0.0
        # index -> capture time and p' low-passed (:meth:`_smooth_velocity`)
        self._v: dict[int, tuple[int, np.ndarray]] = {}
        self._heard: dict[int, float] = {}  # index -> own monotonic receive time
        self.holding: str | None = None  # the neighbour that holds the robot
        self.blocked = 0  # commands whose speed the safety filter cut

    # ------------------------------------------------------------------ the others
    def on_peer(self, robot: str, msg: dict, mono: float) -> None:
        """An estimate of another robot of the fleet (one that arrives after its robot was
        dropped from :attr:`hearing` was already on its way: it is left alone)."""
        j = self._index[robot]
        if j not in self.hearing:
            return
        self._peers[j] = msg
        self._heard[j] = mono
        self._smooth_velocity(j, msg)

    def on_frame(self, msg: dict) -> tuple[list[str], list[str]]:
        """A camera frame of the whole fleet (``ddr/fleet/vision/poses``): the robots to start
        hearing and those to stop hearing, by their markers' distance to this robot's
        (:data:`HEAR_M`, :data:`HEAR_HYSTERESIS_M`). A frame without this robot's marker, or
        with ``safety_peers`` other than ``"nearby"``, changes nothing; neighbours are always
        heard."""
        robots = msg["robots"]
        if not self.nearby or self.robot_id not in robots:
            return [], []
        k = robots.index(self.robot_id)
        x0, y0 = msg["x"][k], msg["y"][k]
        near, far = HEAR_M * HEAR_M, (HEAR_M + HEAR_HYSTERESIS_M) ** 2
        start, stop = [], []
        for rid, x, y in zip(robots, msg["x"], msg["y"], strict=True):
            j = self._index.get(rid)
            if j is None or j == self.index or j in self.law.neighbours:
                continue
            d2 = (x - x0) ** 2 + (y - y0) ** 2
            if j not in self.hearing and d2 <= near:
                self.hearing.add(j)
                start.append(rid)
            elif j in self.hearing and d2 > far:
                self.hearing.discard(j)
                for state in (self._peers, self._v, self._heard):
                    state.pop(j, None)
                stop.append(rid)
        return start, stop

    def _smooth_velocity(self, j: int, msg: dict) -> None:
        """Robot j's velocity p' through the first-order low-pass of time constant
        ``neighbour_velocity_tau_ms`` (module doc), stepped by the capture times."""
        t = int(msg["t_capture"])
        p_dot = np.asarray(msg["p_dot"], float)
        last = self._v.get(j)
        if last is None or self._v_tau_s <= 0:
            self._v[j] = (t, p_dot)
        elif t > last[0]:
            # v <- v + (1 - exp(-dt / tau)) (v_measured - v)
            k = 1.0 - math.exp(-(t - last[0]) / 1e9 / self._v_tau_s)
            self._v[j] = (t, last[1] + k * (p_dot - last[1]))

    def _stale_neighbour(self, mono: float) -> str | None:
        """Why some neighbour is not fresh, or None."""
        for j in self.law.neighbours:
            heard = self._heard.get(j)
            if heard is None:
                return f"no estimate of neighbour {self.ids[j]} yet"
            if self._peers[j].get("stale", False):
                return f"neighbour {self.ids[j]}'s estimator reports a stale estimate"
            age = mono - heard
            if age > self._neighbour_stale_s:
                return (
                    f"no fresh estimate of neighbour {self.ids[j]} for {age * 1e3:.0f} ms "
                    f"(neighbour_stale_ms {self.config.neighbour_stale_ms:g})"
                )
        return None

    def _moved(self, j: int, t_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Robot j's points p and a moved to time ``t_ns`` (p with its low-passed velocity, the
        law's; a with the estimate's own, the safety filter's), and that p'."""
        msg = self._peers[j]
        dt = min(max((t_ns - int(msg["t_capture"])) / 1e9, 0.0), MAX_EXTRAPOLATION_S)
        p_dot = self._v[j][1]
        p = np.asarray(msg["p"], float) + dt * p_dot
        a = np.asarray(msg["a"], float) + dt * np.asarray(msg["a_dot"], float)
        return p, a, p_dot

    # ------------------------------------------------------------------ own estimates
    @property
    def law_name(self) -> str:
        return self.law.law.name

    def _hold(self, mono: float) -> str | None:
        """Hold the wheels while a neighbour's estimate is stale (:attr:`holding` says which)."""
        self.holding = self._stale_neighbour(mono)
        return None if self.holding is None else f"holding: {self.holding}"

    def on_estimate(self, msg: dict, mono: float) -> tuple[dict, dict] | None:
        """Command and reference for this robot's own estimate (None if it cannot be used)."""
        admitted = self._admit(msg, mono)
        if admitted is None:
            return None
        tcap, dt = admitted
        if self.config.epoch_ns:
            t_ref = (tcap - self.config.epoch_ns) / 1e9
        else:
            t_ref = self._t_ref_base + (tcap - self._tcap_origin) / 1e9
        px, py, theta = self.predictor.predict(t_ref, msg["p"], msg["theta"])
        tau = self.predictor.delay
        t_act_ns = tcap + self._predict_ns
        h = self.tracker.robot.h
        a_i = (px - h * math.cos(theta), py - h * math.sin(theta))
        neighbours: dict[int, Neighbour] = {}
        others = []
        for j in self._peers:
            p_j, a_j, p_dot_j = self._moved(j, t_act_ns)
            others.append((j, a_j))
            if j in self.law.neighbours:
                neighbours[j] = Neighbour((p_j[0], p_j[1]), (p_dot_j[0], p_dot_j[1]))
        ref = self.centre(max(t_ref + tau, 0.0))
        try:
            if self.law.kind == "velocity":
                step = self.law.velocity(dt, (px, py), neighbours, ref)
                safe = self.filter.filter(a_i, theta, step.q, others, msg["a_dot"], dt=dt)
                right, left = self.law.wheels(safe.q, theta)
            else:
                step, safe, (right, left) = self._voltages(
                    msg, dt, (px, py), theta, a_i, neighbours, others, ref
                )
        except ValueError as exc:
            raise EstimateError("formation", str(exc)) from None
        self.blocked += bool(safe.blocked_by)
        if not (math.isfinite(right) and math.isfinite(left)):
            raise EstimateError("tracking", f"non-finite command {right!r}, {left!r}")
        command, reference = self._emit(
            msg, mono, tcap, t_ref, theta, self.law.kind, (right, left), step.e1, step.e2,
            step.target,
        )  # fmt: skip
        if safe.blocked_by:
            command["reason"] = "safety: slowed for " + ", ".join(
                self.ids[j] for j in safe.blocked_by
            )
        return command, reference

    def _voltages(self, msg, dt, p, theta, a_i, neighbours, others, ref):
        """A voltage law's sample (CTA, TWA, BER): its acceleration of point p through the
        barriers' cascade (:meth:`~components.core.safety.SafetyFilter.accelerate`), then the
        voltages that realise it (eq. 4.16-4.17) and the motor compensation of the single
        robot's voltage laws at the velocity the robot is to hold."""
        p_dot, law = msg["p_dot"], self.law
        step = law.voltage_step(dt, p, p_dot, neighbours, ref)
        acc = step.nu + step.target.p_ddot  # eq. 4.17: p'' = nu + r_i''
        safe = self.filter.accelerate(a_i, theta, p_dot, acc, others, msg["a_dot"], dt=dt)
        hold = step.target.p_dot
        if safe.overridden:
            # the barriers hold the robot back: the governed point starts again from where
            # the robot is, rather than run on ahead of it
            law.governor.reset()
            hold = safe.command.q
        wheels = law.voltages(safe.acc, theta, p_dot, msg["theta_dot"], hold)
        return step, safe.command, wheels

    # ------------------------------------------------------------------ watchdog
    def on_tick(self, mono: float) -> dict | None:
        if self.tracking:
            why = self._stale_neighbour(mono)
            if why is not None:
                self.holding = why
                self._stop(mono, f"holding: {why}")
        return super().on_tick(mono)

    def next_deadline(self, mono: float) -> float:
        deadline = super().next_deadline(mono)
        if self.tracking:
            for j in self.law.neighbours:
                if j in self._heard:
                    deadline = min(deadline, self._heard[j] + self._neighbour_stale_s + 1e-6)
        return deadline

    def status(self) -> dict:
        """The formation mode's part of the controller's status."""
        return {
            "formation": {
                "index": self.index,
                "neighbours": list(self.neighbour_ids),
                "leader": self.law.leader,
                "offset": [float(v) for v in self.law.offset],
                "hearing": [self.ids[j] for j in sorted(self.hearing)],
                "holding": self.holding,
                "safety_blocked": self.blocked,
            }
        }
