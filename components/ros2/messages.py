"""ROS 2 messages of the bridge: the types, their hashes, and our bus messages <-> ROS messages.

Types, CDR and RIHS01 hashes come from ``rosbags``' type stores (one per distro); nothing here
does I/O. Frames follow REP-105: ``map`` -> ``<robot>/odom`` -> ``<robot>/base_link`` (point a,
the axle centre) -> ``<robot>/control_point`` (point p, h ahead). This project's choices:

* ``map`` and ``<robot>/odom`` coincide (identity on ``/tf_static``): the camera measures the
  pose in the world frame, so the odometry never drifts from it.
* ``reference`` is a ``geometry_msgs/PoseStamped`` (p_d, heading along p_d'): RViz shows it as
  it is and ``ros2 topic echo`` reads it; the derivatives stay on our bus.
* ``wheel_commands`` is a ``sensor_msgs/JointState`` of the joints ``<robot>/right_wheel`` and
  ``<robot>/left_wheel``: ``velocity`` [rad/s] for the wheel-speed laws, ``effort`` carrying
  the motor voltage [V] for the voltage laws (JointState has no voltage field).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore

from components.ros2 import rmw

_STORES = {
    "humble": Stores.ROS2_HUMBLE,
    "jazzy": Stores.ROS2_JAZZY,
    "kilted": Stores.ROS2_KILTED,
    "rolling": Stores.LATEST,
}

ODOMETRY = "nav_msgs/msg/Odometry"
PATH = "nav_msgs/msg/Path"
TF = "tf2_msgs/msg/TFMessage"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
VECTOR3_STAMPED = "geometry_msgs/msg/Vector3Stamped"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
TWIST = "geometry_msgs/msg/Twist"
JOINT_STATE = "sensor_msgs/msg/JointState"
DIAGNOSTICS = "diagnostic_msgs/msg/DiagnosticArray"
CLOCK = "rosgraph_msgs/msg/Clock"
STRING = "std_msgs/msg/String"

_COV = np.zeros(36, dtype=np.float64)


class RosDecodeError(ValueError):
    """A CDR payload that does not decode as the expected type."""


@cache
def typestore(distro: str) -> Any:
    """The rosbags type store of one distro (Jazzy's message definitions for the default)."""
    if distro not in _STORES:
        raise rmw.RmwError(f"unknown distro {distro!r}; expected one of {', '.join(rmw.DISTROS)}")
    return get_typestore(_STORES[distro])


@dataclass(frozen=True)
class RosType:
    """One message type as the wire names it: its name and RIHS01 hash."""

    name: str
    rihs01: str

    def wire_hash(self, distro: str) -> str:
        return rmw.type_hash(distro, self.rihs01)


@cache
def ros_type(distro: str, name: str) -> RosType:
    # rosbags' Humble store still computes the hash; Humble's rmw_zenoh does not send it
    return RosType(name, typestore(distro).hash_rihs01(name))


class Codec:
    """CDR encode/decode and message construction for one distro."""

    def __init__(self, distro: str) -> None:
        self.distro = distro
        self.ts = typestore(distro)
        self.T = self.ts.types

    def encode(self, msg: Any) -> bytes:
        return bytes(self.ts.serialize_cdr(msg, msg.__msgtype__))

    def decode(self, data: bytes, name: str) -> Any:
        try:
            return self.ts.deserialize_cdr(data, name)
        except Exception as exc:  # rosbags raises several kinds on truncated or bad data
            raise RosDecodeError(f"{name}: {type(exc).__name__}: {exc}") from None

    # -- building blocks ---------------------------------------------------------------------
    def time(self, t_ns: int) -> Any:
        sec, nsec = divmod(int(t_ns), 1_000_000_000)
        return self.T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)

    def header(self, t_ns: int, frame: str) -> Any:
        return self.T["std_msgs/msg/Header"](stamp=self.time(t_ns), frame_id=frame)

    def quat(self, theta: float) -> Any:
        h = 0.5 * theta
        return self.T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(h), w=math.cos(h))

    def vec3(self, x: float, y: float, z: float = 0.0) -> Any:
        return self.T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))

    def pose(self, x: float, y: float, theta: float) -> Any:
        point = self.T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0)
        return self.T["geometry_msgs/msg/Pose"](position=point, orientation=self.quat(theta))

    def transform(self, t_ns: int, parent: str, child: str, x: float, y: float, th: float) -> Any:
        tf = self.T["geometry_msgs/msg/Transform"](
            translation=self.vec3(x, y), rotation=self.quat(th)
        )
        return self.T["geometry_msgs/msg/TransformStamped"](
            header=self.header(t_ns, parent), child_frame_id=child, transform=tf
        )

    def odometry(
        self,
        t_ns: int,
        frame: str,
        child: str,
        x: float,
        y: float,
        theta: float,
        v: float,
        w: float,
    ) -> Any:
        """Pose in ``frame``; twist in ``child`` (forward speed ``v``, yaw rate ``w``)."""
        T = self.T
        twist = T["geometry_msgs/msg/Twist"](linear=self.vec3(v, 0.0), angular=self.vec3(0, 0, w))
        return T[ODOMETRY](
            header=self.header(t_ns, frame),
            child_frame_id=child,
            pose=T["geometry_msgs/msg/PoseWithCovariance"](
                pose=self.pose(x, y, theta), covariance=_COV.copy()
            ),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=_COV.copy()),
        )

    def path(self, t_ns: int, frame: str, xs: Sequence[float], ys: Sequence[float]) -> Any:
        """A nav_msgs/Path through the points, each pose heading to the next."""
        poses = []
        n = len(xs)
        for i in range(n):
            j = min(i + 1, n - 1)
            k = j - 1 if j == i else i
            th = math.atan2(ys[j] - ys[k], xs[j] - xs[k]) if n > 1 else 0.0
            poses.append(self.pose_stamped(t_ns, frame, xs[i], ys[i], th))
        return self.T[PATH](header=self.header(t_ns, frame), poses=poses)

    def pose_stamped(self, t_ns: int, frame: str, x: float, y: float, theta: float) -> Any:
        return self.T[POSE_STAMPED](header=self.header(t_ns, frame), pose=self.pose(x, y, theta))

    def tf_message(self, transforms: list[Any]) -> Any:
        return self.T[TF](transforms=transforms)

    def clock(self, t_ns: int) -> Any:
        return self.T[CLOCK](clock=self.time(t_ns))

    def vector3_stamped(self, t_ns: int, frame: str, x: float, y: float) -> Any:
        return self.T[VECTOR3_STAMPED](header=self.header(t_ns, frame), vector=self.vec3(x, y))

    def joint_state(
        self, t_ns: int, names: list[str], velocity: list[float], effort: list[float]
    ) -> Any:
        return self.T[JOINT_STATE](
            header=self.header(t_ns, ""),
            name=names,
            position=np.zeros(0, dtype=np.float64),
            velocity=np.array(velocity, dtype=np.float64),
            effort=np.array(effort, dtype=np.float64),
        )

    def diagnostics(self, t_ns: int, statuses: list[tuple[int, str, str, dict[str, Any]]]) -> Any:
        """``statuses``: (level, name, message, key/values) each."""
        T = self.T
        kv = T["diagnostic_msgs/msg/KeyValue"]
        return T[DIAGNOSTICS](
            header=self.header(t_ns, ""),
            status=[
                T["diagnostic_msgs/msg/DiagnosticStatus"](
                    level=level,
                    name=name,
                    message=message,
                    hardware_id=name,
                    values=[kv(key=str(k), value=str(v)) for k, v in sorted(values.items())],
                )
                for level, name, message, values in statuses
            ],
        )

    def twist_stamped(self, t_ns: int, v: float, w: float) -> Any:
        twist = self.T[TWIST](linear=self.vec3(v, 0.0), angular=self.vec3(0.0, 0.0, w))
        return self.T[TWIST_STAMPED](header=self.header(t_ns, ""), twist=twist)


def yaw(q: Any) -> float:
    """The heading of a quaternion (rotation about z)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def stamp_ns(t: Any) -> int:
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)
