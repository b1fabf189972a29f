"""Collecting a robot's messages: decode, keep, record (JSON Lines; MCAP through a sink), live line.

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
from collections.abc import Iterable, Mapping, Sequence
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

    Parameters
    ----------
    robot : str
        Robot id.
    keep : bool
        Keep the messages in memory (for the summary and plots).
    record : text file, optional
        Where to write the JSON Lines recording.
    window_s : float
        Window of the live rates.
    sinks : sequence of Sink
        Also given every kept message.
    """

    def __init__(
        self,
        robot: str,
        keep: bool = True,
        record: IO[str] | None = None,
        window_s: float = 2.0,
        sinks: Sequence[Sink] = (),
    ) -> None:
        self.robot = robot
        self.keep = keep
        self.window_ns = int(window_s * 1e9)
        self._record = record
        self.sinks = list(sinks)
        self._lock = threading.Lock()
        self.entries: list[Entry] = []
        self.counters: Counter[str] = Counter()
        self.last: dict[str, dict[str, Any]] = {}
        self._times: dict[str, deque[int]] = {}

    def on_raw(self, key: str, payload: bytes, t_recv: int) -> None:
        topic = topic_of(key, self.robot)
        if topic is None or topic in COMMAND_TOPICS:  # not the loop's: not summarized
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
            self.counters["received"] += 1
            self.counters[topic] += 1
            self.last[topic] = msg
            times = self._times.setdefault(topic, deque())
            times.append(t_recv)
            while times and times[0] < t_recv - self.window_ns:
                times.popleft()
            if self.keep:
                self.entries.append((t_recv, topic, msg))
            if self._record is not None:
                line = {"t": t_recv, "key": key or _key(self.robot, topic), "msg": msg}
                self._record.write(json.dumps(line, default=_json_default) + "\n")
            for sink in self.sinks:
                sink.add(t_recv, topic, msg)

    def messages(self) -> list[tuple[str, dict[str, Any]]]:
        """``(topic, msg)`` of every kept message, in receive order."""
        with self._lock:
            return [(topic, msg) for _, topic, msg in self.entries]

    def snapshot(self) -> list[Entry]:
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
    """Read a recording: ``[(t_recv, topic, msg), ...]`` in file order, JSON Lines or MCAP
    (``.mcap``, :func:`components.recording.mcap_file.load_mcap`).

    ``robot`` keeps only that robot's keys (default: the robot of the first line).
    """
    if is_mcap(path):
        from components.recording.mcap_file import load_mcap

        return load_mcap(path, robot)
    out: list[Entry] = []
    with open(path) as f:
        for n, line in enumerate(f, 1):
            if not line.strip():
                continue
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
            if parsed[0] == robot:
                out.append((rec["t"], parsed[1], dict(rec["msg"])))
    return out
