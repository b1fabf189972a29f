"""Is the simulated clock faithful? The same scenarios on both clocks, side by side.

For each case (STA with the realistic camera, STA with the ideal camera at 200 Hz, CTA with
the realistic camera: the ``sim`` profile, circle, ``--duration`` seconds), ``--seeds`` runs on
the simulated clock (seeds 1..N, in this process: ``deploy.simrun.run_profile``) and
``--runs`` runs on the wall clock (``deploy/launch sim --duration S --summary F`` as a child
process, one after the other; the wall clock's camera noise is seeded too, so its spread is the
machine's timing). Prints, per case and clock, e_rms and e_max (the summary's: second half,
truth against reference) as mean and range, and the latency p50; then whether the simulated
runs' mean lies within the wall runs' range (the two clocks agree within the wall clock's
run-to-run spread).

Run: ``.venv/bin/python bench/bench_faithful.py [--duration 30] [--seeds 5] [--runs 5]
[--json OUT]`` (about 3 minutes of wall time per case for 5 wall runs of 30 s).
"""

from __future__ import annotations

import argparse
import json
import logging
import socket
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

CASES = {
    "sta-realistic": {"law": "sta", "camera": "realistic"},
    "sta-ideal": {"law": "sta", "camera": "ideal"},  # the ideal preset runs at 200 Hz
    "cta-realistic": {"law": "cta", "camera": "realistic"},
}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wall_run(case: dict, duration: float, seed: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "summary.json"
        cmd = [
            sys.executable, "-m", "deploy.launcher", "sim", "--duration", str(duration),
            "--law", case["law"], "--camera", case["camera"], "--seed", str(seed),
            "--port", str(_free_port()), "--set", f"tuio_port={_free_port()}",
            "--set", f"espino_port={_free_port()}", "--summary", str(out), "--run-dir", tmp,
        ]  # fmt: skip
        subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, timeout=duration + 120)
        return json.loads(out.read_text())


def sim_run(case: dict, duration: float, seed: int) -> dict:
    from deploy.simrun import run_profile

    return run_profile("sim", case, duration=duration, seed=seed).summary


def figures(summaries: list[dict]) -> dict:
    out = {}
    for key in ("e_rms", "e_max"):
        mm = [s[key] * 1e3 for s in summaries]
        out[key] = {"mean": statistics.fmean(mm), "min": min(mm), "max": max(mm), "runs": mm}
    out["latency_p50_ms"] = statistics.fmean(s["latency_ms"]["p50"] for s in summaries)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=30.0, help="seconds per run (30)")
    p.add_argument("--seeds", type=int, default=5, help="simulated runs per case (5)")
    p.add_argument("--runs", type=int, default=5, help="wall-clock runs per case (5)")
    p.add_argument("--cases", default=",".join(CASES), help=f"comma-separated: {', '.join(CASES)}")
    p.add_argument("--json", metavar="OUT", help="write the figures here")
    args = p.parse_args(argv)
    logging.disable(logging.INFO)
    report = {}
    print(
        "| case | clock | runs | e_rms mm: mean (range) | e_max mm: mean (range) | "
        "latency p50 ms | sim mean within wall range |"
    )
    print("|---|---|---|---|---|---|---|")
    for name in args.cases.split(","):
        case = CASES[name]
        sim = figures([sim_run(case, args.duration, s) for s in range(1, args.seeds + 1)])
        wall = figures([wall_run(case, args.duration, s) for s in range(1, args.runs + 1)])
        within = all(wall[k]["min"] <= sim[k]["mean"] <= wall[k]["max"] for k in ("e_rms", "e_max"))
        report[name] = {"sim": sim, "wall": wall, "within": within}
        for clock, f, n in (("sim", sim, args.seeds), ("wall", wall, args.runs)):
            print(
                f"| {name} | {clock} | {n} | {f['e_rms']['mean']:.2f} ({f['e_rms']['min']:.2f}-"
                f"{f['e_rms']['max']:.2f}) | {f['e_max']['mean']:.2f} ({f['e_max']['min']:.2f}-"
                f"{f['e_max']['max']:.2f}) | {f['latency_p50_ms']:.1f} | "
                f"{('yes' if within else 'no') if clock == 'sim' else ''} |",
                flush=True,
            )
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
