"""A recording (the run shortened to 8 s for the test budget): a ``deploy/launch sim
--clock sim --record run.mcap`` read back with the ``mcap`` library (not ours), and
``ddr-replay run.mcap --rate max`` into a real zenoh subscriber."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import tomllib
from pathlib import Path

import msgpack
import pytest
from mcap.reader import make_reader
from support import REPO, free_port

from components import bus, contract
from components.core import messages
from components.recording.channels import topic_schema


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> tuple[Path, dict]:
    tmp = tmp_path_factory.mktemp("rec")
    mcap, summary = tmp / "run.mcap", tmp / "summary.json"
    p = subprocess.run(
        [sys.executable, "-m", "deploy.launcher", "sim", "--clock", "sim", "--duration", "8",
         "--record", str(mcap), "--summary", str(summary), "--run-dir", str(tmp / "out")],
        cwd=REPO, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    return mcap, json.loads(summary.read_text())


def test_one_json_channel_per_topic_foxglove_views_counts_match_the_summary(run):
    path, summary = run
    with open(path, "rb") as f:
        reader = make_reader(f)
        s = reader.get_summary()
        by_topic = {ch.topic: (cid, ch) for cid, ch in s.channels.items()}
        counts = s.statistics.channel_message_counts
        for topic in contract.TOPICS:
            cid, ch = by_topic[contract.key("ddr1", topic)]
            schema = s.schemas[ch.schema_id]
            assert (ch.message_encoding, schema.encoding) == ("json", "jsonschema")
            assert json.loads(schema.data) == topic_schema(topic)
            assert counts[cid] == summary["messages"][topic], topic
        views = {
            contract.VIEW_TRUTH_POSE: "foxglove.PoseInFrame",
            contract.VIEW_ESTIMATE_POSE: "foxglove.PoseInFrame",
            contract.VIEW_FIDUCIAL: "foxglove.PoseInFrame",
            contract.VIEW_TF: "foxglove.FrameTransforms",
            contract.VIEW_SCENE: "foxglove.SceneUpdate",
        }
        for view, name in views.items():
            cid, ch = by_topic[contract.key("ddr1", view)]
            assert s.schemas[ch.schema_id].name == name
            assert counts[cid] >= 5, view  # the scene at 1 Hz
        # every message decodes and passes its schema; log_time is its t (simulated clock)
        n = 0
        for _, _, m in reader.iter_messages(topics=[contract.key("ddr1", contract.ESTIMATE)]):
            msg = messages.validate(contract.ESTIMATE, json.loads(m.data))
            assert m.log_time == msg["t"] and m.publish_time >= m.log_time
            n += 1
        assert n == summary["messages"][contract.ESTIMATE] > 200  # 30 fps over 8 s
        _, ch, last = next(
            reader.iter_messages(topics=[contract.key("ddr1", contract.VIEW_SCENE)], reverse=True)
        )
        ids = {e["id"] for e in json.loads(last.data)["entities"]}
        assert {"reference_path", "path_truth", "path_estimate", "robot"} <= ids
        meta = {m.name: m.metadata for m in reader.iter_metadata()}["ddr.run"]
        assert (meta["profile"], meta["law"], meta["trajectory"], meta["seed"]) == (
            "sim", "sta", "circle", "0"
        )  # fmt: skip
        sta = Path(__file__).parents[2] / "deploy" / "config" / "controller-sim-sta.toml"
        tuned = tomllib.loads(sta.read_text())["controller"]["gains"]
        assert json.loads(meta["gains"])["gains"] == tuned  # the run's controller file
        assert meta["mcap"] and meta["ddr-smc"]
        attached = {a.name: a.data for a in reader.iter_attachments()}
        assert json.loads(attached["summary.json"])["messages"] == summary["messages"]
        assert json.loads(attached["profile.json"])["name"] == "sim"
        assert len(s.chunk_indexes) >= 1  # chunked


def test_replay_at_max_rate_delivers_every_estimate_to_a_zenoh_subscriber(run):
    path, summary = run
    with open(path, "rb") as f:
        key = contract.key("ddr1", contract.ESTIMATE)
        recorded = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=[key])]
    ep = f"tcp/127.0.0.1:{free_port()}"
    got: list[tuple[str, dict]] = []
    lock = threading.Lock()

    def on_raw(k: str, payload: bytes, _t: int) -> None:
        with lock:
            got.append((k, msgpack.unpackb(payload)))

    with bus.open_node("test", bus.BusOptions(robot="r9", listen=(ep,))) as node:
        node.subscribe_raw(contract.robot_keys("r9"), on_raw)
        p = subprocess.run(
            [sys.executable, "-m", "components.recording.replay", str(path), "--rate", "max",
             "--connect", ep, "--robot", "r9"],
            cwd=REPO, capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert p.returncode == 0, p.stderr
    estimates = [m for k, m in got if k == contract.key("r9", contract.ESTIMATE)]
    assert [m["seq"] for m in estimates] == [m["seq"] for m in recorded]
    assert [m["p"] for m in estimates] == [m["p"] for m in recorded]
    # restamped to the replay's time, spacing kept
    shift = estimates[0]["t"] - recorded[0]["t"]
    assert shift > 0 and all(
        a["t"] - b["t"] == shift for a, b in zip(estimates, recorded, strict=True)
    )
    total = sum(summary["messages"].values())
    assert len(got) == total
    assert f"published {total} messages" in p.stdout and "on robot r9" in p.stdout
