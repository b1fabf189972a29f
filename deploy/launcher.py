"""``deploy/launch <profile>``: start a profile's processes, supervise them, stop them cleanly.

::

    deploy/launch sim --duration 60 --law sta --trajectory circle --summary out/summary.json \\
        --plots out/plots --live

The profile (a name in ``deploy/profiles`` or a path) lists the processes in start order.
This module is the command line and a choice between two runs of them: ``--clock wall`` (the
default, :mod:`deploy.wallrun`: one process per component over zenoh, each started once the
one before it is ready, restarted with backoff by its policy, a critical process that stays
down stopping the run) and ``--clock sim`` (:mod:`deploy.simrun`: every component in this
process on the simulated clock). Ctrl-C, SIGTERM or the end of ``--duration`` (counted from
the moment everything is ready) stop the run; on the wall clock SIGTERM goes to each process
group, SIGKILL after ``--grace`` seconds. Logs go to ``<run-dir>/logs/``.

With ``--summary``, ``--plots``, ``--record`` or ``--live`` the run's messages are collected
(the same collector ``ddr-monitor`` uses); both runs make their summary in one place
(:func:`deploy.outcome.run_summary`), and this module writes the summary JSON and the plots.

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
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

from components import contract
from components.settings import ConfigError, read_toml
from deploy import ros2_launch
from deploy.faults import WallFaults
from deploy.profile import (
    ResolvedProcess,
    check_overrides,
    load_profile,
    resolve,
    resolve_vars,
)

log = logging.getLogger("ddr.launch")


#: The launcher's name in its usage and errors: the console script's when run as
#: ``ddr-launch`` (an installed wheel), else the repository's wrapper.
PROG = "ddr-launch" if Path(sys.argv[0]).name == "ddr-launch" else "deploy/launch"


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog=PROG,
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
        "--robots",
        type=int,
        metavar="N",
        help="a fleet profile's number of robots, r01..rNN (fleet default 3)",
    )
    p.add_argument(
        "--port", type=int, help="zenoh TCP port where the processes meet (sim default 7447)"
    )
    p.add_argument(
        "--duration",
        type=float,
        default=0.0,
        help="stop after S seconds once everything is ready (0 = until Ctrl-C; a fleet "
        "profile: its [fleet].duration_s)",
    )
    p.add_argument(
        "--formation",
        metavar="NAME|FILE.toml",
        help="a fleet's formation: line, wedge, hexagon, circle or a formation file "
        "(deploy/formations/README.md)",
    )
    p.add_argument("--law", choices=tuple(contract.CONTROLLER_LAWS))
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
    ros2_launch.add_args(p)
    args = p.parse_args(argv)
    ros2_launch.check_args(p, args)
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
            raise ConfigError(f"--set wants VAR=VALUE, got {item!r}")
        values[name] = value
    return values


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
    for proc in procs:
        if proc.spec.component != "controller" or "--config" not in proc.argv:
            continue
        path = proc.argv[proc.argv.index("--config") + 1]
        try:
            return dict(read_toml(path).get("controller", {}))
        except ConfigError:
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
    if profile.robots:
        meta["robots"] = ",".join(profile.robots)
    # a fleet's file holds every robot's channels (components/recording/mcap_file.py)
    return Recording(args.record, "" if profile.robots else values["robot"], meta)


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


def run(args: argparse.Namespace) -> int:
    """Launch, supervise, stop; see the module docstring."""
    profile = load_profile(args.profile, args.robots)
    if profile.robots and not args.duration:
        args.duration = profile.fleet.duration_s
    if profile.robots and (args.foxglove is not None or args.live):
        raise ConfigError(
            f"{profile.path}: --foxglove and --live take one robot's topics; the fleet "
            "profile does not offer them yet (--record FILE.mcap|FILE.jsonl does)"
        )
    if profile.robots and args.faults and args.clock != "sim":
        raise ConfigError(
            f"{profile.path}: --faults {args.faults}: a fleet's faults run on the simulated "
            "clock (--clock sim); on the wall clock each robot's wheel link would need its own "
            "fault proxy, not offered yet"
        )
    if profile.robots and args.robot:
        raise ConfigError(
            f"{profile.path}: --robot {args.robot}: a fleet's robot ids follow the naming rule "
            f"({', '.join(profile.robots[:2])}, ...); --robots N sets how many"
        )
    given = overrides(args)
    ros2_launch.settle_port(args, profile, given)
    check_overrides(profile, (item.partition("=")[0] for item in args.set))
    values = resolve_vars(profile, given)
    formation = None
    if args.formation:
        from deploy.fleet import formation_overrides

        formation, extra = formation_overrides(profile, args.formation, values)
        values = resolve_vars(profile, {**given, **extra})
    faults = None
    if args.faults:  # checked before anything starts (exit 2); deploy/faults.py
        faults = WallFaults.load(args.faults, profile, values, args.host_group)
        if args.clock == "wall":
            values.update(faults.bind())  # starts the fault proxies the senders point at
        else:  # the simulated links carry the link faults; the camera, the occlusion
            values.update(faults.occlusion_vars())
            values.update(faults.disturbance_vars())
    procs: tuple[ResolvedProcess, ...] = resolve(profile, values, sys.executable, args.host_group)
    procs = ros2_launch.extend(args, values, procs, sys.executable)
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
    why = ros2_launch.reachable_or_error(args)
    if why is not None:
        if faults is not None:
            faults.close()
        print(f"{PROG}: {why}", file=sys.stderr)
        return 1
    from components.recording.live import BridgeError

    try:
        bridge = _bridge(args, values["robot"])
    except BridgeError as exc:
        if faults is not None:
            faults.close()
        print(f"{PROG}: --foxglove: {exc}", file=sys.stderr)
        return 2
    args.formation_spec = formation  # the fleet summary's offsets and edges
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
        print(f"{PROG}: --record: {exc}", file=sys.stderr)
        return 2
    sinks = [*([] if recording is None else recording.sinks), *([bridge] if bridge else [])]
    summary = None
    try:
        rc, summary = _run_on_clock(args, profile, values, procs, log_dir, faults, recording, sinks)
    finally:
        if recording is not None:
            recording.close(_attachments(profile, values, procs, summary))
    return rc


def _run_on_clock(
    args: argparse.Namespace,
    profile: Any,
    values: dict[str, str],
    procs: tuple[ResolvedProcess, ...],
    log_dir: Path,
    faults: WallFaults | None,
    recording: Any,
    sinks: list[Any],
) -> tuple[int, dict[str, Any] | None]:
    """Run on the clock ``--clock`` chose (:mod:`deploy.wallrun` or :mod:`deploy.simrun`), then
    write, print and judge the summary and write the plots, the same way for both."""
    stop = threading.Event()
    _install_stop(stop)
    live = _Live(sys.stderr) if args.live else None
    record = None if recording is None else recording.file
    keep = bool(args.summary or args.plots)
    try:
        if args.clock == "sim":
            out = _run_sim(args, profile, values, procs, log_dir, faults, record, sinks, stop, live)
        else:
            from deploy import wallrun

            out = wallrun.run_resolved(
                profile,
                values,
                procs,
                duration=args.duration,
                log_dir=log_dir,
                faults=faults,
                observe=bool(keep or args.record or args.live or sinks),
                keep=keep,
                summary=bool(args.summary),
                record=record,
                sinks=sinks,
                should_stop=stop.is_set,
                on_live=None if live is None else live.show,
                grace=args.grace,
                seed=args.seed,
                formation=args.formation_spec,
            )
    finally:
        if live is not None:
            live.end()
    summary = out.summary
    rc = 1 if out.failed or out.error else 0
    if args.summary and summary is not None:
        _write_json(args.summary, summary)
        _print_summary(summary)
    stream = None if out.collector is None else out.collector.stream
    if args.plots and profile.robots and out.collector is not None:
        from components.monitor.fleet_plots import plot_fleet

        for path in plot_fleet(out.collector.fleet, args.plots):
            log.info("wrote %s", path)
    elif args.plots and stream is not None:
        from components.monitor.plots import plot_run
        from components.monitor.summary import clock_report

        shift = clock_report(stream.offsets())[1] if args.clock == "wall" else None
        for path in plot_run(out.collector.plots, stream, args.plots, shift):
            log.info("wrote %s", path)
    # not judged (None) without --summary or --plots
    if summary is not None and not _converged(summary):
        rc = 1
    return rc, summary


def _run_sim(
    args: argparse.Namespace,
    profile: Any,
    values: dict[str, str],
    procs: tuple[ResolvedProcess, ...],
    log_dir: Path,
    faults: WallFaults | None,
    record: Any,
    sinks: list[Any],
    stop: threading.Event,
    live: _Live | None,
) -> Any:
    """``--clock sim``: the profile's components in this process (:mod:`deploy.simrun`)."""
    from deploy import simrun

    simrun.log_components_to(log_dir / "sim.log")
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
    out = simrun.run_resolved(
        profile,
        values,
        procs,
        duration=args.duration,
        speed=args.speed,
        faults=None if faults is None else faults.plan,
        keep=bool(args.summary or args.plots),
        plots=bool(args.plots),
        record=record,
        sinks=sinks,
        should_stop=stop.is_set,
        on_live=on_live,
        formation=args.formation_spec,
    )
    summary = out.summary
    log.info(
        "simulated %.1f s in %.2f s of wall time (%.0fx); restarts %d",
        summary["duration"],
        out.wall_s,
        summary["duration"] / out.wall_s if out.wall_s > 0 else float("inf"),
        summary["restarts"],
    )
    if summary["down"]:
        log.error("process(es) down for good: %s", summary["down"])
    return out


def _converged(summary: dict[str, Any]) -> bool:
    """False (and the reason logged as an error) when a judged run did not converge."""
    if summary["converged"] is False:
        log.error("the loop never closed: %s", summary["reason"])
        return False
    return True


def _print_summary(summary: dict[str, Any]) -> None:
    if "per_robot" in summary:  # a fleet's
        keys = ("robots", "duration", "min_distance_m", "contacts", "formation_error_m")
        print(json.dumps({k: summary[k] for k in (*keys, "restarts", "converged", "reason")}))
        return
    keys = ("law", "trajectory", "duration", "samples", "e_rms", "e_max", "latency_ms")
    print(json.dumps({k: summary[k] for k in (*keys, "frames", "restarts", "converged")}))


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        return run(args)
    except ConfigError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
