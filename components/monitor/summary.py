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
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from components.contract import ESTIMATE, GATEWAY_SENT, POSE, REFERENCE, TRUTH
from components.core import metrics

Message = tuple[str, Mapping[str, Any]]


#: The time at which each position source's ``p`` was true.
POSITION_TIME = {TRUTH: "t", ESTIMATE: "t_capture"}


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


def latency_ms(sent: list[Mapping[str, Any]]) -> dict[str, float | None]:
    """``{"p50", "p99", "max"}`` of ``t - t_capture`` (ms) over packets that carried commands."""
    lat = np.array(
        [
            (m["t"] - m["t_capture"]) / 1e6
            for m in sent
            if not m.get("stopped", False) and m.get("t_capture", 0) > 0
        ],
        dtype=float,
    )
    if lat.size == 0:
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


def summarize(
    messages: Iterable[Message],
    *,
    law: str,
    trajectory: str,
    duration: float,
    restarts: int = 0,
    frames: Mapping[str, Any] | None = None,
    use_truth: bool = True,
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
    """
    by_topic: dict[str, list[Mapping[str, Any]]] = {}
    for topic, msg in messages:
        by_topic.setdefault(topic, []).append(msg)
    truth = by_topic.get(TRUTH, [])
    source = TRUTH if use_truth and truth else ESTIMATE
    err = tracking_error(
        by_topic.get(REFERENCE, []), by_topic.get(source, []), POSITION_TIME[source]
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
        "latency_ms": latency_ms(by_topic.get(GATEWAY_SENT, [])),
        "frames": dict(frames) if frames is not None else frames_from_poses(by_topic.get(POSE, [])),
        "restarts": int(restarts),
        "messages": {t: len(v) for t, v in sorted(by_topic.items())},
    }
