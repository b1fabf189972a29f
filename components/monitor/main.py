"""``ddr-monitor``: one robot's topics live in the terminal, recording, plots.

::

    ddr-monitor [--robot ID] [--connect ENDPOINT] [--record FILE.mcap|FILE.jsonl] [--plots DIR]
                [--duration S]
    ddr-monitor --plots DIR --from FILE.mcap|FILE.jsonl
    ddr-monitor plot FILE.mcap|FILE.jsonl --plots DIR [--summary FILE.json]

The live line shows the rate of each topic, the last end-to-end latency (``gateway/sent``
``t - t_capture``), the controller's tracking error ``|e1|``, the last wheel command and bytes,
and which components hold their liveliness token. ``--record FILE.mcap`` streams every message
to an MCAP file (:mod:`components.recording.mcap_file`); another name records JSON Lines
``{"t": ns, "key": ..., "msg": {...}}`` (see :mod:`components.monitor.collect`).
``--plots`` writes the figures of :mod:`components.monitor.plots` when the monitor stops;
``--from FILE`` (or ``plot``, which can also write a summary) makes them from a recording.

Without ``--connect``/``--listen`` the monitor connects to ``tcp/127.0.0.1:7447``, where the
launcher's ``sim`` profile meets.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import signal
import sys
import threading
from collections.abc import Sequence
from pathlib import Path

from components import contract
from components.clock import WallClock

DEFAULT_CONNECT = "tcp/127.0.0.1:7447"


def _plot_main(argv: Sequence[str]) -> int:
    p = argparse.ArgumentParser(
        prog="ddr-monitor plot", description="plots (and a summary) from a recording"
    )
    p.add_argument("recording", help="MCAP or JSON Lines file written by --record")
    p.add_argument("--plots", required=True, metavar="DIR")
    p.add_argument("--robot", help="robot id (default: the first key's)")
    p.add_argument("--summary", metavar="FILE.json", help="also write the run summary")
    args = p.parse_args(argv)
    from components.monitor.collect import RecordingError, open_recording
    from components.monitor.plots import PlotSeries, plot_run
    from components.monitor.summary import RunStream

    series, stream = PlotSeries(), RunStream()
    law = trajectory = ""
    first_ref = last_ref = None  # t of the first and the last reference
    try:
        entries, note = open_recording(args.recording, args.robot)
        if note is not None:
            print(f"ddr-monitor: {note}", file=sys.stderr)
        for t_recv, topic, msg in entries:
            series.add(topic, msg)
            stream.add(t_recv, topic, msg)
            if topic == contract.CMD_WHEELS:
                law = msg["law"]
            elif topic == contract.REFERENCE:
                trajectory = msg["trajectory"]
                first_ref = msg["t"] if first_ref is None else first_ref
                last_ref = msg["t"]
    except (OSError, RecordingError) as exc:
        print(f"ddr-monitor: {exc}", file=sys.stderr)
        return 2
    for path in plot_run(series, stream, args.plots):
        print(path)
    if args.summary:
        span = 0.0 if first_ref is None or last_ref is None else (last_ref - first_ref) / 1e9
        summary = stream.summary(
            law=law, trajectory=trajectory, duration=span, clock_offsets=stream.offsets()
        )
        Path(args.summary).parent.mkdir(parents=True, exist_ok=True)
        Path(args.summary).write_text(json.dumps(summary, indent=2) + "\n")
    return 0


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    from components import bus

    p = argparse.ArgumentParser(
        prog="ddr-monitor",
        description=__doc__.splitlines()[0],
        epilog="ddr-monitor plot FILE --plots DIR: plots from a recording",
    )
    bus.add_bus_args(p)
    p.add_argument(
        "--config",
        metavar="FILE",
        help="TOML file (checked; the monitor has no parameters of its own)",
    )
    p.add_argument(
        "--record",
        metavar="FILE.mcap|FILE.jsonl",
        help="record every message: MCAP for a .mcap name, JSON Lines otherwise",
    )
    p.add_argument("--plots", metavar="DIR", help="write plots when the monitor stops")
    p.add_argument(
        "--from",
        dest="from_file",
        metavar="FILE",
        help="with --plots: the plots of a recording (MCAP or JSON Lines), no bus",
    )
    p.add_argument(
        "--duration", type=float, default=0.0, help="stop after S seconds (0 = until Ctrl-C)"
    )
    p.add_argument("--interval", type=float, default=0.5, help="seconds between status lines")
    p.add_argument("--quiet", action="store_true", help="no live line")
    args = p.parse_args(argv)
    if args.from_file is not None and (not args.plots or args.record):
        p.error("--from FILE needs --plots DIR (and no --record)")
    if not args.connect and not args.listen:
        args.connect = [DEFAULT_CONNECT]
    if not (math.isfinite(args.duration) and args.duration >= 0):
        p.error(f"--duration must be a finite number >= 0, got {args.duration}")
    if not (math.isfinite(args.interval) and args.interval > 0):
        p.error(f"--interval must be a finite number > 0, got {args.interval}")
    if args.config is not None:
        try:
            _check_config(args.config)
        except ValueError as exc:
            p.error(str(exc))
    return args


def _check_config(path: str) -> None:
    """The monitor has no parameters of its own: ``--config`` must be a readable TOML file with
    no top-level keys and an empty (or no) ``[monitor]`` table; other tables are ignored (one
    file can configure several processes)."""
    from components.settings import ConfigError, read_toml

    data = read_toml(path)
    table = data.get("monitor", {})
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: monitor must be a table, got {table!r}")
    unknown = sorted(table) + sorted(k for k, v in data.items() if not isinstance(v, dict))
    if unknown:
        raise ConfigError(
            f"{path}: unknown key(s) for monitor: {unknown} "
            "(the monitor takes its options on the command line)"
        )


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "plot":
        return _plot_main(argv[1:])
    args = parse_args(argv)
    if args.from_file is not None:
        return _plot_main([args.from_file, "--plots", args.plots])
    from components import bus
    from components.monitor.collect import Collector, Recording

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    record = None
    try:
        options = bus.BusOptions.from_args(args)
        if args.record:
            record = Recording(args.record, options.robot, {"source": "ddr-monitor"})
    except (bus.BusError, OSError) as exc:
        print(f"ddr-monitor: {exc}", file=sys.stderr)
        return 2
    collector = Collector(
        options.robot,
        keep=bool(args.plots),
        record=None if record is None else record.file,
        sinks=[] if record is None else record.sinks,
    )
    alive: set[str] = set()
    lock = threading.Lock()

    def on_alive(component: str, up: bool) -> None:
        with lock:
            (alive.add if up else alive.discard)(component)

    tty = sys.stdout.isatty()
    clock = WallClock()
    t0 = clock.monotonic()
    try:
        with bus.open_node("monitor", options, {"record": args.record}, clock=clock) as node:
            node.watch_alive(on_alive)
            node.subscribe_raw(contract.robot_keys(options.robot), collector.on_raw)
            while not stop.is_set():
                elapsed = clock.monotonic() - t0
                if args.duration and elapsed >= args.duration:
                    break
                if not args.quiet:
                    with lock:
                        who = {c for c in alive if c != "monitor"}
                    line = collector.status_line(clock.now_ns(), who, elapsed_s=elapsed)
                    if tty:
                        cols = shutil.get_terminal_size((120, 24)).columns
                        line = "\r" + line[: max(cols - 1, 20)] + "\033[K"
                    else:
                        line += "\n"
                    sys.stdout.write(line)
                    sys.stdout.flush()
                clock.wait(stop, args.interval)
    except bus.BusError as exc:
        print(f"ddr-monitor: {exc}", file=sys.stderr)
        return 1
    finally:
        if record is not None:
            record.close()
        if tty and not args.quiet:
            sys.stdout.write("\n")
    if args.plots and collector.stream is not None and collector.plots is not None:
        from components.monitor.plots import plot_run

        for path in plot_run(collector.plots, collector.stream, args.plots):
            print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
