"""Collecting a robot's messages: decode, summarise, record (JSON Lines; MCAP by a sink), live line.

A recording is JSON Lines, one message per line::

    {"t": 1765640000123456789, "key": "ddr/ddr1/estimate", "msg": {"seq": 1, ...}}

``t`` is the receive time (the clock's ``now_ns()``), ``key`` the zenoh key expression, ``msg`` the
decoded MessagePack map. ``jq``, pandas (``read_json(lines=True)``) and any JSON reader read it.
"""

from __future__ import annotations

import json
import logging
import math
import threading
from collections import Counter, deque
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import IO, Any, Protocol

import msgpack

from components.contract import (
    CMD_WHEELS,
    COMMAND_TOPICS,
    ESTIMATE,
    GATEWAY_SENT,
    POSE,
    TRUTH,
    parse_key,
    topic_of,
)
from components.contract import key as _key
from components.core import messages
from components.recording.mcap_file import RecordingError, is_mcap

log = logging.getLogger("ddr.monitor")

#: Malformed messages logged one by one before the collector only counts them.
_LOGGED_REJECTIONS = 10

#: Keys whose topic a collector remembers (a robot's keys are a few dozen; a peer publishing
#: under many more names cannot grow it without bound).
_TOPIC_CACHE = 256

#: Topics shown by the live line, with short labels.
LIVE_TOPICS = (
    (POSE, "pose"),
    (ESTIMATE, "est"),
    (CMD_WHEELS, "cmd"),
    (GATEWAY_SENT, "sent"),
    (TRUTH, "truth"),
)

Entry = tuple[int, str, dict[str, Any]]


class Sink(Protocol):
    """Where the collector hands every valid message (a recorder, the live bridge)."""

    def add(self, t_recv: int, topic: str, msg: dict[str, Any]) -> None: ...


def _json_default(obj: Any) -> Any:
    if isinstance(obj, bytes | bytearray):
        return list(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


class Collector:
    """Thread-safe sink for raw samples of one robot (``Node.subscribe_raw`` callback).

    Messages of known topics are validated (bad ones are counted under ``rejected`` and
    dropped); others (``<component>/status`` replies are not samples) are kept if they are
    MessagePack maps. ``record`` receives every kept message as a JSON line, and each of
    ``sinks`` (an MCAP recorder, the live bridge) every one through ``add``; a malformed message
    reaches neither (counted, the first ones logged).

    With ``keep`` the summary's figures (:attr:`stream`, a
    :class:`~components.monitor.summary.RunStream`) and the plots' series (:attr:`plots`, a
    :class:`~components.monitor.plots.PlotSeries`) are computed as the messages arrive, in
    bounded memory; only ``messages`` keeps the messages themselves (:meth:`snapshot`, for
    the tests and experiments that look at every one of a short run).

    Parameters
    ----------
    robot : str
        Robot id.
    keep : bool
        Compute the summary's figures and the plots' series.
    messages : bool
        Also keep every message in memory (memory grows with the run).
    record : text file, optional
        Where to write the JSON Lines recording.
    window_s : float
        Window of the live rates.
    sinks : sequence of Sink
        Also given every kept message.
    expect_s : float, optional
        How long the run is set to last (s): a long one folds its settled errors as they
        come (:class:`components.monitor.summary.RunStream`).
    plots : bool
        With ``keep``, also collect the plots' series (a fleet's robots do not: the fleet's
        figures are drawn from its own stream).
    """

    def __init__(
        self,
        robot: str,
        keep: bool = True,
        record: IO[str] | None = None,
        window_s: float = 2.0,
        sinks: Sequence[Sink] = (),
        messages: bool = False,
        expect_s: float | None = None,
        plots: bool = True,
    ) -> None:
        from components.monitor.plots import PlotSeries
        from components.monitor.summary import RunStream

        self.robot = robot
        self.keep_messages = messages
        self.stream = RunStream(expect_s=expect_s) if keep else None
        self.plots = PlotSeries() if keep and plots else None
        self.window_ns = int(window_s * 1e9)
        self._record = record
        self.sinks = list(sinks)
        self._lock = threading.Lock()
        self.entries: list[Entry] = []
        self.counters: Counter[str] = Counter()
        self.last: dict[str, dict[str, Any]] = {}
        self._times: dict[str, deque[int]] = {}
        #: key -> its topic, None for a key not summarized (each key parsed once)
        self._topics: dict[str, str | None] = {}

    def topic(self, key: str) -> str | None:
        """The topic of ``key`` that this collector summarizes: None for another robot's key
        or a command topic (not the loop's)."""
        try:
            return self._topics[key]
        except KeyError:
            topic = topic_of(key, self.robot)
            if topic in COMMAND_TOPICS:
                topic = None
            if len(self._topics) < _TOPIC_CACHE:
                self._topics[key] = topic
            return topic

    def on_raw(self, key: str, payload: bytes, t_recv: int) -> None:
        topic = self.topic(key)
        if topic is None:  # not the loop's: not summarized
            return
        try:
            if topic in messages.SCHEMAS:
                msg = messages.decode(topic, payload)
            else:
                msg = msgpack.unpackb(payload, raw=False)
                if not isinstance(msg, dict):
                    raise messages.MessageError("type", f"{topic}: not a map")
        except (messages.MessageError, ValueError, msgpack.ExtraData) as exc:
            with self._lock:
                self.counters["rejected"] += 1
                self.counters[f"rejected.{getattr(exc, 'reason', 'msgpack')}"] += 1
                n = self.counters["rejected"]
            if n <= _LOGGED_REJECTIONS:
                log.warning("rejected a message on %s: %s", key, str(exc).splitlines()[0])
            return
        self.add(t_recv, topic, msg, key=key)

    def add(self, t_recv: int, topic: str, msg: dict[str, Any], key: str | None = None) -> None:
        """Store one decoded message (also used when replaying a recording)."""
        with self._lock:
            counters = self.counters
            counters["received"] += 1
            counters[topic] += 1
            self.last[topic] = msg
            times = self._times.get(topic)
            if times is None:
                times = self._times[topic] = deque()
            times.append(t_recv)
            start = t_recv - self.window_ns
            while times[0] < start:  # t_recv itself stays
                times.popleft()
            if self.stream is not None:
                self.stream.add(t_recv, topic, msg)
            if self.plots is not None:
                self.plots.add(topic, msg)
            if self.keep_messages:
                self.entries.append((t_recv, topic, msg))
            if self._record is not None:
                line = {"t": t_recv, "key": key or _key(self.robot, topic), "msg": msg}
                self._record.write(json.dumps(line, default=_json_default) + "\n")
            for sink in self.sinks:
                sink.add(t_recv, topic, msg)

    def messages(self) -> list[tuple[str, dict[str, Any]]]:
        """``(topic, msg)`` of every message (``messages`` true), in receive order."""
        return [(topic, msg) for _, topic, msg in self.snapshot()]

    def snapshot(self) -> list[Entry]:
        """``(t_recv, topic, msg)`` of every message (``messages`` true), in receive order."""
        if not self.keep_messages:
            raise ValueError("this collector keeps no messages (Collector(messages=True))")
        with self._lock:
            return list(self.entries)

    def rate(self, topic: str, now_ns: int) -> float:
        """Messages per second of ``topic`` over the last window."""
        with self._lock:
            times = self._times.get(topic)
            if not times:
                return 0.0
            n = sum(1 for t in times if t >= now_ns - self.window_ns)
        return n / (self.window_ns / 1e9)

    def status_line(
        self,
        now_ns: int,
        alive: Iterable[str] = (),
        expected: Iterable[str] = (),
        elapsed_s: float | None = None,
    ) -> str:
        """One line: error, latency, last wheel command and bytes, who is alive, rates."""
        parts = []
        if elapsed_s is not None:
            parts.append(f"t={elapsed_s:5.1f}s")
        with self._lock:
            sent = self.last.get(GATEWAY_SENT)
            cmd = self.last.get(CMD_WHEELS)
        if sent and sent.get("t_capture"):
            parts.append(f"lat {(sent['t'] - sent['t_capture']) / 1e6:6.2f}ms")
        if cmd is not None:
            e1 = cmd.get("e1")
            if e1 is not None:
                parts.append(f"|e1| {1000 * math.hypot(*e1):6.1f}mm")
            unit = "V" if cmd.get("kind") == "voltage" else "rad/s"
            parts.append(f"R {cmd['right']:+6.2f} L {cmd['left']:+6.2f} {unit}")
        if sent is not None:
            parts.append(f"bytes {tuple(sent['bytes'])}{' STOP' if sent.get('stopped') else ''}")
        alive_set = set(alive)
        expected_l = list(expected)
        if expected_l:
            missing = [c for c in expected_l if c not in alive_set]
            parts.append(
                f"alive {len(expected_l) - len(missing)}/{len(expected_l)}"
                + (f" missing {','.join(missing)}" if missing else "")
            )
        elif alive_set:
            parts.append(f"alive {','.join(sorted(alive_set))}")
        parts.append(
            " ".join(f"{label} {self.rate(topic, now_ns):3.0f}Hz" for topic, label in LIVE_TOPICS)
        )
        return " | ".join(parts)


class Recording:
    """``--record FILE``: MCAP for a ``.mcap`` name (streamed, :mod:`components.recording`),
    JSON Lines otherwise. Hand :attr:`file` to the collector as ``record`` and :attr:`sinks` as
    ``sinks``; :meth:`close` at the end (an MCAP file takes the run's attachments then).
    """

    def __init__(
        self, path: str | Path, robot: str, metadata: Mapping[str, Any] | None = None
    ) -> None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        self.file: IO[str] | None = None
        self.mcap: Any = None
        if is_mcap(path):
            from components.recording.mcap_file import McapRecorder, versions

            meta = {**(metadata or {}), **versions(), "robot": robot}
            self.mcap = McapRecorder(path, robot, {k: str(v) for k, v in meta.items()})
        else:
            self.file = open(path, "w")  # noqa: SIM115 - closed in close()

    @property
    def sinks(self) -> list[Sink]:
        return [] if self.mcap is None else [self.mcap]

    def close(self, attachments: Iterable[tuple[str, str, bytes]] = ()) -> None:
        if self.file is not None:
            self.file.close()
        if self.mcap is not None:
            self.mcap.close(attachments)


def load_recording(path: str | Path, robot: str | None = None) -> list[Entry]:
    """Read a recording: ``[(t_recv, topic, msg), ...]`` in file order (:func:`open_recording`)."""
    entries, _ = open_recording(path, robot)
    return list(entries)


def open_recording(
    path: str | Path, robot: str | None = None
) -> tuple[Iterator[Entry], str | None]:
    """A recording's ``(t_recv, topic, msg)`` one at a time in file order, JSON Lines or MCAP
    (``.mcap``, :func:`components.recording.mcap_file.iter_mcap`), and one line saying how
    much of an unfinished file is read (None for a finished one): an MCAP file up to its last
    whole record, a JSON Lines file without its last line when that line was cut short.

    ``robot`` keeps only that robot's keys (default: the robot of the first line). A file
    that cannot be read raises :class:`RecordingError` here or while iterating.
    """
    if is_mcap(path):
        from components.recording.mcap_file import iter_mcap, read_contents

        contents = read_contents(path)
        note = contents.recovered() if contents.unfinished else None
        return iter_mcap(path, robot, contents), note
    with open(path, "rb") as f:
        f.seek(0, 2)
        size = f.tell()
        f.seek(max(0, size - _TAIL))
        tail = f.read()
    # cut: a last line without its newline that is not JSON, after at least one whole line
    _, newline, last = tail.rpartition(b"\n")
    cut = bool(newline and last.strip()) and not _parses(last)
    note = None
    if cut:
        note = (
            f"{path}: unfinished recording (its writer stopped mid-line): its last line is "
            "left out, every whole line before it is read"
        )
    return _jsonl(path, robot, cut), note


#: How much of a JSON Lines file's end is read to tell a line cut short (bytes; a line is
#: about 500).
_TAIL = 1 << 16


def _parses(line: bytes) -> bool:
    try:
        json.loads(line)
    except ValueError:
        return False
    return True


def _jsonl(path: str | Path, robot: str | None, cut: bool) -> Iterator[Entry]:
    with open(path) as f:
        line = f.readline()
        n = 0
        while line:
            n += 1
            nxt = f.readline()
            if cut and not nxt:
                return  # the line cut short by the writer's end
            if line.strip():
                entry, robot = _jsonl_entry(path, n, line, robot)
                if entry is not None:
                    yield entry
            line = nxt


def _jsonl_entry(
    path: str | Path, n: int, line: str, robot: str | None
) -> tuple[Entry | None, str | None]:
    try:
        rec = json.loads(line)
    except json.JSONDecodeError as exc:
        raise RecordingError(f"{path}:{n}: not JSON: {exc}") from None
    if (
        not isinstance(rec, Mapping)
        or not isinstance(rec.get("t"), int)
        or not isinstance(rec.get("key"), str)
        or not isinstance(rec.get("msg"), Mapping)
    ):
        raise RecordingError(f"{path}:{n}: expected {{t: int, key: str, msg: map}}")
    parsed = parse_key(rec["key"])
    if parsed is None:
        raise RecordingError(f"{path}:{n}: key {rec['key']!r} is not ddr/<robot>/...")
    if robot is None:
        robot = parsed[0]
    if parsed[0] != robot:
        return None, robot
    return (rec["t"], parsed[1], dict(rec["msg"])), robot
