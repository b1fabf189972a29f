"""The run summary of ``deploy/launch --summary FILE.json``: pure functions of the messages.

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
``converge_bound_m``) the run is judged link by link, upstream first: the gateway let a command
through (a ``gateway/sent`` packet other than stop: else every command was rejected, or none
arrived), the robot moved (``sim/truth`` moved more than :data:`MOVED_M` from where it started,
when the reference asked it to), and it tracked (``e_max`` <= the bound). ``converged`` is
false when any check failed, and ``reason`` names every failed check in that order; a check
with nothing to judge (no ``sim/truth`` on the ``real`` profile, no position sample in the
second half) is skipped and ``reason`` says what was not checked. Without a bound the run is
not judged: ``converged`` is None.

Clocks (``clocks``; :func:`clock_offsets`, :func:`align`): the figures above compare stamps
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

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from components.contract import CMD_WHEELS, ESTIMATE, GATEWAY_SENT, POSE, REFERENCE, TRUTH
from components.core import metrics

Message = tuple[str, Mapping[str, Any]]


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
    lag: dict[str, int] = {}
    for t_recv, topic, msg in entries:
        name = CLOCK_OF.get(topic)
        t = msg.get("t")
        if name is None or isinstance(t, bool) or not isinstance(t, int):
            continue
        d = int(t_recv) - t
        if name not in lag or d < lag[name]:
            lag[name] = d
    return lag


def align(
    messages: Iterable[Message], offsets: Mapping[str, int] | None
) -> tuple[list[Message], dict[str, Any]]:
    """The messages with their stamps on one clock, and the summary's ``clocks`` (module doc).

    ``offsets`` is :func:`clock_offsets` of the run, or None without receive times. Stamps of
    0 (a stop the gateway or controller made itself) stay 0.
    """
    msgs = list(messages)
    tol = CLOCK_TOLERANCE_MS
    if offsets is None:
        note = "no receive times: the processes' clocks were not shown to agree"
        return msgs, {"agree": None, "aligned": False, "offsets_ms": {}, "note": note}
    ms = {name: round(v / 1e6, 3) for name, v in sorted(offsets.items())}
    report: dict[str, Any] = {"agree": True, "aligned": False, "offsets_ms": ms}
    if all(abs(v) <= tol for v in ms.values()):
        report["note"] = f"clocks agree within {tol:g} ms; stamps used as they are"
        return msgs, report
    missing = sorted({c for t, _ in msgs for c in STAMP_CLOCKS.get(t, {}).values()} - set(ms))
    out: list[Message] = []
    for topic, msg in msgs:
        fields = STAMP_CLOCKS.get(topic)
        if fields:
            moved = dict(msg)
            for name, clock in fields.items():
                v = moved.get(name)
                if clock in offsets and isinstance(v, int) and not isinstance(v, bool) and v:
                    moved[name] = v + offsets[clock]
            msg = moved
        out.append((topic, msg))
    report.update(agree=False, aligned=True)
    report["note"] = (
        f"clocks disagree by more than {tol:g} ms: each stamp moved onto the collector's clock "
        "by its clock's estimated offset (min of receive time - t: the offset plus the fastest "
        "delivery)" + (f"; no message to estimate {', '.join(missing)}" if missing else "")
    )
    return out, report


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


def latency_ms(sent: Sequence[Mapping[str, Any]]) -> dict[str, float | None]:
    """``{"p50", "p99", "max"}`` of ``t - t_capture`` (ms) over packets that carried commands;
    all None when there is none, or when one is negative (stamps of clocks that disagree: not
    a measurement)."""
    lat = np.array(
        [
            (m["t"] - m["t_capture"]) / 1e6
            for m in sent
            if not m.get("stopped", False) and m.get("t_capture", 0) > 0
        ],
        dtype=float,
    )
    if lat.size == 0 or lat.min() < 0:
        return {"p50": None, "p99": None, "max": None}
    return {
        "p50": float(np.percentile(lat, 50)),
        "p99": float(np.percentile(lat, 99)),
        "max": float(lat.max()),
    }


def frames_from_poses(poses: list[Mapping[str, Any]]) -> dict[str, int | None]:
    """Frame counts seen on ``vision/pose`` (the bridge's rejections are not on the bus)."""
    return {
        "received": len(poses),
        "held": sum(1 for m in poses if m.get("held")),
        "rejected": None,
    }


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


def _moves(msgs: list[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    return [m for m in msgs if not m.get("stopped", False)]


def _farthest(points: Iterable[Any], origin: Any) -> float:
    p = np.asarray(list(points), dtype=float).reshape(-1, 2)
    return float(np.hypot(*(p - np.asarray(origin, dtype=float)).T).max()) if p.size else 0.0


def convergence(
    by_topic: Mapping[str, list[Mapping[str, Any]]],
    e_max: float | None,
    bound: float | None,
) -> tuple[bool | None, str]:
    """``(converged, reason)`` of one run (the module doc): None without a bound.

    Parameters
    ----------
    by_topic : dict
        The run's messages per topic.
    e_max : float or None
        The summary's ``e_max`` (m; None when no position sample entered it).
    bound : float or None
        The profile's ``converge_bound_m`` (m).
    """
    if bound is None:
        return None, "not judged: the profile sets no converge_bound_m"
    failed: list[str] = []
    passed: list[str] = []
    skipped: list[str] = []
    commands = _moves(by_topic.get(CMD_WHEELS, []))
    sent = by_topic.get(GATEWAY_SENT, [])
    moving = _moves(sent)
    if moving:
        passed.append(f"{len(moving)} wheel packets other than stop left the gateway")
    elif commands and sent:
        failed.append(
            f"every command was rejected by the gateway ({len(commands)} commands on "
            f"{CMD_WHEELS}, only stop packets left it)"
        )
    else:
        failed.append(
            "no wheel packet other than stop left the gateway "
            "(gateway -> ESPino link carried nothing)"
        )
    truth = by_topic.get(TRUTH, [])
    if not truth:
        skipped.append(f"robot motion (no {TRUTH})")
    else:
        start = truth[0]["p"]
        asked = _farthest((m["p_d"] for m in by_topic.get(REFERENCE, [])), start)
        moved = _farthest((m["p"] for m in truth), start)
        if moved > MOVED_M:
            passed.append(f"the robot moved {moved:.2f} m ({TRUTH})")
        elif asked > MOVED_M:
            failed.append(f"the robot never moved ({TRUTH})")
        else:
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
) -> dict[str, Any]:
    """The summary dict of one run.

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
    """
    msgs, clocks = align(messages, clock_offsets)
    by_topic: dict[str, list[Mapping[str, Any]]] = {}
    for topic, msg in msgs:
        by_topic.setdefault(topic, []).append(msg)
    truth = by_topic.get(TRUTH, [])
    source = TRUTH if use_truth and truth else ESTIMATE
    err = tracking_error(
        by_topic.get(REFERENCE, []), by_topic.get(source, []), POSITION_TIME[source]
    )
    converged, reason = convergence(by_topic, err["e_max"], converge_bound_m)
    sent = by_topic.get(GATEWAY_SENT, [])
    latency = latency_ms(sent)
    if latency["p50"] is None and any(
        not m.get("stopped", False) and m.get("t_capture", 0) > 0 for m in sent
    ):
        clocks["note"] += (
            "; a capture -> wheel latency came out negative: the clocks disagree and latency "
            "is not reported"
        )
    return {
        "law": law,
        "trajectory": trajectory,
        "duration": float(duration),
        "samples": err["samples"],
        "e_rms": err["e_rms"],
        "e_max": err["e_max"],
        "error_source": source,
        "tracked_s": err["tracked_s"],
        "latency_ms": latency,
        "frames": dict(frames) if frames is not None else frames_from_poses(by_topic.get(POSE, [])),
        "restarts": int(restarts),
        "messages": {t: len(v) for t, v in sorted(by_topic.items())},
        "converged": converged,
        "reason": reason,
        "clocks": clocks,
    }
