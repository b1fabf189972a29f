"""``ddr-experiment robot``: the thesis's robot experiments (sections 3.5 and 4.4) on the emulated
robot, in the loop as the thesis ran it (``thesis``) and with this project's defaults
(``ddr-smc``).

Every run is the ``sim`` profile on the simulated clock (:func:`deploy.simrun.run_profile`):
firmware_sim, the camera emulator, bridge, estimator, controller and gateway, built from the
profile's own command lines. The error is the run summary's (:mod:`components.core.metrics`):
the true point p against the reference at equal time, over the second half of the run.

Setups (this project's reading of the thesis, each choice labelled):

* ``thesis``: no latency compensation (the bridge's ``latency_ms = 0``, ``predict_ms = 0``),
  no motor compensation (``emf = coulomb_v = 0``: the law rejects the back-EMF as the
  disturbance of eq. 4.5), the gateway's per-wheel clip at W_SAT (eq. A.1,
  ``saturation = "clip"``), and the thesis's initial conditions off the path. Sections 3.5
  and 4.4 track the references of eqs. 3.50, 3.55 and 4.34 and state no initial pose; the
  one sections 3.4 and 4.3 give with those references, point p at (-0.7, 0.7) m with
  theta = 0, is used (our inference that the experiments started the same way). The gains
  are ``controller-thesis-<law>.toml`` where the thesis's loop needs its own (found by
  ``ddr-experiment tune --setup thesis``), else the live ones (``controller-sim-<law>.toml``);
  the thesis says only that its experimental gains "had to be scaled and adjusted" (sec. 5.1).
* ``ddr-smc``: the ``sim`` profile as it is (latency taken off, prediction for the wheel-speed
  laws, curvature-keeping saturation, start on the path).

``chatter`` is the rms, over the second half, of the change of the commanded wheel quantity
from one command to the next, both wheels (rad/s for the wheel-speed laws, V for the voltage
laws).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from components import contract
from components.clock import stopwatch
from components.core.metrics import WHOLE_SPAN, tracking_error_of
from components.experiment.pool import run_jobs
from components.settings import parse_number, read_toml
from deploy.data import CONFIG_DIR

__all__ = ["CASES", "SETUPS", "Case", "add_parser", "run_one", "summarize_runs"]

PROFILE = "sim"


@dataclass(frozen=True)
class Case:
    """One experiment of the thesis: law, trajectory and the thesis's own error figure."""

    name: str
    law: str
    trajectory: str
    thesis_mm: float | None
    thesis_source: str | None


CASES = {
    c.name: c
    for c in (
        Case(
            "circle-sta",
            "sta",
            "circle",
            None,
            "sec. 3.5, figs. 3.34-3.35: the smallest errors of STA, SGN and LIN (no figure)",
        ),
        Case(
            "circle-sgn",
            "sgn",
            "circle",
            None,
            "sec. 3.5, figs. 3.34-3.36: smaller than LIN, mostly in y (no figure)",
        ),
        Case("circle-lin", "lin", "circle", 80.0, "sec. 3.5, figs. 3.34-3.35: about |0.08| m"),
        Case(
            "lemniscate-sta",
            "sta",
            "lemniscate",
            60.0,
            "sec. 3.5, figs. 3.41-3.42: |0.06| m for most of the run",
        ),
        Case(
            "circle-cta",
            "cta",
            "circle",
            None,
            "sec. 4.4, figs. 4.15-4.16: smaller than BER and TWA (no figure)",
        ),
        Case("circle-twa", "twa", "circle", None, None),
        Case("circle-ber", "ber", "circle", 80.0, "sec. 4.4, figs. 4.15-4.16: about |8| cm"),
    )
}

SETUPS = ("thesis", "ddr-smc")

#: The thesis's initial conditions of point p (sections 3.4 and 4.3, with eqs. 3.50 and 4.34).
THESIS_P0 = (-0.7, 0.7, 0.0)
#: The controller's (and the profile's) offset of point p from point a [m].
H = 0.1


class UsageError(ValueError):
    """A bad command-line value (exit status 2)."""


def names(text: str, valid: Sequence[str], what: str) -> list[str]:
    """Comma-separated names, each one of ``valid``; UsageError (one line) otherwise."""
    out = [s.strip() for s in text.split(",") if s.strip()]
    bad = [n for n in out if n not in valid]
    if bad or not out:
        raise UsageError(f"unknown {what} {','.join(bad) or repr(text)}; valid: {','.join(valid)}")
    return out


#: Keys of this project's additions to the loop, which the ``thesis`` setup leaves out.
PROJECT_KEYS = ("predict_ms", "emf", "coulomb_v")


def config_path(law: str, setup: str) -> Path:
    """The tuning file of ``law`` in ``setup``: ``controller-thesis-<law>.toml`` when the
    thesis setup has its own gains, else ``controller-sim-<law>.toml``."""
    thesis = CONFIG_DIR / f"controller-thesis-{law}.toml"
    if setup == "thesis" and thesis.exists():
        return thesis
    return CONFIG_DIR / f"controller-sim-{law}.toml"


def firmware_table(camera: str) -> dict:
    """The emulated robot's table in the sim profile with ``camera``'s preset
    (``firmware-sim-<camera>.toml``: its truth rate), for a run that gives the firmware more
    keys: a process's ``settings`` replace its ``--config`` file's table."""
    return dict(read_toml(CONFIG_DIR / f"firmware-sim-{camera}.toml")["firmware_sim"])


#: ``--gains``: the tuning files found on the undisturbed emulator (``nominal``:
#: :func:`config_path`), or those of ``ddr-experiment tune --objective robust``
#: (``controller-robust-<law>.toml``).
GAINS = ("nominal", "robust")


def gains_path(law: str, setup: str, gains: str = "nominal") -> Path:
    """The tuning file of ``law``: :func:`config_path`, or the robust one."""
    if gains == "robust":
        return CONFIG_DIR / f"controller-robust-{law}.toml"
    return config_path(law, setup)


def gains_tables(laws: Sequence[str], gains: str) -> dict[str, dict] | None:
    """The laws' robust ``[controller]`` tables, or None for the nominal gains (the profile's
    own tuning files)."""
    if gains == "nominal":
        return None
    return {law: _file_table(gains_path(law, "ddr-smc", gains)) for law in laws}


def _file_table(path: Path) -> dict[str, Any]:
    return read_toml(path).get("controller", {})


def controller_table(law: str, setup: str, table: dict[str, Any] | None = None) -> dict:
    """The ``[controller]`` table a run uses: ``table``, or the law's tuning file when None
    (:func:`config_path`); without this project's additions in the ``thesis`` setup."""
    if table is None:
        table = _file_table(config_path(law, setup))
    table = dict(table)
    if setup == "thesis":
        for key in PROJECT_KEYS:
            table.pop(key, None)
    return table


def toml_text(table: dict, header: str = "") -> str:
    """A ``[controller]`` TOML file of ``table`` (numbers, strings and a ``gains`` table)."""

    def value(v: Any) -> str:
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list | tuple):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(float(v)) if isinstance(v, float) else str(v)

    lines = [header.rstrip("\n")] if header else []
    lines.append("[controller]")
    lines += [f"{k} = {value(v)}" for k, v in table.items() if k != "gains"]
    if table.get("gains"):
        lines.append("[controller.gains]")
        lines += [f"{k} = {value(v)}" for k, v in table["gains"].items()]
    return "\n".join(lines) + "\n"


def overrides(case: Case, setup: str, config_path: str) -> dict[str, Any]:
    """The ``sim`` profile variables of one run."""
    over: dict[str, Any] = {
        "law": case.law,
        "trajectory": case.trajectory,
        "controller_config": config_path,
    }
    if setup == "thesis":
        x, y, theta = THESIS_P0
        over.update(
            bridge_config="",  # latency_ms = 0: t_capture is the receive time
            saturation="clip",
            # the profile places point a: a = p - h (cos theta, sin theta)
            x0=x - H * math.cos(theta),
            y0=y - H * math.sin(theta),
            theta0=theta,
        )
    return over


def _chatter(commands: list[dict], window: tuple[int, int] | None) -> float | None:
    """rms of the change of the wheel commands between consecutive commands in the window."""
    if window is None:
        return None
    lo, hi = window
    sel = [c for c in commands if lo <= c["t"] <= hi and not c.get("stopped")]
    if len(sel) < 2:
        return None
    w = np.array([[c["right"], c["left"]] for c in sel], dtype=float)
    return float(np.sqrt(np.mean(np.diff(w, axis=0) ** 2)))


def run_one(
    case_name: str,
    setup: str,
    seed: int,
    duration: float,
    table: dict[str, Any] | None = None,
    series: bool = False,
) -> dict[str, Any]:
    """One run of ``case_name`` in ``setup`` with the controller ``table`` (None: the law's
    tuning file): its figures (m, the command unit), convergence and reason; with ``series``
    the time series of the plots."""
    from deploy.simrun import run_profile

    case = CASES[case_name]
    table = controller_table(case.law, setup, table)
    out = run_profile(
        PROFILE,
        overrides(case, setup, str(config_path(case.law, setup))),
        duration=duration,
        seed=seed,
        settings={"controller": table},
    )
    s = out.summary
    by_topic: dict[str, list[dict]] = {}
    for topic, msg in out.collector.messages():
        by_topic.setdefault(topic, []).append(msg)
    truth = by_topic.get(contract.TRUTH, [])
    refs = by_topic.get(contract.REFERENCE, [])
    sent = by_topic.get(contract.CMD_WHEELS, [])
    commands = [c for c in sent if not c.get("stopped")]
    half = tracking_error_of(refs, truth, "t")
    converged, reason = bool(s["converged"]), s["reason"]
    # a stop after tracking started, before the controller's last words: the estimates
    # stopped (the robot left the camera's view)
    started = next((i for i, c in enumerate(sent) if not c.get("stopped")), len(sent))
    stops = [c.get("reason", "") for c in sent[started:-1] if c.get("stopped")]
    if stops and not converged:
        reason = f"{reason}; the controller stopped tracking: {stops[0]}"
    bad = [c for c in commands if not (math.isfinite(c["right"]) and math.isfinite(c["left"]))]
    if bad:
        converged, reason = False, f"{len(bad)} non-finite wheel commands"
    result: dict[str, Any] = {
        "case": case_name,
        "setup": setup,
        "seed": seed,
        "e_max": s["e_max"],
        "e_rms": s["e_rms"],
        "chatter": _chatter(commands, half.window_ns),
        "converged": converged and s["e_max"] is not None,
        "reason": reason if s["e_max"] is not None else "no position sample in the window",
        "kind": contract.LAWS[case.law].command,
    }
    if series:
        result["series"] = _series(refs, truth, commands)
    return result


def _series(refs: list[dict], truth: list[dict], commands: list[dict]) -> dict[str, np.ndarray]:
    """Time series for the figures: truth at 50 Hz against the reference, the commands."""
    if not refs or not truth:
        return {}
    t0 = int(refs[0]["t"])
    every = truth[:: max(1, len(truth) // 3000)]
    full = tracking_error_of(refs, every, "t", window=WHOLE_SPAN)
    tr = np.array([m["t"] for m in refs], dtype=np.int64)
    pd = np.array([m["p_d"] for m in refs], dtype=float)
    tt = np.array([m["t"] for m in every], dtype=np.int64)
    keep = (tt >= tr[0]) & (tt <= tr[-1])
    p = np.array([m["p"] for m in every], dtype=float)[keep]
    ref = np.column_stack([np.interp(tt[keep] - t0, tr - t0, pd[:, i]) for i in range(2)])
    ct = np.array([c["t"] for c in commands], dtype=np.int64)
    return {
        "t": (tt[keep] - t0) / 1e9,
        "p": p,
        "p_d": ref,
        "e": p - ref,
        "e_abs": full.e,
        "theta": np.array([m["theta"] for m in every], dtype=float)[keep],
        "t_cmd": (ct - t0) / 1e9,
        "cmd": np.array([[c["right"], c["left"]] for c in commands], dtype=float).reshape(-1, 2),
    }


def _stats(values: list[float | None], scale: float) -> dict[str, float | None]:
    vals = [v * scale for v in values if v is not None and math.isfinite(v)]
    if len(vals) < len(values) or not vals:
        return {"mean": None, "max": None}
    return {"mean": round(float(np.mean(vals)), 3), "max": round(float(np.max(vals)), 3)}


def summarize_runs(runs: Sequence[dict]) -> list[dict[str, Any]]:
    """The JSON's ``cases`` entries: one per (case, setup), figures over its seeds."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in runs:
        groups.setdefault((r["case"], r["setup"]), []).append(r)
    out = []
    for (name, setup), rs in groups.items():
        case = CASES[name]
        failed = [r for r in rs if not r["converged"]]
        out.append(
            {
                "case": name,
                "law": case.law,
                "trajectory": case.trajectory,
                "setup": setup,
                "seeds": len(rs),
                "e_max_mm": _stats([r["e_max"] for r in rs], 1e3),
                "e_rms_mm": _stats([r["e_rms"] for r in rs], 1e3),
                "chatter": _stats([r["chatter"] for r in rs], 1.0),
                "chatter_unit": "rad/s" if rs[0]["kind"] == "velocity" else "V",
                "converged": not failed,
                "reason": "; ".join(f"seed {r['seed']}: {r['reason']}" for r in failed) or None,
                "thesis_mm": case.thesis_mm,
                "thesis_source": case.thesis_source,
            }
        )
    return out


def run_all(
    jobs: Sequence[tuple], workers: int, progress=lambda msg: print(msg, file=sys.stderr)
) -> list[dict]:
    """Run ``run_one(*job)`` for each job on ``workers`` processes; results in job order."""
    elapsed = stopwatch()
    finished = 0

    def done(_i: int, result: dict) -> None:
        nonlocal finished
        finished += 1
        progress(_line(finished, len(jobs), result, elapsed()))

    return run_jobs(run_one, jobs, workers, done)


def _line(i: int, n: int, r: dict, seconds: float) -> str:
    e = "-" if r["e_max"] is None else f"{r['e_max'] * 1e3:.1f} mm"
    ok = "" if r["converged"] else f"  NOT CONVERGED: {r['reason']}"
    return f"[{i}/{n}] {r['case']} {r['setup']} seed {r['seed']}: e_max {e}{ok} ({seconds:.0f} s)"


def format_table(cases: Sequence[dict]) -> str:
    """docs/RESULTS.md's table: both setups per case next to the thesis's figure."""
    lines = [
        "| case | setup | e_max mean / max [mm] | e_rms mean [mm] | chatter mean | converged "
        "| thesis |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in cases:
        e, r, ch = c["e_max_mm"], c["e_rms_mm"], c["chatter"]

        def f(v, fmt="{:.1f}"):
            return "-" if v is None else fmt.format(v)

        thesis = "-" if c["thesis_mm"] is None else f"about {c['thesis_mm']:g} mm"
        lines.append(
            f"| {c['case']} | {c['setup']} | {f(e['mean'])} / {f(e['max'])} | {f(r['mean'])} "
            f"| {f(ch['mean'], '{:.3g}')} {c['chatter_unit']} | "
            f"{'yes' if c['converged'] else 'no'} | {thesis} |"
        )
    return "\n".join(lines)


def add_parser(sub) -> None:
    """Register ``robot`` on the ``ddr-experiment`` subparsers."""
    p = sub.add_parser("robot", help="the thesis's robot experiments (sec. 3.5, 4.4) on the sim")
    p.add_argument("--json", type=Path, help="write the summary JSON here")
    p.add_argument("--plots", type=Path, help="write PNG figures into this folder")
    p.add_argument("--cases", default=",".join(CASES), help="default: all seven")
    p.add_argument("--setup", default="both", help="thesis | ddr-smc | both (default)")
    p.add_argument("--seeds", default="1", help="runs per case and setup, seeds 0..N-1")
    p.add_argument("--duration", default="60", help="simulated seconds per run (default 60)")
    p.add_argument("--workers", default="0", help="processes (default: all cores)")
    p.add_argument("--gains", default="nominal", help="nominal (default) | robust")
    p.set_defaults(func=main)


def positive_int(text: str, what: str) -> int:
    value = parse_number(text, int, lambda v: v >= 1)
    if value is None:
        raise UsageError(f"{what} must be an integer >= 1, got {text!r}")
    return value


def positive_float(text: str, what: str) -> float:
    value = parse_number(text, float, lambda v: v > 0)
    if value is None:
        raise UsageError(f"{what} must be a positive number of seconds, got {text!r}")
    return value


def workers_of(text: str, jobs: int) -> int:
    value = parse_number(text, int, lambda v: v >= 0)
    if value is None:
        raise UsageError(f"--workers must be an integer >= 0, got {text!r}")
    return max(1, min(jobs, value or os.cpu_count() or 1))


def main(args: argparse.Namespace) -> int:
    """``ddr-experiment robot``; returns the exit status."""
    try:
        cases = names(args.cases, list(CASES), "case")
        setups = list(SETUPS) if args.setup == "both" else names(args.setup, SETUPS, "setup")
        seeds = positive_int(args.seeds, "--seeds")
        duration = positive_float(args.duration, "--duration")
        (gains,) = names(args.gains, GAINS, "gains")
        tables = {
            c: None if gains == "nominal" else _file_table(gains_path(CASES[c].law, "", gains))
            for c in cases
        }
        jobs = [
            (c, s, seed, duration, tables[c], seed == 0 and args.plots is not None)
            for c in cases
            for s in setups
            for seed in range(seeds)
        ]
        workers = workers_of(args.workers, len(jobs))
    except UsageError as exc:
        print(f"ddr-experiment robot: {exc}", file=sys.stderr)
        return 2
    elapsed = stopwatch()
    runs = run_all(jobs, workers)
    summary = {
        "profile": PROFILE,
        "gains": gains,
        "duration_s": duration,
        "clock": "sim",
        "cases": summarize_runs(runs),
        "elapsed_s": round(elapsed(), 1),
    }
    print(format_table(summary["cases"]))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2) + "\n")
    if args.plots:
        from components.experiment.plots import robot_figures

        for r in runs:
            if r.get("series"):
                robot_figures(r, args.plots)
        print(f"figures in {args.plots}", file=sys.stderr)
    return 0
