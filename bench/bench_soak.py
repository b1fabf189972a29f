"""The soak: one simulated hour of the ``sim`` profile under faults, with ``--summary`` and
``--record``, checked for flat memory, exact counters and a complete recording.

::

    deploy/launch sim --clock sim --duration 3600 --faults bench/soak.toml --live \\
        --summary OUT/summary.json --record OUT/soak.mcap

``bench/soak.toml``: 5 % loss on both UDP links, a controller kill every 10 minutes, a 2 s
occlusion every 7 minutes. The launcher runs as a child process; its live line (every 5
simulated seconds) gives the simulated time, against which this script samples the child's
resident memory (``/proc/<pid>/status`` ``VmRSS``) and the wall clock. The peak is the child's
``ru_maxrss``. A 60 s lap (same flags, no faults) in the same call is the speed baseline.

Checks (exit status 1, each failed one said on its own line):

- the run converges: after every fault (each kill, each occlusion) the tracking error comes
  back within the profile's bound (0.2 m) and stays there until the next one; the error is
  the summary's (truth against the reference, :mod:`components.core.metrics`) over each span
  from :data:`SETTLE_S` after a fault to the next fault, from the recording. (The summary's
  own ``converged`` judges the second half as one window: a restarted controller resumes the
  mission where it is now (DESIGN.md section 7, "The mission's epoch"), but the robot stood
  still through the restart's backoff, which doubles per restart to 8 s, and it is as far
  behind as the reference went meanwhile, up to about 0.6 m for a few seconds; so it is
  printed, not checked.)
- peak RSS < 400 MB, and the largest RSS of the last ten simulated minutes within 10 % of that
  of the second ten (the first ten hold the start-up);
- each link and bus subscription received what was sent to it less what the faults dropped
  (plus what they duplicated), from the components' own counters (the summary's ``links``):
  the camera -> bridge and gateway -> ESPino datagrams, every topic each component
  subscribes to (the controller over its last life: the recording's estimates since its
  restart). At most one datagram or sample may still be in flight when the counters are read
  (this project's tolerance: the links' and the bus's delivery takes 0.1-1.4 ms);
- the restarts equal the scheduled kills;
- the recording reads back with one message per published one (its summary section's counts
  per channel against the summary's ``messages``).

Figures: peak RSS, RSS of the second and last ten minutes, the speed (simulated s per wall s)
of the first and last ten minutes and of the lap, and the hour's speed over the lap's.

Run: ``.venv/bin/python bench/bench_soak.py [--duration 3600] [--out DIR] [--json FILE]``
(``make soak``). ``--duration`` shorter than 1200 s checks no memory drift (no windows).
"""

from __future__ import annotations

import argparse
import itertools
import json
import re
import resource
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
FAULTS = ROOT / "bench" / "soak.toml"
PEAK_MB = 400.0
DRIFT = 0.10
IN_FLIGHT = 1
#: The sim profile's converge_bound_m, and how long the loop may take to come back after a
#: fault before the bound holds again (this project's choice; measured: 6-9 s after a kill).
BOUND_M = 0.2
SETTLE_S = 30.0
TEN_MIN = 600.0
_LIVE = re.compile(r"^t=\s*([\d.]+)s")
_SPEED = re.compile(r"simulated ([\d.]+) s in ([\d.]+) s of wall time")


def _rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


def soak_profile(out: Path, kills: int) -> Path:
    """The ``sim`` profile with the controller's restart budget (``max_restarts``, default 3,
    counted over the process's life) raised to the scheduled kills plus 3: the soak kills it
    more often than a run's budget allows (this project's choice; the profile is unchanged)."""
    text = (ROOT / "deploy" / "profiles" / "sim.toml").read_text()
    marker = 'role = "controller"\n'
    assert marker in text and "max_restarts" not in text
    path = out / "sim-soak.toml"
    path.write_text(text.replace(marker, f"{marker}max_restarts = {kills + 3}\n", 1))
    return path


def launch(
    out: Path, duration: float, seed: int, faults: Path | None, profile: str | Path = "sim"
) -> dict[str, Any]:
    """One run of the launcher: its summary, samples ``(sim_s, wall_s, rss_mb)``, peak RSS."""
    cmd = [
        sys.executable, "-m", "deploy.launcher", str(profile), "--clock", "sim",
        "--duration", f"{duration:g}", "--seed", str(seed), "--live",
        "--summary", str(out / "summary.json"), "--record", str(out / "soak.mcap"),
        "--run-dir", str(out / "run"),
        *(["--faults", str(faults)] if faults else []),
    ]  # fmt: skip
    samples: list[tuple[float, float, float]] = []
    lines: list[str] = []
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    assert proc.stderr is not None
    for line in proc.stderr:
        lines.append(line)
        m = _LIVE.match(line)
        if m:
            rss = _rss_mb(proc.pid)
            if rss is not None:
                samples.append((float(m.group(1)), time.perf_counter() - t0, rss))
    rc = proc.wait()
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024  # the largest child
    speed = next((m for m in map(_SPEED.search, lines) if m), None)
    summary_path = out / "summary.json"
    return {
        "rc": rc,
        "summary": json.loads(summary_path.read_text()) if summary_path.exists() else None,
        "samples": samples,
        "peak_mb": peak,
        "speed": float(speed.group(1)) / float(speed.group(2)) if speed else None,
        "log_tail": "".join(line for line in lines[-5:] if not _LIVE.match(line)),
    }


def _window(samples: list[tuple[float, float, float]], a: float, b: float) -> list:
    return [s for s in samples if a <= s[0] <= b]


def _speed_of(samples: list[tuple[float, float, float]], a: float, b: float) -> float | None:
    w = _window(samples, a, b)
    if len(w) < 2 or w[-1][1] <= w[0][1]:
        return None
    return (w[-1][0] - w[0][0]) / (w[-1][1] - w[0][1])


def fault_times(faults: dict[str, Any], duration: float) -> list[float]:
    """The seconds at which the fault file disturbs the loop (kills, occlusions), sorted."""
    times = [f["at_s"] for f in faults.get("process", []) if f["action"] == "kill"]
    for oc in faults.get("occlusion", []):
        t = oc["at_s"]
        while t < duration:
            times.append(t)
            if "every_s" not in oc:
                break
            t += oc["every_s"]
    return sorted(t for t in times if t < duration)


def read_back(path: Path, since_ns: int) -> tuple[Any, Any, int]:
    """One pass over the recording: the reference's ``(t, p_d)``, the truth's ``(t, p)`` and
    the estimates the recorder received at or after ``since_ns``."""
    from array import array

    from components import contract
    from components.monitor.collect import open_recording

    ref, truth = (array("q"), array("d"), array("d")), (array("q"), array("d"), array("d"))
    since = 0
    entries, _ = open_recording(path)
    for t_recv, topic, m in entries:
        if topic == contract.REFERENCE:
            ref[0].append(m["t"]), ref[1].append(m["p_d"][0]), ref[2].append(m["p_d"][1])
        elif topic == contract.TRUTH:
            truth[0].append(m["t"]), truth[1].append(m["p"][0]), truth[2].append(m["p"][1])
        elif topic == contract.ESTIMATE and t_recv >= since_ns:
            since += 1
    return ref, truth, since


def recovered(ref: Any, truth: Any, faults: list[float], duration: float) -> list[dict]:
    """Per span between faults: e_max from :data:`SETTLE_S` after its fault to the next."""
    import numpy as np

    from components.clock import SIM_EPOCH_NS
    from components.core import metrics

    def cols(c: Any) -> tuple[np.ndarray, np.ndarray]:
        return np.frombuffer(c[0], dtype=np.int64), np.column_stack(
            [np.frombuffer(c[1]), np.frombuffer(c[2])]
        )

    (tr, pd), (tt, pt) = cols(ref), cols(truth)
    out = []
    edges = [0.0, *faults, duration]
    for a, b in itertools.pairwise(edges):
        start = a + SETTLE_S
        if start >= b:
            continue
        m = metrics.tracking_error(
            tr, pd, tt, pt, window=metrics.WHOLE_SPAN,
            t_from=SIM_EPOCH_NS + int(start * 1e9), t_until=SIM_EPOCH_NS + int(b * 1e9),
        )  # fmt: skip
        out.append({"from_s": start, "to_s": b, "samples": m.samples, "e_max": m.e_max})
    return out


def check(
    run: dict[str, Any], duration: float, faults: dict[str, Any], record: Path
) -> tuple[list, dict]:
    """``(failures, figures)`` of the soak's run (the module doc)."""
    from components import contract
    from components.recording.mcap_file import read_contents

    fail: list[str] = []
    s = run["summary"]
    if s is None:
        return [f"no summary (launcher exit {run['rc']}): {run['log_tail']}"], {}
    fig: dict[str, Any] = {"peak_rss_mb": round(run["peak_mb"], 1)}
    if s["duration"] < duration:  # judged on what it ran
        fail.append(f"the run stopped at {s['duration']:g} s of {duration:g}: {s.get('down')}")
        duration = s["duration"]
    kills = sum(
        1 for f in faults.get("process", []) if f["action"] == "kill" and f["at_s"] < duration
    )
    started = s["links"]["started"].get("controller", 0)
    ref, truth, estimates_since = read_back(record, started)
    spans = recovered(ref, truth, fault_times(faults, duration), duration)
    worst = max(spans, key=lambda x: -1 if x["e_max"] is None else x["e_max"], default=None)
    fig["summary_converged"] = s["converged"]
    fig["summary_e_max_mm"] = None if s["e_max"] is None else round(s["e_max"] * 1e3, 1)
    fig["spans_between_faults"] = len(spans)
    fig["worst_span_e_max_mm"] = (
        None if worst is None or worst["e_max"] is None else round(worst["e_max"] * 1e3, 1)
    )
    if not spans:
        fail.append(f"no span between faults longer than {SETTLE_S:g} s to judge convergence on")
    for sp in spans:
        if sp["e_max"] is None or sp["e_max"] > BOUND_M:
            fail.append(
                f"did not converge between faults: e_max {sp['e_max']} m over "
                f"{sp['from_s']:g}-{sp['to_s']:g} s (bound {BOUND_M:g} m)"
            )
    if run["peak_mb"] >= PEAK_MB:
        fail.append(f"peak RSS {run['peak_mb']:.0f} MB >= {PEAK_MB:g} MB")
    samples = run["samples"]
    if duration >= 2 * TEN_MIN:
        second = _window(samples, TEN_MIN, 2 * TEN_MIN)
        last = _window(samples, duration - TEN_MIN, duration)
        if not second or not last:
            fail.append("no memory sample in the second or the last ten minutes")
        else:
            a, b = max(r for *_, r in second), max(r for *_, r in last)
            fig.update(rss_second_ten_mb=round(a, 1), rss_last_ten_mb=round(b, 1))
            fig["rss_last_over_second"] = round(b / a, 3)
            if abs(b / a - 1) > DRIFT:
                fail.append(f"RSS drifted: last ten minutes {b:.0f} MB vs second ten {a:.0f} MB")
    fig["speed_first_ten"] = _speed_of(samples, 0, min(TEN_MIN, duration))
    fig["speed_last_ten"] = _speed_of(samples, max(duration - TEN_MIN, 0), duration)
    # the links: sent - dropped + duplicated == received (at most IN_FLIGHT still on its way)
    links = s["links"]
    for name in ("camera", "wheels"):
        lk = links[name]
        f = lk.get("faults", {})
        due = lk["sent"] - f.get("dropped", 0) + f.get("duplicated", 0)
        fig[f"{name}_sent_dropped_received"] = (lk["sent"], f.get("dropped", 0), lk["received"])
        if not 0 <= due - lk["received"] <= IN_FLIGHT:
            fail.append(
                f"link {name}: {lk['sent']} sent - {f.get('dropped', 0)} dropped + "
                f"{f.get('duplicated', 0)} duplicated = {due}, but {lk['received']} received"
            )
    published = links["published"]  # as the observer had them when the counters were read
    for comp, topics in sorted(links["bus"].items()):
        for topic, got in sorted(topics.items()):
            # the controller's counters start again with each life: since its last start
            due = estimates_since if comp == "controller" else published.get(topic, 0)
            if not 0 <= due - got <= IN_FLIGHT:
                fail.append(f"{comp} received {got} {topic}, {due} were published to it")
    fig["restarts"] = s["restarts"]
    if s["restarts"] != kills:
        fail.append(f"{s['restarts']} restarts for {kills} scheduled kills")
    c = read_contents(record)
    recorded: dict[str, int] = {}
    for cid, (_, topic) in c.topics.items():
        recorded[topic] = recorded.get(topic, 0) + c.counts.get(cid, 0)
    everything = {t: n for t, n in s["messages"].items() if t in contract.SCHEMAS}
    wrong = {t: (recorded.get(t, 0), n) for t, n in everything.items() if recorded.get(t, 0) != n}
    fig["recorded_messages"] = sum(recorded.values())
    if c.unfinished or wrong:
        fail.append(f"the recording does not hold one message per published one: {wrong}")
    return fail, fig


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=3600.0, help="simulated seconds")
    p.add_argument("--seed", type=int, default=9)
    p.add_argument("--out", type=Path, help="keep the runs here (default: a temporary dir)")
    p.add_argument("--json", type=Path, help="also write the figures here")
    p.add_argument("--faults", type=Path, default=FAULTS, help="fault file (default %(default)s)")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="ddr-soak-") as tmp:
        out = args.out or Path(tmp)
        (out / "lap").mkdir(parents=True, exist_ok=True)
        (out / "soak").mkdir(parents=True, exist_ok=True)
        faults = tomllib.loads(args.faults.read_text())
        kills = sum(1 for f in faults.get("process", []) if f["action"] == "kill")
        lap = launch(out / "lap", 60.0, args.seed, None)
        profile = soak_profile(out, kills)
        soak = launch(out / "soak", args.duration, args.seed, args.faults, profile)
        failures, fig = check(soak, args.duration, faults, out / "soak" / "soak.mcap")
    fig["speed_lap_60s"] = lap["speed"]
    fig["speed_hour"] = soak["speed"]
    if lap["speed"] and soak["speed"]:
        fig["hour_over_lap"] = round(soak["speed"] / lap["speed"], 3)
    for k in ("speed_first_ten", "speed_last_ten", "speed_lap_60s", "speed_hour"):
        if fig.get(k) is not None:
            fig[k] = round(fig[k], 2)
    print(json.dumps({"duration_s": args.duration, **fig}, indent=2))
    if args.json:
        args.json.write_text(json.dumps(fig, indent=2) + "\n")
    for line in failures:
        print(f"soak: FAILED: {line}", file=sys.stderr)
    if not failures:
        print("soak: every check passed", file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
