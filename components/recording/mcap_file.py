"""MCAP recordings: the streaming recorder (``--record FILE.mcap``) and the reader.

A recording (DESIGN.md, "Recording, replay and live view") has one JSON channel per topic and
per view (:func:`components.recording.channels.channel_defs`), named by its key
``ddr/<robot>/<topic>``, each with its JSON Schema; channel metadata ``ddr.robot``,
``ddr.topic`` and ``ddr.kind`` (``topic`` or ``view``). A message's ``log_time`` is its ``t``
(simulated time on the simulated clock), ``publish_time`` the recorder's receive time, and
``sequence`` its index on its channel. The run's metadata record ``ddr.run`` holds the
profile, law, gains, trajectory, seed, clock and versions; the run's summary and the resolved
profile are attachments (``summary.json``, ``profile.json``).

The recorder streams: messages go into zstd-compressed chunks of 1 MiB that are written when
full (the ``mcap`` library's writer), and nothing is kept per message (the views keep bounded
paths). Malformed bus messages never reach it (the collector rejects and counts them).
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from components import contract
from components.recording.channels import (
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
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
    """A :class:`~components.monitor.collect.Collector` sink writing one robot's MCAP file.

    Parameters
    ----------
    path : str or Path
        The file (created, or replaced).
    robot : str
        Robot id: the channels are ``ddr/<robot>/...``.
    metadata : dict of str, optional
        Written at once as the ``ddr.run`` metadata record (string values).
    """

    def __init__(
        self, path: str | Path, robot: str, metadata: Mapping[str, str] | None = None
    ) -> None:
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        self.robot = robot
        self._file: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(self._file, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=LIBRARY)
        self._channels: dict[str, int] = {}
        schemas: dict[str, int] = {}
        for cd in channel_defs():
            if cd.schema_name not in schemas:
                schemas[cd.schema_name] = self._writer.register_schema(
                    name=cd.schema_name,
                    encoding=SCHEMA_ENCODING,
                    data=json.dumps(cd.schema, sort_keys=True).encode(),
                )
            self._channels[cd.topic] = self._writer.register_channel(
                topic=contract.key(robot, cd.topic),
                message_encoding=MESSAGE_ENCODING,
                schema_id=schemas[cd.schema_name],
                metadata={
                    "ddr.robot": robot,
                    "ddr.topic": cd.topic,
                    "ddr.kind": "view" if cd.is_view else "topic",
                },
            )
        self.views = Views(robot)
        self.counts: Counter[str] = Counter()
        self._last_recv = 0
        if metadata:
            self._writer.add_metadata("ddr.run", {k: str(v) for k, v in metadata.items()})
        self._closed = False

    def add(self, t_recv: int, topic: str, msg: dict[str, Any]) -> None:
        """Record one validated message of ``topic`` and the views it gives."""
        if topic not in contract.SCHEMAS:
            self.counts["unrecorded"] += 1  # not a topic of the contract (no schema)
            return
        self._last_recv = t_recv
        self._write(topic, int(msg["t"]), t_recv, json_view(topic, msg))
        for view, log_time, vmsg in self.views.feed(topic, msg):
            self._write(view, log_time, t_recv, vmsg)

    def _write(self, topic: str, log_time: int, publish_time: int, msg: dict[str, Any]) -> None:
        seq = self.counts[topic]
        self.counts[topic] = seq + 1
        self._writer.add_message(
            self._channels[topic], log_time, encode_json(msg), publish_time, sequence=seq
        )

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


# ---------------------------------------------------------------- reading


@dataclass
class McapContents:
    """What the summary of a recording says: its project channels and their counts."""

    path: str
    #: channel id -> (robot, topic) of the channels of contract topics
    topics: dict[int, tuple[str, str]] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0

    @property
    def robots(self) -> list[str]:
        return sorted({robot for robot, _ in self.topics.values()})


def _problem(path: str | Path, exc: BaseException) -> RecordingError:
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return RecordingError(f"{path}: corrupt or unreadable MCAP file ({text})")


def _reader(f: IO[bytes]) -> Any:
    from mcap.reader import SeekingReader

    return SeekingReader(f, validate_crcs=True)


#: What the mcap library raises on a truncated or corrupt file.
def _errors() -> tuple[type[BaseException], ...]:
    import struct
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


def read_contents(path: str | Path) -> McapContents:
    """The project channels of a recording, from its summary section.

    Raises :class:`RecordingError` (one line) for a missing, truncated or corrupt file and for
    one without a channel of this project.
    """
    out = McapContents(str(path))
    try:
        with open(path, "rb") as f:
            head = f.read(len(MAGIC))
            if head != MAGIC:
                raise RecordingError(f"{path}: not an MCAP file (no MCAP magic at its start)")
            f.seek(-len(MAGIC), 2)
            if f.read(len(MAGIC)) != MAGIC:
                raise RecordingError(
                    f"{path}: truncated or unfinished MCAP file (no MCAP magic at its end)"
                )
            f.seek(0)
            reader = _reader(f)
            summary = reader.get_summary()
            if summary is None:
                raise RecordingError(
                    f"{path}: truncated or unfinished MCAP file (no summary section)"
                )
            for cid, ch in summary.channels.items():
                parsed = contract.parse_key(ch.topic)
                if (
                    parsed is not None
                    and parsed[1] in contract.SCHEMAS
                    and ch.message_encoding == MESSAGE_ENCODING
                ):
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
) -> Iterator[tuple[int, int, int, bytes]]:
    """``(channel_id, log_time, publish_time, data)`` with log times in ``[start_ns, end_ns)``,
    in file order (the order the recorder received them: no sort, twice as fast as the mcap
    reader's log-time order); raises :class:`RecordingError` on a corrupt chunk."""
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


def load_mcap(path: str | Path, robot: str | None = None) -> list[tuple[int, str, dict[str, Any]]]:
    """A recording's topic messages as ``[(publish_time, topic, msg), ...]`` in file order
    (the entries :func:`components.monitor.plots.make_plots` draws); ``robot`` defaults to
    the file's first robot."""
    contents = read_contents(path)
    robot = robot or contents.robots[0]
    if robot not in contents.robots:
        raise RecordingError(
            f"{path}: robot {robot!r} is not in the file (robots: {', '.join(contents.robots)})"
        )
    ids = [cid for cid, (r, _) in contents.topics.items() if r == robot]
    out = []
    for cid, _, publish_time, data in iter_messages(path, ids):
        try:
            msg = json.loads(data)
        except ValueError as exc:
            raise RecordingError(f"{path}: a message is not JSON ({exc})") from None
        topic = contents.topics[cid][1]
        out.append((publish_time, topic, from_json_view(topic, msg)))
    return out
