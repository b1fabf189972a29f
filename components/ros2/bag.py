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

from components import contract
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


class BagReadError(ValueError):
    """A directory that is not a readable rosbag2 bag of this bridge."""


def read_bag(path: str | Path, robot: str) -> list[tuple[int, str, dict[str, Any]]]:
    """A bridge's bag as our bus messages ``[(log_time, topic, msg), ...]``, in time order.

    ``estimate`` comes from ``odom`` and the ``/tf`` of the same stamp (point p from
    base_link -> control_point; a_dot, p_dot from the body twist), ``cmd/wheels`` from
    ``wheel_commands`` and the ``smc/error`` of the same stamp, ``reference`` from
    ``reference``. What ROS messages do not carry is lost: the estimate's filter name
    (``method`` is ``rosbag2``), p_d' and p_d'' (0), e2 and the law (``law`` is ``rosbag2``).
    """
    import math

    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import ReaderError

    from components.ros2.messages import stamp_ns, yaw

    ns = f"/{robot}"
    wanted = {f"{ns}/odom", "/tf", f"{ns}/reference", f"{ns}/wheel_commands", f"{ns}/smc/error"}
    out: list[tuple[int, str, dict[str, Any]]] = []
    odom: dict[int, Any] = {}
    errors: dict[int, tuple[float, float]] = {}
    seq = 0
    try:
        with AnyReader([Path(path)]) as reader:
            conns = [c for c in reader.connections if c.topic in wanted]
            if not conns:
                raise BagReadError(f"{path}: no topic of robot {robot!r} in the bag")
            for conn, t_log, raw in reader.messages(conns):
                msg = reader.deserialize(raw, conn.msgtype)
                if conn.topic.endswith("/odom"):
                    odom[stamp_ns(msg.header.stamp)] = msg
                elif conn.topic == "/tf":
                    point = [
                        tf for tf in msg.transforms if tf.child_frame_id.endswith("/control_point")
                    ]
                    t = stamp_ns(point[0].header.stamp) if point else None
                    o = odom.pop(t, None) if t is not None else None
                    if o is None:
                        continue
                    pose, tw = o.pose.pose, o.twist.twist
                    th = yaw(pose.orientation)
                    c, s = math.cos(th), math.sin(th)
                    dx, dy = point[0].transform.translation.x, point[0].transform.translation.y
                    v, w = tw.linear.x, tw.angular.z
                    a = [pose.position.x, pose.position.y]
                    seq += 1
                    out.append((t_log, contract.ESTIMATE, {
                        "seq": seq, "t_capture": t, "t": t, "a": a, "theta": th,
                        "a_dot": [v * c, v * s], "theta_dot": w,
                        "p": [a[0] + c * dx - s * dy, a[1] + s * dx + c * dy],
                        "p_dot": [v * c - w * (s * dx + c * dy), v * s + w * (c * dx - s * dy)],
                        "method": "rosbag2",
                    }))  # fmt: skip
                elif conn.topic.endswith("/smc/error"):
                    errors[stamp_ns(msg.header.stamp)] = (msg.vector.x, msg.vector.y)
                elif conn.topic.endswith("/wheel_commands"):
                    t = stamp_ns(msg.header.stamp)
                    kind = "velocity" if len(msg.velocity) == 2 else "voltage"
                    pair = msg.velocity if kind == "velocity" else msg.effort
                    e1 = errors.pop(t, None)
                    seq += 1
                    out.append((t_log, contract.CMD_WHEELS, {
                        "seq": seq, "t_capture": t, "t": t, "kind": kind,
                        "right": float(pair[0]), "left": float(pair[1]), "law": "rosbag2",
                        "e1": None if e1 is None else list(e1), "e2": None,
                        "stopped": e1 is None and not any(pair),
                    }))  # fmt: skip
                else:  # reference
                    t = stamp_ns(msg.header.stamp)
                    p = msg.pose.position
                    out.append((t_log, contract.REFERENCE, {
                        "t": t, "p_d": [p.x, p.y], "p_d_dot": [0.0, 0.0],
                        "p_d_ddot": [0.0, 0.0], "trajectory": "rosbag2",
                    }))  # fmt: skip
    except (ReaderError, OSError) as exc:
        raise BagReadError(f"{path}: not a readable rosbag2 bag: {exc}") from None
    return out
