"""The tracking error: the one definition used by the run summary, the tests and the plots.

Pure functions (numpy only, no I/O, no bus).

Definition (the run summary's, :mod:`components.monitor.summary`): each position sample, point
p at the time ``t`` (ns) when it was true, is compared with the reference ``p_d`` linearly
interpolated at the same ``t`` between the reference samples around it; its error is the
distance ``|p - p_d(t)|`` (m). Samples outside the reference span are not used. Of the samples
inside, those in the *window* enter the figures: by default the second half of the reference
span (from its midpoint to its end, both included); ``window`` picks another fraction of the
span, and ``t_from`` / ``t_until`` further bound the window by absolute times
(``t_from <= t < t_until``). ``e_rms`` and ``e_max`` are the rms and the maximum of the errors
in the window; ``tracked_s`` is the span of the reference in seconds.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "SECOND_HALF",
    "WHOLE_SPAN",
    "TrackingMetrics",
    "tracking_error",
    "tracking_error_of",
]

#: The window of the run summary: the second half of the reference span.
SECOND_HALF = (0.5, 1.0)
#: The whole reference span.
WHOLE_SPAN = (0.0, 1.0)


@dataclass(frozen=True)
class TrackingMetrics:
    """The tracking error over a window: the per-sample series and its figures."""

    #: Times (ns, int64, ascending) of the position samples that entered the error.
    t: np.ndarray = field(repr=False)
    #: Their errors ``|p - p_d(t)|`` (m).
    e: np.ndarray = field(repr=False)
    #: Span of the reference in seconds (0 with fewer than two reference samples).
    tracked_s: float = 0.0
    #: The window actually used, ``(first, last)`` ns, both included; None without a reference.
    window_ns: tuple[int, int] | None = None

    @property
    def samples(self) -> int:
        return int(self.e.size)

    @property
    def e_rms(self) -> float | None:
        return float(np.sqrt(np.mean(self.e**2))) if self.e.size else None

    @property
    def e_max(self) -> float | None:
        return float(self.e.max()) if self.e.size else None

    def figures(self) -> dict[str, Any]:
        """``{"samples", "e_rms", "e_max", "tracked_s"}`` (None errors when no sample)."""
        return {
            "samples": self.samples,
            "e_rms": self.e_rms,
            "e_max": self.e_max,
            "tracked_s": self.tracked_s,
        }


def _times(t: Any) -> np.ndarray:
    a = np.asarray(t).reshape(-1)
    if a.dtype.kind == "f":
        a = np.rint(a)
    return a.astype(np.int64)


def _points(p: Any) -> np.ndarray:
    return np.asarray(p, dtype=float).reshape(-1, 2)


def _sorted(t: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if t.size != p.shape[0]:
        raise ValueError(f"{t.size} times for {p.shape[0]} points")
    order = np.argsort(t, kind="stable")
    return t[order], p[order]


def _fraction_of(span: int, f: float) -> int:
    """``floor(span * f)`` exactly (``span`` ns can exceed float precision when multiplied)."""
    num, den = float(f).as_integer_ratio()
    return span * num // den


def tracking_error(
    t_ref: Any,
    p_d: Any,
    t: Any,
    p: Any,
    *,
    window: tuple[float, float] = SECOND_HALF,
    t_from: int | None = None,
    t_until: int | None = None,
) -> TrackingMetrics:
    """The tracking error of positions ``p`` at times ``t`` against the reference (module doc).

    Parameters
    ----------
    t_ref, p_d : array-like, shapes (n,) and (n, 2)
        Reference times (ns) and positions ``p_d`` (m), in any order.
    t, p : array-like, shapes (m,) and (m, 2)
        Position samples: when each was true (ns) and point p (m), in any order.
    window : (float, float)
        Fractions ``(a, b)``, ``0 <= a <= b <= 1``, of the reference span: the samples with
        ``t0 + floor(a * span) <= t <= t0 + floor(b * span)`` are used (``t0`` the first
        reference time). Default :data:`SECOND_HALF`; :data:`WHOLE_SPAN` for all of it.
    t_from, t_until : int, optional
        Absolute bounds (ns) intersected with the window: ``t_from <= t < t_until``.
    """
    a, b = (float(w) for w in window)
    if not 0.0 <= a <= b <= 1.0:
        raise ValueError(f"window must be fractions 0 <= a <= b <= 1 of the span, got {window}")
    tr, pd = _sorted(_times(t_ref), _points(p_d))
    tp, pp = _sorted(_times(t), _points(p))
    none = np.zeros(0, dtype=np.int64), np.zeros(0)
    if tr.size < 2:
        return TrackingMetrics(*none)
    t0 = int(tr[0])
    span = int(tr[-1]) - t0
    tracked_s = span / 1e9
    lo, hi = t0 + _fraction_of(span, a), t0 + _fraction_of(span, b)
    if t_from is not None:
        lo = max(lo, int(t_from))
    if t_until is not None:
        hi = min(hi, int(t_until) - 1)
    use = (tp >= lo) & (tp <= hi)
    if not use.any():
        return TrackingMetrics(*none, tracked_s=tracked_s, window_ns=(lo, hi))
    # Interpolate in float on times relative to the first reference (ns since the epoch
    # exceed float64's integer precision).
    xr = (tr - t0).astype(float)
    xq = (tp[use] - t0).astype(float)
    ref = np.column_stack([np.interp(xq, xr, pd[:, i]) for i in range(2)])
    e = np.hypot(*(pp[use] - ref).T)
    return TrackingMetrics(tp[use], e, tracked_s=tracked_s, window_ns=(lo, hi))


def tracking_error_of(
    references: Sequence[Mapping[str, Any]],
    positions: Sequence[Mapping[str, Any]],
    time_field: str = "t",
    *,
    window: tuple[float, float] = SECOND_HALF,
    t_from: int | None = None,
    t_until: int | None = None,
) -> TrackingMetrics:
    """:func:`tracking_error` of messages (DESIGN.md section 3).

    Parameters
    ----------
    references : sequence of dict
        ``reference`` messages (``t`` ns, ``p_d`` [x, y] m).
    positions : sequence of dict
        Messages with a time (ns) and ``p`` [x, y] (m): ``sim/truth`` or ``estimate``.
    time_field : str
        The positions' time key, when their ``p`` was true: ``t`` for ``sim/truth``,
        ``t_capture`` for ``estimate`` (its ``t`` is when it was published).
    window, t_from, t_until
        As in :func:`tracking_error`.
    """
    return tracking_error(
        [m["t"] for m in references],
        [m["p_d"] for m in references],
        [m[time_field] for m in positions],
        [m["p"] for m in positions],
        window=window,
        t_from=t_from,
        t_until=t_until,
    )
