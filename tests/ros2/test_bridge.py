"""The bridge against clients not written here: zenoh-ros2-sdk's subscriber, publisher and CLI
(each in a process of its own), zenoh's advanced subscriber, rosbags and mcap-ros2-support.

The bridge runs in the test process on a real zenoh bus; the ROS graph's router is a zenoh
router process on a free loopback port, as ``rmw_zenohd`` would be.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import threading
import time

import pytest
import zenoh
import zenoh.ext
from support import free_port, wait_until

from components import contract
from components.bus import BusOptions, open_node, query_status
from components.ros2 import rmw
from components.ros2.graph import client_config
from components.ros2.main import build
from components.ros2.messages import Codec, ros_type
from components.runtime import WallThread

ROBOT = "ddr1"


def read_jsonl(path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


class Stack:
    """Our bus (a test node listening) and the bridge on it, in this process."""

    def __init__(self, ros_port: int, *extra: str) -> None:
        port = free_port()
        self.ours = open_node("estimator", BusOptions(listen=(f"tcp/127.0.0.1:{port}",)))
        spec = build(
            ["--connect", f"tcp/127.0.0.1:{port}", "--ros-connect", f"tcp/127.0.0.1:{ros_port}",
             "--log-level", "WARNING", *extra]
        )  # fmt: skip
        self.bridge = spec.component
        self.node = open_node(spec.component.name, spec.options, spec.config)
        self.thread = WallThread(spec.component, self.node).start()
        assert wait_until(lambda: "ros2" in self.ours.alive(0.2), 10)

    def status(self) -> dict:
        return query_status(self.ours, "ros2")

    def close(self) -> None:
        self.thread.stop()
        self.node.close()
        self.ours.close()


@pytest.fixture
def stack(ros_router):
    s = Stack(ros_router)
    yield s
    s.close()


def estimate(i: int) -> dict:
    now = time.time_ns()
    th = 0.1 + 0.01 * i
    a = [0.7 + 0.001 * i, -0.1 + 0.002 * i]
    p = [a[0] + 0.1 * math.cos(th), a[1] + 0.1 * math.sin(th)]
    return dict(
        seq=i, t_capture=now - 30_000_000, t=now, a=a, theta=th, a_dot=[0.03, 0.06],
        theta_dot=0.3, p=p, p_dot=[0.0, 0.0], method="kf",
    )  # fmt: skip


def sdk_topics(port: int) -> dict[str, str]:
    out = subprocess.run(
        [sys.executable, "-m", "zenoh_ros2_sdk.cli", "--router", f"127.0.0.1:{port}",
         "--no-daemon", "topic", "list", "-t"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    topics = {}
    for line in out.stdout.splitlines():
        name, _, typ = line.strip().partition(" ")
        if name:
            topics[name] = typ.strip("[]")
    return topics


def test_outside_cli_lists_every_topic_and_the_tokens_vanish_within_2s_of_death(
    ros_router, procs, bridge_topics
):
    expected = {
        **bridge_topics,
        "/ddr1/cmd_vel": "geometry_msgs/msg/TwistStamped",
        "/goal_pose": "geometry_msgs/msg/PoseStamped",
        "/ddr1/plan": "nav_msgs/msg/Path",
        "/ddr1/control_mode": "std_msgs/msg/String",
    }
    bus_port = free_port()
    bridge = procs.start(
        sys.executable, "-m", "deploy.run", "components.ros2.main:main",
        "--listen", f"tcp/127.0.0.1:{bus_port}", "--ros-connect", f"tcp/127.0.0.1:{ros_router}",
    )  # fmt: skip
    gone = threading.Event()
    with zenoh.open(client_config(f"tcp/127.0.0.1:{ros_router}")) as watcher:
        present: set[str] = set()

        def on_token(sample: zenoh.Sample) -> None:
            key = str(sample.key_expr)
            if sample.kind == zenoh.SampleKind.PUT:
                present.add(key)
            else:
                present.discard(key)
                if not any("/ddr_bridge" in k for k in present):
                    gone.set()

        sub = watcher.liveliness().declare_subscriber("@ros2_lv/0/**", on_token, history=True)
        assert wait_until(lambda: len(present) >= 1 + len(expected), 30), present
        topics = sdk_topics(ros_router)
        assert {t: topics.get(t) for t in expected} == expected
        node = [k for k in present if "/NN/" in k]
        assert node and node[0].endswith("/NN/%/%ddr1/ddr_bridge")
        killed = time.monotonic()
        bridge.send_signal(signal.SIGKILL)
        assert gone.wait(5.0)
        assert time.monotonic() - killed < 2.0
        sub.undeclare()


def test_outside_subscriber_decodes_odom_equal_to_the_estimate_in_sequence(stack, procs, tmp_path):
    out = tmp_path / "odom.jsonl"
    sub = procs.client("sub", stack_port(stack), "/ddr1/odom", "nav_msgs/msg/Odometry", out, 20, 30)
    pub = stack.ours.publisher(contract.ESTIMATE)
    sent = {}
    time.sleep(0.5)  # the subscriber's declaration reaches the bridge's session
    for i in range(40):
        msg = estimate(i)
        sent[msg["t_capture"]] = msg
        pub.put(msg)
        time.sleep(0.02)
    assert sub.wait(30) == 0
    got = read_jsonl(out)
    assert len(got) == 20
    seqs = [g["seq"] for g in got]
    assert seqs == list(range(seqs[0], seqs[0] + 20))  # consecutive: no gap
    assert len({g["gid"] for g in got}) == 1
    for g in got:
        m = g["msg"]
        stamp = m["header"]["stamp"]["sec"] * 10**9 + m["header"]["stamp"]["nanosec"]
        e = sent[stamp]  # stamped with the estimate's t_capture
        assert m["header"]["frame_id"] == "ddr1/odom" and m["child_frame_id"] == "ddr1/base_link"
        pos, q = m["pose"]["pose"]["position"], m["pose"]["pose"]["orientation"]
        assert (pos["x"], pos["y"]) == pytest.approx(e["a"], abs=1e-12)
        assert 2 * math.atan2(q["z"], q["w"]) == pytest.approx(e["theta"], abs=1e-12)
        th = e["theta"]
        v = e["a_dot"][0] * math.cos(th) + e["a_dot"][1] * math.sin(th)
        assert m["twist"]["twist"]["linear"]["x"] == pytest.approx(v, abs=1e-12)
        assert m["twist"]["twist"]["angular"]["z"] == pytest.approx(0.3, abs=1e-12)
    status = stack.status()
    assert status["ros_sent"]["odom"] == 40
    assert status["ros_sent"]["/tf"] == 40


def stack_port(stack: Stack) -> int:
    return int(stack.bridge.config.ros_connect.rsplit(":", 1)[1])


def test_a_late_subscriber_still_gets_tf_static_and_reference_path(stack, procs, tmp_path):
    path = {"t": time.time_ns(), "x": [0.0, 0.5, 1.0], "y": [0.0, 0.25, 0.0], "trajectory": "plan"}
    pub = stack.ours.publisher(contract.REFERENCE_PATH)
    # one sample, sent once the bridge's subscription reaches this publisher (a put before
    # that is lost, as on any zenoh bus)
    assert wait_until(lambda: stack.ours.matched(contract.REFERENCE_PATH), 10)
    pub.put(path)
    assert wait_until(lambda: stack.status()["ros_sent"]["reference_path"] == 1, 10)
    time.sleep(0.5)  # nobody was subscribed when they went out
    out = tmp_path / "tf_static.jsonl"
    sub = procs.client(
        "sub", stack_port(stack), "/tf_static", "tf2_msgs/msg/TFMessage", out, 1, 20, "--transient"
    )
    codec = Codec("jazzy")
    rtype = ros_type("jazzy", "nav_msgs/msg/Path")
    key = rmw.data_key(0, "/ddr1/reference_path", rtype.name, rtype.rihs01)
    got = []
    with zenoh.open(client_config(f"tcp/127.0.0.1:{stack_port(stack)}")) as late:
        history = zenoh.ext.HistoryConfig(detect_late_publishers=True)
        adv = zenoh.ext.declare_advanced_subscriber(
            late, key, lambda s: got.append(s.payload.to_bytes()), history=history
        )
        assert wait_until(lambda: got, 10)
        adv.undeclare()
    msg = codec.decode(got[0], rtype.name)
    assert [(p.pose.position.x, p.pose.position.y) for p in msg.poses] == [
        (0.0, 0.0), (0.5, 0.25), (1.0, 0.0)
    ]  # fmt: skip
    assert msg.header.frame_id == "map"
    assert sub.wait(20) == 0
    tf = read_jsonl(out)[0]["msg"]["transforms"][0]
    assert (tf["header"]["frame_id"], tf["child_frame_id"]) == ("map", "ddr1/odom")
    assert tf["transform"]["rotation"]["w"] == 1.0


def _raw_put(port: int, key: str, payload: bytes, attachment: bytes | None) -> None:
    with zenoh.open(client_config(f"tcp/127.0.0.1:{port}")) as s:
        time.sleep(0.3)  # the subscriber's interest reaches this session
        s.put(key, payload, attachment=attachment)
        time.sleep(0.3)


def test_every_bad_sample_is_rejected_counted_and_never_reaches_the_controller(stack):
    heard = []
    stack.ours.subscribe(contract.CMD_VEL, heard.append)
    codec = Codec("jazzy")
    rtype = ros_type("jazzy", "geometry_msgs/msg/TwistStamped")
    good = codec.encode(codec.twist_stamped(0, 0.2, 0.1))
    key = rmw.data_key(0, "/ddr1/cmd_vel", rtype.name, rtype.rihs01)
    wrong = rmw.data_key(0, "/ddr1/cmd_vel", rtype.name, "RIHS01_" + "0" * 64)
    att = rmw.Sequencer("@ros2_lv/0/x/0/1/MP/%/%/t/%ddr1%cmd_vel/T/H/::,:,:,:,,")
    port = stack_port(stack)
    _raw_put(port, key, good, None)  # no attachment
    _raw_put(port, wrong, good, att.next(1))  # a type hash that is not TwistStamped's
    _raw_put(port, key, b"\x00\x01\x00\x00\x07", att.next(2))  # truncated CDR
    _raw_put(port, key, good, att.next(3)[:20])  # a short attachment
    _raw_put(port, key, good, att.next(4))  # the one good sample
    assert wait_until(lambda: len(heard) == 1, 10)
    counters = stack.status()["counters"]
    assert counters["rejected.no_attachment"] == 1
    assert counters["rejected.type_hash"] == 1
    assert counters["rejected.cdr"] == 1
    assert counters["rejected.attachment"] == 1
    assert counters["rejected"] == 4
    assert heard[0]["v"] == 0.2 and heard[0]["omega"] == 0.1
    assert stack.status()["ros_received"]["cmd_vel"] == 1


def test_outside_goal_plan_and_mode_become_commands_on_our_bus(stack, procs):
    plans, modes = [], []
    stack.ours.subscribe(contract.CMD_PLAN, plans.append)
    stack.ours.subscribe(contract.CMD_MODE, modes.append)
    port = stack_port(stack)
    assert procs.client("goal", port, 0.9, 0.2).wait(30) == 0
    assert procs.client("plan", port, "/ddr1/plan", "0,0", "0.3,0", "0.3,0.4").wait(30) == 0
    assert procs.client("mode", port, "/ddr1/control_mode", "teleop").wait(30) == 0
    assert wait_until(lambda: modes, 10)
    goal = next(p for p in plans if p["kind"] == "goal")
    assert (goal["x"], goal["y"]) == ([0.9], [0.2])
    plan = next(p for p in plans if p["kind"] == "plan")
    assert (plan["x"], plan["y"], plan["speed"]) == ([0.0, 0.3, 0.3], [0.0, 0.0, 0.4], 0.1)
    assert modes[0]["mode"] == "teleop"


def test_the_bag_reads_back_in_both_readers_with_the_bridges_counts(ros_router, tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "bag"
    s = Stack(ros_router, "--record-ros2", str(bag))
    try:
        est = s.ours.publisher(contract.ESTIMATE)
        wheels = s.ours.publisher(contract.CMD_WHEELS)
        sent_estimates = []
        for i in range(25):
            sent_estimates.append(estimate(i))
            est.put(sent_estimates[-1])
            now = time.time_ns()
            wheels.put(dict(seq=i, t_capture=now, t=now, kind="velocity", right=1.0, left=0.5,
                            law="sta", e1=[0.01, -0.02], e2=None))  # fmt: skip
            time.sleep(0.01)
        assert wait_until(lambda: s.status()["ros_sent"]["wheel_commands"] == 25, 10)
    finally:
        s.close()
    sent = {rmw.qualified("/ddr1", t): n for t, n in s.bridge.sent.items()}
    assert sent["/ddr1/odom"] == 25 and sent["/ddr1/smc/error"] == 25
    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        odom = [
            reader.deserialize(raw, c.msgtype)
            for c, _, raw in reader.messages(
                [c for c in reader.connections if c.topic == "/ddr1/odom"]
            )
        ]
    assert counts == sent
    assert [o.pose.pose.position.x for o in odom] == pytest.approx(
        [0.7 + 0.001 * i for i in range(25)]
    )
    (mcap_file,) = bag.glob("*.mcap")
    decoded: dict[str, int] = {}
    with open(mcap_file, "rb") as f:
        for _, channel, _, msg in make_reader(
            f, decoder_factories=[DecoderFactory()]
        ).iter_decoded_messages():
            decoded[channel.topic] = decoded.get(channel.topic, 0) + 1
            if channel.topic == "/ddr1/smc/error":
                assert (msg.vector.x, msg.vector.y) == (0.01, -0.02)
    assert decoded == {t: n for t, n in sent.items() if n}
    meta = (bag / "metadata.yaml").read_text()
    assert "storage_identifier: mcap" in meta and "cdr" in meta
    _replay_the_bag_onto_our_bus(bag, sent_estimates)


def _replay_the_bag_onto_our_bus(bag, sent_estimates):
    ep = f"tcp/127.0.0.1:{free_port()}"
    got: dict[str, list[dict]] = {contract.ESTIMATE: [], contract.CMD_WHEELS: []}
    with open_node("test", BusOptions(listen=(ep,))) as node:
        for topic, box in got.items():
            node.subscribe(topic, box.append)
        out = subprocess.run(
            [sys.executable, "-m", "components.recording.replay", str(bag), "--rate", "max",
             "--stamps", "recorded", "--connect", ep],
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert out.returncode == 0, out.stderr
        assert wait_until(lambda: len(got[contract.CMD_WHEELS]) == 25, 10)
    estimates = got[contract.ESTIMATE]
    assert len(estimates) == 25
    for e, sent in zip(estimates, sent_estimates, strict=True):
        assert e["t_capture"] == sent["t_capture"]
        assert e["a"] == pytest.approx(sent["a"], abs=1e-12)
        assert e["theta"] == pytest.approx(sent["theta"], abs=1e-12)
        assert e["p"] == pytest.approx(sent["p"], abs=1e-12)
        c, s = math.cos(sent["theta"]), math.sin(sent["theta"])
        v = sent["a_dot"][0] * c + sent["a_dot"][1] * s  # odom keeps the forward speed only
        assert e["a_dot"] == pytest.approx([v * c, v * s], abs=1e-12)
    assert all(w["e1"] == [0.01, -0.02] and w["right"] == 1.0 for w in got[contract.CMD_WHEELS])
