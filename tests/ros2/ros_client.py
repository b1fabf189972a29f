"""An outside ROS 2 client for the tests, run as its own process: zenoh-ros2-sdk (PyPI).

zenoh-ros2-sdk's session is a process-wide singleton, so every test starts this script in a
process of its own. The message definitions and type hashes come from ``rosbags`` (offline the
SDK would try to git-clone ros2/common_interfaces, and its own hashes of nested types differ).

    python ros_client.py sub PORT TOPIC TYPE OUT.jsonl COUNT TIMEOUT_S [--transient]
    python ros_client.py twist PORT TOPIC V W RATE_HZ DURATION_S [--unstamped]
    python ros_client.py goal PORT X Y
    python ros_client.py plan PORT TOPIC X1,Y1 X2,Y2 ...
    python ros_client.py mode PORT TOPIC MODE

``sub`` writes one JSON line per message: the attachment's sequence number and GID, and the
message as a plain dict; it prints ``ready`` once subscribed and exits after COUNT messages or
TIMEOUT_S. The publishers print ``ready`` once declared, then publish.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import threading
import time

import numpy as np
from rosbags.typesys import Stores, get_typestore
from zenoh_ros2_sdk import ROS2Publisher, ROS2Subscriber
from zenoh_ros2_sdk.qos import QosDurability, QosProfile
from zenoh_ros2_sdk.session import ZenohSession

TS = get_typestore(Stores.ROS2_JAZZY)


def plain(obj):
    """A rosbags message as JSON-ready dicts and lists."""
    if dataclasses.is_dataclass(obj):
        return {f.name: plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, list):
        return [plain(v) for v in obj]
    return obj


def session(port: int) -> ZenohSession:
    s = ZenohSession.get_instance("127.0.0.1", port)
    s.store.register(TS.fielddefs)
    return s


def definition(type_name: str) -> dict:
    return {
        "msg_definition": TS.generate_msgdef(type_name)[0],
        "type_hash": TS.hash_rihs01(type_name),
    }


class RecordingSubscriber(ROS2Subscriber):
    """The SDK's subscriber, keeping each sample's attachment too."""

    def __init__(self, *args, **kwargs):
        self.attachments: list[bytes | None] = []
        super().__init__(*args, **kwargs)

    def _listener(self, sample):
        att = sample.attachment
        self.attachments.append(None if att is None else att.to_bytes())
        self._process_sample(sample)


def sub(port, topic, type_name, out, count, timeout, *flags):
    s = session(int(port))
    got: list[dict] = []
    done = threading.Event()
    lock = threading.Lock()
    sub_ref: list[RecordingSubscriber] = []

    def on_msg(msg):
        with lock:
            if done.is_set():  # COUNT reached: what comes later is not kept
                return
            att = sub_ref[0].attachments[-1] if sub_ref and sub_ref[0].attachments else None
            got.append(
                {
                    "seq": None if att is None else int.from_bytes(att[:8], "little", signed=True),
                    "gid": None if att is None else att[17:].hex(),
                    "msg": plain(msg),
                }
            )
            if len(got) >= int(count):
                done.set()

    qos = QosProfile(durability=QosDurability.TRANSIENT_LOCAL) if "--transient" in flags else None
    subscriber = RecordingSubscriber(
        topic, type_name, on_msg, router_port=int(port), qos=qos, **definition(type_name)
    )
    sub_ref.append(subscriber)
    print("ready", flush=True)
    done.wait(float(timeout))
    with lock, open(out, "w") as f:
        for line in got:
            f.write(json.dumps(line) + "\n")
    subscriber.close()
    s.close()
    return 0 if done.is_set() else 3


def _pub(s, topic, type_name, port):
    return ROS2Publisher(topic, type_name, router_port=int(port), **definition(type_name))


def twist(port, topic, v, w, rate, duration, *flags):
    s = session(int(port))
    T = s.store.types
    unstamped = "--unstamped" in flags
    type_name = "geometry_msgs/msg/Twist" if unstamped else "geometry_msgs/msg/TwistStamped"
    pub = _pub(s, topic, type_name, port)
    time.sleep(0.5)  # the bridge's subscription meets this publisher through the router
    print("ready", flush=True)
    vec = T["geometry_msgs/msg/Vector3"]
    tw = T["geometry_msgs/msg/Twist"](
        linear=vec(x=float(v), y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=float(w))
    )
    end = time.monotonic() + float(duration)
    while time.monotonic() < end:
        if unstamped:
            pub.publish(linear=tw.linear, angular=tw.angular)
        else:
            ns = time.time_ns()
            stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
            pub.publish(header=T["std_msgs/msg/Header"](stamp=stamp, frame_id=""), twist=tw)
        time.sleep(1.0 / float(rate))
    print("silent", flush=True)
    pub.close()
    s.close()
    return 0


def _pose_stamped(T, x, y):
    stamp = T["builtin_interfaces/msg/Time"](sec=0, nanosec=0)
    pose = T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
        orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
    )
    return T["geometry_msgs/msg/PoseStamped"](
        header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="map"), pose=pose
    )


def _send_once(pub, **fields):
    time.sleep(0.5)
    print("ready", flush=True)
    for _ in range(3):  # the same goal three times: one is enough, a lost first is not fatal
        pub.publish(**fields)
        time.sleep(0.2)


def goal(port, x, y):
    s = session(int(port))
    ps = _pose_stamped(s.store.types, float(x), float(y))
    pub = _pub(s, "/goal_pose", "geometry_msgs/msg/PoseStamped", port)
    _send_once(pub, header=ps.header, pose=ps.pose)
    pub.close()
    s.close()
    return 0


def plan(port, topic, *points):
    s = session(int(port))
    T = s.store.types
    poses = [_pose_stamped(T, *map(float, p.split(","))) for p in points]
    pub = _pub(s, topic, "nav_msgs/msg/Path", port)
    _send_once(pub, header=poses[0].header, poses=poses)
    pub.close()
    s.close()
    return 0


def mode(port, topic, value):
    s = session(int(port))
    pub = _pub(s, topic, "std_msgs/msg/String", port)
    _send_once(pub, data=value)
    pub.close()
    s.close()
    return 0


if __name__ == "__main__":
    commands = {"sub": sub, "twist": twist, "goal": goal, "plan": plan, "mode": mode}
    sys.exit(commands[sys.argv[1]](*sys.argv[2:]))
