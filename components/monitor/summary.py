"""The run summary of ``deploy/launch --summary FILE.json``, computed as the messages arrive.

:class:`RunStream` takes each message as the collector receives it and keeps only what the
figures need, in bounded memory; :func:`summarize` is the same over a list of messages.

Tracking error (``e_rms``, ``e_max``, metres): the distance between point p and the reference
``p_d`` over the second half of the run. The run is the span of the ``reference`` messages
(the controller's time base: tracking starts with the first reference); the second half starts
at its midpoint. Each position sample (``sim/truth`` ``p`` at its ``t`` when there is truth,
else the ``estimate`` ``p`` at its ``t_capture``, when the pose was true) is compared with
``p_d`` linearly interpolated at the same time between the reference messages around it;
samples outside the reference span are not used. ``samples`` is how many position samples
entered the error; ``tracked_s`` is the span of the reference in seconds (shorter than the run
when the controller stopped tracking). The definition is
:func:`components.core.metrics.tracking_error`, shared with the plots and the tests.

Latency (``latency_ms``): ``gateway/sent`` ``t - t_capture`` of every packet that carried a
command (``stopped`` false), in milliseconds; percentiles are numpy's linear interpolation.

Convergence (``converged``, ``reason``; :func:`convergence`): with a bound (the profile's
``converge_bound_m``) the loop is judged link by link, upstream first: camera datagrams reached
the vision bridge (its status counter ``received``; without its status, poses on
``vision/pose``), estimates were published, commands other than stop, wheel packets other than
stop left the gateway (else every command was rejected, or none arrived), the ESPino received
wheel packets (``firmware_sim``'s status counter ``espino.datagrams``), the robot moved
(``sim/truth`` moved more than :data:`MOVED_M` from where it started, when the reference asked
it to). The first silent link (nothing heard there nor downstream of it) is the reason, named
with the addresses from the status replies (the port the ESPino listens on, where the gateway
sends); the links after it are its consequences and are not named. Tracking (``e_max`` <= the
bound) is judged on its own. ``converged`` is false when a check failed; a check with nothing
to judge (no status, no ``sim/truth`` on the ``real`` profile, no position sample in the second
half) is skipped and ``reason`` says what was not checked. Without a bound the run is not
judged: ``converged`` is None. The counters are in ``links`` (:func:`links`).

Clocks (``clocks``; :func:`clock_offsets`, :func:`clock_report`): the figures above compare stamps
from different processes, which may run on hosts whose wall clocks disagree by seconds. With
the collector's receive times, the offset of each publisher's clock is estimated as the
minimum over its messages of ``receive time - t`` (the offset plus the fastest delivery; this
project's own method). When every offset is within :data:`CLOCK_TOLERANCE_MS` the clocks agree
and the stamps are used as they are; otherwise each stamp is moved onto the collector's clock
by its own clock's offset (``aligned`` true; ``t_capture`` and a reference's ``t`` are the
bridge's clock) and the figures come from the moved stamps. Without receive times the clocks
were not shown to agree, and ``clocks`` says so. A latency that still comes out negative is
not a measurement: ``latency_ms`` is then None and ``clocks.note`` says why.
"""

from __future__ import annotations

import logging
from array import array
from collections import Counter, deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from components.contract import CMD_WHEELS, ESTIMATE, GATEWAY_SENT, POSE, REFERENCE, TRUTH
from components.core import metrics

Message = tuple[str, Mapping[str, Any]]

log = logging.getLogger("ddr.summary")


#: The time at which each position source's ``p`` was true.
POSITION_TIME = {TRUTH: "t", ESTIMATE: "t_capture"}

#: Whose clock stamps each topic's ``t`` at publication (the clocks whose offsets are estimated).
CLOCK_OF = {
    TRUTH: "firmware_sim",
    POSE: "vision_bridge",
    ESTIMATE: "estimator",
    CMD_WHEELS: "controller",
    GATEWAY_SENT: "gateway",
}
_BRIDGE = CLOCK_OF[POSE]
#: The clock of every time field the figures use: ``t_capture`` is the bridge's, carried
#: unchanged, and a reference's ``t`` is a ``t_capture`` plus the prediction horizon.
STAMP_CLOCKS: dict[str, dict[str, str]] = {
    TRUTH: {"t": CLOCK_OF[TRUTH]},
    POSE: {"t": _BRIDGE, "t_capture": _BRIDGE},
    ESTIMATE: {"t": CLOCK_OF[ESTIMATE], "t_capture": _BRIDGE},
    CMD_WHEELS: {"t": CLOCK_OF[CMD_WHEELS], "t_capture": _BRIDGE},
    REFERENCE: {"t": _BRIDGE},
    GATEWAY_SENT: {"t": CLOCK_OF[GATEWAY_SENT], "t_capture": _BRIDGE},
}
#: Clocks whose estimated offsets are all within this (ms) agree (one host, or hosts in sync).
CLOCK_TOLERANCE_MS = 5.0


def clock_offsets(entries: Iterable[tuple[int, str, Mapping[str, Any]]]) -> dict[str, int]:
    """``{clock: ns}``: per publisher of :data:`CLOCK_OF`, the minimum over its messages of
    ``receive time - t`` (``entries`` are ``(t_receive_ns, topic, msg)``, as collected)."""
    stream = RunStream()
    for t_recv, topic, msg in entries:
        stream.add(t_recv, topic, msg)
    return stream.offsets()


def clock_report(
    offsets: Mapping[str, int] | None, clocks: Iterable[str] = ()
) -> tuple[dict[str, Any], dict[str, int] | None]:
    """The summary's ``clocks`` (module doc), and the offset (ns) to add to each clock's
    stamps: None when the stamps are used as they are.

    ``offsets`` is :func:`clock_offsets` of the run, or None without receive times;
    ``clocks`` are those whose stamps the run's messages carry (named when no message gave
    their offset).
    """
    tol = CLOCK_TOLERANCE_MS
    if offsets is None:
        note = "no receive times: the processes' clocks were not shown to agree"
        return {"agree": None, "aligned": False, "offsets_ms": {}, "note": note}, None
    ms = {name: round(v / 1e6, 3) for name, v in sorted(offsets.items())}
    report: dict[str, Any] = {"agree": True, "aligned": False, "offsets_ms": ms}
    if all(abs(v) <= tol for v in ms.values()):
        report["note"] = f"clocks agree within {tol:g} ms; stamps used as they are"
        return report, None
    missing = sorted(set(clocks) - set(ms))
    report.update(agree=False, aligned=True)
    report["note"] = (
        f"clocks disagree by more than {tol:g} ms: each stamp moved onto the collector's clock "
        "by its clock's estimated offset (min of receive time - t: the offset plus the fastest "
        "delivery)" + (f"; no message to estimate {', '.join(missing)}" if missing else "")
    )
    return report, dict(offsets)


def moved(stamps: np.ndarray, clock: str, shift: Mapping[str, int] | None) -> np.ndarray:
    """``stamps`` (ns) of ``clock`` moved by its offset in ``shift``; stamps of 0 (a stop the
    gateway or controller made itself) stay 0."""
    if not shift or clock not in shift:
        return stamps
    return np.where(stamps != 0, stamps + shift[clock], stamps)


def tracking_error(
    references: list[Mapping[str, Any]],
    positions: list[Mapping[str, Any]],
    time_field: str = "t",
) -> dict[str, Any]:
    """``{"samples", "e_rms", "e_max", "tracked_s"}`` of ``positions[i]["p"]`` vs the reference.

    The figures of :func:`components.core.metrics.tracking_error_of` over the second half of
    the reference span (the module doc); ``tracked_s`` is the span of the reference messages in
    seconds.

    Parameters
    ----------
    references : list of dict
        ``reference`` messages (``t`` ns, ``p_d`` [x, y] m).
    positions : list of dict
        Messages with a time (ns) and ``p`` [x, y] (m): ``sim/truth`` or ``estimate``.
    time_field : str
        The positions' time key: when their ``p`` was true (:data:`POSITION_TIME`: an
        estimate's ``t`` is when it was published, its ``t_capture`` when the pose was true).
    """
    return metrics.tracking_error_of(references, positions, time_field).figures()


def _percentiles(lat: np.ndarray) -> dict[str, float | None]:
    if lat.size == 0 or lat.min() < 0:
        return {"p50": None, "p99": None, "max": None}
    return {
        "p50": float(np.percentile(lat, 50)),
        "p99": float(np.percentile(lat, 99)),
        "max": float(lat.max()),
    }


def _carried_command(m: Mapping[str, Any]) -> bool:
    return not m.get("stopped", False) and m.get("t_capture", 0) > 0


def latency_ms(sent: Sequence[Mapping[str, Any]]) -> dict[str, float | None]:
    """``{"p50", "p99", "max"}`` of ``t - t_capture`` (ms) over packets that carried commands;
    all None when there is none, or when one is negative (stamps of clocks that disagree: not
    a measurement)."""
    lat = [(m["t"] - m["t_capture"]) / 1e6 for m in sent if _carried_command(m)]
    return _percentiles(np.array(lat, dtype=float))


def frames_from_status(status: Mapping[str, Any] | None) -> dict[str, int] | None:
    """Frame counts from the vision bridge's status reply (its counters), if it answered."""
    if not status or not isinstance(status.get("counters"), Mapping):
        return None
    c = status["counters"]
    return {
        "received": int(c.get("frames", c.get("received", 0))),
        "held": int(c.get("held", 0)),
        "rejected": int(c.get("rejected", 0)),
    }


#: Below this displacement (m) of ``sim/truth`` from its first sample the robot never moved.
MOVED_M = 0.01

#: Rows per chunk of a stored series (:class:`_Positions`).
CHUNK = 4096
#: A run set to last this long (s) or more folds the errors surely in its window as they come
#: (:class:`_Settled`; this project's choice: shorter runs keep every sample, and their
#: figures stay bit for bit those of the whole message list) ...
SETTLE_MIN_S = 600.0
#: ... interpolating each sample between the last this many references.
SETTLE_REFS = 256
#: A live stream forgets the positions before the window every this many samples ...
PRUNE_EVERY = 2 * CHUNK
#: ... less this margin (ns; this project's choice: what the clocks' estimated offsets may
#: still move by, and a reference arriving out of order)
PRUNE_MARGIN_NS = 10_000_000_000

#: The components whose status counters the loop's links are judged on (:func:`links`).
LINK_COMPONENTS = ("camera_sim", "vision_bridge", "estimator", "controller", "gateway",
                   "firmware_sim")  # fmt: skip


def ask_status(
    ask: Callable[[str], Mapping[str, Any] | None], components: Iterable[str]
) -> dict[str, Mapping[str, Any] | None]:
    """``{component: status}`` of the :data:`LINK_COMPONENTS` among ``components``, each from
    ``ask(component)`` (None when it does not answer, or the query fails)."""
    out: dict[str, Mapping[str, Any] | None] = {}
    wanted = set(components)
    for name in LINK_COMPONENTS:
        if name in wanted:
            try:
                out[name] = ask(name)
            except (ValueError, RuntimeError) as exc:  # a bus error: judged without it
                log.warning("no status from %s: %s", name, exc)
                out[name] = None
    return out


def _counters(status: Mapping[str, Any] | None) -> Mapping[str, Any] | None:
    if not status or not isinstance(status.get("counters"), Mapping):
        return None
    return status["counters"]


def links(status: Mapping[str, Mapping[str, Any] | None]) -> dict[str, Any]:
    """The summary's ``links``: what each wire link and each bus subscription carried, from
    the components' own status counters (``status``: component -> its status reply, None when
    it did not answer).

    ``camera``: datagrams the camera emulator sent (``tuio_sent + m_sent``) and the vision
    bridge received; ``wheels``: packets the gateway sent and the ESPino (``firmware_sim``)
    received; ``bus``: per component, the samples of each topic it received
    (``received.<topic>``), and ``started`` when (its ``now_ns()``) each component's current
    life began (a restarted component counts from there). A count is None when its
    component did not answer.
    """
    c = {name: _counters(status.get(name)) for name in LINK_COMPONENTS}
    cam = (status.get("camera_sim") or {}).get("camera")
    espino = (status.get("firmware_sim") or {}).get("espino")
    out: dict[str, Any] = {
        "camera": {
            "sent": (
                int(cam.get("tuio_sent", 0)) + int(cam.get("m_sent", 0))
                if isinstance(cam, Mapping)
                else None
            ),
            "received": None
            if c["vision_bridge"] is None
            else int(c["vision_bridge"].get("received", 0)),
        },
        "wheels": {
            "sent": None if c["gateway"] is None else int(c["gateway"].get("sent", 0)),
            "received": int(espino.get("datagrams", 0)) if isinstance(espino, Mapping) else None,
        },
        "bus": {
            name: {
                k.removeprefix("received."): int(v)
                for k, v in sorted(counters.items())
                if k.startswith("received.")
            }
            for name, counters in c.items()
            if counters is not None
        },
        "started": {
            name: st["started"]
            for name, st in status.items()
            if st is not None and isinstance(st.get("started"), int)
        },
    }
    return out


def _address(status: Mapping[str, Any] | None, *path: str) -> str | None:
    v: Any = status or {}
    for k in path:
        v = v.get(k) if isinstance(v, Mapping) else None
    return None if v is None else str(v)


def _chain(
    stream: RunStream,
    status: Mapping[str, Mapping[str, Any] | None],
    asked: float,
    moved_m: float | None,
) -> list[tuple[int | float | None, str, str]]:
    """The loop's links, upstream first: ``(traffic, passed, failed)``; traffic None: nothing
    to judge it on."""
    lk = links(status)
    n = stream.counts
    bridge = status.get("vision_bridge")
    cam_to = _address(status.get("camera_sim"), "config", "port")
    heard = lk["camera"]["received"]
    if heard is not None:
        udp = _address(bridge, "config", "udp_port")
        camera = (
            heard,
            f"{heard} camera datagrams reached the vision bridge",
            f"the vision bridge heard no camera datagram{f' on udp {udp}' if udp else ''}"
            + (f": the camera sends to port {cam_to}" if cam_to else ""),
        )
    else:
        camera = (
            n[POSE] or None,
            f"{n[POSE]} poses on {POSE}",
            f"no pose on {POSE}",
        )
    espino_heard = lk["wheels"]["received"]
    sends_to = _address(status.get("gateway"), "espino")
    port = _address(status.get("firmware_sim"), "udp_port")
    commands, sent, moving = stream.commands, n[GATEWAY_SENT], stream.sent_moving
    chain: list[tuple[int | float | None, str, str]] = [
        camera,
        (n[ESTIMATE], f"{n[ESTIMATE]} estimates", f"the estimator published no {ESTIMATE}"),
        (
            commands,
            f"{commands} commands other than stop",
            f"the controller sent no command other than stop on {CMD_WHEELS}",
        ),
        (
            moving,
            f"{moving} wheel packets other than stop left the gateway",
            f"every command was rejected by the gateway ({commands} commands on "
            f"{CMD_WHEELS}, only stop packets left it)"
            if commands and sent
            else "no wheel packet other than stop left the gateway "
            "(gateway -> ESPino link carried nothing)",
        ),
        (
            espino_heard,
            f"{espino_heard} wheel packets reached the ESPino",
            f"the ESPino heard no wheel packet{f' on udp {port}' if port else ''}"
            + (f": the gateway sends to {sends_to}" if sends_to else ""),
        ),
    ]
    if moved_m is not None and (moved_m > MOVED_M or asked > MOVED_M):
        chain.append(
            (
                moved_m if moved_m > MOVED_M else 0,
                f"the robot moved {moved_m:.2f} m ({TRUTH})",
                f"the robot never moved ({TRUTH})",
            )
        )
    return chain


def convergence(
    stream: RunStream,
    e_max: float | None,
    bound: float | None,
    status: Mapping[str, Mapping[str, Any] | None] | None = None,
) -> tuple[bool | None, str]:
    """``(converged, reason)`` of one run (the module doc): None without a bound.

    Parameters
    ----------
    stream : RunStream
        The run's messages, as collected.
    e_max : float or None
        The summary's ``e_max`` (m; None when no position sample entered it).
    bound : float or None
        The profile's ``converge_bound_m`` (m).
    status : dict, optional
        Component -> its status reply (None: it did not answer), :data:`LINK_COMPONENTS`.
    """
    if bound is None:
        return None, "not judged: the profile sets no converge_bound_m"
    failed: list[str] = []
    passed: list[str] = []
    skipped: list[str] = []
    asked, moved_m = stream.motion()
    chain = _chain(stream, status or {}, asked, moved_m)
    # The first silent link: no traffic there, and none downstream of it (traffic further
    # down proves the link carried something, whatever its own counter says).
    heard_below = False
    first_silent = None
    for i in range(len(chain) - 1, -1, -1):
        traffic = chain[i][0]
        if traffic:
            heard_below = True
        elif traffic is not None and not heard_below:
            first_silent = i
    for i, (traffic, ok, bad) in enumerate(chain):
        if i == first_silent:
            failed.append(bad)
            break
        if traffic:
            passed.append(ok)
    if moved_m is None:
        skipped.append(f"robot motion (no {TRUTH})")
    elif not (moved_m > MOVED_M or asked > MOVED_M):
        skipped.append("robot motion (the reference did not ask it to move)")
    if e_max is None:
        skipped.append("tracking (no position sample in the second half)")
    elif e_max > bound:
        failed.append(
            f"tracking diverged: e_max {e_max:.2f} m over the second half > bound {bound:.2f} m"
        )
    else:
        passed.append(f"e_max {e_max:.3f} m over the second half <= bound {bound:.2f} m")
    words = "; ".join(failed) if failed else "loop closed: " + ", ".join(passed)
    if skipped:
        words += "; not checked: " + ", ".join(skipped)
    return not failed, words


class _Positions:
    """Times (ns) and points (m) of one position source, in arrival order, 24 bytes each, in
    chunks of :data:`CHUNK` rows: a long run's store grows and forgets by whole chunks of one
    size, which the allocator reuses, so memory does not fragment (as copying one growing
    array did: about 35 MB more resident memory per simulated hour than the rows held)."""

    def __init__(self) -> None:
        self._t: list[np.ndarray] = []
        self._p: list[np.ndarray] = []
        self._fill = CHUNK  # rows used in the last chunk
        # the last chunk's memory, written item by item (a numpy item assignment costs more)
        self._tv: memoryview | None = None
        self._pv: memoryview | None = None

    def __len__(self) -> int:
        return max(0, (len(self._t) - 1) * CHUNK + self._fill)

    def add(self, t: int, p: Sequence[float]) -> None:
        if self._fill == CHUNK:
            self._t.append(np.empty(CHUNK, np.int64))
            self._p.append(np.empty((CHUNK, 2)))
            self._tv, self._pv = memoryview(self._t[-1]), memoryview(self._p[-1].reshape(-1))
            self._fill = 0
        k = self._fill
        self._tv[k] = t
        self._pv[2 * k] = float(p[0])
        self._pv[2 * k + 1] = float(p[1])
        self._fill = k + 1

    def times(self) -> np.ndarray:
        if not self._t:
            return np.zeros(0, np.int64)
        return np.concatenate([*self._t[:-1], self._t[-1][: self._fill]])

    def points(self) -> np.ndarray:
        if not self._p:
            return np.zeros((0, 2))
        return np.concatenate([*self._p[:-1], self._p[-1][: self._fill]])

    def drop_before(self, t_ns: int) -> np.ndarray:
        """Forget the whole chunks (but the last) whose samples are all before ``t_ns``;
        returns their points."""
        k = 0
        while k < len(self._t) - 1 and int(self._t[k].max()) < t_ns:
            k += 1
        gone = np.concatenate(self._p[:k]) if k else np.zeros((0, 2))
        del self._t[:k], self._p[:k]
        return gone


class _Settled:
    """The errors of the truth samples surely inside the window of a long run, folded into
    sums as their references arrive, so that the second half of an hour is not stored.

    A run of a set length ``expect`` (at least :data:`SETTLE_MIN_S`) ends its reference span
    within ``expect`` of its first reference ``t0``, so the window's start stays before
    ``t0 + expect / 2``: a sample after that plus :data:`PRUNE_MARGIN_NS` is in the window.
    Each such sample's error is computed as :func:`components.core.metrics.tracking_error`
    computes it (the reference interpolated in float on times from ``t0``, then ``hypot``),
    from the references around it, and only ``n``, the sum of squares and the maximum are
    kept. ``exact`` turns False if that could differ from the whole list's figures (a
    reference out of order, a sample older than the recent references, the clocks moved, the
    span longer than expected): the summary says so.
    """

    def __init__(self, t0: int, from_ns: int) -> None:
        self.t0 = t0
        self.from_ns = from_ns
        self.refs: deque[tuple[int, float, float]] = deque(maxlen=SETTLE_REFS)
        self.pending: list[tuple[int, float, float]] = []
        self.n = 0
        self.sq = 0.0
        self.max: float | None = None
        self.exact = True

    def reference(self, t: int, p: Sequence[float]) -> None:
        if self.refs and t < self.refs[-1][0]:
            self.exact = False
        self.refs.append((t, float(p[0]), float(p[1])))
        if self.pending and self.pending[0][0] <= t:
            self._fold(t)

    def _fold(self, t_ref: int) -> None:
        due = [q for q in self.pending if q[0] <= t_ref]
        self.pending = [q for q in self.pending if q[0] > t_ref]
        if due[0][0] < self.refs[0][0] or len(self.refs) < 2:
            self.exact = False  # older than the recent references: not interpolated here
        rt = (np.array([r[0] for r in self.refs], np.int64) - self.t0).astype(float)
        qt = (np.array([q[0] for q in due], np.int64) - self.t0).astype(float)
        ref_x = np.interp(qt, rt, [r[1] for r in self.refs])
        ref_y = np.interp(qt, rt, [r[2] for r in self.refs])
        e = np.hypot(np.array([q[1] for q in due]) - ref_x, np.array([q[2] for q in due]) - ref_y)
        self.n += e.size
        self.sq += float(np.sum(e**2))
        top = float(e.max())
        self.max = top if self.max is None else max(self.max, top)

    def figures(self, raw: metrics.TrackingMetrics) -> dict[str, Any]:
        """``raw``'s figures (the samples kept as they came) with the folded ones added."""
        out = raw.figures()
        if not self.n:
            return out
        n = raw.samples + self.n
        out["samples"] = n
        out["e_rms"] = float(np.sqrt((float(np.sum(raw.e**2)) + self.sq) / n))
        out["e_max"] = self.max if raw.e_max is None else max(raw.e_max, self.max)
        if raw.window_ns is not None and raw.window_ns[0] > self.from_ns:
            self.exact = False
        return out


class RunStream:
    """The summary's figures of a run, computed as its messages arrive, in bounded memory.

    :meth:`add` takes each message as collected; :meth:`summary` gives the summary dict. Kept
    per message: the counts, the clocks' offsets, and only the numbers the figures need (a
    reference's ``t`` and ``p_d``, a position's time and ``p``: 24 bytes; a latency: 8 bytes),
    in typed arrays instead of the messages; a live stream (with receive times) forgets the
    positions that can no longer enter the second half (:data:`PRUNE_EVERY`). The figures stay
    exact, bit for bit those of the whole list of messages (this project's choice), for about
    12 MB per simulated hour of the ``sim`` profile against the messages' 2 GB; a run set to
    last long (``expect_s``) stores no more after its first half.

    Parameters
    ----------
    use_truth : bool
        Measure the error on ``sim/truth`` when there is any (the estimates are then dropped
        at the first truth); else on ``estimate``.
    expect_s : float, optional
        How long the run is set to last (s). From :data:`SETTLE_MIN_S` on, a live stream
        folds the truth samples surely in the window into sums as they come
        (:class:`_Settled`), so that its memory stays flat after the first half; the
        figures then differ from the whole list's by rounding (the sum of squares in another
        order) and are otherwise the same.
    """

    def __init__(self, use_truth: bool = True, expect_s: float | None = None) -> None:
        self.use_truth = use_truth
        self._expect_ns = int(expect_s * 1e9) if expect_s and expect_s >= SETTLE_MIN_S else 0
        self._settled: _Settled | None = None
        self.counts: Counter[str] = Counter()
        self._lag: dict[str, int] = {}
        self.references = _Positions()
        self.positions = {TRUTH: _Positions(), ESTIMATE: _Positions()}
        self._start: tuple[float, float] | None = None  # the first truth's p
        self._moved = 0.0  # the farthest a forgotten truth sample was from it
        self.held = 0
        self.commands = 0
        self.sent_moving = 0
        self._latency = array("q")  # t - t_capture of each packet that carried a command

    def add(self, t_recv: int | None, topic: str, msg: Mapping[str, Any]) -> None:
        """One message of ``topic``; ``t_recv`` its receive time (ns), None if unknown."""
        self.counts[topic] += 1
        name = CLOCK_OF.get(topic)
        if t_recv is not None and name is not None:
            t = msg.get("t")
            if type(t) is int or (isinstance(t, int) and not isinstance(t, bool)):
                d = int(t_recv) - t
                lag = self._lag.get(name)
                if lag is None or d < lag:
                    self._lag[name] = d
        if topic == TRUTH:  # the most frequent first (the branches exclude each other)
            if self.counts[TRUTH] == 1:
                self._start = (msg["p"][0], msg["p"][1])
                if self.use_truth:
                    self.positions[ESTIMATE] = _Positions()  # truth is the source from now on
            self._position(TRUTH, msg["t"], msg["p"], t_recv is not None)
        elif topic == REFERENCE:
            self.references.add(msg["t"], msg["p_d"])
            if self._settled is not None:
                self._settled.reference(msg["t"], msg["p_d"])
            elif self._expect_ns and self.use_truth and t_recv is not None:
                t0 = msg["t"]
                self._settled = _Settled(t0, t0 + self._expect_ns // 2 + PRUNE_MARGIN_NS)
        elif topic == ESTIMATE:
            if not (self.use_truth and self.counts[TRUTH]):
                self._position(ESTIMATE, msg[POSITION_TIME[ESTIMATE]], msg["p"], t_recv is not None)
        elif topic == POSE:
            self.held += bool(msg.get("held"))
        elif topic == CMD_WHEELS:
            self.commands += not msg.get("stopped", False)
        elif topic == GATEWAY_SENT:
            self.sent_moving += not msg.get("stopped", False)
            if _carried_command(msg):
                self._latency.append(msg["t"] - msg["t_capture"])

    def _position(self, topic: str, t: int, p: Sequence[float], live: bool) -> None:
        settled = self._settled
        if topic == TRUTH and settled is not None and t > settled.from_ns and self._agree():
            settled.pending.append((t, float(p[0]), float(p[1])))
            if self._start is not None:
                far = float(np.hypot(p[0] - self._start[0], p[1] - self._start[1]))
                self._moved = max(self._moved, far)
            return
        pos = self.positions[topic]
        pos.add(t, p)
        if live and len(pos) % PRUNE_EVERY == 0:
            self._forget(topic)

    def _forget(self, topic: str) -> None:
        """Forget the positions that cannot enter the window: before the current midpoint of
        the reference span (it only moves later) less :data:`PRUNE_MARGIN_NS`, on the
        positions' clock by the current offsets (they move by less than the margin)."""
        if len(self.references) < 2:
            return
        ref = self.references.times()
        t0, t1 = int(ref.min()), int(ref.max())
        lo = t0 + (t1 - t0) // 2
        clock = STAMP_CLOCKS[topic][POSITION_TIME[topic]]
        shift = self._lag.get(clock, 0) - self._lag.get(_BRIDGE, 0)
        gone = self.positions[topic].drop_before(lo - shift - PRUNE_MARGIN_NS)
        if topic == TRUTH and gone.size and self._start is not None:
            self._moved = max(self._moved, float(np.hypot(*(gone - self._start).T).max()))

    def _agree(self) -> bool:
        """The clocks' offsets so far all within :data:`CLOCK_TOLERANCE_MS` (no shift)."""
        return all(abs(v) <= CLOCK_TOLERANCE_MS * 1e6 for v in self._lag.values())

    def offsets(self) -> dict[str, int]:
        """:func:`clock_offsets` of the messages so far (those with a receive time)."""
        return dict(self._lag)

    @property
    def source(self) -> str:
        """The topic the error is measured on."""
        return TRUTH if self.use_truth and self.counts[TRUTH] else ESTIMATE

    def tracking(
        self,
        shift: Mapping[str, int] | None = None,
        window: tuple[float, float] = metrics.SECOND_HALF,
    ) -> metrics.TrackingMetrics:
        """The tracking error (:func:`components.core.metrics.tracking_error`) of the source's
        positions, stamps moved by ``shift`` (:func:`clock_report`)."""
        source = self.source
        pos = self.positions[source]
        clock = STAMP_CLOCKS[source][POSITION_TIME[source]]
        return metrics.tracking_error(
            moved(self.references.times(), _BRIDGE, shift),
            self.references.points(),
            moved(pos.times(), clock, shift),
            pos.points(),
            window=window,
        )

    def motion(self) -> tuple[float, float | None]:
        """``(asked, moved)``: the farthest the reference and ``sim/truth`` went from the first
        truth (m); moved None without truth."""
        if self._start is None:
            return 0.0, None
        start = np.asarray(self._start)
        ref, truth = self.references.points(), self.positions[TRUTH].points()
        asked = float(np.hypot(*(ref - start).T).max()) if ref.size else 0.0
        kept = float(np.hypot(*(truth - start).T).max()) if truth.size else 0.0
        return asked, max(self._moved, kept)

    def latency_ms(self, shift: Mapping[str, int] | None = None) -> dict[str, float | None]:
        """:func:`latency_ms` of the run, stamps moved by ``shift``."""
        lat = np.frombuffer(self._latency, dtype=np.int64) if len(self._latency) else np.zeros(0)
        if shift and lat.size:
            lat = lat + shift.get(CLOCK_OF[GATEWAY_SENT], 0) - shift.get(_BRIDGE, 0)
        return _percentiles(lat / 1e6)

    def summary(
        self,
        *,
        law: str,
        trajectory: str,
        duration: float,
        restarts: int = 0,
        frames: Mapping[str, Any] | None = None,
        converge_bound_m: float | None = None,
        clock_offsets: Mapping[str, int] | None = None,
        status: Mapping[str, Mapping[str, Any] | None] | None = None,
    ) -> dict[str, Any]:
        """The summary dict (:func:`summarize`): ``clock_offsets`` are :meth:`offsets` (or
        another estimate; None: the clocks are not checked), ``status`` component -> its
        status reply, for the links (:func:`links`, :func:`convergence`)."""
        present = {c for t in self.counts for c in STAMP_CLOCKS.get(t, {}).values()}
        clocks, shift = clock_report(clock_offsets, present)
        raw = self.tracking(shift)
        settled = self._settled
        err = raw.figures() if settled is None else settled.figures(raw)
        if settled is not None and (shift is not None or not settled.exact):
            clocks["note"] += (
                "; the long run's figures folded as they came may differ from the whole "
                "message list's (a reference out of order, moved clocks or a longer span)"
            )
        converged, reason = convergence(self, err["e_max"], converge_bound_m, status)
        latency = self.latency_ms(shift)
        if latency["p50"] is None and len(self._latency):
            clocks["note"] += (
                "; a capture -> wheel latency came out negative: the clocks disagree and latency "
                "is not reported"
            )
        out = {
            "law": law,
            "trajectory": trajectory,
            "duration": float(duration),
            "samples": err["samples"],
            "e_rms": err["e_rms"],
            "e_max": err["e_max"],
            "error_source": self.source,
            "tracked_s": err["tracked_s"],
            "latency_ms": latency,
            "frames": dict(frames)
            if frames is not None
            else {"received": self.counts[POSE], "held": self.held, "rejected": None},
            "restarts": int(restarts),
            "messages": {t: n for t, n in sorted(self.counts.items())},
            "converged": converged,
            "reason": reason,
            "clocks": clocks,
        }
        if status is not None:
            out["links"] = links(status)
        return out


def summarize(
    messages: Iterable[Message],
    *,
    law: str,
    trajectory: str,
    duration: float,
    restarts: int = 0,
    frames: Mapping[str, Any] | None = None,
    use_truth: bool = True,
    converge_bound_m: float | None = None,
    clock_offsets: Mapping[str, int] | None = None,
    status: Mapping[str, Mapping[str, Any] | None] | None = None,
) -> dict[str, Any]:
    """The summary dict of one run's messages (:class:`RunStream`, which a live run feeds as
    they arrive).

    Parameters
    ----------
    messages : iterable of (topic, msg)
        Every message received during the run (topics as in DESIGN.md section 3).
    law, trajectory : str
        What the run tracked.
    duration : float
        Seconds the run lasted (after every process was ready).
    restarts : int
        Process restarts the launcher performed.
    frames : dict, optional
        ``{"received", "held", "rejected"}`` from the vision bridge's status; when None they
        are counted from ``vision/pose`` messages.
    use_truth : bool
        Measure the error on ``sim/truth`` when there is any (else on ``estimate``).
    converge_bound_m : float, optional
        Judge convergence with this bound on ``e_max`` (:func:`convergence`); None: not judged.
    clock_offsets : dict, optional
        The run's :func:`clock_offsets` (from the collector's receive times); None: the clocks
        are not checked (``clocks.agree`` None).
    status : dict, optional
        Component -> its status reply (:func:`links`); None: no ``links``, and the loop is
        judged on the messages alone.
    """
    stream = RunStream(use_truth=use_truth)
    for topic, msg in messages:
        stream.add(None, topic, msg)
    return stream.summary(
        law=law,
        trajectory=trajectory,
        duration=duration,
        restarts=restarts,
        frames=frames,
        converge_bound_m=converge_bound_m,
        clock_offsets=clock_offsets,
        status=status,
    )
