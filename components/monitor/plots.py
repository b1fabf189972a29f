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
at its ``t_capture``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from components.contract import CMD_WHEELS, ESTIMATE, GATEWAY_SENT, REFERENCE, TRUTH
from components.core import metrics
from components.monitor.summary import POSITION_TIME

Entry = tuple[int, str, dict[str, Any]]


def _series(entries: Sequence[Entry], topic: str) -> list[dict[str, Any]]:
    return sorted((m for _, t, m in entries if t == topic and "t" in m), key=lambda m: m["t"])


def _vec(msgs: list[dict[str, Any]], field: str) -> np.ndarray:
    return np.array(
        [m[field] if m.get(field) is not None else [np.nan, np.nan] for m in msgs], dtype=float
    ).reshape(-1, 2)


def make_plots(entries: Sequence[Entry], out_dir: str | Path) -> list[Path]:
    """Write the PNG files of the table above into ``out_dir``; return their paths.

    ``entries`` are ``(t_receive_ns, topic, msg)`` (a :class:`Collector` snapshot or a
    recording). Figures without data are skipped.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ref = _series(entries, REFERENCE)
    truth = _series(entries, TRUTH)
    est = _series(entries, ESTIMATE)
    cmd = _series(entries, CMD_WHEELS)
    sent = _series(entries, GATEWAY_SENT)
    everything = ref or truth or est or cmd or sent
    if not everything:
        return []
    t0 = (
        ref[0] if ref else min((s[0] for s in (truth, est, cmd, sent) if s), key=lambda m: m["t"])
    )["t"]

    def ts(msgs: list[dict[str, Any]]) -> np.ndarray:
        return (np.array([m["t"] for m in msgs], dtype=np.int64) - t0) / 1e9

    written: list[Path] = []

    def save(fig: Any, name: str) -> None:
        fig.tight_layout()
        path = out / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    # fig. 3.30: XY plane
    fig, ax = plt.subplots(figsize=(6, 6))
    if ref:
        pd = _vec(ref, "p_d")
        ax.plot(pd[:, 0], pd[:, 1], "k--", lw=1, label="reference $p_d$")
    if truth:
        p = _vec(truth, "p")
        ax.plot(p[:, 0], p[:, 1], "C0", lw=1.2, label="truth $p$")
    if est:
        p = _vec(est, "p")
        ax.plot(p[:, 0], p[:, 1], "C1", lw=0.8, alpha=0.8, label="estimate $p$")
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
        if ref:
            ax.plot(ts(ref), _vec(ref, "p_d")[:, i], "k--", lw=1, label=f"${name}_d$")
        if truth:
            ax.plot(ts(truth), _vec(truth, "p")[:, i], "C0", lw=1, label=f"{name} truth")
        if est:
            ax.plot(ts(est), _vec(est, "p")[:, i], "C1", lw=0.8, label=f"{name} estimate")
        ax.set_ylabel(f"{name} [m]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title("Tracking: controlled outputs (point p)")
    save(fig, "outputs.png")

    # fig. 3.32: theta
    if truth or est:
        fig, ax = plt.subplots(figsize=(8, 3.5))
        if truth:
            ax.plot(ts(truth), [m["theta"] for m in truth], "C0", lw=1, label="theta truth")
        if est:
            ax.plot(ts(est), [m["theta"] for m in est], "C1", lw=0.8, label="theta estimate")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("theta [rad]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        ax.set_title("Tracking: measured output theta")
        save(fig, "theta.png")

    # fig. 3.34 / 3.35: errors. The position error is the run summary's (same source, same
    # definition: components.core.metrics); the converged figure is its window.
    source, positions = ("truth", truth) if truth else (ESTIMATE, est)
    time_field = POSITION_TIME[TRUTH if truth else ESTIMATE]
    positions = [m for m in positions if m.get(time_field) is not None and m.get("p") is not None]
    references = [m for m in ref if m.get("p_d") is not None]

    def errors(name: str, window: tuple[float, float]) -> None:
        fig, ax = plt.subplots(figsize=(8, 3.5))
        drew = False
        err = metrics.tracking_error_of(references, positions, time_field, window=window)
        if cmd:
            t_ns = np.array([m["t"] for m in cmd], dtype=np.int64)
            keep = np.ones(t_ns.size, dtype=bool)
            if window != metrics.WHOLE_SPAN and err.window_ns is not None:
                keep = (t_ns >= err.window_ns[0]) & (t_ns <= err.window_ns[1])
            t = ts(cmd)
            e1 = _vec(cmd, "e1")
            ax.plot(t[keep], 1000 * e1[keep, 0], "C2", lw=0.8, label="$e_{1,x}$ (controller)")
            ax.plot(t[keep], 1000 * e1[keep, 1], "C3", lw=0.8, label="$e_{1,y}$ (controller)")
            drew = True
        if err.samples:
            ax.plot((err.t - t0) / 1e9, 1000 * err.e, "C0", lw=1, label=f"$|p - p_d|$ ({source})")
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
    if ref:
        errors("errors_converged.png", metrics.SECOND_HALF)

    # fig. 3.36: wheel commands
    if cmd or sent:
        fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
        if cmd:
            unit = "V" if cmd[-1].get("kind") == "voltage" else "rad/s"
            t = ts(cmd)
            axes[0].plot(t, [m["right"] for m in cmd], "C0", lw=0.8, label="right")
            axes[0].plot(t, [m["left"] for m in cmd], "C1", lw=0.8, label="left")
            axes[0].set_ylabel(f"command [{unit}]")
            axes[0].legend(loc="upper right", fontsize=8)
        if sent:
            t = ts(sent)
            b = np.array([m["bytes"] for m in sent], dtype=float).reshape(-1, 2)
            axes[1].plot(t, b[:, 0], "C0", lw=0.8, label="motor 1 (right)")
            axes[1].plot(t, b[:, 1], "C1", lw=0.8, label="motor 2 (left)")
            axes[1].axhline(128, color="k", lw=0.5)
            axes[1].set_ylabel("MD25 byte")
            axes[1].legend(loc="upper right", fontsize=8)
        for ax in axes:
            ax.grid(True, alpha=0.3)
        axes[-1].set_xlabel("t [s]")
        axes[0].set_title("Tracking: control signals, wheels")
        save(fig, "wheels.png")
    return written
