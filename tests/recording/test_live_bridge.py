"""``ddr-foxglove`` as a real process, checked with a plain WebSocket client (the ``websockets``
package) on the ``foxglove.sdk.v1`` subprotocol: channels, schemas, data after a subscribe."""

from __future__ import annotations

import json
import socket
import struct
import subprocess
import sys
import threading
import time

import pytest
from support import REPO, free_port, record_sim_run, truth_hz
from websockets.sync.client import connect

from components import bus, contract
from components.recording import live
from components.recording.channels import topic_schema
from deploy import launcher


def estimate(seq: int) -> dict:
    t = time.time_ns()
    return {
        "seq": seq, "t_capture": t - 1000, "t": t, "a": [0.5, 0.2], "theta": 0.3,
        "a_dot": [0.0, 0.0], "theta_dot": 0.0, "p": [0.6, 0.2], "p_dot": [0.0, 0.0],
        "method": "kf",
    }  # fmt: skip


def test_websocket_client_gets_channels_schemas_and_data():
    ep = f"tcp/127.0.0.1:{free_port()}"
    stop = threading.Event()
    with bus.open_node("estimator", bus.BusOptions(listen=(ep,))) as node:
        pub = node.publisher(contract.ESTIMATE)

        def publish() -> None:
            seq = 0
            while not stop.wait(0.02):
                pub.put(estimate(seq))
                seq += 1

        proc = subprocess.Popen(
            [sys.executable, "-m", "components.recording.live", "--connect", ep, "--port", "0"],
            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        thread = threading.Thread(target=publish)
        thread.start()
        try:
            assert proc.stdout is not None
            line = proc.stdout.readline()
            assert "serving ws://127.0.0.1:" in line, line or proc.stderr.read()
            url = line.split()[2]
            with connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=10) as ws:
                assert ws.subprotocol == "foxglove.sdk.v1"
                channels: dict[str, dict] = {}
                want = {contract.key("ddr1", t) for t in (*contract.TOPICS, *contract.VIEWS)}
                deadline = time.monotonic() + 10
                while not want <= set(channels) and time.monotonic() < deadline:
                    msg = json.loads(ws.recv(timeout=10))
                    if msg["op"] == "advertise":
                        channels.update({c["topic"]: c for c in msg["channels"]})
                assert want <= set(channels)
                est = channels[contract.key("ddr1", contract.ESTIMATE)]
                assert (est["encoding"], est["schemaEncoding"]) == ("json", "jsonschema")
                assert est["schemaName"] == "ddr.Estimate"
                assert json.loads(est["schema"]) == topic_schema(contract.ESTIMATE)
                pose = channels[contract.key("ddr1", contract.VIEW_ESTIMATE_POSE)]
                assert pose["schemaName"] == "foxglove.PoseInFrame"
                subs = {1: est["id"], 2: pose["id"]}
                ws.send(
                    json.dumps(
                        {
                            "op": "subscribe",
                            "subscriptions": [{"id": s, "channelId": c} for s, c in subs.items()],
                        }
                    )
                )
                got: dict[int, list] = {1: [], 2: []}
                deadline = time.monotonic() + 10
                while (not got[1] or not got[2]) and time.monotonic() < deadline:
                    frame = ws.recv(timeout=10)
                    if isinstance(frame, bytes) and frame[0] == 0x01:
                        sub, log_time = struct.unpack_from("<IQ", frame, 1)
                        got[sub].append((log_time, json.loads(frame[13:])))
            log_time, m = got[1][0]
            assert m["method"] == "kf" and m["p"] == [0.6, 0.2] and log_time == m["t"]
            log_time, p = got[2][0]
            assert p["frame_id"] == "world" and p["pose"]["position"]["x"] == 0.5
        finally:
            stop.set()
            thread.join()
            proc.terminate()
            out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    assert "served" in out and "rejected 0 malformed" in out


@pytest.fixture
def busy_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        yield s.getsockname()[1]


def test_port_in_use_is_refused_with_exit_2(busy_port, capsys, tmp_path):
    rc = live.main(["--port", str(busy_port), "--listen", f"tcp/127.0.0.1:{free_port()}"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err == (
        f"ddr-foxglove: cannot serve on 127.0.0.1:{busy_port}: the port is in use"
    )
    rc = launcher.main(
        ["sim", "--clock", "sim", "--foxglove", str(busy_port), "--run-dir", str(tmp_path)]
    )
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "--foxglove: cannot serve on" in err and "in use" in err
    assert "\n" not in err and not (tmp_path / "logs").exists()


def test_bridge_as_a_sink_of_a_simulated_run_serves_the_recording_channels(tmp_path):
    """What ``deploy/launch sim --clock sim --foxglove`` does: the bridge fed by the run's
    collector, next to the MCAP recorder, the same channels on both."""
    from mcap.reader import make_reader

    bridge = live.FoxgloveBridge("ddr1", port=0)
    try:
        with connect(bridge.url, subprotocols=["foxglove.sdk.v1"], open_timeout=10) as ws:
            channels: dict[str, dict] = {}
            while len(channels) < len(contract.TOPICS) + len(contract.VIEWS):
                msg = json.loads(ws.recv(timeout=10))
                if msg["op"] == "advertise":
                    channels.update({c["topic"]: c for c in msg["channels"]})
            truth = channels[contract.key("ddr1", contract.TRUTH)]
            ws.send(
                json.dumps(
                    {"op": "subscribe", "subscriptions": [{"id": 7, "channelId": truth["id"]}]}
                )
            )
            time.sleep(0.2)  # the subscription reaches the server
            record_sim_run(tmp_path / "run.mcap", 0.5, bridge)
            frames = []
            while len(frames) < round(truth_hz() * 0.5):  # every truth of 0.5 simulated seconds
                frame = ws.recv(timeout=5)
                if isinstance(frame, bytes) and frame[0] == 0x01:
                    frames.append(frame)
            with pytest.raises(TimeoutError):  # and no more
                ws.recv(timeout=0.2)
    finally:
        bridge.close()
    with open(tmp_path / "run.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    recorded = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
    assert {t: c["schemaName"] for t, c in channels.items()} == recorded
    sub, log_time = struct.unpack_from("<IQ", frames[0], 1)
    first = json.loads(frames[0][13:])
    assert sub == 7 and log_time == first["t"] >= 1_767_225_600 * 10**9  # simulated epoch
