"""Plots of one run (matplotlib, Agg, PNG), after the thesis's figures 3.30-3.36.

========================  ======================================================  ===========
file                      content                                                 thesis
========================  ======================================================  ===========
``xy.png``                point p in the XY plane: reference, truth, estimate     fig. 3.30
``outputs.png``           x(t), y(t) of point p against the reference             fig. 3.31
``theta.png``             theta(t): truth and estimate (measured output)          fig. 3.32
``errors.png``            e1 = p - p_d (controller) and the error |p - p_d|        fig. 3.34
``errors_converged.png``  the same over the summary's window (second half)        fig. 3.35
``wheels.png``            wheel commands (rad/s or V) and the MD25 bytes sent     fig. 3.36
========================  ======================================================  ===========

Time is seconds since the first ``reference`` message (tracking start), or since the first
message when there is no reference. The error |p - p_d| is the run summary's, per sample
(:func:`components.core.metrics.tracking_error`): truth when there is any, else the estimate
at its ``t_capture``. The figures are made from what was kept while the messages arrived
(:class:`PlotSeries`): a run longer than :data:`PLOT_POINTS` samples of a topic is drawn from
an evenly spread subset of them, so an hour costs the memory of a minute.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from components.contract import CMD_WHEELS, ESTIMATE, GATEWAY_SENT, REFERENCE, TRUTH
from components.core import metrics
from components.monitor.summary import CLOCK_OF, POSITION_TIME, STAMP_CLOCKS, RunStream, moved

Entry = tuple[int, str, dict[str, Any]]

#: The most points a plotted series keeps: a longer run is downsampled (this project's choice;
#: a figure 8 inches wide at 110 dpi has under 900 pixels across).
PLOT_POINTS = 4000

_NAN = float("nan")


def _pair(v: Any) -> tuple[float, float]:
    return (_NAN, _NAN) if v is None else (float(v[0]), float(v[1]))


_ESTIMATE_TRUE = ESTIMATE + "@" + POSITION_TIME[ESTIMATE]

#: What the figures draw of each topic's messages: a row of floats, ``t`` first.
_ROWS: dict[str, Callable[[Mapping[str, Any]], tuple[float, ...]]] = {
    REFERENCE: lambda m: (m["t"], *_pair(m.get("p_d"))),
    TRUTH: lambda m: (m["t"], *_pair(m.get("p")), m.get("theta", _NAN)),
    ESTIMATE: lambda m: (m["t"], *_pair(m.get("p")), m.get("theta", _NAN)),
    # the estimate at the time its pose was true, for the error without truth
    _ESTIMATE_TRUE: lambda m: (m[POSITION_TIME[ESTIMATE]], *_pair(m.get("p"))),
    CMD_WHEELS: lambda m: (m["t"], *_pair(m.get("e1")), m["right"], m["left"]),
    GATEWAY_SENT: lambda m: (m["t"], *_pair(m.get("bytes"))),
}


class Decimated:
    """Every ``stride``-th row of a stream, ``stride`` doubling whenever ``limit`` rows are
    kept: fewer than ``limit`` rows, spread evenly over the stream so far, in constant memory
    (this project's choice). A stream shorter than ``limit`` is kept whole."""

    def __init__(self, limit: int = PLOT_POINTS) -> None:
        self.limit = limit
        self.rows: list[tuple[float, ...]] = []
        self.stride = 1
        self.n = 0

    def add(self, row: tuple[float, ...]) -> None:
        if self.n % self.stride == 0:
            self.rows.append(row)
            if len(self.rows) >= self.limit:
                del self.rows[1::2]
                self.stride *= 2
        self.n += 1


class PlotSeries:
    """What the figures draw, collected as the messages arrive: per topic a
    :class:`Decimated` series of the fields drawn (``t`` as int nanoseconds)."""

    def __init__(self, limit: int = PLOT_POINTS) -> None:
        self.series = {topic: Decimated(limit) for topic in _ROWS}  # ESTIMATE feeds two
        self.kind = "velocity"  # of the last wheel command

    def add(self, topic: str, msg: Mapping[str, Any]) -> None:
        row = _ROWS.get(topic)
        if row is None or "t" not in msg:
            return
        self.series[topic].add(row(msg))
        if topic == CMD_WHEELS:
            self.kind = msg.get("kind", self.kind)
        elif topic == ESTIMATE and msg.get(POSITION_TIME[ESTIMATE]) is not None:
            self.series[_ESTIMATE_TRUE].add(_ROWS[_ESTIMATE_TRUE](msg))

    def arrays(
        self, shift: Mapping[str, int] | None = None
    ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Per topic with rows: its times (int64 ns, ascending, moved by ``shift``:
        :func:`components.monitor.summary.clock_report`) and the other fields (float rows)."""
        out = {}
        for topic, d in self.series.items():
            if not d.rows:
                continue
            t = moved(np.array([r[0] for r in d.rows], dtype=np.int64), _t_clock(topic), shift)
            values = np.array([r[1:] for r in d.rows], dtype=float)
            order = np.argsort(t, kind="stable")
            out[topic] = (t[order], values[order])
        return out


def _t_clock(topic: str) -> str:
    if topic == _ESTIMATE_TRUE:
        return STAMP_CLOCKS[ESTIMATE][POSITION_TIME[ESTIMATE]]
    return STAMP_CLOCKS[topic]["t"] if topic in STAMP_CLOCKS else CLOCK_OF.get(topic, "")


def make_plots(entries: Iterable[Entry], out_dir: str | Path) -> list[Path]:
    """Write the PNG files of the table above into ``out_dir``; return their paths.

    ``entries`` are ``(t_receive_ns, topic, msg)`` (collected, or read from a recording), read
    once. Figures without data are skipped.
    """
    series, stream = PlotSeries(), RunStream()
    for t_recv, topic, msg in entries:
        series.add(topic, msg)
        stream.add(t_recv, topic, msg)
    return plot_run(series, stream, out_dir)


def plot_run(
    series: PlotSeries,
    stream: RunStream,
    out_dir: str | Path,
    shift: Mapping[str, int] | None = None,
) -> list[Path]:
    """The figures of one run: ``series`` drawn as they are, the error ``|p - p_d|`` of the
    positions in ``series`` against every reference of ``stream`` (the summary's definition,
    exact at each sample drawn); stamps moved by ``shift``
    (:func:`components.monitor.summary.clock_report`). Returns the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    data = series.arrays(shift)
    if not data:
        return []
    empty = (np.zeros(0, dtype=np.int64), np.zeros((0, 4)))
    ref, truth, est, cmd, sent = (
        data.get(topic, empty) for topic in (REFERENCE, TRUTH, ESTIMATE, CMD_WHEELS, GATEWAY_SENT)
    )
    t0 = int(ref[0][0]) if ref[0].size else min(int(t[0]) for t, _ in data.values())

    def ts(t_ns: np.ndarray) -> np.ndarray:
        return (t_ns - t0) / 1e9

    written: list[Path] = []

    def save(fig: Any, name: str) -> None:
        fig.tight_layout()
        path = out / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    # fig. 3.30: XY plane
    fig, ax = plt.subplots(figsize=(6, 6))
    if ref[0].size:
        ax.plot(ref[1][:, 0], ref[1][:, 1], "k--", lw=1, label="reference $p_d$")
    if truth[0].size:
        ax.plot(truth[1][:, 0], truth[1][:, 1], "C0", lw=1.2, label="truth $p$")
    if est[0].size:
        ax.plot(est[1][:, 0], est[1][:, 1], "C1", lw=0.8, alpha=0.8, label="estimate $p$")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    ax.set_title("Tracking: XY plane")
    save(fig, "xy.png")

    # fig. 3.31: controlled outputs x(t), y(t)
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for i, name in enumerate(("x", "y")):
        ax = axes[i]
        if ref[0].size:
            ax.plot(ts(ref[0]), ref[1][:, i], "k--", lw=1, label=f"${name}_d$")
        if truth[0].size:
            ax.plot(ts(truth[0]), truth[1][:, i], "C0", lw=1, label=f"{name} truth")
        if est[0].size:
            ax.plot(ts(est[0]), est[1][:, i], "C1", lw=0.8, label=f"{name} estimate")
        ax.set_ylabel(f"{name} [m]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title("Tracking: controlled outputs (point p)")
    save(fig, "outputs.png")

    # fig. 3.32: theta
    if truth[0].size or est[0].size:
        fig, ax = plt.subplots(figsize=(8, 3.5))
        if truth[0].size:
            ax.plot(ts(truth[0]), truth[1][:, 2], "C0", lw=1, label="theta truth")
        if est[0].size:
            ax.plot(ts(est[0]), est[1][:, 2], "C1", lw=0.8, label="theta estimate")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("theta [rad]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        ax.set_title("Tracking: measured output theta")
        save(fig, "theta.png")

    # fig. 3.34 / 3.35: errors. The position error is the run summary's (same source, same
    # definition, every sample: components.core.metrics); the converged figure is its window.
    source, (pos_t, pos_v) = (
        ("truth", truth) if truth[0].size else (ESTIMATE, data.get(_ESTIMATE_TRUE, empty))
    )
    ref_t = moved(stream.references.times(), STAMP_CLOCKS[REFERENCE]["t"], shift)
    ref_p = stream.references.points()

    def errors(name: str, window: tuple[float, float]) -> None:
        fig, ax = plt.subplots(figsize=(8, 3.5))
        drew = False
        err = metrics.tracking_error(ref_t, ref_p, pos_t, pos_v[:, :2], window=window)
        if cmd[0].size:
            keep = np.ones(cmd[0].size, dtype=bool)
            if window != metrics.WHOLE_SPAN and err.window_ns is not None:
                keep = (cmd[0] >= err.window_ns[0]) & (cmd[0] <= err.window_ns[1])
            t, e1 = ts(cmd[0][keep]), 1000 * cmd[1][keep]
            ax.plot(t, e1[:, 0], "C2", lw=0.8, label="$e_{1,x}$ (controller)")
            ax.plot(t, e1[:, 1], "C3", lw=0.8, label="$e_{1,y}$ (controller)")
            drew = True
        if err.samples:
            ax.plot(ts(err.t), 1000 * err.e, "C0", lw=1, label=f"$|p - p_d|$ ({source})")
            drew = True
        if not drew:
            plt.close(fig)
            return
        ax.set_xlabel("t [s]")
        ax.set_ylabel("error [mm]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        converged = window != metrics.WHOLE_SPAN
        ax.set_title("Tracking: error signals" + (" (after convergence)" if converged else ""))
        save(fig, name)

    errors("errors.png", metrics.WHOLE_SPAN)
    if ref[0].size:
        errors("errors_converged.png", metrics.SECOND_HALF)

    # fig. 3.36: wheel commands
    if cmd[0].size or sent[0].size:
        fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
        if cmd[0].size:
            unit = "V" if series.kind == "voltage" else "rad/s"
            axes[0].plot(ts(cmd[0]), cmd[1][:, 2], "C0", lw=0.8, label="right")
            axes[0].plot(ts(cmd[0]), cmd[1][:, 3], "C1", lw=0.8, label="left")
            axes[0].set_ylabel(f"command [{unit}]")
            axes[0].legend(loc="upper right", fontsize=8)
        if sent[0].size:
            axes[1].plot(ts(sent[0]), sent[1][:, 0], "C0", lw=0.8, label="motor 1 (right)")
            axes[1].plot(ts(sent[0]), sent[1][:, 1], "C1", lw=0.8, label="motor 2 (left)")
            axes[1].axhline(128, color="k", lw=0.5)
            axes[1].set_ylabel("MD25 byte")
            axes[1].legend(loc="upper right", fontsize=8)
        for ax in axes:
            ax.grid(True, alpha=0.3)
        axes[-1].set_xlabel("t [s]")
        axes[0].set_title("Tracking: control signals, wheels")
        save(fig, "wheels.png")
    return written
