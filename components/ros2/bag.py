"""rosbag2 bags of the bridge's outbound topics, through ``rosbags``.

A bag is a directory with ``metadata.yaml`` and one MCAP file (storage ``mcap``, serialization
``cdr``, the message definitions as ``ros2msg`` schemas with their RIHS01 hashes), the layout
``ros2 bag record -s mcap`` writes and ``ros2 bag play`` reads. Each message is written with
the CDR bytes the bridge put on the ROS graph, at its header stamp.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rosbags.rosbag2 import StoragePlugin, Writer

from components.ros2.messages import RosType, typestore


class BagError(OSError):
    """The bag directory cannot be written."""


class BagWriter:
    """Open a bag at ``path`` (which must not exist yet) for messages of ``distro``."""

    def __init__(self, path: str | Path, distro: str) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"--record-ros2 {self.path}: already exists (rosbag2 wants a new dir)")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._ts = typestore(distro)
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._conns: dict[str, Any] = {}
        self.counts: dict[str, int] = {}

    def add(self, topic: str, rtype: RosType) -> None:
        """A connection for ``topic`` (a fully qualified name)."""
        self._conns[topic] = self._writer.add_connection(
            topic, rtype.name, typestore=self._ts, serialization_format="cdr"
        )
        self.counts[topic] = 0

    def write(self, topic: str, data: bytes, t_ns: int) -> None:
        self._writer.write(self._conns[topic], t_ns, data)
        self.counts[topic] += 1

    def close(self) -> None:
        self._writer.close()
