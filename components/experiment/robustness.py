"""The robustness study: each law on emulated robots its model does not know.

Every sample draws one emulated robot and camera (:data:`RANGES`, uniform draws, seeded by
``--seed`` and the sample's index) and each law tracks the thesis circle on it with the
``sim`` profile on the simulated clock (the profile's own live tuning, the controller's model
unchanged: r = 0.05 m, d = 0.275 m, the bridge taking 30 ms of camera latency off). The same
sample is the same robot for every law, so the laws are compared on the same robots. A run's
e_max and e_rms are the summary's (``sim/truth``, second half of the run); a run whose summary
is not converged (e_max above the profile's bound, the loop not closed), whose error is not
finite or that fails is counted as not converged, with its reason.

The ranges and their reasons are this project's choices (the thesis reports no spread of its
robot's parameters).
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from components.experiment.emulated import quiet, with_args
from components.experiment.pool import run_jobs

__all__ = [
    "DEFAULT_LAWS",
    "DURATION_S",
    "RANGES",
    "draw",
    "figures",
    "format_sensitivity",
    "run_sample",
    "sensitivity",
    "study",
    "summarize_runs",
]

DEFAULT_LAWS = ("sta", "lin", "cta")
#: Simulated seconds of a run (``--duration``; the judged window is the second half).
DURATION_S = 12.0

#: name -> (low, high, unit, reason). Multipliers apply to the emulator's nominal values
#: (firmware_sim/config.py: r 0.05 m, d 0.275 m from the thesis's table A.1; the EMG30's
#: datasheet fit; mass 2.5 kg and yaw inertia 0.03 kg m^2, estimates).
RANGES: dict[str, tuple[float, float, str, str]] = {
    "wheel_radius": (
        0.95,
        1.05,
        "x 0.05 m",
        "tyre wear and inflation, and the thesis's table A.1 giving r to 5 mm",
    ),
    "track_width": (
        0.95,
        1.05,
        "x 0.275 m",
        "the contact points' spread across the tyre width (25 mm on a 275 mm track)",
    ),
    "motor_constants": (
        0.8,
        1.2,
        "x Ke, Kt (per motor) and R",
        "the EMG30 datasheet's own constants disagree by 6 %; unit-to-unit spread and "
        "winding temperature",
    ),
    "mass_inertia": (
        0.5,
        1.5,
        "x 2.5 kg, x 0.03 kg m^2 (each)",
        "both are estimates (the thesis does not give them), and a payload changes them",
    ),
    "md25_accel": (
        1,
        10,
        "MD25 register 13, integer",
        "the MD25 documentation's whole range; the thesis does not state the value it used",
    ),
    "camera_latency": (
        0.020,
        0.080,
        "s",
        "reacTIVision's processing and the USB camera's exposure vary with the scene and "
        "the host; the bridge keeps compensating 30 ms",
    ),
    "camera_fps": (
        15.0,
        60.0,
        "frames/s",
        "the LifeCam Studio's modes under reacTIVision; the thesis states no frame rate",
    ),
    "load_torque": (
        -0.05,
        0.05,
        "N m per wheel (robot sense)",
        "a matched disturbance: a slope of up to about 5 degrees, or a dragging caster; a "
        "third of the EMG30's rated 0.147 N m",
    ),
    "slip": (
        0.0,
        0.1,
        "ratio per wheel",
        "a matched disturbance: ground speed (1 - s) r w on a dusty or smooth floor",
    ),
}

#: The emulator's nominal values the multipliers scale (firmware_sim.config defaults).
NOMINAL = {"r": 0.05, "d": 0.275, "R": 4.8, "mass": 2.5, "inertia": 0.03}


def draw(seed: int, index: int) -> dict:
    """The emulated robot and camera of sample ``index`` (deterministic in seed, index)."""
    rng = np.random.default_rng([seed, index])

    def u(name: str, size: int | None = None):
        lo, hi = RANGES[name][:2]
        return rng.uniform(lo, hi, size)

    mass_scale, inertia_scale = u("mass_inertia", 2)
    return {
        "index": index,
        "wheel_radius_m": NOMINAL["r"] * float(u("wheel_radius")),
        "track_width_m": NOMINAL["d"] * float(u("track_width")),
        "motor_scale": [float(v) for v in u("motor_constants", 2)],
        "motor_R_ohm": NOMINAL["R"] * float(u("motor_constants")),
        "mass_kg": NOMINAL["mass"] * float(mass_scale),
        "inertia_kg_m2": NOMINAL["inertia"] * float(inertia_scale),
        "md25_accel": int(rng.integers(RANGES["md25_accel"][0], RANGES["md25_accel"][1] + 1)),
        "camera_latency_s": float(u("camera_latency")),
        "camera_fps": float(u("camera_fps")),
        "load_torque_nm": [float(v) for v in u("load_torque", 2)],
        "slip": [float(v) for v in u("slip", 2)],
    }


def _firmware_params(robot: dict) -> dict:
    return {
        "motor_scale": robot["motor_scale"],
        "motor": {"R": robot["motor_R_ohm"]},
        "body": {
            "r": robot["wheel_radius_m"],
            "d": robot["track_width_m"],
            "mass": robot["mass_kg"],
            "inertia": robot["inertia_kg_m2"],
        },
        "disturbance": {"load_torque": robot["load_torque_nm"], "slip": robot["slip"]},
    }


def run_sample(
    law: str, robot: dict, seed: int, duration: float, table: dict | None = None
) -> dict:
    """One law on one drawn robot with the ``[controller]`` ``table`` (None: the profile's
    tuning file); never raises (a failure is a run not converged)."""
    out = {"law": law, "sample": robot["index"], "e_max_mm": None, "e_rms_mm": None}
    try:
        summary = _simulate(law, robot, seed, duration, table)
    except Exception as exc:  # the study goes on: this run failed, and says why
        return {**out, "converged": False, "reason": f"{type(exc).__name__}: {exc}"}
    e_max, e_rms = summary.get("e_max"), summary.get("e_rms")
    finite = all(isinstance(v, int | float) and math.isfinite(v) for v in (e_max, e_rms))
    if finite:
        out.update(e_max_mm=1e3 * e_max, e_rms_mm=1e3 * e_rms)
    converged = bool(summary.get("converged")) and finite
    reason = summary.get("reason") or ("" if finite else "no finite tracking error")
    if summary.get("down"):
        converged, reason = False, f"processes down: {summary['down']}"
    return {**out, "converged": converged, "reason": reason}


def _simulate(law: str, robot: dict, seed: int, duration: float, table: dict | None) -> dict:
    from components.experiment.robot import firmware_table
    from deploy.profile import load_profile, resolve, resolve_vars, with_settings
    from deploy.simrun import check_simulable, run_resolved

    profile = load_profile("sim")
    over = {
        "law": law,
        "seed": seed,
        "accel": robot["md25_accel"],
        "fps": f"{robot['camera_fps']:.3f}",
    }
    values = resolve_vars(profile, over)
    procs = resolve(profile, values, sys.executable)
    check_simulable(profile, procs)
    if table is not None:
        procs = with_settings(procs, "controller", table)
    firmware = {**firmware_table(values["camera"]), **_firmware_params(robot)}
    procs = with_settings(procs, "firmware-sim", firmware)
    procs = with_args(procs, "camera-sim", ["--latency", f"{robot['camera_latency_s']:.4f}"])
    return run_resolved(profile, values, quiet(procs), duration=duration).summary


def _stats(values: Sequence[float]) -> dict:
    if not values:
        return {"p50": None, "p95": None, "max": None}
    arr = np.asarray(values, dtype=float)
    return {
        "p50": float(np.percentile(arr, 50)),
        "p95": float(np.percentile(arr, 95)),
        "max": float(np.max(arr)),
    }


def summarize_runs(runs: Sequence[dict], laws: Sequence[str]) -> dict:
    """Per law: e_max and e_rms (mm) p50/p95/max over the runs with a finite error (converged
    or not), and the count of runs not converged."""
    out = {}
    for law in laws:
        mine = [r for r in runs if r["law"] == law]
        out[law] = {
            "e_max_mm": _stats([r["e_max_mm"] for r in mine if r["e_max_mm"] is not None]),
            "e_rms_mm": _stats([r["e_rms_mm"] for r in mine if r["e_rms_mm"] is not None]),
            "not_converged": sum(1 for r in mine if not r["converged"]),
        }
    return out


def study(
    samples: int,
    laws: Sequence[str],
    seed: int,
    duration: float,
    workers: int = 2,
    progress: Callable[[str], None] | None = None,
    tables: dict[str, dict] | None = None,
) -> tuple[dict, list[dict], list[dict]]:
    """(the study's document, every run, every drawn robot); ``tables`` are the laws'
    ``[controller]`` tables (a law without one: the profile's tuning file)."""
    robots = [draw(seed, k) for k in range(samples)]
    tables = tables or {}
    tasks = [
        (law, robot, seed + robot["index"], duration, tables.get(law))
        for robot in robots
        for law in laws
    ]
    runs: list[dict] = []
    workers = max(1, min(workers, len(tasks), os.cpu_count() or 1))

    def done(run: dict) -> None:
        runs.append(run)
        if progress is not None:
            e = "-" if run["e_max_mm"] is None else f"{run['e_max_mm']:.1f} mm"
            flag = "" if run["converged"] else f"  NOT CONVERGED: {run['reason']}"
            progress(f"[{len(runs)}/{len(tasks)}] {run['law']} sample {run['sample']}: {e}{flag}")

    run_jobs(run_sample, tasks, workers, lambda _i, run: done(run))
    runs.sort(key=lambda r: (list(laws).index(r["law"]), r["sample"]))
    doc = {
        "samples": samples,
        "seed": seed,
        "ranges": {
            name: {"low": lo, "high": hi, "unit": unit, "reason": reason}
            for name, (lo, hi, unit, reason) in RANGES.items()
        },
        "laws": summarize_runs(runs, laws),
    }
    return doc, runs, robots


#: One number per drawn parameter for :func:`sensitivity`.
FACTORS: dict[str, Callable[[dict], float]] = {
    "wheel radius": lambda r: r["wheel_radius_m"],
    "track width": lambda r: r["track_width_m"],
    "motor Ke/Kt (lower)": lambda r: min(r["motor_scale"]),
    "motor R": lambda r: r["motor_R_ohm"],
    "mass": lambda r: r["mass_kg"],
    "inertia": lambda r: r["inertia_kg_m2"],
    "MD25 accel": lambda r: r["md25_accel"],
    "camera latency": lambda r: r["camera_latency_s"],
    "camera fps": lambda r: r["camera_fps"],
    "|load torque| (larger)": lambda r: max(abs(t) for t in r["load_torque_nm"]),
    "load torque sum (+ fwd)": lambda r: sum(r["load_torque_nm"]),
    "slip (larger)": lambda r: max(r["slip"]),
}


def sensitivity(runs: Sequence[dict], robots: Sequence[dict], laws: Sequence[str]) -> dict:
    """Per law and drawn parameter: median e_max (mm) of the third of the samples with the
    lowest value of the parameter and of the third with the highest, ``(low, high)``."""
    by_index = {r["index"]: r for r in robots}
    out: dict = {}
    for law in laws:
        mine = [r for r in runs if r["law"] == law and r["e_max_mm"] is not None]
        if len(mine) < 3:
            continue
        out[law] = {}
        for name, value in FACTORS.items():
            ranked = sorted(mine, key=lambda r: value(by_index[r["sample"]]))
            third = len(ranked) // 3
            low = float(np.median([r["e_max_mm"] for r in ranked[:third]]))
            high = float(np.median([r["e_max_mm"] for r in ranked[-third:]]))
            out[law][name] = (low, high)
    return out


def format_sensitivity(table: dict) -> str:
    """:func:`sensitivity` as text: median e_max of the lowest and the highest third."""
    laws = list(table)
    lines = [
        "median e_max [mm], lowest third -> highest third of each drawn parameter",
        f"{'parameter':<24}" + "".join(f"{law.upper():>16}" for law in laws),
    ]
    for name in FACTORS:
        cells = "".join(
            f"{table[law][name][0]:>7.1f} ->{table[law][name][1]:>6.1f}" for law in laws
        )
        lines.append(f"{name:<24}{cells}")
    return "\n".join(lines)


def _finish(plt: Any, fig: Any, ax: Any, title: str, path: Path) -> Path:
    """Titles, labels the legend of, and writes one figure; returns its path."""
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figures(runs: Sequence[dict], robots: Sequence[dict], laws: Sequence[str], out: Path):
    """e_max per law (sorted, as a distribution) and e_max against the load torque."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    by_index = {r["index"]: r for r in robots}
    paths = []
    fig, ax = plt.subplots(figsize=(7, 4))
    for law in laws:
        e = sorted(r["e_max_mm"] for r in runs if r["law"] == law and r["e_max_mm"] is not None)
        if e:
            ax.semilogy(np.linspace(0, 100, len(e)), e, lw=1.2, label=law.upper())
    ax.set(xlabel="percentile of the samples", ylabel="e_max [mm] (second half)")
    paths.append(
        _finish(
            plt, fig, ax, "Robustness: e_max over the drawn robots", out / "robustness_emax.png"
        )
    )
    fig, ax = plt.subplots(figsize=(7, 4))
    for law in laws:
        pts = [
            (max(abs(t) for t in by_index[r["sample"]]["load_torque_nm"]), r["e_max_mm"])
            for r in runs
            if r["law"] == law and r["e_max_mm"] is not None
        ]
        if pts:
            ax.semilogy(*zip(*pts, strict=True), ".", label=law.upper())
    ax.set(xlabel="larger |load torque| of the two wheels [N m]", ylabel="e_max [mm]")
    paths.append(
        _finish(
            plt, fig, ax, "Robustness: e_max against the load torque", out / "robustness_load.png"
        )
    )
    return paths
