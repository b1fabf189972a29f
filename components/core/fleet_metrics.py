"""Fleet figures, per sample and over a run: edge errors and the distance between bodies.

Pure, streaming: :class:`FleetMetrics` takes one sample at a time (O(N^2) per sample: every
edge, every pair) and keeps three floats per sample, never the positions.

* edge error of edge (i, j): |(p_i - p_j) - (c_i - c_j)| [m], point p against the offsets;
* ``formation_error_m``: ``final``, the max over edges and over the last ``final_s`` (5 s) of
  the run; ``rms``, the rms over edges and samples of the run's second half;
* ``reach_time_s``: the time, from the first sample, after which the max edge error stays
  within ``reach_m`` (1 cm) to the end (None when the last sample is outside);
* ``min_distance_m``: the min over pairs and samples of the distance between points a
  (the bodies' centres), and when and between whom.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from components.core.formation import Formation

__all__ = ["FleetMetrics", "edge_errors", "fleet_figures_of", "min_pair_distance"]


def edge_errors(p, formation: Formation) -> np.ndarray:
    """|(p_i - p_j) - (c_i - c_j)| of every edge, in the formation's edge order [m]."""
    if not formation.edges:
        return np.zeros(0)
    p = np.asarray(p, dtype=float)
    c = np.asarray(formation.offsets, dtype=float)
    i, j = np.asarray(formation.edges).T
    d = (p[i] - p[j]) - (c[i] - c[j])
    return np.hypot(d[:, 0], d[:, 1])


def min_pair_distance(a) -> tuple[float, int, int]:
    """The smallest distance between two points a [m] and the pair (i < j); (inf, -1, -1)
    for fewer than two robots."""
    a = np.asarray(a, dtype=float)
    if len(a) < 2:
        return math.inf, -1, -1
    diff = a[:, None, :] - a[None, :, :]
    dist = np.hypot(diff[..., 0], diff[..., 1])
    iu = np.triu_indices(len(a), 1)
    k = int(np.argmin(dist[iu]))
    return float(dist[iu][k]), int(iu[0][k]), int(iu[1][k])


@dataclass
class FleetMetrics:
    """The run's fleet figures from samples (module doc); ``add`` each, ``figures`` at the end."""

    formation: Formation
    final_s: float = 5.0
    reach_m: float = 0.01
    _t: list[float] = field(default_factory=list, repr=False)
    _max: list[float] = field(default_factory=list, repr=False)
    _ms: list[float] = field(default_factory=list, repr=False)
    min_distance: float = math.inf
    min_pair: tuple[int, int] = (-1, -1)
    min_time: float | None = None

    def add(self, t: float, p, a) -> tuple[float, float]:
        """One sample at time t [s]: points p and a, shape (n, 2). Returns (max edge error,
        min distance between points a) of the sample."""
        e = edge_errors(p, self.formation)
        emax = float(e.max()) if e.size else 0.0
        self._t.append(float(t))
        self._max.append(emax)
        self._ms.append(float(np.mean(e**2)) if e.size else 0.0)
        dist, i, j = min_pair_distance(a)
        if dist < self.min_distance:
            self.min_distance, self.min_pair, self.min_time = dist, (i, j), float(t)
        return emax, dist

    def figures(self) -> dict:
        """``formation_error_m`` {final, rms}, ``reach_time_s``, ``min_distance_m``,
        ``min_pair``, ``min_time_s`` (None where no sample says)."""
        if not self._t:
            return {
                "formation_error_m": {"final": None, "rms": None},
                "reach_time_s": None,
                "min_distance_m": None,
                "min_pair": None,
                "min_time_s": None,
            }
        t, emax, ms = np.asarray(self._t), np.asarray(self._max), np.asarray(self._ms)
        t0, t1 = t[0], t[-1]
        final = float(emax[t >= t1 - self.final_s].max())
        rms = float(math.sqrt(ms[t >= t0 + 0.5 * (t1 - t0)].mean()))
        outside = np.flatnonzero(emax > self.reach_m)
        if outside.size == 0:
            reach = 0.0
        elif outside[-1] == len(t) - 1:
            reach = None
        else:
            reach = float(t[outside[-1] + 1] - t0)
        return {
            "formation_error_m": {"final": final, "rms": rms},
            "reach_time_s": reach,
            "min_distance_m": None if math.isinf(self.min_distance) else self.min_distance,
            "min_pair": None if self.min_pair[0] < 0 else list(self.min_pair),
            "min_time_s": self.min_time,
        }


def fleet_figures_of(
    truths: Mapping[int, Sequence[Mapping[str, Any]]],
    formation: Formation,
    period_ns: int = 40_000_000,
    **options: Any,
) -> dict:
    """:class:`FleetMetrics` figures of a run's ``sim/truth`` messages, per robot index.

    The robots' samples are taken together on a grid of ``period_ns`` (default 40 ms) from
    the latest first sample to the earliest last one, each robot at its last sample at or
    before the grid time (``t`` ns, ``x``/``y`` point a, ``p`` point p). ``options`` go to
    :class:`FleetMetrics` (``final_s``, ``reach_m``). Times in the figures are seconds from
    the grid's start.
    """
    if sorted(truths) != list(range(formation.n)):
        raise ValueError(f"need sim/truth of robots 0..{formation.n - 1}, got {sorted(truths)}")
    series = []
    for i in range(formation.n):
        msgs = sorted(truths[i], key=lambda m: m["t"])
        if not msgs:
            return FleetMetrics(formation, **options).figures()
        t = np.array([int(m["t"]) for m in msgs], dtype=np.int64)
        series.append((t, msgs))
    start = max(int(t[0]) for t, _ in series)
    end = min(int(t[-1]) for t, _ in series)
    metrics = FleetMetrics(formation, **options)
    for now in range(start, end + 1, period_ns):
        p = np.empty((formation.n, 2))
        a = np.empty((formation.n, 2))
        for i, (t, msgs) in enumerate(series):
            m = msgs[int(np.searchsorted(t, now, side="right")) - 1]
            p[i] = m["p"]
            a[i] = (m["x"], m["y"])
        metrics.add((now - start) / 1e9, p, a)
    return metrics.figures()
