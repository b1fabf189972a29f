"""Per-frame cost of the four loop components' logic, warm, on the frames of a real run.

One run of the default scenario on the simulated clock (``deploy/launch sim --clock sim
--seed 3``, ``--law`` as given) records what each loop component's handler received: the
bridge's TUIO datagrams (with the clock's ``now_ns``), the estimator's ``vision/pose``
bodies, the controller's ``estimate`` bodies and the gateway's ``cmd/wheels`` bodies (each
with its ``monotonic``), already decoded as the bus delivers them. Then each component's
logic alone is fed its recorded inputs, from a fresh logic object built from the same
config, ``--repeat`` times; the least time per frame is printed:

* vision-bridge: ``BridgeLogic.on_tuio(datagram, t)`` (TUIO frame -> pose body);
* estimator: ``EstimatorLogic.on_pose(pose)`` (-> estimate body);
* controller: ``ControllerLogic.on_estimate(estimate, mono)`` (-> wheel command and
  reference bodies);
* gateway: ``GatewayLogic.on_command(command, mono)`` and the wheel packet's two bytes
  (``wire.encode_wheel_packet``).

With ``--profile``, cProfile's top frames (own time) of each component's replay are printed
too. With ``--against REV``, the same is run in ``git archive REV`` (each tree in a child
process of its own, alternated ``--rounds`` times, least kept) and the two trees are printed
side by side with their ratio, and whether each component's outputs (every body it returned)
are the same in both, else the largest difference of their numbers (relative to max(1, |x|);
each tree's component is fed its own run's inputs, so a difference upstream shows downstream
too): a cut that changes no published number keeps them the same.

Run: ``.venv/bin/python bench/bench_frame.py [--law sta] [--duration 60] [--repeat 5]
[--profile] [--against REV] [--rounds 3]``.
"""

from __future__ import annotations

import argparse
import cProfile
import hashlib
import json
import os
import pstats
import subprocess
import sys
import time
from pathlib import Path

from trees import revision_tree

ROOT = Path(__file__).resolve().parent.parent
COMPONENTS = ("vision_bridge", "estimator", "controller", "gateway")


def record(law: str, duration: float) -> dict:
    """Each loop component's inputs and config in one simulated-clock run (the tree on
    ``PYTHONPATH``): the handlers are wrapped, in this process only, to keep their inputs."""
    from components.controller.main import Controller
    from components.estimator.main import Estimator
    from components.gateway.main import Gateway
    from components.vision_bridge.main import VisionBridge
    from deploy.simrun import run_profile

    rec: dict = {name: {"inputs": []} for name in COMPONENTS}

    def wrap(cls, method: str, name: str, args_of) -> None:
        inner = getattr(cls, method)

        def handler(self, *args):
            r = rec[name]
            if not r["inputs"]:
                r["config"] = self.config
                r["epoch"] = getattr(self.logic, "_epoch_ns", None)
            r["inputs"].append(args_of(self, *args))
            return inner(self, *args)

        setattr(cls, method, handler)

    wrap(VisionBridge, "on_datagram", "vision_bridge", lambda s, d, _src: (d, s.clock.now_ns()))
    wrap(Estimator, "on_pose", "estimator", lambda s, m: (m,))
    wrap(Controller, "on_estimate", "controller", lambda s, m: (m, s.clock.monotonic()))
    wrap(Gateway, "on_command", "gateway", lambda s, m: (m, s.clock.monotonic()))
    run_profile("sim", {"law": law}, duration=duration, seed=3, keep_messages=False)
    return rec


def replayer(name: str, r: dict):
    """A function that feeds component ``name`` all its recorded inputs from a fresh logic
    object and returns the bodies it gave (or the reason it rejected a frame)."""
    from components.controller.logic import ControllerLogic
    from components.core import wire
    from components.estimator.logic import EstimatorLogic
    from components.gateway.logic import GatewayLogic
    from components.vision_bridge.logic import BridgeLogic

    config, inputs = r["config"], r["inputs"]
    latency = int(config.latency_ms * 1e6) if name == "vision_bridge" else 0

    def run() -> list:
        out = []
        add = out.append
        if name == "vision_bridge":
            logic = BridgeLogic(config)
            for data, now in inputs:
                try:
                    add(logic.on_tuio(data, now - latency))
                except ValueError as exc:
                    add(getattr(exc, "reason", "error"))
        elif name == "estimator":
            logic = EstimatorLogic(config)
            for (msg,) in inputs:
                try:
                    add(logic.on_pose(msg))
                except ValueError as exc:
                    add(getattr(exc, "reason", "error"))
        elif name == "controller":
            logic = ControllerLogic(config)
            logic.resume_at(r["epoch"])
            for msg, mono in inputs:
                try:
                    add(logic.on_estimate(msg, mono))
                except ValueError as exc:
                    add(getattr(exc, "reason", "error"))
        else:
            logic = GatewayLogic(config)
            encode = wire.encode_wheel_packet
            for msg, mono in inputs:
                try:
                    pkt = logic.on_command(msg, mono)
                except ValueError as exc:
                    add(getattr(exc, "reason", "error"))
                    continue
                add((pkt, encode(pkt.right, pkt.left)))
        return out

    return run


def digest(outputs: list) -> str:
    """A digest of a component's outputs: the same numbers give the same digest."""
    return hashlib.sha256(repr(outputs).encode()).hexdigest()[:12]


def numbers(value, out: list[float]) -> list[float]:
    """Every number in ``value`` (bodies, tuples, packets), in order, as floats."""
    if isinstance(value, bool | int | float):
        out.append(float(value))
    elif isinstance(value, dict):
        for v in value.values():
            numbers(v, out)
    elif isinstance(value, list | tuple):
        for v in value:
            numbers(v, out)
    elif hasattr(value, "__dataclass_fields__"):
        numbers([getattr(value, f) for f in value.__dataclass_fields__], out)
    return out


def largest_difference(a: list[float], b: list[float]) -> float | None:
    """The largest |a - b| relative to max(1, |a|) of two trees' numbers (None: they
    differ in kind or count)."""
    if len(a) != len(b):
        return None
    return max((abs(x - y) / max(1.0, abs(x)) for x, y in zip(a, b, strict=True)), default=0.0)


def child(law: str, duration: float, repeat: int, profile: bool) -> dict:
    """Record, then time each component's replay in this process (the tree on PYTHONPATH)."""
    import logging

    logging.disable(logging.CRITICAL)
    rec = record(law, duration)
    result = {}
    for name in COMPONENTS:
        run = replayer(name, rec[name])
        n = len(rec[name]["inputs"])
        outputs = run()  # warm-up, and the outputs to compare
        best = float("inf")
        for _ in range(repeat):
            t0 = time.perf_counter_ns()
            run()
            best = min(best, time.perf_counter_ns() - t0)
        entry = {"frames": n, "us": best / 1e3 / n, "digest": digest(outputs)}
        entry["numbers"] = numbers(outputs, [])
        if profile:
            prof = cProfile.Profile()
            prof.runcall(run)
            stats = pstats.Stats(prof)
            rows = []
            for (file, line, func), (_cc, calls, tt, _ct, _) in stats.stats.items():
                where = f"{Path(file).parent.name}/{Path(file).name}:{line}" if line else file
                rows.append((tt, f"{where}({func})", calls))
            rows.sort(reverse=True)
            entry["top"] = [(1e6 * tt / n, what, calls / n) for tt, what, calls in rows[:10]]
        result[name] = entry
    return result


def run_child(tree: Path, args: argparse.Namespace, profile: bool) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", "--law", args.law,
           "--duration", str(args.duration), "--repeat", str(args.repeat)]  # fmt: skip
    if profile:
        cmd.append("--profile")
    p = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, check=False)
    if p.returncode != 0:
        raise SystemExit(f"bench_frame: the run in {tree} failed:\n{p.stderr[-3000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def best_of(runs: list[dict]) -> dict:
    return {name: {**runs[0][name], "us": min(r[name]["us"] for r in runs)} for name in COMPONENTS}


def print_profile(label: str, res: dict) -> None:
    for name in COMPONENTS:
        print(f"\n{label} {name}: cProfile top frames, own time (us per frame, calls per frame)")
        for us, what, calls in res[name].get("top", []):
            print(f"  {us:7.2f} us  {calls:5.1f}  {what}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--law", default="sta", help="the controller's law (sta)")
    ap.add_argument("--duration", type=float, default=60.0, help="simulated s recorded (60)")
    ap.add_argument("--repeat", type=int, default=5, help="replays per child, least kept (5)")
    ap.add_argument("--rounds", type=int, default=3, help="alternations with --against (3)")
    ap.add_argument("--profile", action="store_true", help="print cProfile's top frames")
    ap.add_argument("--against", help="git revision to run side by side")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(child(args.law, args.duration, args.repeat, args.profile)))
        return 0
    print(
        f"warm per-frame cost of each component's logic: sim --clock sim --seed 3 --law "
        f"{args.law}, {args.duration:g} simulated s recorded, least of {args.repeat} replays"
    )
    if args.against is None:
        res = best_of([run_child(ROOT, args, args.profile)])
        for name in COMPONENTS:
            r = res[name]
            print(f"  {name:14s} {r['frames']:6d} frames  {r['us']:7.2f} us/frame")
        if args.profile:
            print_profile("this tree", res)
        return 0
    with revision_tree(ROOT, args.against, "bench_frame") as base:
        old, new = [], []
        for i in range(args.rounds):
            profile = args.profile and i == 0
            old.append(run_child(base, args, profile))
            new.append(run_child(ROOT, args, profile))
        a, b = best_of(old), best_of(new)
    print(f"  {'component':14s} {'frames':>6s}  {args.against:>10s}  this tree  ratio  outputs")
    for name in COMPONENTS:
        if a[name]["digest"] == b[name]["digest"]:
            same = "the same"
        else:
            diff = largest_difference(a[name]["numbers"], b[name]["numbers"])
            same = "DIFFER" if diff is None else f"differ by at most {diff:.1e} (relative)"
        print(
            f"  {name:14s} {b[name]['frames']:6d}  {a[name]['us']:7.2f} us  {b[name]['us']:7.2f} "
            f"us  {b[name]['us'] / a[name]['us']:.3f}  {same}"
        )
    if args.profile:
        print_profile(args.against, old[0])
        print_profile("this tree", new[0])
    return 0


if __name__ == "__main__":
    sys.exit(main())
