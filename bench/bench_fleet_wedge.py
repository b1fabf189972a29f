"""The four-robot wedge on the circle: how close its steady state sits to the 1 cm bound.

Runs ``deploy/launch fleet --robots 4 --formation wedge --set trajectory=circle --clock sim
--seed S --duration D --record F.jsonl`` once per variant, one after another, and from each
recording's ``sim/truth`` (every robot's point p at 50 Hz) computes the largest edge error
max_ij |(p_i - p_j) - (c_i - c_j)| and, every second over the last ``--tail`` seconds, its
maximum over the 5 s before: the run summary's ``formation_error_m.final``, taken at many
ends. Printed per variant: that statistic's median, 90th percentile and maximum (mm), each
edge's rms (mm), the summary's own ``final`` and the median as a ratio against the first
variant's, measured in the same call.

Variants: ``undirected`` (the formation tuning before the shipped one: the undirected graph,
``child_weight = 1``, half the neighbours' velocity fed forward, ``feedforward = 0.5``, the
single robot's k1 = 0.2, k2 = 0.024), ``raw`` (that, with each neighbour's estimated velocity as it
comes, ``neighbour_velocity_tau_ms = 0``), ``shipped`` (``deploy/config/controller-sim-sta.toml``
as it is: its ``moving_formation``, ``child_weight = 0``, ``feedforward = 1``, k1 = 0.14,
k2 = 0.012, and the 1 s low-pass), ``ideal`` (shipped, with the ideal camera: 200 fps, no
noise, no quantisation).

Run: ``.venv/bin/python bench/bench_fleet_wedge.py [--variants undirected,raw,shipped,ideal]
[--seed 0] [--duration 90] [--tail 50]``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from components.formation_file import load_formation  # noqa: E402

#: The summary's final window [s].
FINAL_S = 5.0


def undirected_config(folder: Path, name: str, **extra: float) -> Path:
    """The shipped STA tuning with the formation settings before it (module doc), and
    ``extra`` keys of ``[controller]``."""
    with open(ROOT / "deploy" / "config" / "controller-sim-sta.toml", "rb") as f:
        table = tomllib.load(f)["controller"]
    table.pop("moving_formation", None)
    table.update(child_weight=1.0, feedforward=0.5, **extra)
    gains = table.pop("gains")
    lines = ["[controller]", *(f"{k} = {v!r}" for k, v in table.items()), "[controller.gains]"]
    path = folder / f"controller-{name}.toml"
    path.write_text("\n".join([*lines, *(f"{k} = {v!r}" for k, v in gains.items())]) + "\n")
    return path


def variant_args(name: str, folder: Path) -> list[str]:
    if name == "undirected":
        return ["--set", f"controller_config={undirected_config(folder, name)}"]
    if name == "raw":
        path = undirected_config(folder, name, neighbour_velocity_tau_ms=0.0)
        return ["--set", f"controller_config={path}"]
    if name == "shipped":
        return []
    if name == "ideal":
        return ["--camera", "ideal"]
    raise SystemExit(f"--variants: unknown variant {name!r} (undirected, raw, shipped, ideal)")


def edge_errors(record: Path) -> tuple[np.ndarray, np.ndarray]:
    """Seconds from the first truth, and every edge's error there (edges x samples) [m]."""
    truth: dict[str, list[tuple[int, float, float]]] = {}
    with open(record) as f:  # the JSON Lines recording: one {"t", "key", "msg"} a line
        for line in f:
            entry = json.loads(line)
            if entry["key"].endswith("/sim/truth"):
                msg = entry["msg"]
                truth.setdefault(entry["key"].split("/")[1], []).append((msg["t"], *msg["p"]))
    ids = sorted(truth)
    formation = load_formation("wedge", len(ids), trajectory="circle")
    series = {r: np.array(v, float) for r, v in truth.items()}
    t = series[ids[0]][:, 0]
    p = np.stack(
        [
            np.stack([np.interp(t, s[:, 0], s[:, 1]), np.interp(t, s[:, 0], s[:, 2])], axis=1)
            for s in (series[r] for r in ids)
        ]
    )
    c = np.asarray(formation.offsets, float)
    e = np.stack([np.linalg.norm(p[i] - p[j] - (c[i] - c[j]), axis=1) for i, j in formation.edges])
    return (t - t[0]) / 1e9, e


def figures(ts: np.ndarray, e: np.ndarray, tail: float) -> dict:
    worst = e.max(axis=0)
    ends = np.arange(ts[-1] - tail + FINAL_S, ts[-1] + 1e-9, 1.0)
    finals = np.array([worst[(ts > end - FINAL_S) & (ts <= end)].max() for end in ends])
    last = ts >= ts[-1] - tail
    return {
        "median": float(np.median(finals)),
        "p90": float(np.percentile(finals, 90)),
        "max": float(finals.max()),
        "edges_rms": [float(np.sqrt(np.mean(row[last] ** 2))) for row in e],
        "final": float(worst[ts > ts[-1] - FINAL_S].max()),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", default="undirected,raw,shipped,ideal")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--duration", type=float, default=90.0)
    ap.add_argument("--tail", type=float, default=50.0)
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for name in args.variants.split(","):
            record = folder / f"{name}.jsonl"
            cmd = [
                sys.executable, "-m", "deploy.launcher", "fleet", "--robots", "4",
                "--formation", "wedge", "--set", "trajectory=circle", "--clock", "sim",
                "--seed", str(args.seed), "--duration", f"{args.duration:g}",
                "--record", str(record), "--run-dir", str(folder / name),
                *variant_args(name, folder),
            ]  # fmt: skip
            done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
            if not record.exists():
                print(done.stderr, file=sys.stderr)
                return 1
            rows.append((name, figures(*edge_errors(record), args.tail)))
    base = rows[0][1]["median"]
    print(
        f"wedge on the circle, seed {args.seed}, {args.duration:g} s on the simulated clock; "
        f"5 s max of the largest edge error, every 1 s over the last {args.tail:g} s (mm)"
    )
    print("| variant | median | p90 | max | edges rms | final | median / first |")
    print("|---|---|---|---|---|---|---|")
    for name, f in rows:
        edges = " ".join(f"{v * 1e3:.1f}" for v in f["edges_rms"])
        print(
            f"| {name} | {f['median'] * 1e3:.1f} | {f['p90'] * 1e3:.1f} | {f['max'] * 1e3:.1f} "
            f"| {edges} | {f['final'] * 1e3:.1f} | {f['median'] / base:.2f} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
