"""``ddr-experiment disturbance``: every law against disturbances its model does not know.

Each run is the ``sim`` profile on the simulated clock tracking the thesis circle (R = 0.7 m,
T = 60 s: 73 mm/s) with one ``[[disturbance]]`` of a fault file (:mod:`firmware_sim.disturbance`)
acting from the start of the judged window (the second half of the run) to its end, so the
onset and the steady state are both judged. A case is (law, kind, magnitude, frequency): the
magnitude multiplies the kind's reference of :data:`KINDS` (this project's choices, sized to a
fraction of what the robot can do); a periodic kind at frequency f > 0 has that magnitude as
the amplitude of a sine. Each case runs ``--seeds`` seeds (camera noise and losses); the
figures are e_max and e_rms of the run summary (the true point p against the reference), and
the control effort, the rms of the wheel commands over the same window (rad/s for the
wheel-speed laws, V for the voltage laws).

What theory predicts (thesis sections 2.2, 3.3, 4.2 and 5.1, as :data:`THEORY` says per law;
the reading of them for the emulated loop is this project's):

* STA keeps the sliding set e = 0 while the disturbance's rate |rho'| stays below its gain
  bound (k2 with k1 large enough, sec. 3.3), so its error stays at the floor of noise and delay;
* a PID's error grows with the disturbance's rate (its integrator rejects a constant only);
* SGN rejects any bounded disturbance below k1, chattering at the sample rate;
* CTA, one relative degree up (sec. 4.2), rejects a Lipschitz torque at the voltage level,
  where TWA (which needs rho bounded and its own terms) and BER (linear) leave an offset.

The emulated loop departs from that where sec. 5.1 says the experiments did: point p's
dynamics are not a pure integrator (here the MD25's ramp and regulator sit between the law and
the wheels) and the sensor's sampling rate limits the precision. This project's reading: the
camera's 30 ms of latency and 33 ms frames make a delayed loop, on which a discontinuous or
high-gain action oscillates at a frequency set by the delay, so the gains that stay stable
are lower than the disturbance's bound asks. ``--camera ideal`` (200 Hz, no latency, no
noise) is the delay sweep's other end, and ``--latency-ms`` a point between: the realistic
camera (30 fps, its noise and losses) with another latency, which the bridge takes off and the
prediction horizon follows.

A run costs about 1.2 s of CPU (20 simulated seconds at about 17x real time; a worker's
start-up, about 2 s, is paid once: the pool's processes are kept for every run), so the
default sweep's 180 runs are about 4 minutes of two cores; it is the other sessions on a
shared machine that stretch it.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from components import contract
from components.clock import stopwatch
from components.core.laws import LAW_NAMES
from components.experiment.grid import parse_grid, point_table
from components.experiment.pool import run_jobs
from components.experiment.robot import (
    GAINS,
    SETUPS,
    UsageError,
    config_path,
    controller_table,
    gains_path,
    names,
    positive_float,
    positive_int,
    workers_of,
)
from components.settings import parse_toml, read_toml

__all__ = [
    "CAMERA_LATENCY_MS",
    "KINDS",
    "THEORY",
    "Kind",
    "fault_text",
    "format_table",
    "latency_settings",
    "run_case",
    "study",
]


@dataclass(frozen=True)
class Kind:
    """A disturbance kind of the experiment: its reference magnitude (``unit``) and how one
    of magnitude ``m`` (times the reference) and frequency ``f`` is written in a fault file."""

    name: str
    reference: float
    unit: str
    periodic: bool
    fields: str  # the kind's other fields, with {m} the magnitude (and {f} the frequency)
    why: str


#: The reference disturbances (magnitude 1); this project's choices.
KINDS: dict[str, Kind] = {
    k.name: k
    for k in (
        Kind(
            "drift",
            0.02,
            "m/s",
            True,
            "speed_mps = {m}\ndirection_deg = 45.0\nfrequency_hz = {f}",
            "a conveyor or current at 27 % of the circle's speed, matched at point p's level",
        ),
        Kind(
            "slope",
            2.0,
            "deg",
            True,
            "angle_deg = {m}\ndirection_deg = 0.0\nfrequency_hz = {f}",
            "a 2 degree ramp of the floor: 0.021 N m per wheel, half the EMG30's friction",
        ),
        Kind(
            "slip_patch",
            0.3,
            "slip ratio",
            False,
            "region = [0.0, -2.0, 2.0, 2.0]\nslip = [{m}, {m}]",
            "the half x > 0 of the arena slippery: the circle enters and leaves it",
        ),
        Kind(
            "push",
            0.3,
            "N s",
            False,
            "impulse_ns = {m}\ndirection_deg = 0.0",
            "a knock (0.3 N s: 0.1 m/s on the 2.8 kg the wheels feel) 5 s into the window",
        ),
        Kind(
            "payload",
            2.0,
            "x mass and inertia",
            False,
            "factor = {m}",
            "a load as heavy as the robot put on it",
        ),
        Kind(
            "torque",
            -0.03,
            "N m per wheel",
            True,
            "torque_nm = [{m}, {m}]\nfrequency_hz = {f}",
            "a drag pulling both wheels backwards, a fifth of the EMG30's rated torque",
        ),
    )
}

#: What theory predicts per law (the thesis's sections; the wording is this project's).
THEORY = {
    "sta": "keeps the sliding set while |rho'| < its gain bound (sec. 3.3): error at the "
    "noise and delay floor",
    "sgn": "rejects any |rho| < k1 (sec. 3.3), chattering at the sample rate",
    "lin": "PID: rejects a constant (integral action), its error grows with the disturbance's rate",
    "cta": "rejects a Lipschitz torque at the voltage level (sec. 4.2): error at the floor",
    "twa": "needs rho and its terms bounded (sec. 4.2): an offset under a torque",
    "ber": "linear in e1, e2 (sec. 4.2): an offset under a torque, growing with its rate",
}

#: Seconds into the judged window at which a push lands.
PUSH_AFTER_S = 5.0

#: The realistic camera preset's latency (``firmware_sim.config.CameraConfig.latency_s``), ms:
#: the one the tuning files' prediction horizons were found with.
CAMERA_LATENCY_MS = 30.0


def fault_text(kind: str, magnitude: float, frequency: float, at_s: float) -> str:
    """The fault file of one case: ``[[disturbance]]`` of ``kind`` at ``magnitude`` times its
    reference and ``frequency`` Hz (0: constant), from ``at_s`` to the end of the run."""
    k = KINDS[kind]
    m = k.reference * magnitude
    at = at_s + (PUSH_AFTER_S if kind == "push" else 0.0)
    body = k.fields.format(m=repr(m), f=repr(float(frequency)))
    return f'[[disturbance]]\nkind = "{kind}"\nat_s = {at!r}\n{body}\n'


def _effort(commands: list[dict], window: tuple[int, int] | None) -> float | None:
    """rms of the wheel commands (both wheels) sent in the window."""
    if window is None:
        return None
    lo, hi = window
    sel = [c for c in commands if lo <= c["t"] <= hi and not c.get("stopped")]
    if not sel:
        return None
    u = np.array([[c["right"], c["left"]] for c in sel], dtype=float)
    return float(np.sqrt(np.mean(u**2)))


def run_case(
    law: str,
    kind: str | None,
    magnitude: float,
    frequency: float,
    setup: str,
    seed: int,
    duration: float,
    gains: str = "nominal",
    camera: str = "realistic",
    table: dict | None = None,
    latency_ms: float | None = None,
) -> dict[str, Any]:
    """One run (``kind`` None: undisturbed) with the ``gains`` tuning file, or the
    ``[controller]`` ``table`` when given; ``latency_ms`` (realistic camera only) is the
    camera's capture-to-datagram latency, which the vision bridge takes off as well, and a
    prediction horizon (``predict_ms``, counted from the capture) moves with it, so the
    controller still predicts as far past the pose's arrival as its tuning did (None: the
    preset's :data:`CAMERA_LATENCY_MS`, this project's choice). Never raises (a failure is a
    run not converged)."""
    out: dict[str, Any] = {
        "law": law,
        "kind": kind,
        "magnitude": magnitude,
        "frequency_hz": frequency,
        "seed": seed,
    }
    try:
        if table is None:
            table = _gains_table(law, setup, gains)
        out.update(
            _simulate(
                law, kind, magnitude, frequency, setup, seed, duration, table, camera, latency_ms
            )
        )
    except Exception as exc:  # the sweep goes on: this run failed, and says why
        out.update(e_max=None, e_rms=None, effort=None, converged=False)
        out["reason"] = f"{type(exc).__name__}: {exc}"
    return out


def _simulate(
    law, kind, magnitude, frequency, setup, seed, duration, table, camera, latency_ms
) -> dict:
    from components.core.metrics import tracking_error_of
    from components.experiment.robot import CASES, firmware_table, overrides
    from deploy.simrun import run_profile

    case = next(c for c in CASES.values() if c.law == law and c.trajectory == "circle")
    settings: dict[str, dict] = {"controller": controller_table(law, setup, table)}
    if kind is not None:
        text = fault_text(kind, magnitude, frequency, duration / 2)
        settings["firmware-sim"] = {
            **firmware_table(camera),
            "disturbances": parse_toml(text, kind)["disturbance"],
        }
    if latency_ms is not None:
        settings = latency_settings(settings, latency_ms)
    over = {**overrides(case, setup, str(config_path(law, setup))), "camera": camera}
    res = run_profile("sim", over, duration=duration, seed=seed, settings=settings)
    s = res.summary
    by_topic: dict[str, list[dict]] = {}
    for topic, msg in res.collector.messages():
        by_topic.setdefault(topic, []).append(msg)
    sent = [c for c in by_topic.get(contract.CMD_WHEELS, []) if not c.get("stopped")]
    window = tracking_error_of(
        by_topic.get(contract.REFERENCE, []), by_topic.get(contract.TRUTH, []), "t"
    ).window_ns
    e_max, e_rms = s.get("e_max"), s.get("e_rms")
    finite = all(isinstance(v, int | float) and math.isfinite(v) for v in (e_max, e_rms))
    return {
        "e_max": e_max if finite else None,
        "e_rms": e_rms if finite else None,
        "effort": _effort(sent, window),
        "converged": bool(s.get("converged")) and finite and not s.get("down"),
        "reason": s.get("reason") or ("" if finite else "no finite tracking error"),
    }


def latency_settings(settings: dict[str, dict], latency_ms: float) -> dict[str, dict]:
    """``settings`` (process -> its table) with the camera's latency and the bridge's at
    ``latency_ms``, and the controller's ``predict_ms``, counted from the capture, moved by as
    much as the latency moved from :data:`CAMERA_LATENCY_MS`."""
    out = {**settings, "camera-sim": {"latency_s": latency_ms / 1e3}}
    out["vision-bridge"] = {"latency_ms": latency_ms}
    ctrl = dict(settings.get("controller", {}))
    if "predict_ms" in ctrl:
        ctrl["predict_ms"] = ctrl["predict_ms"] + latency_ms - CAMERA_LATENCY_MS
    out["controller"] = ctrl
    return out


def point_over_gains(laws: Sequence[str], setup: str, gains: str, text: str) -> dict:
    """The ``[controller]`` table of ``--point``: the one law's ``gains`` file with the keys
    of ``text`` (``KEY=VALUE,...``, the keys of ``tune --grid``) set; UsageError otherwise."""
    if len(laws) != 1:
        raise UsageError(f"--point sets one law's keys: give one --laws, got {','.join(laws)}")
    grid = parse_grid(text, laws[0], setup)
    if any(len(v) != 1 for v in grid.values()):
        raise UsageError(f"--point {text!r}: one value per key (KEY=VALUE)")
    over = point_table({k: v[0] for k, v in grid.items()})
    table = _gains_table(laws[0], setup, gains)
    gains_table = {**table.get("gains", {}), **over.pop("gains", {})}
    return {**table, **over, **({"gains": gains_table} if gains_table else {})}


def _gains_table(law: str, setup: str, gains: str) -> dict:
    return read_toml(gains_path(law, setup, gains)).get("controller", {})


def study(jobs: Sequence[tuple], workers: int, progress=None) -> list[dict]:
    """``run_case(*job)`` for each job on ``workers`` processes; results in job order."""
    elapsed = stopwatch()
    finished = 0

    def done(r: dict) -> None:
        nonlocal finished
        finished += 1
        if progress is not None:
            e = "-" if r["e_max"] is None else f"{r['e_max'] * 1e3:.1f} mm"
            what = "undisturbed" if r["kind"] is None else f"{r['kind']} x{r['magnitude']:g}"
            if r["frequency_hz"]:
                what += f" at {r['frequency_hz']:g} Hz"
            flag = "" if r["converged"] else f"  NOT CONVERGED: {r['reason']}"
            progress(
                f"[{finished}/{len(jobs)}] {r['law']} {what} seed {r['seed']}: "
                f"e_max {e}{flag} ({elapsed():.0f} s)"
            )

    return run_jobs(run_case, jobs, workers, lambda _i, r: done(r))


def _mm(values: list[float | None]) -> dict[str, float | None]:
    vals = [1e3 * v for v in values if v is not None]
    if len(vals) < len(values) or not vals:
        return {"mean": None, "max": None}
    return {"mean": round(float(np.mean(vals)), 3), "max": round(float(np.max(vals)), 3)}


def summarize(runs: Sequence[dict], setup: str) -> dict[str, Any]:
    """The JSON's ``undisturbed`` (law: mean e_max mm) and ``cases``."""
    groups: dict[tuple, list[dict]] = {}
    for r in runs:
        groups.setdefault((r["law"], r["kind"], r["magnitude"], r["frequency_hz"]), []).append(r)
    undisturbed, cases = {}, []
    for (law, kind, magnitude, frequency), rs in groups.items():
        e_max = _mm([r["e_max"] for r in rs])
        if kind is None:
            undisturbed[law] = e_max["mean"]
            continue
        efforts = [r["effort"] for r in rs if r["effort"] is not None]
        cases.append(
            {
                "law": law,
                "kind": kind,
                "magnitude": magnitude,
                "value": KINDS[kind].reference * magnitude,
                "unit": KINDS[kind].unit,
                "frequency_hz": frequency,
                "setup": setup,
                "seeds": len(rs),
                "e_max_mm": e_max,
                "e_rms_mm": _mm([r["e_rms"] for r in rs])["mean"],
                "effort": round(float(np.mean(efforts)), 4) if efforts else None,
                "effort_unit": "rad/s" if contract.LAWS[law].command == "velocity" else "V",
                "converged": all(r["converged"] for r in rs),
            }
        )
    return {"undisturbed": undisturbed, "cases": cases}


def format_table(doc: dict) -> str:
    """docs/RESULTS.md's table: e_max mean per law and case, and its ratio to the law's undisturbed
    e_max (``x2.0``); ``!`` marks a case with a run not converged."""
    laws = list(doc["undisturbed"])
    head = "| disturbance | " + " | ".join(law.upper() for law in laws) + " |"
    lines = [head, "|---" * (len(laws) + 1) + "|"]
    base = doc["undisturbed"]
    lines.append(
        "| none | "
        + " | ".join("-" if base[law] is None else f"{base[law]:.1f}" for law in laws)
        + " |"
    )
    keys = sorted(
        {(c["kind"], c["magnitude"], c["frequency_hz"]) for c in doc["cases"]},
        key=lambda k: (list(KINDS).index(k[0]), k[1], k[2]),
    )
    cell = {(c["law"], c["kind"], c["magnitude"], c["frequency_hz"]): c for c in doc["cases"]}
    for kind, magnitude, frequency in keys:
        k = KINDS[kind]
        what = f"{kind} {k.reference * magnitude:g} {k.unit}"
        if frequency:
            what += f" at {frequency:g} Hz"
        cells = []
        for law in laws:
            c = cell.get((law, kind, magnitude, frequency))
            e = None if c is None else c["e_max_mm"]["mean"]
            if e is None:
                cells.append("-")
                continue
            ratio = f" (x{e / base[law]:.1f})" if base.get(law) else ""
            cells.append(f"{e:.1f}{ratio}{'' if c['converged'] else ' !'}")
        lines.append(f"| {what} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def figures(doc: dict, out: Path) -> list[Path]:
    """One map per law (magnitude by frequency, colour e_max) for each periodic kind, and one
    curve per kind with every law on it, next to what theory predicts."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    laws = list(doc["undisturbed"])
    cases = doc["cases"]
    periodic = [k for k in KINDS if KINDS[k].periodic and any(c["kind"] == k for c in cases)]
    for law in laws:
        fig, axes = plt.subplots(1, max(1, len(periodic)), figsize=(4 * max(1, len(periodic)), 3.4))
        axes = np.atleast_1d(axes)
        for ax, kind in zip(axes, periodic, strict=False):
            mine = [c for c in cases if c["law"] == law and c["kind"] == kind]
            mags = sorted({c["magnitude"] for c in mine})
            freqs = sorted({c["frequency_hz"] for c in mine})
            grid = np.full((len(mags), len(freqs)), np.nan)
            for c in mine:
                e = c["e_max_mm"]["mean"]
                if e is not None:
                    grid[mags.index(c["magnitude"]), freqs.index(c["frequency_hz"])] = e
            im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
            ax.set_xticks(range(len(freqs)), [f"{f:g}" for f in freqs])
            ax.set_yticks(range(len(mags)), [f"{KINDS[kind].reference * m:g}" for m in mags])
            ax.set(xlabel="frequency [Hz]", ylabel=f"{kind} [{KINDS[kind].unit}]")
            fig.colorbar(im, ax=ax, label="e_max [mm]")
        fig.suptitle(f"{law.upper()}: e_max under periodic disturbances", fontsize=10)
        fig.tight_layout()
        paths.append(out / f"disturbance_map_{law}.png")
        fig.savefig(paths[-1], dpi=100)
        plt.close(fig)
    for kind in KINDS:
        mine = [c for c in cases if c["kind"] == kind]
        if not mine:
            continue
        f0 = min(c["frequency_hz"] for c in mine)
        fig, ax = plt.subplots(figsize=(7.5, 4.2))
        for law in laws:
            pts = sorted(
                (KINDS[kind].reference * c["magnitude"], c["e_max_mm"]["mean"])
                for c in mine
                if c["law"] == law and c["frequency_hz"] == f0 and c["e_max_mm"]["mean"]
            )
            if pts:
                ax.semilogy(*zip(*pts, strict=True), "o-", label=law.upper())
        ax.set(xlabel=f"{kind} [{KINDS[kind].unit}]", ylabel="e_max [mm] (second half)")
        title = f"{kind}" + (f" at {f0:g} Hz" if f0 else " (constant)")
        ax.set_title(title, fontsize=10)
        ax.legend(fontsize=8, loc="upper left")
        theory = "\n".join(f"{law.upper()}: {THEORY[law]}" for law in laws)
        fig.text(0.01, 0.01, theory, fontsize=6, va="bottom")
        fig.tight_layout(rect=(0, 0.05 + 0.03 * len(laws), 1, 1))
        paths.append(out / f"disturbance_{kind}.png")
        fig.savefig(paths[-1], dpi=100)
        plt.close(fig)
    return paths


def _numbers(text: str, what: str, low: float = 0.0) -> list[float]:
    try:
        values = [float(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise UsageError(f"{what} must be numbers a,b,..., got {text!r}") from None
    if not values or any(not (math.isfinite(v) and v >= low) for v in values):
        raise UsageError(f"{what} must be finite numbers >= {low:g}, got {text!r}")
    return values


def add_parser(sub) -> None:
    """Register ``disturbance`` on the ``ddr-experiment`` subparsers."""
    p = sub.add_parser("disturbance", help="every law against disturbances over time")
    p.add_argument("--laws", default=",".join(LAW_NAMES), help="default: all six")
    p.add_argument("--kinds", default=",".join(KINDS), help="default: all six")
    p.add_argument("--magnitudes", default="1", help="times each kind's reference (default 1)")
    p.add_argument(
        "--frequencies", default="0,0.2", help="Hz, periodic kinds only; 0 constant (default 0,0.2)"
    )
    p.add_argument("--seeds", default="1", help="runs per case, seeds 0..N-1 (default 1)")
    p.add_argument("--setup", default="ddr-smc", help="ddr-smc (default) | thesis")
    p.add_argument("--gains", default="nominal", help="nominal (default) | robust")
    p.add_argument("--camera", default="realistic", help="realistic (default) | ideal")
    p.add_argument(
        "--point",
        metavar="KEY=VALUE,...",
        help="one law: its --gains file with these keys set (the keys of tune's --grid)",
    )
    p.add_argument(
        "--latency-ms",
        help="realistic camera: its latency and the bridge's, ms (default: the preset's 30)",
    )
    p.add_argument("--duration", default="20", help="simulated seconds per run (default 20)")
    p.add_argument("--workers", default="0", help="processes (default: all cores)")
    p.add_argument("--json", type=Path, help="write the JSON here")
    p.add_argument("--plots", type=Path, help="write PNG figures into this folder")
    p.add_argument("--table", type=Path, metavar="JSON", help="print the table of a JSON, no runs")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    """``ddr-experiment disturbance``; returns the exit status."""
    try:
        if args.table is not None:
            try:
                doc = json.loads(args.table.read_text())
            except (OSError, ValueError) as exc:
                raise UsageError(f"--table {args.table}: cannot read the JSON: {exc}") from None
            print(format_table(doc))
            return 0
        laws = names(args.laws, list(LAW_NAMES), "law")
        kinds = names(args.kinds, list(KINDS), "kind")
        magnitudes = _numbers(args.magnitudes, "--magnitudes")
        if 0.0 in magnitudes:
            raise UsageError("--magnitudes: 0 is the undisturbed run, which always runs")
        frequencies = _numbers(args.frequencies, "--frequencies")
        seeds = positive_int(args.seeds, "--seeds")
        (setup,) = names(args.setup, list(SETUPS), "setup")
        (gains,) = names(args.gains, list(GAINS), "gains")
        (camera,) = names(args.camera, ["realistic", "ideal"], "camera")
        duration = positive_float(args.duration, "--duration")
        latency_ms = None
        if args.latency_ms is not None:
            if camera != "realistic":
                raise UsageError("--latency-ms is the realistic camera's latency: not with ideal")
            values = _numbers(args.latency_ms, "--latency-ms")
            if len(values) != 1:
                raise UsageError(f"--latency-ms takes one number, got {args.latency_ms!r}")
            latency_ms = values[0]
        table = None if args.point is None else point_over_gains(laws, setup, gains, args.point)
        common = (setup, duration, gains, camera, table, latency_ms)
        jobs = [(law, None, 0.0, 0.0, setup, s, *common[1:]) for law in laws for s in range(seeds)]
        for law in laws:
            for kind in kinds:
                freqs = frequencies if KINDS[kind].periodic else [0.0]
                for m in magnitudes:
                    for f in freqs:
                        jobs += [(law, kind, m, f, setup, s, *common[1:]) for s in range(seeds)]
        workers = workers_of(args.workers, len(jobs))
    except UsageError as exc:
        print(f"ddr-experiment disturbance: {exc}", file=sys.stderr)
        return 2
    elapsed = stopwatch()
    runs = study(jobs, workers, progress=lambda m: print(m, file=sys.stderr, flush=True))
    doc = {
        "profile": "sim",
        "clock": "sim",
        "duration_s": duration,
        "window": "second half (the disturbance acts over all of it; a push 5 s into it)",
        "gains": gains,
        "point": args.point,
        "camera": camera,
        "camera_latency_ms": latency_ms
        if latency_ms is not None
        else (CAMERA_LATENCY_MS if camera == "realistic" else 0.0),
        "references": {
            k: {"value": v.reference, "unit": v.unit, "why": v.why} for k, v in KINDS.items()
        },
        "theory": {law: THEORY[law] for law in laws},
        **summarize(runs, setup),
        "elapsed_s": round(elapsed(), 1),
    }
    print(format_table(doc))
    print(f"{len(jobs)} runs in {doc['elapsed_s']:.0f} s", file=sys.stderr)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=2) + "\n")
    if args.plots:
        for path in figures(doc, args.plots):
            print(path, file=sys.stderr)
    return 0
