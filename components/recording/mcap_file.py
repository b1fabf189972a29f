"""MCAP recordings: the streaming recorder (``--record FILE.mcap``) and the reader.

A recording (DESIGN.md, "Recording, replay and live view") has one JSON channel per topic and
per view (:func:`components.recording.channels.channel_defs`), named by its key
``ddr/<robot>/<topic>``, each with its JSON Schema; channel metadata ``ddr.robot``,
``ddr.topic`` and ``ddr.kind`` (``topic`` or ``view``). A message's ``log_time`` is its ``t``
(simulated time on the simulated clock), ``publish_time`` the recorder's receive time, and
``sequence`` its index on its channel. The run's metadata record ``ddr.run`` holds the
profile, law, gains, trajectory, seed, clock and versions; the run's summary and the resolved
profile are attachments (``summary.json``, ``profile.json``).

The recorder streams: messages go into zstd-compressed chunks that are written when they
reach 1 MiB and at least once a second of run time (by the receive times: simulated time on
the simulated clock), each followed by a flush of the file, so a recorder that is killed
loses at most about the last second (the ``mcap`` library's writer). Nothing is kept per
message (the views keep bounded paths). Malformed bus messages never reach it (the
collector rejects and counts them).

An unfinished file (its writer killed: no summary section, no closing magic) is read up to
its last whole record (:func:`read_contents` says so in :attr:`McapContents.unfinished`), and
:func:`recover` writes a finished, indexed copy of it. What is whole is found by the records'
own framing (opcode, length: MCAP specification, "Records"); a record cut short by the end of
the file is what a kill leaves, anything else that does not read (a chunk's CRC, its
compression) is a corrupt file, refused.
"""

from __future__ import annotations

import json
import struct
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from components import contract
from components.recording.channels import (
    FOXGLOVE_SCHEMAS,
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
    VIEW_SCHEMA,
    Views,
    channel_defs,
    encode_json,
    from_json_view,
    json_view,
)

LIBRARY = "ddr-smc"
#: The MCAP magic, at both ends of a finished file (MCAP specification).
MAGIC = b"\x89MCAP0\r\n"
CHUNK_SIZE = 1 << 20
#: The longest a message waits in the open chunk (ns of receive time) before it is written.
CHUNK_PERIOD_NS = 1_000_000_000


class RecordingError(ValueError):
    """A recording that cannot be read: one line naming the file and the problem."""


def is_mcap(path: str | Path) -> bool:
    """Recordings are MCAP by the ``.mcap`` extension, JSON Lines otherwise."""
    return str(path).lower().endswith(".mcap")


def versions() -> dict[str, str]:
    """Versions of what wrote a recording."""
    import platform
    from importlib import metadata

    out = {"python": platform.python_version()}
    for dist in ("ddr-smc", "mcap", "eclipse-zenoh", "msgpack"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "unknown"
    return out


class McapRecorder:
    """A :class:`~components.monitor.collect.Collector` sink writing a run's MCAP file: one
    robot's, or a fleet's (:meth:`for_robot`: each robot's channels, views and counts, in one
    file; the collectors of several robots may write from several threads).

    Parameters
    ----------
    path : str or Path
        The file (created, or replaced).
    robot : str
        Robot id: the channels are ``ddr/<robot>/...`` ("": a fleet's file, whose robots
        come with :meth:`for_robot`).
    metadata : dict of str, optional
        Written at once as the ``ddr.run`` metadata record (string values).
    """

    def __init__(
        self, path: str | Path, robot: str, metadata: Mapping[str, str] | None = None
    ) -> None:
        import threading

        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        self.robot = robot
        self._file: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(self._file, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=LIBRARY)
        self._lock = threading.Lock()
        self._schemas: dict[str, int] = {}
        self._robots: dict[str, _RobotChannels] = {}
        self._scenes: dict[str, list[int]] = {}  # key -> [channel id, next sequence]
        self._last_recv = 0
        self._chunk_since: int | None = None
        if metadata:
            self._writer.add_metadata("ddr.run", {k: str(v) for k, v in metadata.items()})
        self._closed = False
        if robot:
            self.views = self.for_robot(robot).views

    @property
    def counts(self) -> Counter[str]:
        """Messages written per channel topic (views included), of every robot."""
        out: Counter[str] = Counter()
        for one in self._robots.values():
            out.update(one.counts)
        return out

    def for_robot(self, robot: str) -> _RobotChannels:
        """The sink of ``robot``'s messages (its channels registered at the first call)."""
        with self._lock:
            if robot not in self._robots:
                self._robots[robot] = _RobotChannels(self, robot)
            return self._robots[robot]

    def _schema(self, name: str, schema: Mapping[str, Any]) -> int:
        if name not in self._schemas:
            data = json.dumps(schema, sort_keys=True).encode()
            self._schemas[name] = self._writer.register_schema(
                name=name, encoding=SCHEMA_ENCODING, data=data
            )
        return self._schemas[name]

    def add(self, t_recv: int, topic: str, msg: dict[str, Any]) -> None:
        """Record one validated message of ``topic`` of the file's robot and its views."""
        self._robots[self.robot].add(t_recv, topic, msg)

    def add_scene(self, key: str, log_time: int, t_recv: int, scene: dict[str, Any]) -> None:
        """Record a ``foxglove.SceneUpdate`` that belongs to no robot on channel ``key`` (a
        fleet's graph, ``ddr/fleet/view/graph``), registered at its first message."""
        with self._lock:
            if key not in self._scenes:
                name = VIEW_SCHEMA[contract.VIEW_SCENE]
                self._scenes[key] = [
                    self._writer.register_channel(
                        topic=key,
                        message_encoding=MESSAGE_ENCODING,
                        schema_id=self._schema(name, FOXGLOVE_SCHEMAS[name]),
                        metadata={"ddr.robot": contract.FLEET, "ddr.kind": "view"},
                    ),
                    0,
                ]
            entry = self._scenes[key]
            seq, entry[1] = entry[1], entry[1] + 1
        self._write(entry[0], log_time, t_recv, seq, scene)

    def _write(
        self, channel: int, log_time: int, publish_time: int, seq: int, msg: dict[str, Any]
    ) -> None:
        with self._lock:
            self._last_recv = publish_time
            if self._chunk_since is None:
                self._chunk_since = publish_time
            data = encode_json(msg)
            self._writer.add_message(channel, log_time, data, publish_time, sequence=seq)
            if publish_time - self._chunk_since >= CHUNK_PERIOD_NS:
                self._writer.flush()  # the open chunk, its indexes, and the file's buffer
                self._chunk_since = None

    def close(
        self,
        attachments: Iterable[tuple[str, str, bytes]] = (),
        metadata: Mapping[str, Mapping[str, str]] | None = None,
    ) -> None:
        """Write ``(name, media_type, data)`` attachments and metadata records, then the
        summary section, and close the file."""
        if self._closed:
            return
        self._closed = True
        try:
            for name, media_type, data in attachments:
                self._writer.add_attachment(
                    create_time=self._last_recv,
                    log_time=self._last_recv,
                    name=name,
                    media_type=media_type,
                    data=data,
                )
            for name, record in (metadata or {}).items():
                self._writer.add_metadata(name, {k: str(v) for k, v in record.items()})
            self._writer.finish()
        finally:
            self._file.close()


class _RobotChannels:
    """One robot's channels (``ddr/<robot>/...``) and views in a :class:`McapRecorder`."""

    def __init__(self, recorder: McapRecorder, robot: str) -> None:
        self._recorder = recorder
        self._channels: dict[str, int] = {}
        for cd in channel_defs():
            self._channels[cd.topic] = recorder._writer.register_channel(
                topic=contract.key(robot, cd.topic),
                message_encoding=MESSAGE_ENCODING,
                schema_id=recorder._schema(cd.schema_name, cd.schema),
                metadata={
                    "ddr.robot": robot,
                    "ddr.topic": cd.topic,
                    "ddr.kind": "view" if cd.is_view else "topic",
                },
            )
        self.views = Views(robot)
        self.counts: Counter[str] = Counter()

    def add(self, t_recv: int, topic: str, msg: dict[str, Any]) -> None:
        """Record one validated message of ``topic`` and the views it gives."""
        if topic not in contract.SCHEMAS:
            self.counts["unrecorded"] += 1  # not a topic of the contract (no schema)
            return
        self._write(topic, int(msg["t"]), t_recv, json_view(topic, msg))
        for view, log_time, vmsg in self.views.feed(topic, msg):
            self._write(view, log_time, t_recv, vmsg)

    def _write(self, topic: str, log_time: int, publish_time: int, msg: dict[str, Any]) -> None:
        seq = self.counts[topic]
        self.counts[topic] = seq + 1
        self._recorder._write(self._channels[topic], log_time, publish_time, seq, msg)


# ---------------------------------------------------------------- reading


@dataclass
class McapContents:
    """What the summary of a recording says: its project channels and their counts.

    For an unfinished file (:attr:`unfinished`) they come from reading it up to its last
    whole record, which ends at byte :attr:`whole_bytes` of :attr:`size`.
    """

    path: str
    #: channel id -> (robot, topic) of the channels of contract topics
    topics: dict[int, tuple[str, str]] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0
    unfinished: bool = False
    whole_bytes: int = 0
    size: int = 0

    @property
    def robots(self) -> list[str]:
        return sorted({robot for robot, _ in self.topics.values()})

    def recovered(self) -> str:
        """One line: how much of an unfinished file was read."""
        n = sum(self.counts.values())
        span = (self.end_ns - self.start_ns) / 1e9 if n else 0.0
        return (
            f"{self.path}: unfinished recording (its writer stopped before closing it): "
            f"recovered {n} messages, {span:.1f} s, up to its last whole record "
            f"(byte {self.whole_bytes} of {self.size})"
        )


def _problem(path: str | Path, exc: BaseException) -> RecordingError:
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return RecordingError(f"{path}: corrupt or unreadable MCAP file ({text})")


def _reader(f: IO[bytes]) -> Any:
    from mcap.reader import SeekingReader

    return SeekingReader(f, validate_crcs=True)


#: What the mcap library raises on a truncated or corrupt file.
def _errors() -> tuple[type[BaseException], ...]:
    import zlib

    import zstandard
    from mcap.exceptions import McapError

    # lz4 reports a corrupt frame as a RuntimeError
    return (
        McapError,
        zstandard.ZstdError,
        struct.error,
        zlib.error,
        ValueError,
        KeyError,
        EOFError,
        OSError,
        RuntimeError,
    )


def _finished(f: IO[bytes]) -> bool:
    """Whether the file ends with the MCAP magic (its writer closed it)."""
    f.seek(0, 2)
    if f.tell() < 2 * len(MAGIC):
        return False
    f.seek(-len(MAGIC), 2)
    return f.read(len(MAGIC)) == MAGIC


def _whole_end(f: IO[bytes], size: int) -> int:
    """The offset after the last whole top-level record (opcode u8, length u64, body)."""
    pos = len(MAGIC)
    while True:
        f.seek(pos)
        head = f.read(9)
        if len(head) < 9:
            return pos
        _, length = struct.unpack("<BQ", head)
        if pos + 9 + length > size:
            return pos
        pos += 9 + length


class _Prefix:
    """A binary file read only up to ``end`` (what :func:`_whole_end` found whole)."""

    def __init__(self, f: IO[bytes], end: int) -> None:
        self._f = f
        self._end = end
        f.seek(0)

    def read(self, n: int = -1) -> bytes:
        left = self._end - self._f.tell()
        return self._f.read(left if n < 0 else min(n, left))


def _records(path: str | Path, f: IO[bytes], end: int) -> Iterator[Any]:
    """The records of an unfinished file up to byte ``end``, chunks opened and CRCs checked;
    raises :class:`RecordingError` on a record that does not read (a corrupt file)."""
    from mcap.exceptions import EndOfFile
    from mcap.stream_reader import StreamReader

    reader = StreamReader(_Prefix(f, end), validate_crcs=True)  # type: ignore[arg-type]
    try:
        yield from reader.records
    except EndOfFile:
        return  # the end of the whole records
    except _errors() as exc:
        raise _problem(path, exc) from None


def _project_channel(ch: Any) -> tuple[str, str] | None:
    parsed = contract.parse_key(ch.topic)
    if (
        parsed is not None
        and parsed[1] in contract.SCHEMAS
        and ch.message_encoding == MESSAGE_ENCODING
    ):
        return parsed
    return None


def _scan(path: str | Path, f: IO[bytes], size: int) -> McapContents:
    from mcap.records import Channel, Message

    end = _whole_end(f, size)
    out = McapContents(str(path), unfinished=True, whole_bytes=end, size=size)
    first = True
    for rec in _records(path, f, end):
        if isinstance(rec, Channel):
            parsed = _project_channel(rec)
            if parsed is not None:
                out.topics[rec.id] = parsed
        elif isinstance(rec, Message):
            out.counts[rec.channel_id] = out.counts.get(rec.channel_id, 0) + 1
            if first:
                out.start_ns = out.end_ns = rec.log_time
                first = False
            out.start_ns = min(out.start_ns, rec.log_time)
            out.end_ns = max(out.end_ns, rec.log_time)
    return out


def read_contents(path: str | Path) -> McapContents:
    """The project channels of a recording, from its summary section, or for an unfinished
    file (no closing magic: its writer was killed) from its whole records (module doc).

    Raises :class:`RecordingError` (one line) for a missing or corrupt file and for one
    without a channel of this project.
    """
    out = McapContents(str(path))
    try:
        with open(path, "rb") as f:
            head = f.read(len(MAGIC))
            if head != MAGIC:
                raise RecordingError(f"{path}: not an MCAP file (no MCAP magic at its start)")
            if not _finished(f):
                out = _scan(path, f, f.tell())
            else:
                f.seek(0)
                summary = _reader(f).get_summary()
                if summary is None:
                    raise RecordingError(f"{path}: MCAP file without a summary section")
                for cid, ch in summary.channels.items():
                    parsed = _project_channel(ch)
                    if parsed is not None:
                        out.topics[cid] = parsed
                if summary.statistics is not None:
                    out.counts = dict(summary.statistics.channel_message_counts)
                    out.start_ns = summary.statistics.message_start_time
                    out.end_ns = summary.statistics.message_end_time
    except RecordingError:
        raise
    except FileNotFoundError:
        raise RecordingError(f"{path}: no such file") from None
    except _errors() as exc:
        raise _problem(path, exc) from None
    if not out.topics and out.unfinished:
        raise RecordingError(
            f"{path}: truncated or unfinished MCAP file with no channel of this project in its "
            f"whole records (they end at byte {out.whole_bytes} of {out.size})"
        )
    if not out.topics:
        raise RecordingError(
            f"{path}: no channel of this project (ddr/<robot>/<topic>, JSON) in the file"
        )
    return out


def iter_messages(
    path: str | Path,
    channel_ids: Sequence[int] | None = None,
    start_ns: int | None = None,
    end_ns: int | None = None,
    contents: McapContents | None = None,
) -> Iterator[tuple[int, int, int, bytes]]:
    """``(channel_id, log_time, publish_time, data)`` with log times in ``[start_ns, end_ns)``,
    in file order (the order the recorder received them: no sort, twice as fast as the mcap
    reader's log-time order); an unfinished file (``contents``, :func:`read_contents`) up to
    its last whole record. Raises :class:`RecordingError` on a corrupt chunk."""
    if contents is not None and contents.unfinished:
        yield from _iter_unfinished(path, contents.whole_bytes, channel_ids, start_ns, end_ns)
        return
    try:
        with open(path, "rb") as f:
            reader = _reader(f)
            summary = reader.get_summary()
            topics = None
            if channel_ids is not None and summary is not None:
                topics = [summary.channels[c].topic for c in channel_ids]
            for _, ch, m in reader.iter_messages(
                topics=topics, starting_at=start_ns, ending_before=end_ns, log_time_order=False
            ):
                yield ch.id, m.log_time, m.publish_time, m.data
    except _errors() as exc:
        raise _problem(path, exc) from None


def _iter_unfinished(
    path: str | Path,
    end: int,
    channel_ids: Sequence[int] | None,
    start_ns: int | None,
    end_ns: int | None,
) -> Iterator[tuple[int, int, int, bytes]]:
    from mcap.records import Message

    wanted = None if channel_ids is None else set(channel_ids)
    try:
        with open(path, "rb") as f:
            for rec in _records(path, f, end):
                if not isinstance(rec, Message):
                    continue
                if wanted is not None and rec.channel_id not in wanted:
                    continue
                if (start_ns is not None and rec.log_time < start_ns) or (
                    end_ns is not None and rec.log_time >= end_ns
                ):
                    continue
                yield rec.channel_id, rec.log_time, rec.publish_time, rec.data
    except OSError as exc:
        raise _problem(path, exc) from None


def recover(src: str | Path, dst: str | Path) -> McapContents:
    """Write ``src``'s whole records as a finished, indexed MCAP file ``dst`` (schemas,
    channels, messages with their times and sequence numbers, metadata, attachments: the
    summary section and indexes are the writer's). ``src`` may be finished (then ``dst`` is
    a re-indexed copy). Returns what :func:`read_contents` says of ``src``; raises
    :class:`RecordingError` for a corrupt ``src`` (nothing is left at ``dst``)."""
    from mcap.records import Attachment, Channel, Message, Metadata, Schema
    from mcap.writer import CompressionType, Writer

    contents = read_contents(src)
    if Path(src).resolve() == Path(dst).resolve():
        raise RecordingError(f"{dst}: the copy must not replace the recording it recovers")
    tmp = Path(f"{dst}.part")
    try:
        with open(src, "rb") as f, open(tmp, "wb") as out:
            f.seek(0, 2)
            end = contents.whole_bytes if contents.unfinished else f.tell()
            writer = Writer(out, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
            writer.start(profile="", library=LIBRARY)
            schemas: dict[int, int] = {0: 0}
            channels: dict[int, int] = {}
            records = _records(src, f, end) if contents.unfinished else _finished_records(src, f)
            for rec in records:
                if isinstance(rec, Schema) and rec.id not in schemas:
                    schemas[rec.id] = writer.register_schema(rec.name, rec.encoding, rec.data)
                elif isinstance(rec, Channel) and rec.id not in channels:
                    channels[rec.id] = writer.register_channel(
                        rec.topic, rec.message_encoding, schemas.get(rec.schema_id, 0), rec.metadata
                    )
                elif isinstance(rec, Message) and rec.channel_id in channels:
                    writer.add_message(
                        channels[rec.channel_id],
                        rec.log_time,
                        rec.data,
                        rec.publish_time,
                        sequence=rec.sequence,
                    )
                elif isinstance(rec, Metadata):
                    writer.add_metadata(rec.name, dict(rec.metadata))
                elif isinstance(rec, Attachment):
                    writer.add_attachment(
                        rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data
                    )
            writer.finish()
        tmp.replace(dst)
    finally:
        tmp.unlink(missing_ok=True)
    return contents


def _finished_records(path: str | Path, f: IO[bytes]) -> Iterator[Any]:
    from mcap.stream_reader import StreamReader

    f.seek(0)
    try:
        yield from StreamReader(f, validate_crcs=True).records
    except _errors() as exc:
        raise _problem(path, exc) from None


def iter_mcap(
    path: str | Path, robot: str | None = None, contents: McapContents | None = None
) -> Iterator[tuple[int, str, dict[str, Any]]]:
    """A recording's topic messages, ``(publish_time, topic, msg)`` one at a time in file
    order (the entries :func:`components.monitor.plots.make_plots` draws); ``robot``
    defaults to the file's first robot; ``contents`` is :func:`read_contents` if already
    read."""
    contents = contents or read_contents(path)
    robot = robot or contents.robots[0]
    if robot not in contents.robots:
        raise RecordingError(
            f"{path}: robot {robot!r} is not in the file (robots: {', '.join(contents.robots)})"
        )
    ids = [cid for cid, (r, _) in contents.topics.items() if r == robot]
    for cid, _, publish_time, data in iter_messages(path, ids, contents=contents):
        try:
            msg = json.loads(data)
        except ValueError as exc:
            raise RecordingError(f"{path}: a message is not JSON ({exc})") from None
        topic = contents.topics[cid][1]
        yield publish_time, topic, from_json_view(topic, msg)
