"""Bad input of the recorder and replay: recordings that cannot be replayed, bad options,
schema-invalid recorded messages, malformed bus messages at the recorder."""

from __future__ import annotations

import json
import threading
import time

import msgpack
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from support import estimate, free_port, wait_until

from components import bus, contract
from components.monitor import main as monitor_main
from components.monitor.collect import Collector
from components.recording import replay
from components.recording.mcap_file import McapRecorder

T0 = 1_767_225_600 * 10**9


@pytest.fixture
def good(tmp_path):
    path = tmp_path / "good.mcap"
    rec = McapRecorder(path, "ddr1")
    for i in range(50):
        rec.add(T0 + i * 10**7, contract.ESTIMATE, estimate(i, T0 + i * 10**7))
    rec.close()
    return path


def run_replay(capsys, *argv: str) -> tuple[int, str]:
    try:
        rc = replay.main(list(argv))
    except SystemExit as exc:  # argparse
        rc = exc.code
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return rc, err


def one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    return lines[0]


def test_truncated_corrupt_foreign_and_missing_files(tmp_path, good, capsys):
    data = good.read_bytes()
    cases = {
        # cut inside its first chunk: no whole record holds a channel (a file cut later is
        # read up to its last whole record: test_crash_recovery.py)
        "trunc.mcap": (data[:200], "truncated or unfinished MCAP file with no channel"),
        "empty.mcap": (b"", "not an MCAP file"),
        "text.mcap": (b"hello, not a recording\n" * 10, "not an MCAP file"),
    }
    listen = f"tcp/127.0.0.1:{free_port()}"
    for name, (content, words) in cases.items():
        (tmp_path / name).write_bytes(content)
        rc, err = run_replay(capsys, str(tmp_path / name), "--listen", listen)
        assert rc == 2 and words in one_line(err) and name in err, err
    # a chunk's bytes flipped in the middle: its CRC or zstd frame fails
    bad = bytearray(data)
    for i in range(200, 260):
        bad[i] ^= 0x55
    (tmp_path / "corrupt.mcap").write_bytes(bytes(bad))
    rc, err = run_replay(
        capsys, str(tmp_path / "corrupt.mcap"), "--listen", listen, "--wait", "0", "--rate", "max"
    )
    assert rc == 2 and "corrupt.mcap: corrupt or unreadable MCAP file" in one_line(err), err
    rc, err = run_replay(capsys, str(tmp_path / "none.mcap"), "--listen", listen)
    assert rc == 2 and "none.mcap: no such file" in one_line(err)
    # the monitor's --from says the same
    rc = monitor_main.main(["--plots", str(tmp_path / "p"), "--from", str(tmp_path / "trunc.mcap")])
    assert rc == 2 and "truncated" in one_line(capsys.readouterr().err)


def test_no_project_channel_and_robot_not_in_file(tmp_path, good, capsys):
    other = tmp_path / "other.mcap"
    with open(other, "wb") as f:
        w = Writer(f)
        w.start()
        ch = w.register_channel(topic="/camera/image", message_encoding="json", schema_id=0)
        w.add_message(ch, log_time=1, data=b"{}", publish_time=1)
        w.finish()
    rc, err = run_replay(capsys, str(other))
    assert rc == 2 and "other.mcap: no channel of this project" in one_line(err)
    rc, err = run_replay(capsys, str(good), "--from-robot", "r7")
    assert rc == 2 and "good.mcap: robot 'r7' is not in the file (robots: ddr1)" in one_line(err)
    rc, err = run_replay(capsys, str(good), "--topics", "sim/truth")
    assert rc == 2 and "good.mcap: no message of sim/truth" in one_line(err)


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--rate", "0"], "--rate"),
        (["--rate", "-1"], "--rate"),
        (["--rate", "nan"], "--rate"),
        (["--rate", "inf"], "--rate"),
        (["--rate", "fast"], "--rate"),
        (["--topics", "estimate,bogus"], "bogus"),
        (["--start", "-1"], "--start"),
        (["--start", "5", "--end", "2"], "--end"),
    ],
)
def test_bad_options_exit_2(good, capsys, args, words):
    rc, err = run_replay(capsys, str(good), *args)
    assert rc == 2 and words in err.splitlines()[-1], err


def test_schema_invalid_recorded_messages_are_counted_never_published(tmp_path, capsys):
    path = tmp_path / "mixed.mcap"
    key = contract.key("ddr1", contract.ESTIMATE)
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("ddr.Estimate", "jsonschema", b'{"type":"object"}')
        ch = w.register_channel(topic=key, message_encoding="json", schema_id=sid)
        bad_p = {**estimate(1, T0 + 1), "p": [float("nan"), 0.0]}
        for i, data in enumerate(
            [
                json.dumps(estimate(0, T0)).encode(),
                json.dumps(bad_p).encode(),  # NaN: fails the schema
                json.dumps({"seq": 2, "t": T0 + 2}).encode(),  # fields missing
                b"{not json",
                json.dumps(estimate(4, T0 + 4)).encode(),
            ]
        ):
            w.add_message(ch, log_time=T0 + i, data=data, publish_time=T0 + i)
        w.finish()
    ep = f"tcp/127.0.0.1:{free_port()}"
    got: list[dict] = []
    lock = threading.Lock()

    def on_raw(_k: str, payload: bytes, _t: int) -> None:
        with lock:
            got.append(msgpack.unpackb(payload))

    with bus.open_node("test", bus.BusOptions(listen=(ep,))) as node:
        node.subscribe_raw(contract.robot_keys("ddr1"), on_raw)
        rc = replay.main([str(path), "--connect", ep, "--rate", "max", "--stamps", "recorded"])
        assert rc == 0
        assert wait_until(lambda: len(got) >= 2, 3.0)
    out = capsys.readouterr().out
    assert [m["seq"] for m in got] == [0, 4]
    assert "published 2 messages" in out and "3 failed their schema and were not published" in out


def test_recorder_survives_malformed_bus_messages(tmp_path):
    path = tmp_path / "rec.mcap"
    rec = McapRecorder(path, "ddr1")
    c = Collector("ddr1", keep=False, sinks=[rec])
    key = contract.key("ddr1", contract.ESTIMATE)
    c.on_raw(key, msgpack.packb(estimate(0, T0)), T0)
    c.on_raw(key, b"\xc1\xc1 not msgpack", T0 + 1)
    c.on_raw(key, msgpack.packb({"seq": 1}), T0 + 2)  # fields missing
    c.on_raw(key, msgpack.packb([1, 2, 3]), T0 + 3)  # not a map
    c.on_raw(key, msgpack.packb({**estimate(2, T0 + 4), "theta": float("inf")}), T0 + 4)
    c.on_raw(key, msgpack.packb(estimate(3, T0 + 5)), T0 + 5)
    rec.close()
    assert c.counters["rejected"] == 4 and c.counters[contract.ESTIMATE] == 2
    with open(path, "rb") as f:
        msgs = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=[key])]
    assert [m["seq"] for m in msgs] == [0, 3]


def test_window_rate_and_remap(good, capsys):
    ep = f"tcp/127.0.0.1:{free_port()}"
    got: list[tuple[str, dict, float]] = []
    lock = threading.Lock()

    def on_raw(k: str, payload: bytes, _t: int) -> None:
        with lock:
            got.append((k, msgpack.unpackb(payload), time.monotonic()))

    with bus.open_node("test", bus.BusOptions(robot="r2", listen=(ep,))) as node:
        node.subscribe_raw(contract.robot_keys("r2"), on_raw)
        t0 = time.monotonic()
        argv = [str(good), "--connect", ep, "--robot", "r2", "--start", "0.2", "--end", "0.3"]
        assert replay.main([*argv, "--rate", "0.5"]) == 0
        elapsed = time.monotonic() - t0
        assert wait_until(lambda: len(got) >= 10, 3.0)
    assert {k for k, _, _ in got} == {contract.key("r2", contract.ESTIMATE)}
    assert [m["seq"] for _, m, _ in got] == list(range(20, 30))  # [0.2 s, 0.3 s)
    # 90 ms of recording at half speed: the replay paces 180 ms from the first to the last. The
    # receiver's stamps carry the bus's delivery jitter (a late first delivery once gave 169 ms),
    # so they are held to more than the 135 ms midway between full speed (90) and half (180).
    assert elapsed >= 0.17 and 0.135 < got[-1][2] - got[0][2] < 1.0
    assert got[-1][1]["t"] - got[0][1]["t"] == pytest.approx(0.18e9, rel=0.01)  # restamped
    assert "published 10 messages" in capsys.readouterr().out
