"""``ddr-replay``: put a recorded run back on the bus.

::

    ddr-replay FILE.mcap|BAG_DIR [--robot ID] [--from-robot ID] [--connect ENDPOINT]...
               [--rate 1|X|max] [--topics T,...] [--start S] [--end S] [--loop]
               [--stamps now|recorded] [--wait S]
    ddr-replay --recover IN.mcap OUT.mcap

Every recorded message of the chosen topics (default: all of the contract's topics in the file;
never the views) is validated against its schema and published MessagePack-encoded on its key,
``ddr/<robot>/<topic>``, in the order the recorder received them, each at its log time (its
``t``) relative to the first, divided by ``--rate`` (``max``: as fast as the bus takes them; the
publishers block instead of dropping). To the monitor, a controller or the plots a replay is a
live run. ``--from-robot`` picks the file's robot (needed when it holds several), ``--robot``
the id on the bus (default the same: a different one remaps). ``--start``/``--end`` are seconds
from the recording's first message. ``--stamps now`` (default) shifts every time field (``t``,
``t_capture``; a zero stays zero) so the first message is stamped at the replay's start and the
rest follow at the replayed spacing, as a live run would; ``recorded`` keeps the stamps of the
file. ``--wait`` seconds (default 2) are given to a subscriber to appear before the first
message.

A message that fails its schema is counted and never published; the end line says how many.
An unfinished file (its recorder was killed) is replayed up to its last whole record, and one
line on stderr says how much was recovered. ``--recover IN OUT`` writes those records as a
finished, indexed MCAP file (:func:`components.recording.mcap_file.recover`) and publishes
nothing. A missing or corrupt file, one without a channel of this project, or a robot the
file does not hold is one line naming the file and the problem, exit status 2.

A rosbag2 directory that ``--record-ros2`` wrote (``ddr-replay DIR``) is read back too
(:func:`components.ros2.bag.read_bag`): ``estimate``, ``reference`` and ``cmd/wheels`` of
``--from-robot`` (default ddr1), as far as the ROS messages carry them.

Replaying only ``--topics vision/pose`` into a live estimator and controller re-runs a recorded
camera stream through new code (README, "Recording, replay and live view").
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
from collections import Counter
from collections.abc import Sequence
from typing import Any

from components import contract
from components.clock import WallClock
from components.core import messages
from components.recording.channels import from_json_view
from components.recording.mcap_file import (
    McapContents,
    RecordingError,
    iter_messages,
    read_contents,
    recover,
)
from components.settings import number_type

DEFAULT_CONNECT = "tcp/127.0.0.1:7447"

#: The time fields of each topic (``time`` kind in the contract's schemas).
TIME_FIELDS = {
    topic: tuple(f.name for f in fields if f.kind == "time")
    for topic, fields in contract.SCHEMAS.items()
}


_positive = number_type(float, lambda v: v > 0, "must be a positive number or 'max'")


def parse_rate(text: str) -> float | None:
    """``max`` -> None; a positive finite number -> itself."""
    return None if text == "max" else _positive(text)


def parse_topics(text: str) -> tuple[str, ...]:
    topics = tuple(t.strip() for t in text.split(",") if t.strip())
    unknown = [t for t in topics if t not in contract.SCHEMAS]
    if not topics or unknown:
        raise argparse.ArgumentTypeError(
            f"unknown topic(s) {unknown or [text]}; topics are {', '.join(contract.TOPICS)}"
        )
    return topics


_seconds = number_type(float, lambda v: v >= 0, "must be seconds >= 0")


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    from components import bus

    p = argparse.ArgumentParser(prog="ddr-replay", description=__doc__.splitlines()[0])
    p.add_argument(
        "recording",
        metavar="FILE.mcap|BAG_DIR",
        help="recording written by --record, or a rosbag2 directory written by --record-ros2",
    )
    p.add_argument(
        "out", nargs="?", metavar="OUT.mcap", help="with --recover: the finished copy to write"
    )
    p.add_argument(
        "--recover",
        action="store_true",
        help="write FILE's whole records (an unfinished recording) as a finished, indexed "
        "OUT.mcap, and exit",
    )
    bus.add_bus_args(p)
    p.set_defaults(robot=None)
    p.add_argument("--from-robot", metavar="ID", help="the file's robot (default: its only one)")
    p.add_argument(
        "--rate", type=parse_rate, default=1.0, metavar="1|X|max", help="speed (default 1)"
    )
    p.add_argument("--topics", type=parse_topics, metavar="T,...", help="topics to replay")
    p.add_argument("--start", type=_seconds, default=0.0, metavar="S")
    p.add_argument("--end", type=_seconds, default=None, metavar="S")
    p.add_argument("--loop", action="store_true", help="start again at the end, until Ctrl-C")
    p.add_argument("--stamps", choices=("now", "recorded"), default="now")
    p.add_argument("--wait", type=_seconds, default=2.0, metavar="S")
    args = p.parse_args(argv)
    if args.recover != (args.out is not None):
        p.error("--recover takes IN.mcap OUT.mcap (and OUT.mcap needs --recover)")
    if args.end is not None and args.end <= args.start:
        p.error(f"--end ({args.end:g}) must be after --start ({args.start:g})")
    if not args.connect and not args.listen:
        args.connect = [DEFAULT_CONNECT]
    return args


class Replay:
    """One replay of a recording's chosen channels onto a node's publishers."""

    def __init__(
        self,
        path: str,
        channels: dict[int, str],
        publishers: dict[str, Any],
        rate: float | None,
        restamp: bool,
        clock: WallClock,
        entries: list[tuple[int, str, dict[str, Any]]] | None = None,
        contents: McapContents | None = None,
    ) -> None:
        self.path = path
        self.entries = entries  # a bag's messages (None: the MCAP file's channels)
        self.contents = contents
        self.channels = channels
        self.publishers = publishers
        self.rate = rate
        self.restamp = restamp
        self.clock = clock
        self.published: Counter[str] = Counter()
        self.invalid: Counter[str] = Counter()

    def _stamp(self, topic: str, msg: dict[str, Any], t0: int, now0: int) -> None:
        scale = 1.0 if self.rate is None else 1.0 / self.rate
        for name in TIME_FIELDS[topic]:
            value = msg.get(name)
            if value:
                msg[name] = now0 + int((value - t0) * scale)

    def _messages(self, start_ns: int | None, end_ns: int | None):
        if self.entries is not None:
            for log_time, topic, msg in self.entries:
                if (start_ns is None or log_time >= start_ns) and (
                    end_ns is None or log_time < end_ns
                ):
                    yield topic, log_time, dict(msg)
            return
        for cid, log_time, _, data in iter_messages(
            self.path, list(self.channels), start_ns, end_ns, self.contents
        ):
            yield self.channels[cid], log_time, data

    def run(self, start_ns: int | None, end_ns: int | None, stop: threading.Event) -> None:
        """One pass; returns early when ``stop`` is set."""
        t0: int | None = None
        mono0 = self.clock.monotonic()
        now0 = self.clock.now_ns()
        for topic, log_time, data in self._messages(start_ns, end_ns):
            if stop.is_set():
                return
            if t0 is None:
                t0 = log_time
            if self.rate is not None:
                due = mono0 + (log_time - t0) / 1e9 / self.rate
                delay = due - self.clock.monotonic()
                if delay > 0 and self.clock.wait(stop, delay):
                    return
            try:
                msg = messages.validate(
                    topic,
                    from_json_view(topic, json.loads(data)) if isinstance(data, bytes) else data,
                )
            except (ValueError, messages.MessageError):
                self.invalid[topic] += 1
                continue
            if self.restamp:
                self._stamp(topic, msg, t0, now0)
            self.publishers[topic].put(msg)
            self.published[topic] += 1


def _choose_robot(args: argparse.Namespace, robots: list[str]) -> str:
    if args.from_robot is not None:
        if args.from_robot not in robots:
            raise RecordingError(
                f"{args.recording}: robot {args.from_robot!r} is not in the file "
                f"(robots: {', '.join(robots)})"
            )
        return args.from_robot
    if len(robots) > 1:
        raise RecordingError(
            f"{args.recording}: holds robots {', '.join(robots)}: choose one with --from-robot"
        )
    return robots[0]


def _bag(args: argparse.Namespace, wanted: set[str]) -> tuple[str, list, int]:
    """A rosbag2 directory's messages of the wanted topics: (robot, entries, first log time)."""
    from components.ros2.bag import BagReadError, read_bag

    robot = args.from_robot or contract.DEFAULT_ROBOT
    try:
        entries = [e for e in read_bag(args.recording, robot) if e[1] in wanted]
    except BagReadError as exc:
        raise RecordingError(str(exc)) from None
    if not entries:
        raise RecordingError(
            f"{args.recording}: no message of {', '.join(sorted(wanted))} for robot {robot!r}"
        )
    return robot, entries, entries[0][0]


def _recover(src: str, dst: str) -> int:
    try:
        contents = recover(src, dst)
    except (RecordingError, OSError) as exc:
        print(f"ddr-replay: {exc}", file=sys.stderr)
        return 2
    n = sum(contents.counts.values())
    what = "recovered" if contents.unfinished else "copied (the file was finished)"
    print(f"ddr-replay: {src}: {what} {n} messages into {dst}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    if args.recover:
        return _recover(args.recording, args.out)
    from components import bus

    entries, contents = None, None
    try:
        wanted = set(args.topics or contract.TOPICS)
        channels: dict[int, str] = {}
        if os.path.isdir(args.recording):
            source, entries, first_ns = _bag(args, wanted)
        else:
            contents = read_contents(args.recording)
            if contents.unfinished:
                print(f"ddr-replay: {contents.recovered()}", file=sys.stderr)
            source = _choose_robot(args, contents.robots)
            first_ns = contents.start_ns
            channels = {
                cid: topic
                for cid, (robot, topic) in contents.topics.items()
                if robot == source and topic in wanted and contents.counts.get(cid, 0)
            }
        if not channels and entries is None:
            raise RecordingError(
                f"{args.recording}: no message of {', '.join(sorted(wanted))} "
                f"for robot {source!r} in the file"
            )
    except RecordingError as exc:
        print(f"ddr-replay: {exc}", file=sys.stderr)
        return 2
    args.robot = args.robot or source
    try:
        options = bus.BusOptions.from_args(args)
    except bus.BusError as exc:
        print(f"ddr-replay: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    clock = WallClock()
    start_ns = first_ns + int(args.start * 1e9)
    end_ns = None if args.end is None else first_ns + int(args.end * 1e9)
    topics = sorted(set(channels.values()) if entries is None else {e[1] for e in entries})
    elapsed = 0.0
    try:
        with bus.open_node("replay", options, {"recording": args.recording}, clock=clock) as node:
            pubs = {t: node.publisher(t, blocking=True) for t in topics}
            waited = clock.monotonic()
            while not any(node.matched(t) for t in topics):
                if clock.monotonic() - waited >= args.wait or clock.wait(stop, 0.02):
                    break
            replay = Replay(
                args.recording,
                channels,
                pubs,
                args.rate,
                args.stamps == "now",
                clock,
                entries,
                contents,
            )
            t_start = clock.monotonic()
            while not stop.is_set():
                replay.run(start_ns, end_ns, stop)
                if not args.loop:
                    break
            elapsed = clock.monotonic() - t_start
    except RecordingError as exc:
        print(f"ddr-replay: {exc}", file=sys.stderr)
        return 2
    except bus.BusError as exc:
        print(f"ddr-replay: {exc}", file=sys.stderr)
        return 1
    total = sum(replay.published.values())
    per_topic = ", ".join(f"{t} {n}" for t, n in sorted(replay.published.items()))
    line = f"ddr-replay: {args.recording}: published {total} messages in {elapsed:.2f} s"
    line += f" ({per_topic}) on robot {args.robot}"
    bad = sum(replay.invalid.values())
    if bad:
        detail = ", ".join(f"{t} {n}" for t, n in sorted(replay.invalid.items()))
        line += f"; {bad} failed their schema and were not published ({detail})"
    print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
