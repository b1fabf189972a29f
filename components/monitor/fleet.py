"""A fleet's run: its robots' collectors, and the fleet figures of its summary, streamed.

:class:`FleetStream` takes every robot's ``sim/truth`` as it arrives and samples the fleet on
a fixed grid of simulated time (:data:`SAMPLE_S`, this project's choice): the distance between
every pair of points a and, when a formation is given, the formation error

    max over edges (i, j) of | (p_i - p_j) - (c_i - c_j) |

(point p of robot i, its offset c_i from the formation's centre; thesis section 5.3, where
point p turns each robot into an integrator and formation laws for point masses apply). The
contacts are the arena emulation's own (``ddr/fleet/sim/contact``, detected at its physics
rate), counted as they arrive. Its memory is a few floats per sample (about 1 MB per
simulated hour) and a path per robot thinned to :data:`PATH_S`.

:class:`FleetCollector` gives each robot its own :class:`~components.monitor.collect.Collector`
(the single-robot summary's figures, per robot) and feeds their truths to one
:class:`FleetStream`; :func:`fleet_summary` makes the summary of DESIGN.md section 8, "Fleet".
"""

from __future__ import annotations

import math
import threading
from array import array
from collections.abc import Callable, Mapping, Sequence
from typing import IO, Any

import numpy as np

from components.contract import CONTACT, FLEET, TRUTH, VIEW_GRAPH, key
from components.core import messages
from components.core.fleet_metrics import FleetMetrics, min_pair_distance
from components.core.formation import Formation
from components.recording.channels import graph_scene

#: The safety distance between points a (m): two body discs of radius 0.17 m (track 0.275 m
#: plus the wheels, this project's estimate) touch below it.
D_S = 0.34
#: Period of the fleet's samples, in seconds of the robots' clock (this project's choice:
#: 20 Hz, a fifth of the truth's 100 Hz, finer than a body's 0.5 m/s x 0.05 s = 2.5 cm).
SAMPLE_S = 0.05
#: Period of the kept path points of each robot (plots only).
PATH_S = 0.2
#: Contacts kept one by one in the summary's ``contact_log`` (the others only counted).
CONTACT_LOG = 100
#: Period of the formation graph drawn in a recording (s of truth time).
GRAPH_S = 0.5
#: Formation error under which the formation counts as reached (m).
REACH_M = 0.01
#: The window of ``formation_error_m.final``: the last seconds of the run.
FINAL_WINDOW_S = 5.0


class FleetStream:
    """The fleet figures of a run, computed as the robots' truths arrive (bounded memory).

    Parameters
    ----------
    robots : sequence of str
        The robot ids, in robot order (robot i of ``formation`` is ``robots[i]``).
    formation : Formation or None
        Its offsets and edges give the formation figures
        (:class:`components.core.fleet_metrics.FleetMetrics`); None: none.
    """

    def __init__(
        self,
        robots: Sequence[str],
        formation: Formation | None = None,
        sample_s: float = SAMPLE_S,
    ) -> None:
        self.robots = tuple(robots)
        self.index = {r: i for i, r in enumerate(self.robots)}
        n = len(self.robots)
        if formation is not None and formation.n != n:
            raise ValueError(f"a formation of {formation.n} robots for {n} robots")
        self.formation = formation
        self.metrics = None if formation is None else FleetMetrics(formation, FINAL_WINDOW_S)
        self.sample_ns = int(sample_s * 1e9)
        self._a = np.full((n, 2), np.nan)
        self._p = np.full((n, 2), np.nan)
        # their memory, written item by item (a numpy row assignment costs more)
        self._av, self._pv = memoryview(self._a.reshape(-1)), memoryview(self._p.reshape(-1))
        self._next: int | None = None
        self.t = array("d")  # sample times (s)
        self.min_d = array("d")  # min pair distance at each sample (plots)
        self.err = array("d")  # max edge error at each sample, with a formation (plots)
        self.min_distance = math.inf
        self.min_pair: tuple[str, str] | None = None
        self.min_at = math.nan
        self.contacts: list[dict[str, Any]] = []
        self.n_contacts = 0
        self.paths: list[array] = [array("d") for _ in range(n)]
        self._path_next: int | None = None

    def points(self) -> np.ndarray:
        """Each robot's last point p (m; nan before its first truth), in robot order."""
        return self._p.copy()

    def add_truth(self, robot: str, msg: Mapping[str, Any]) -> None:
        """One ``sim/truth`` of ``robot`` (``t`` ns, point a ``x, y``, point p ``p``)."""
        i = self.index.get(robot)
        if i is None:
            return
        t = int(msg["t"])
        if self._next is None:
            self._next = t
            self._path_next = t
        # a sample at T holds every robot's last truth at or before T: taken when the first
        # truth after T arrives (robots publish in turn at the same instants)
        while t > self._next:
            self._sample(self._next)
            self._next += self.sample_ns
        a, p, p_i = self._av, self._pv, msg["p"]
        a[2 * i], a[2 * i + 1] = float(msg["x"]), float(msg["y"])
        p[2 * i], p[2 * i + 1] = float(p_i[0]), float(p_i[1])

    def add_contact(self, msg: Mapping[str, Any]) -> None:
        """One ``ddr/fleet/sim/contact`` of the arena (``t`` ns, robots ``a``, ``b`` (``wall``
        for the wall), ``distance`` m): counted; the first :data:`CONTACT_LOG` kept."""
        self.n_contacts += 1
        if len(self.contacts) < CONTACT_LOG:
            pair = [msg["a"], msg["b"]]
            self.contacts.append({"t": msg["t"] / 1e9, "pair": pair, "distance_m": msg["distance"]})

    def _sample(self, t_ns: int) -> None:
        if np.isnan(self._a).any():
            return  # not every robot has been seen yet
        t = t_ns / 1e9
        self.t.append(t)
        if self.metrics is not None:
            emax, _ = self.metrics.add(t, self._p, self._a)
            self.err.append(emax)
        d, i, j = min_pair_distance(self._a)
        if i >= 0:
            self.min_d.append(d)
            if d < self.min_distance:
                self.min_distance = d
                self.min_pair = (self.robots[i], self.robots[j])
                self.min_at = t
        assert self._path_next is not None
        if t_ns >= self._path_next:
            self._path_next = t_ns + int(PATH_S * 1e9)
            for r, path in enumerate(self.paths):
                path.extend(self._p[r])

    def summary(self) -> dict[str, Any]:
        """The fleet's figures: ``robots``, ``min_distance_m`` (None for one robot),
        ``min_distance_pair``, ``min_distance_at_s``, ``contacts`` (the arena's, counted) and
        ``contact_log`` (times from the first sample), and with a formation
        ``formation_error_m`` {``final``, ``rms``} and ``reach_time_s``
        (:meth:`components.core.fleet_metrics.FleetMetrics.figures`)."""
        out: dict[str, Any] = {
            "robots": len(self.robots),
            "min_distance_m": None if math.isinf(self.min_distance) else self.min_distance,
            "min_distance_pair": None if self.min_pair is None else list(self.min_pair),
            "min_distance_at_s": None if math.isnan(self.min_at) else self.min_at - self._t0(),
            "contacts": self.n_contacts,
            "contact_log": [{**c, "t": c["t"] - self._t0()} for c in self.contacts],
            "formation_error_m": None,
            "reach_time_s": None,
        }
        if self.metrics is not None and len(self.t):
            figures = self.metrics.figures()
            out["formation_error_m"] = figures["formation_error_m"]
            out["reach_time_s"] = figures["reach_time_s"]
        return out

    def _t0(self) -> float:
        return self.t[0] if len(self.t) else 0.0


class _Lines:
    """One JSON Lines file written by every robot's collector: a whole line at a time (on the
    wall clock each robot's samples arrive on their own zenoh threads)."""

    def __init__(self, file: IO[str]) -> None:
        self.file = file
        self._lock = threading.Lock()

    def write(self, line: str) -> int:
        with self._lock:
            return self.file.write(line)


class FleetCollector:
    """One :class:`~components.monitor.collect.Collector` per robot, their truths fed to one
    :class:`FleetStream`; :meth:`subscriptions` gives what to subscribe, robot by robot.
    ``sinks`` are a fleet's recorders (``for_robot(rid)``: a robot's sink, as
    :class:`components.recording.mcap_file.McapRecorder` gives one)."""

    def __init__(
        self,
        robots: Sequence[str],
        keep: bool = True,
        record: IO[str] | None = None,
        formation: Formation | None = None,
        sinks: Sequence[Any] = (),
    ) -> None:
        from components.monitor.collect import Collector

        self.robots = tuple(robots)
        lines = None if record is None else _Lines(record)
        self.collectors = {
            r: Collector(
                r, keep=keep, record=lines, sinks=[s.for_robot(r) for s in sinks], plots=False
            )
            for r in self.robots
        }
        self.fleet = FleetStream(self.robots, formation)
        self.rejected_contacts = 0
        self._sinks = list(sinks)
        self._next_graph: int | None = None

    def on_raw_of(self, robot: str) -> Callable[[str, bytes, int], None]:
        """The raw-sample callback of ``robot``'s keys."""
        collector = self.collectors[robot]

        def on_raw(key: str, payload: bytes, t_recv: int) -> None:
            collector.on_raw(key, payload, t_recv)
            if collector.topic(key) == TRUTH and collector.last.get(TRUTH) is not None:
                self.fleet.add_truth(robot, collector.last[TRUTH])
                self._graph(int(collector.last[TRUTH]["t"]), t_recv)

        return on_raw

    def _graph(self, t: int, t_recv: int) -> None:
        """Every :data:`GRAPH_S` of truth time, the formation's edges between the robots'
        points p to the recorders (``ddr/fleet/view/graph``)."""
        formation = self.fleet.formation
        if not self._sinks or formation is None:
            return
        if self._next_graph is not None and t < self._next_graph:
            return
        self._next_graph = t + int(GRAPH_S * 1e9)
        points = [(float(x), float(y)) for x, y in self.fleet.points()]
        scene = graph_scene(t, points, formation.edges)
        for sink in self._sinks:
            sink.add_scene(key(FLEET, VIEW_GRAPH), t, t_recv, scene)

    def on_contact(self, key: str, payload: bytes, t_recv: int) -> None:
        """The raw-sample callback of ``ddr/fleet/sim/contact`` (a malformed one is counted
        under ``rejected_contacts`` and dropped)."""
        try:
            msg = messages.decode(CONTACT, payload)
        except (messages.MessageError, ValueError):
            self.rejected_contacts += 1
            return
        self.fleet.add_contact(msg)

    @property
    def stream(self) -> Any:
        """The first robot's stream (the launcher's plots take the fleet's from :attr:`fleet`)."""
        return self.collectors[self.robots[0]].stream


def fleet_summary(
    fleet: FleetStream,
    per_robot: Mapping[str, Mapping[str, Any]],
    restarts: Mapping[str, int],
    common: Mapping[str, Any],
) -> dict[str, Any]:
    """The fleet's run summary: ``common`` (law, duration, ...), the :class:`FleetStream`'s
    figures, ``per_robot`` {id: e_rms, e_max, restarts, converged, links ...} from each robot's
    own summary, and the fleet's ``converged`` and ``reason``: no contact, and with a
    formation the formation reached (``formation_error_m.final`` within :data:`REACH_M`),
    without one every robot converged on its own reference (a robot's own verdict is then
    reported, not judged: in formation mode its reference is its share of the law's, which
    the formation error judges)."""
    out: dict[str, Any] = {**common, **fleet.summary()}
    rows: dict[str, Any] = {}
    reasons: list[str] = []
    converged = True
    for rid, s in per_robot.items():
        rows[rid] = {
            "e_rms": s.get("e_rms"),
            "e_max": s.get("e_max"),
            "restarts": restarts.get(rid, 0),
            "converged": s.get("converged"),
            "samples": s.get("samples"),
            "links": s.get("links", {}),
        }
        if s.get("converged") is False and fleet.formation is None:
            converged = False
            reasons.append(f"{rid}: {s.get('reason')}")
    if out["contacts"]:
        converged = False
        first = out["contact_log"][0]
        reasons.append(
            f"{out['contacts']} contact(s), the first {first['pair']} at {first['t']:.2f} s"
        )
    err = out["formation_error_m"]
    if fleet.formation is not None and (err is None or err["final"] > REACH_M):
        converged = False
        final = "no sample" if err is None else f"{err['final']:.3f} m"
        reasons.append(f"formation not reached: final error {final} > {REACH_M} m")
    out["per_robot"] = rows
    out["restarts"] = sum(restarts.values())
    out["converged"] = converged
    out["reason"] = "; ".join(reasons) if reasons else "every robot converged, no contact"
    return out
