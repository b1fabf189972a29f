"""``deploy/launch <profile>``: start a profile's processes, supervise them, stop them cleanly.

::

    deploy/launch sim --duration 60 --law sta --trajectory circle --summary out/summary.json \\
        --plots out/plots --live

The profile (a name in ``deploy/profiles`` or a path) lists the processes in start order; each
is started once the one before it is ready (its liveliness token ``ddr/<robot>/alive/<comp>``,
seen through the launcher's own bus session). A crashed process is restarted with exponential
backoff up to its restart limit; a critical process that stays down stops the run with an
error. Ctrl-C, SIGTERM or the end of ``--duration`` (counted from the moment everything is
ready) stop every process: SIGTERM to each process group, SIGKILL after ``--grace`` seconds.
Logs go to ``<run-dir>/logs/<process>.log``.

With ``--summary``, ``--plots``, ``--record`` or ``--live`` the launcher also subscribes to the
robot's topics during the run (the same collector ``ddr-monitor`` uses) and writes the summary
JSON (:mod:`components.monitor.summary`) and the plots at the end.

Exit status: 0 after a normal stop, 1 when a process failed or did not start or when a
judged run did not converge (the summary's ``converged`` false: the profile's
``converge_bound_m``), 2 for bad options or a bad profile.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import shutil
import signal
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

from components import contract
from deploy.faults import FaultFileError, WallFaults
from deploy.profile import (
    ProfileError,
    ResolvedProcess,
    check_overrides,
    load_profile,
    resolve,
    resolve_vars,
)
from deploy.supervisor import StartError, Supervisor

log = logging.getLogger("ddr.launch")


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="deploy/launch",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "profile",
        help="profile name in deploy/profiles (sim, real, multihost, ...) "
        "or a path to a profile TOML file",
    )
    p.add_argument("--robot", help="robot id (profile default: ddr1)")
    p.add_argument(
        "--port", type=int, help="zenoh TCP port where the processes meet (sim default 7447)"
    )
    p.add_argument(
        "--duration",
        type=float,
        default=0.0,
        help="stop after S seconds once everything is ready (0 = until Ctrl-C)",
    )
    p.add_argument("--law", choices=contract.LAW_NAMES)
    p.add_argument("--trajectory", choices=contract.TRAJECTORY_NAMES)
    p.add_argument("--camera", choices=("realistic", "ideal"), help="camera emulator model")
    p.add_argument("--fps", type=float, help="camera frame rate")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="VAR=VALUE",
        help="set any profile variable (repeatable), e.g. --set espino_host=10.0.0.7",
    )
    p.add_argument("--host-group", help="start only this machine's processes (multihost)")
    p.add_argument(
        "--faults",
        metavar="FILE.toml",
        help="fault schedule: link faults, process kills/freezes, occlusions "
        "(deploy/profiles/README.md, Faults)",
    )
    p.add_argument("--summary", metavar="FILE.json", help="write the run summary here")
    p.add_argument("--plots", metavar="DIR", help="write the run's plots (PNG) here")
    p.add_argument(
        "--record",
        metavar="FILE.mcap|FILE.jsonl",
        help="record every message: MCAP for a .mcap name (Foxglove's channels, metadata, the "
        "summary attached), JSON Lines otherwise",
    )
    p.add_argument("--live", action="store_true", help="print a live status line")
    p.add_argument(
        "--foxglove",
        type=int,
        nargs="?",
        const=8765,
        metavar="PORT",
        help="serve the run live to Foxglove / Lichtblick on ws://127.0.0.1:PORT "
        "(default 8765; on --clock sim pair it with --speed 1)",
    )
    p.add_argument(
        "--run-dir",
        default="out",
        help="run directory; logs in <run-dir>/logs (default %(default)s)",
    )
    p.add_argument(
        "--grace",
        type=float,
        default=5.0,
        help="seconds between SIGTERM and SIGKILL at stop (default %(default)s)",
    )
    p.add_argument(
        "--dry-run", action="store_true", help="print the resolved command lines and exit"
    )
    p.add_argument(
        "--clock",
        choices=("wall", "sim"),
        default="wall",
        help="wall: one process per component over zenoh, in real time (default); sim: every "
        "component in this process on the simulated clock and the in-memory bus",
    )
    p.add_argument(
        "--seed",
        type=int,
        help="seed of the camera's noise and losses and of the link faults (sim default 0)",
    )
    p.add_argument(
        "--speed",
        type=_speed,
        default=None,
        metavar="max|X",
        help="--clock sim: max (default, as fast as possible) or X times real time",
    )
    args = p.parse_args(argv)
    # 'nan < 0' is False: check finiteness first, so NaN/inf never reach the run loop.
    for opt, value in (("--duration", args.duration), ("--grace", args.grace)):
        if not math.isfinite(value) or value < 0:
            p.error(f"{opt} must be a finite number >= 0, got {value!r}")
    if args.fps is not None and not (math.isfinite(args.fps) and 0 < args.fps <= 1000):
        p.error(f"--fps must be a finite number in (0, 1000], got {args.fps!r}")
    if args.port is not None and not 0 < args.port < 65536:
        p.error(f"--port must be 1..65535, got {args.port}")
    if args.foxglove is not None and not 0 <= args.foxglove < 65536:
        p.error(f"--foxglove must be a port 0..65535, got {args.foxglove}")
    return args


def _speed(text: str) -> float | None:
    from deploy.simrun import parse_speed

    return parse_speed(text)


def overrides(args: argparse.Namespace) -> dict[str, Any]:
    """Template variables from the command line (``--set`` last, so it wins)."""
    fps = args.fps
    values: dict[str, Any] = {
        "robot": args.robot,
        "port": args.port,
        "law": args.law,
        "trajectory": args.trajectory,
        "camera": args.camera,
        "fps": (int(fps) if fps is not None and float(fps).is_integer() else fps),
        "duration": args.duration,
        "seed": args.seed if args.seed is not None else (0 if args.clock == "sim" else None),
        "run_dir": str(Path(args.run_dir).resolve()),
    }
    for item in args.set:
        name, sep, value = item.partition("=")
        if not sep or not name.isidentifier():
            raise ProfileError(f"--set wants VAR=VALUE, got {item!r}")
        values[name] = value
    return values


class BusWatch:
    """The launcher's own bus session: liveliness of the components, and the collector.

    Opened on first use (so that a router process in the profile can be started first).
    """

    def __init__(
        self,
        robot: str,
        mode: str,
        listen: Sequence[str],
        connect: Sequence[str],
        collector: Any | None = None,
        zenoh_config: str | None = None,
        open_timeout_s: float | None = None,
    ) -> None:
        self.robot = robot
        self.open_timeout_s = open_timeout_s
        self.mode = mode
        self.listen = tuple(listen)
        self.connect = tuple(connect)
        self.collector = collector
        self.zenoh_config = zenoh_config or None
        self.node: Any | None = None
        self._alive: set[str] = set()
        self._lock = threading.Lock()

    def open(self) -> None:
        if self.node is not None:
            return
        from components import bus  # zenoh only when a bus is needed

        try:
            options = bus.BusOptions(
                robot=self.robot,
                mode=self.mode,
                listen=self.listen,
                connect=self.connect,
                zenoh_config=self.zenoh_config,
                open_timeout_s=self.open_timeout_s,
            )
            self.node = bus.Node(
                "launcher", options, {"listen": list(self.listen), "connect": list(self.connect)}
            )
        except bus.BusError as exc:
            raise StartError(f"the launcher's bus session: {exc}") from None
        self.node.watch_alive(self._on_alive)
        if self.collector is not None:
            self.node.subscribe_raw(contract.robot_keys(self.robot), self.collector.on_raw)
        log.info(
            "bus: %s session, listen %s, connect %s",
            self.mode,
            list(self.listen),
            list(self.connect),
        )

    def _on_alive(self, component: str, alive: bool) -> None:
        with self._lock:
            (self._alive.add if alive else self._alive.discard)(component)

    def alive(self, component: str) -> bool:
        self.open()
        with self._lock:
            return component in self._alive

    def alive_set(self) -> set[str]:
        with self._lock:
            return set(self._alive)

    def status(self, component: str, timeout: float = 2.0) -> dict[str, Any] | None:
        if self.node is None or not component:
            return None
        from components import bus

        return bus.query_status(self.node, component, timeout=timeout)

    def close(self) -> None:
        if self.node is not None:
            self.node.close()
            self.node = None


class _Live:
    """The live status line: rewritten in place on a terminal, one line every 5 s otherwise."""

    def __init__(self, stream: IO[str]) -> None:
        self.stream = stream
        self.tty = stream.isatty()
        self.period = 0.5 if self.tty else 5.0
        self.next = 0.0
        self.width = 0

    def show(self, line: str, now: float) -> None:
        if now < self.next:
            return
        self.next = now + self.period
        if self.tty:
            cols = shutil.get_terminal_size((120, 24)).columns
            self.stream.write("\r" + line[: max(cols - 1, 20)] + "\033[K")
            self.width = len(line)
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def end(self) -> None:
        if self.tty and self.width:
            self.stream.write("\n")
            self.stream.flush()


def _install_stop(stop: threading.Event) -> None:
    def handler(signum: int, _frame: object) -> None:
        if not stop.is_set():
            log.info("%s, stopping", signal.Signals(signum).name)
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)


class _ClearLineHandler(logging.StreamHandler):  # type: ignore[type-arg]
    """On a terminal, clear the live status line before a log line (it is redrawn after)."""

    def emit(self, record: logging.LogRecord) -> None:
        if self.stream.isatty():
            self.stream.write("\r\033[K")
        super().emit(record)


def _setup_logging(log_dir: Path) -> None:
    root = logging.getLogger()
    root.setLevel(logging.INFO)
    fmt = logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s")
    stderr = _ClearLineHandler(sys.stderr)
    stderr.setFormatter(logging.Formatter("launch: %(message)s"))
    stderr.setLevel(logging.INFO)
    filelog = logging.FileHandler(log_dir / "launcher.log")
    filelog.setFormatter(fmt)
    root.addHandler(stderr)
    root.addHandler(filelog)


def _write_json(path: str, data: dict[str, Any]) -> None:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(data, indent=2) + "\n")


def _gains(procs: Sequence[ResolvedProcess]) -> dict[str, Any]:
    """The controller's ``[controller]`` table of its ``--config`` file (empty without one)."""
    import tomllib

    for proc in procs:
        if proc.spec.component != "controller" or "--config" not in proc.argv:
            continue
        path = proc.argv[proc.argv.index("--config") + 1]
        try:
            with open(path, "rb") as f:
                return dict(tomllib.load(f).get("controller", {}))
        except (OSError, tomllib.TOMLDecodeError):
            return {}
    return {}


def _recording(
    args: argparse.Namespace,
    profile: Any,
    values: dict[str, str],
    procs: Sequence[ResolvedProcess],
) -> Any:
    """``--record``: the :class:`~components.monitor.collect.Recording` (None without)."""
    if not args.record:
        return None
    from components.monitor.collect import Recording

    meta = {
        "profile": profile.name,
        "clock": args.clock,
        "law": values.get("law", ""),
        "trajectory": values.get("trajectory", ""),
        "seed": values.get("seed", ""),
        "gains": json.dumps(_gains(procs), sort_keys=True),
    }
    return Recording(args.record, values["robot"], meta)


def _attachments(
    profile: Any,
    values: dict[str, str],
    procs: Sequence[ResolvedProcess],
    summary: dict[str, Any] | None,
) -> list[tuple[str, str, bytes]]:
    """The MCAP attachments of a run: its summary and the resolved profile."""
    resolved = {
        "name": profile.name,
        "path": str(profile.path),
        "variables": dict(values),
        "processes": [{"name": p.name, "argv": list(p.argv)} for p in procs],
    }
    out = [("profile.json", "application/json", json.dumps(resolved, indent=2).encode())]
    if summary is not None:
        out.append(("summary.json", "application/json", json.dumps(summary, indent=2).encode()))
    return out


def _bridge(args: argparse.Namespace, robot: str) -> Any:
    """``--foxglove [PORT]``: the live bridge (None without); a port in use raises
    :class:`~components.recording.live.BridgeError` before anything starts."""
    if args.foxglove is None:
        return None
    from components.recording.live import FoxgloveBridge

    bridge = FoxgloveBridge(robot, port=args.foxglove)
    print(f"launch: Foxglove live view on {bridge.url}", file=sys.stderr, flush=True)
    return bridge


def _router_unusable(connect: Sequence[str], procs: Sequence[ResolvedProcess]) -> str | None:
    """Why the endpoints the launcher's session connects to (a router) cannot be used, or None.

    A host that does not resolve is refused at once. A router this launch does not start
    itself (another machine's host group) must accept connections within the readiness
    timeout of the first process; a router it starts (a ``ready = "tcp"`` process on the same
    port, whatever the protocol or the host's spelling) is judged by that process's readiness.
    Nothing has been started when this refuses, so nothing is left retrying.
    """
    from components import bus

    def port(ep: str) -> str:
        return ep.partition("?")[0].partition("#")[0].rpartition(":")[2]

    served = {port(p.ready_endpoint) for p in procs if p.spec.ready == "tcp"}
    timeout = procs[0].spec.ready_timeout_s if procs else 0.0
    for ep in connect:
        why = bus.unresolved(ep)
        if why is not None:
            return f"router {ep}: {why}; set its address with --set router=tcp/<host>:<port>"
        if port(ep) in served:
            continue
        deadline = time.monotonic() + timeout
        why = bus.unreachable(ep)
        if why is not None:
            log.info("waiting up to %g s for the router at %s: %s", timeout, ep, why)
        while why is not None and time.monotonic() < deadline:
            time.sleep(0.2)
            why = bus.unreachable(ep)
        if why is not None:
            return (
                f"router {ep} not reachable after {timeout:g} s: {why}; is the router's "
                "host group running, and is --set router= its address?"
            )
    return None


def run(args: argparse.Namespace) -> int:
    """Launch, supervise, stop; see the module docstring."""
    profile = load_profile(args.profile)
    given = overrides(args)
    check_overrides(profile, (item.partition("=")[0] for item in args.set))
    values = resolve_vars(profile, given)
    faults = None
    if args.faults:  # checked before anything starts (exit 2); deploy/faults.py
        faults = WallFaults.load(args.faults, profile, values, args.host_group)
        if args.clock == "wall":
            values.update(faults.bind())  # starts the fault proxies the senders point at
        else:  # the simulated links carry the link faults; the camera, the occlusion
            values.update(faults.occlusion_vars())
            values.update(faults.disturbance_vars())
    procs: tuple[ResolvedProcess, ...] = resolve(profile, values, sys.executable, args.host_group)
    if args.dry_run:
        for p in procs:
            print(f"{p.name} [{p.spec.ready}]: {' '.join(p.argv)}")
        if faults is not None:
            print("\n".join(f"fault: {line}" for line in faults.plan.describe()))
            faults.close()
        return 0
    if args.clock == "sim":
        from deploy.simrun import check_simulable

        check_simulable(profile, procs)  # before anything is written
    from components.recording.live import BridgeError

    try:
        bridge = _bridge(args, values["robot"])
    except BridgeError as exc:
        if faults is not None:
            faults.close()
        print(f"deploy/launch: --foxglove: {exc}", file=sys.stderr)
        return 2
    try:
        return _run_observed(args, profile, values, procs, faults, bridge)
    finally:
        if bridge is not None:
            bridge.close()


def _run_observed(
    args: argparse.Namespace,
    profile: Any,
    values: dict[str, str],
    procs: tuple[ResolvedProcess, ...],
    faults: WallFaults | None,
    bridge: Any,
) -> int:
    run_dir = Path(args.run_dir)
    log_dir = run_dir / "logs"
    log_dir.mkdir(parents=True, exist_ok=True)
    _setup_logging(log_dir)
    try:
        recording = _recording(args, profile, values, procs)
    except OSError as exc:
        if faults is not None:
            faults.close()
        print(f"deploy/launch: --record: {exc}", file=sys.stderr)
        return 2
    sinks = [*([] if recording is None else recording.sinks), *([bridge] if bridge else [])]
    summary = None
    try:
        if args.clock == "sim":
            rc, summary = _run_sim(args, profile, values, procs, log_dir, faults, recording, sinks)
        else:
            rc, summary = _run_wall(args, profile, values, procs, log_dir, faults, recording, sinks)
    finally:
        if recording is not None:
            recording.close(_attachments(profile, values, procs, summary))
    return rc


def _run_wall(
    args: argparse.Namespace,
    profile: Any,
    values: dict[str, str],
    procs: tuple[ResolvedProcess, ...],
    log_dir: Path,
    faults: WallFaults | None,
    recording: Any,
    sinks: list[Any],
) -> tuple[int, dict[str, Any] | None]:
    """The wall clock: one process per component (the module doc)."""
    from deploy.profile import fill

    connect = [fill(e, values) for e in profile.bus.connect]
    why = _router_unusable(connect, procs)
    if why:
        log.error("%s", why)
        return 1, None
    collector = None
    observe = bool(args.summary or args.plots or args.record or args.live or sinks)
    if observe:
        from components.monitor.collect import Collector

        collector = Collector(
            values["robot"],
            keep=bool(args.summary or args.plots),
            record=None if recording is None else recording.file,
            sinks=sinks,
        )
    watch = BusWatch(
        values["robot"],
        profile.bus.mode,
        [fill(e, values) for e in profile.bus.listen],
        connect,
        collector,
        zenoh_config=fill(profile.bus.zenoh_config, values),
        open_timeout_s=procs[0].spec.ready_timeout_s if procs else None,
    )
    stop = threading.Event()
    _install_stop(stop)
    sup = Supervisor(procs, log_dir, alive=watch.alive)
    live = _Live(sys.stderr) if args.live else None
    expected = [p.spec.component for p in procs]
    rc = 0
    started = time.monotonic()
    t_ready: float | None = None
    frames = None
    log.info(
        "profile %s (%s), %d processes, logs in %s", profile.name, profile.path, len(procs), log_dir
    )
    try:
        if sup.start_all(should_stop=stop.is_set):
            t_ready = time.monotonic()
            log.info("all %d processes ready in %.1f s", len(procs), t_ready - started)
            if faults is not None:
                faults.start(sup)  # the fault file's times count from here
            if observe:
                watch.open()
            while not stop.is_set():
                now = time.monotonic()
                if args.duration and now - t_ready >= args.duration:
                    log.info("duration %.1f s reached", args.duration)
                    break
                sup.poll()
                failed = sup.failed_critical()
                if failed:
                    log.error("critical process(es) down for good: %s", failed)
                    rc = 1
                    break
                if live is not None and collector is not None:
                    live.show(
                        collector.status_line(
                            time.time_ns(), watch.alive_set(), expected, now - t_ready
                        ),
                        now,
                    )
                time.sleep(0.05)
    except StartError as exc:
        log.error("%s", exc)
        rc = 1
    finally:
        if live is not None:
            live.end()
        elapsed = 0.0 if t_ready is None else time.monotonic() - t_ready
        try:
            if args.summary and watch.node is not None:
                from components.monitor.summary import frames_from_status

                try:
                    frames = frames_from_status(watch.status(profile.frames_component))
                except (ValueError, RuntimeError) as exc:  # then the pose counts are used
                    log.warning("no status from %s: %s", profile.frames_component, exc)
        finally:
            if faults is not None:
                faults.close()  # proxies, pending actions; thaws what it froze
            codes = sup.stop_all(grace_s=args.grace)
            log.info("stopped; exit codes %s; restarts %d", codes, sup.restarts)
            watch.close()
    summary = None
    if collector is None:
        return rc, summary
    from components.monitor.summary import align, clock_offsets, summarize

    entries = collector.snapshot()
    offsets = clock_offsets(entries)
    received = [(topic, msg) for _, topic, msg in entries]
    if args.summary:
        summary = summarize(
            received,
            law=values.get("law", ""),
            trajectory=values.get("trajectory", ""),
            duration=elapsed,
            restarts=sup.restarts,
            frames=frames,
            converge_bound_m=profile.converge_bound_m,
            clock_offsets=offsets,
        )
        summary.update(profile=profile.name, clock="wall", seed=args.seed)
        summary["exit_codes"] = codes
        _write_json(args.summary, summary)
        _print_summary(summary)
        if not _converged(summary):
            rc = 1
    if args.plots:
        from components.monitor.plots import make_plots

        moved, _ = align(received, offsets)
        on_one_clock = [(e[0], topic, msg) for e, (topic, msg) in zip(entries, moved, strict=True)]
        for path in make_plots(on_one_clock, args.plots):
            log.info("wrote %s", path)
    return rc, summary


def _run_sim(
    args: argparse.Namespace,
    profile: Any,
    values: dict[str, str],
    procs: tuple[ResolvedProcess, ...],
    log_dir: Path,
    faults: WallFaults | None,
    recording: Any,
    sinks: list[Any],
) -> tuple[int, dict[str, Any]]:
    """``--clock sim``: the profile's components in this process (:mod:`deploy.simrun`)."""
    from deploy import simrun

    simrun.log_components_to(log_dir / "sim.log")
    stop = threading.Event()
    _install_stop(stop)
    live = _Live(sys.stderr) if args.live else None
    expected = [p.spec.component for p in procs if p.spec.ready != "tcp"]
    on_live = None
    if live is not None:

        def on_live(sim: simrun.SimRun, t: float) -> None:
            alive = sim.observer.alive()
            live.show(sim.collector.status_line(sim.clock.now_ns(), alive, expected, t), t)

    log.info(
        "profile %s (%s) on the simulated clock, seed %s, speed %s, logs in %s",
        profile.name,
        profile.path,
        values["seed"],
        "max" if args.speed is None else f"{args.speed:g}x",
        log_dir,
    )
    try:
        out = simrun.run_resolved(
            profile,
            values,
            procs,
            duration=args.duration,
            speed=args.speed,
            faults=None if faults is None else faults.plan,
            keep=bool(args.summary or args.plots),
            record=None if recording is None else recording.file,
            sinks=sinks,
            should_stop=stop.is_set,
            on_live=on_live,
        )
    finally:
        if live is not None:
            live.end()
    summary = out.summary
    log.info(
        "simulated %.1f s in %.2f s of wall time (%.0fx); restarts %d",
        summary["duration"],
        out.wall_s,
        summary["duration"] / out.wall_s if out.wall_s > 0 else float("inf"),
        summary["restarts"],
    )
    if args.summary:
        _write_json(args.summary, summary)
        _print_summary(summary)
    if args.plots:
        from components.monitor.plots import make_plots

        for path in make_plots(out.collector.snapshot(), args.plots):
            log.info("wrote %s", path)
    if summary["down"]:
        log.error("process(es) down for good: %s", summary["down"])
    converged = _converged(summary)  # not judged (None) without --summary or --plots
    return (1 if out.sim.failed_critical() or not converged else 0), summary


def _converged(summary: dict[str, Any]) -> bool:
    """False (and the reason logged as an error) when a judged run did not converge."""
    if summary["converged"] is False:
        log.error("the loop never closed: %s", summary["reason"])
        return False
    return True


def _print_summary(summary: dict[str, Any]) -> None:
    keys = ("law", "trajectory", "duration", "samples", "e_rms", "e_max", "latency_ms")
    print(json.dumps({k: summary[k] for k in (*keys, "frames", "restarts", "converged")}))


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        return run(args)
    except (ProfileError, FaultFileError) as exc:
        print(f"deploy/launch: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
