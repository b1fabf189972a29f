"""What recording, replay and the MCAP format cost, each against its baseline in the same run.

1. **Recorder overhead.** (a) The wall-clock ``sim`` profile (``deploy/launch sim --duration S
   --summary F``, every component its own process) run without and with ``--record run.mcap``,
   interleaved, ``--wall-runs`` times each (medians): CPU seconds of the whole process tree
   (the launcher hosts the recorder) per second of run, as % of one core, and the end-to-end
   latency p50 / p99 of the summary. (b) The recorder alone: the messages of a simulated run fed to
   :class:`~components.recording.mcap_file.McapRecorder`, CPU per message and % of a core at
   the default rates (the run's message rate), against the JSON Lines writer on the same
   messages.
2. **Replay throughput.** The messages of that run replayed by ``ddr-replay --rate max`` (a
   child process) to a zenoh subscriber in this process, messages per second (its own
   elapsed time, startup excluded), against a bare zenoh session (a child process) putting
   the same MessagePack payloads on the same keys as fast as it can (publishers blocking, as
   the replay's).
3. **Size.** MCAP bytes per minute of the default run (``sim`` profile, STA, circle), against
   the JSON Lines recording of the same run (both written at once).
4. **Memory.** The recorder's process RSS after one minute of the run's messages against after
   an hour of them (the same minute again and again, time shifted), one MCAP file.

Run: ``.venv/bin/python bench/bench_recording.py [--wall-s 20] [--wall-runs 3] [--sim-s 60]
[--json OUT]`` (about six minutes).
"""

from __future__ import annotations

import argparse
import io
import json
import logging
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


_TICK = os.sysconf("SC_CLK_TCK")


def tree_cpu(pid: int) -> float:
    """CPU seconds (user + system) of a process and its descendants now, from /proc."""
    total, todo = 0.0, [pid]
    while todo:
        p = todo.pop()
        try:
            stat = Path(f"/proc/{p}/stat").read_text()
            fields = stat[stat.rindex(")") + 2 :].split()
            total += (int(fields[11]) + int(fields[12])) / _TICK
            for task in Path(f"/proc/{p}/task").iterdir():
                todo += [int(c) for c in (task / "children").read_text().split()]
        except (OSError, ValueError):
            continue  # exited meanwhile
    return total


def wall_run(duration: float, record: Path | None) -> dict:
    """One wall-clock run of the ``sim`` profile: CPU % of a core of the process tree from
    "all processes ready" to one second before the end (startup excluded), latency."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "summary.json"
        cmd = [
            sys.executable, "-m", "deploy.launcher", "sim", "--duration", str(duration),
            "--port", str(_free_port()), "--set", f"tuio_port={_free_port()}",
            "--set", f"espino_port={_free_port()}", "--summary", str(out), "--run-dir", tmp,
        ]  # fmt: skip
        if record is not None:
            cmd += ["--record", str(record)]
        proc = subprocess.Popen(
            cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
        )
        assert proc.stderr is not None
        for line in proc.stderr:
            if "processes ready" in line:
                break
        cpu0, t0 = tree_cpu(proc.pid), time.monotonic()
        time.sleep(max(duration - 1.0, 0.5))
        cpu, span = tree_cpu(proc.pid) - cpu0, time.monotonic() - t0
        proc.stderr.read()
        if proc.wait(timeout=120) != 0:
            raise RuntimeError(f"deploy/launch failed ({proc.returncode})")
        s = json.loads(out.read_text())
    return {
        "cpu_pct_of_core": 100 * cpu / span,
        "latency_p50_ms": s["latency_ms"]["p50"],
        "latency_p99_ms": s["latency_ms"]["p99"],
        "messages": sum(s["messages"].values()),
    }


def recorder_alone(entries: list, duration: float, tmp: Path) -> dict:
    from components.monitor.collect import Collector
    from components.recording.mcap_file import McapRecorder

    def cost(make_sink) -> float:
        best = float("inf")
        for _ in range(3):
            sink, closer = make_sink()
            t0 = time.process_time()
            for t, topic, msg in entries:
                sink(t, topic, msg)
            closer()
            best = min(best, time.process_time() - t0)
        return best

    def mcap_sink():
        rec = McapRecorder(tmp / "alone.mcap", "ddr1")
        return rec.add, rec.close

    def jsonl_sink():
        buf = io.StringIO()
        c = Collector("ddr1", keep=False, record=buf)
        return (lambda t, topic, msg: c.add(t, topic, msg)), buf.close

    def bare():  # the collector without any recording (what both pay anyway)
        c = Collector("ddr1", keep=False)
        return (lambda t, topic, msg: c.add(t, topic, msg)), lambda: None

    base, mcap, jsonl = cost(bare), cost(mcap_sink), cost(jsonl_sink)
    n = len(entries)
    return {
        "messages": n,
        "rate_per_s": n / duration,
        "mcap_us_per_msg": 1e6 * (mcap - base) / n,
        "jsonl_us_per_msg": 1e6 * (jsonl - base) / n,
        "mcap_pct_of_core": 100 * (mcap - base) / duration,
        "jsonl_pct_of_core": 100 * (jsonl - base) / duration,
    }


def _rss_mb() -> float:
    pages = int(Path("/proc/self/statm").read_text().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 1e6


def memory_hour(entries: list, duration: float, tmp: Path) -> dict:
    from components.recording.mcap_file import McapRecorder

    rec = McapRecorder(tmp / "hour.mcap", "ddr1")
    span = int(duration * 1e9)
    reps = max(1, round(3600 / duration))
    rss = []
    for k in range(reps):
        off = k * span
        for t, topic, msg in entries:
            shifted = {**msg, "t": msg["t"] + off}
            if shifted.get("t_capture"):
                shifted["t_capture"] += off
            rec.add(t + off, topic, shifted)
        if k == 0 or k == reps - 1:
            rss.append(_rss_mb())
    rec.close()
    return {
        "minutes": reps * duration / 60,
        "rss_MB_first": rss[0],
        "rss_MB_last": rss[-1],
        "file_MB": (tmp / "hour.mcap").stat().st_size / 1e6,
    }


BARE_PUBLISHER = """
import sys, time, msgpack, zenoh
ep, path = sys.argv[1], sys.argv[2]
items = msgpack.unpackb(open(path, "rb").read())
conf = zenoh.Config()
conf.insert_json5("mode", '"peer"')
conf.insert_json5("connect/endpoints", f'["{ep}"]')
conf.insert_json5("scouting/multicast/enabled", "false")
with zenoh.open(conf) as s:
    pubs = {}
    for key, _ in items:
        if key not in pubs:
            pubs[key] = s.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK,
                                            express=True)
    deadline = time.monotonic() + 3
    while time.monotonic() < deadline:
        if all(p.matching_status.matching for p in pubs.values()):
            break
        time.sleep(0.01)
    t0 = time.perf_counter()
    for key, payload in items:
        pubs[key].put(payload)
    print(len(items), time.perf_counter() - t0, flush=True)
    time.sleep(0.5)
"""


def throughput(mcap: Path, entries: list, tmp: Path) -> dict:
    import msgpack

    from components import bus, contract
    from components.core import messages

    ep = f"tcp/127.0.0.1:{_free_port()}"
    got = [0]
    lock = threading.Lock()

    def on_raw(_k: str, _p: bytes, _t: int) -> None:
        with lock:
            got[0] += 1

    items = [
        (contract.key("ddr1", topic), messages.encode(topic, msg))
        for _, topic, msg in sorted(entries, key=lambda e: e[2]["t"])
    ]
    payloads = tmp / "payloads.msgpack"
    payloads.write_bytes(msgpack.packb(items))
    out: dict = {"messages": len(items)}
    with bus.open_node("bench", bus.BusOptions(listen=(ep,))) as node:
        node.subscribe_raw(contract.robot_keys("ddr1"), on_raw)
        p = subprocess.run(
            [sys.executable, "-m", "components.recording.replay", str(mcap), "--rate", "max",
             "--connect", ep],
            cwd=ROOT, capture_output=True, text=True, check=True, timeout=300,
        )  # fmt: skip
        words = p.stdout.split()
        n, secs = int(words[words.index("published") + 1]), float(words[words.index("in") + 1])
        time.sleep(0.5)
        with lock:
            out["replay"] = {"per_s": n / secs, "published": n, "received": got[0]}
            got[0] = 0
        p = subprocess.run(
            [sys.executable, "-c", BARE_PUBLISHER, ep, str(payloads)],
            cwd=ROOT, capture_output=True, text=True, check=True, timeout=300,
        )  # fmt: skip
        n_s, secs_s = p.stdout.split()
        time.sleep(0.2)
        with lock:
            out["bare_zenoh"] = {"per_s": int(n_s) / float(secs_s), "received": got[0]}
    out["replay_over_bare"] = out["replay"]["per_s"] / out["bare_zenoh"]["per_s"]
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wall-s", type=float, default=20.0)
    ap.add_argument("--sim-s", type=float, default=60.0)
    ap.add_argument("--wall-runs", type=int, default=3, help="wall runs per arm (median)")
    ap.add_argument("--json", metavar="OUT")
    args = ap.parse_args()
    logging.disable(logging.WARNING)
    from components.recording.mcap_file import McapRecorder
    from deploy.simrun import run_profile

    results: dict = {}
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        # 3. size, and the messages for 1b and 2: one simulated run, both formats at once
        mcap, jsonl = tmp / "run.mcap", tmp / "run.jsonl"
        rec = McapRecorder(mcap, "ddr1")
        with open(jsonl, "w") as f:
            out = run_profile("sim", {}, duration=args.sim_s, record=f, sinks=[rec], keep=True)
        rec.close()
        entries = out.collector.snapshot()
        per_min = 60 / args.sim_s
        results["size"] = {
            "mcap_MB_per_min": mcap.stat().st_size * per_min / 1e6,
            "jsonl_MB_per_min": jsonl.stat().st_size * per_min / 1e6,
        }
        results["size"]["mcap_over_jsonl"] = (
            results["size"]["mcap_MB_per_min"] / results["size"]["jsonl_MB_per_min"]
        )
        results["recorder_alone"] = recorder_alone(entries, args.sim_s, tmp)
        results["replay_throughput"] = throughput(mcap, entries, tmp)
        results["memory"] = memory_hour(entries, args.sim_s, tmp)
        # 1a. the wall clock, without and with the recorder, interleaved; the median of each
        arms: dict[str, list[dict]] = {"without": [], "with": []}
        for _ in range(args.wall_runs):
            arms["without"].append(wall_run(args.wall_s, None))
            arms["with"].append(wall_run(args.wall_s, tmp / "wall.mcap"))
        without, with_rec = (
            {k: statistics.median(r[k] for r in arms[arm]) for k in arms[arm][0]}
            for arm in ("without", "with")
        )
        results["wall_overhead"] = {
            "without": without,
            "with_mcap": with_rec,
            "cpu_pct_of_core_added": with_rec["cpu_pct_of_core"] - without["cpu_pct_of_core"],
            "latency_p50_ratio": with_rec["latency_p50_ms"] / without["latency_p50_ms"],
            "latency_p99_ratio": with_rec["latency_p99_ms"] / without["latency_p99_ms"],
        }
    w, r, t, s, m = (
        results["wall_overhead"],
        results["recorder_alone"],
        results["replay_throughput"],
        results["size"],
        results["memory"],
    )
    print(f"{os.cpu_count()} cores; wall runs {args.wall_s:g} s, simulated run {args.sim_s:g} s")
    print(
        f"recorder, wall clock (median of {args.wall_runs}): tree CPU "
        f"{w['without']['cpu_pct_of_core']:.1f} -> "
        f"{w['with_mcap']['cpu_pct_of_core']:.1f} % of a core "
        f"(+{w['cpu_pct_of_core_added']:.1f}); latency p50 "
        f"{w['without']['latency_p50_ms']:.2f} -> {w['with_mcap']['latency_p50_ms']:.2f} ms "
        f"(x{w['latency_p50_ratio']:.3f}), p99 {w['without']['latency_p99_ms']:.2f} -> "
        f"{w['with_mcap']['latency_p99_ms']:.2f} ms (x{w['latency_p99_ratio']:.3f})"
    )
    print(
        f"recorder alone: {r['rate_per_s']:.0f} msg/s; MCAP {r['mcap_us_per_msg']:.0f} us/msg = "
        f"{r['mcap_pct_of_core']:.2f} % of a core; JSONL {r['jsonl_us_per_msg']:.0f} us/msg = "
        f"{r['jsonl_pct_of_core']:.2f} % (MCAP/JSONL x"
        f"{r['mcap_us_per_msg'] / r['jsonl_us_per_msg']:.2f})"
    )
    print(
        f"replay --rate max: {t['replay']['per_s']:.0f} msg/s "
        f"({t['replay']['received']}/{t['messages']} received); bare zenoh "
        f"{t['bare_zenoh']['per_s']:.0f} msg/s ({t['bare_zenoh']['received']} received); "
        f"replay/bare x{t['replay_over_bare']:.3f}"
    )
    print(
        f"size per minute: MCAP {s['mcap_MB_per_min']:.2f} MB, JSONL {s['jsonl_MB_per_min']:.2f} "
        f"MB (MCAP/JSONL x{s['mcap_over_jsonl']:.3f})"
    )
    print(
        f"memory: recorder process RSS {m['rss_MB_first']:.1f} MB after {args.sim_s:g} s of "
        f"messages, {m['rss_MB_last']:.1f} MB after {m['minutes']:.0f} min "
        f"(x{m['rss_MB_last'] / m['rss_MB_first']:.3f}); file {m['file_MB']:.0f} MB"
    )
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
