"""``deploy/launch sim --clock sim --ros2 ENDPOINT``: the whole emulated stack as a ROS 2 graph,
seen and driven by outside clients (zenoh-ros2-sdk's CLI, subscriber and publisher), its bag
read back by rosbags."""

from __future__ import annotations

import json
import subprocess
import sys
import threading

import zenoh

from components.ros2.graph import client_config


def test_launch_sim_clock_with_ros2_is_seen_and_driven_from_outside(
    ros_router, procs, tmp_path, bridge_topics
):
    from rosbags.highlevel import AnyReader

    port = ros_router
    odom = tmp_path / "odom.jsonl"
    sub = procs.client("sub", port, "/ddr1/odom", "nav_msgs/msg/Odometry", odom, 150, 60)
    record, bag = tmp_path / "run.jsonl", tmp_path / "bag"
    launch = procs.start(
        sys.executable, "-m", "deploy.launcher", "sim", "--clock", "sim", "--speed", "1",
        "--law", "teleop", "--duration", "14", "--ros2", f"tcp/127.0.0.1:{port}",
        "--record-ros2", str(bag), "--record", str(record), "--run-dir", str(tmp_path),
    )  # fmt: skip
    bridge_up = threading.Event()
    with zenoh.open(client_config(f"tcp/127.0.0.1:{port}")) as watcher:

        def on_token(sample: zenoh.Sample) -> None:
            if str(sample.key_expr).endswith("/NN/%/%ddr1/ddr_bridge"):
                bridge_up.set()

        tokens = watcher.liveliness().declare_subscriber("@ros2_lv/0/**", on_token, history=True)
        assert bridge_up.wait(60), launch.stderr.read() if launch.poll() is not None else ""
        tokens.undeclare()
    cli = subprocess.run(
        [sys.executable, "-m", "zenoh_ros2_sdk.cli", "--router", f"127.0.0.1:{port}",
         "--no-daemon", "topic", "list", "-t"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    listed = dict(
        (line.split(" ", 1)[0], line.split(" ", 1)[1].strip("[]"))
        for line in cli.stdout.splitlines()
        if " " in line
    )
    out_topics = {**bridge_topics, "/clock": "rosgraph_msgs/msg/Clock"}
    assert {t: listed.get(t) for t in out_topics} == out_topics
    drive = procs.client("twist", port, "/ddr1/cmd_vel", 0.15, 0.0, 10, 2.0)
    assert drive.wait(30) == 0
    assert launch.wait(60) == 0, launch.stderr.read()[-3000:]
    assert sub.wait(60) == 0
    got = [json.loads(line) for line in odom.read_text().splitlines()]
    assert len(got) == 150
    seqs = [g["seq"] for g in got]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    lines = [json.loads(line) for line in record.read_text().splitlines()]
    truth = [e["msg"] for e in lines if e["key"] == "ddr/ddr1/sim/truth"]
    # driven along +y (theta0 = pi/2) at 0.15 m/s for about 2 s, then stopped
    assert truth[-1]["y"] - truth[0]["y"] > 0.15
    assert max(abs(w) for w in truth[-1]["wheel_speed"]) < 0.05
    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts["/ddr1/odom"] > 200 and counts["/clock"] > 1000  # 14 s at 30 and 100 Hz
    assert counts["/ddr1/odom"] >= len(got)


def _launch(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "deploy.launcher", "sim", *args],
        capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip


def test_ros2_adds_the_bridge_and_keeps_the_profile_off_the_ros_routers_port(tmp_path):
    out = _launch("--ros2", "--dry-run", "--run-dir", str(tmp_path))
    assert out.returncode == 0, out.stderr
    bridge = [line for line in out.stdout.splitlines() if line.startswith("ros2-bridge ")]
    assert len(bridge) == 1
    assert "--ros-connect tcp/127.0.0.1:7447" in bridge[0]
    assert "--connect tcp/127.0.0.1:7448" in bridge[0]  # the profile moved to the next port
    assert "--connect tcp/127.0.0.1:7447" not in out.stdout
    sim = _launch("--ros2", "tcp/127.0.0.1:7000", "--clock", "sim", "--dry-run")
    assert "--sim-time" not in out.stdout  # /clock only on the simulated clock
    (line,) = [line for line in sim.stdout.splitlines() if line.startswith("ros2-bridge ")]
    assert line.endswith("--ros-connect tcp/127.0.0.1:7000 --sim-time")


def test_a_ros_endpoint_on_the_profiles_own_port_is_refused():
    out = _launch("--ros2", "tcp/127.0.0.1:7600", "--port", "7600", "--dry-run")
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and "--port 7600" in out.stderr
    bad = _launch("--record-ros2", "/tmp/never", "--dry-run")
    assert bad.returncode == 2 and "--record-ros2 needs --ros2" in bad.stderr


def test_an_unreachable_ros_router_exits_1_before_anything_starts(tmp_path):
    from support import free_port

    port = free_port()
    out = _launch("--clock", "sim", "--duration", "1", "--ros2", f"tcp/127.0.0.1:{port}",
                  "--run-dir", str(tmp_path))  # fmt: skip
    assert out.returncode == 1
    assert f"--ros2 tcp/127.0.0.1:{port}" in out.stderr and "rmw_zenohd" in out.stderr
