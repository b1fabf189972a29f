"""Recordings that survive a kill: the recorder writes a chunk at least once a second of run
time, an unfinished file is read up to its last whole record (replay, monitor, plots), and
``ddr-replay --recover`` writes a finished, indexed copy; a corrupt file is still refused."""

from __future__ import annotations

import json
import shutil

import pytest
from mcap.reader import SeekingReader
from support import estimate, free_port

from components import contract
from components.monitor import main as monitor_main
from components.monitor.collect import Collector, Recording, open_recording
from components.recording import replay
from components.recording.mcap_file import (
    MAGIC,
    McapRecorder,
    RecordingError,
    read_contents,
    recover,
)

T0 = 1_767_225_600 * 10**9
MS = 1_000_000


def unfinished(tmp_path, seconds: float = 5.0, hz: int = 100):
    """A recorder fed ``seconds`` of estimates at ``hz`` and never closed (as a killed
    recorder leaves its file); returns its path, a copy of the bytes on disk, the recorder."""
    path = tmp_path / "live.mcap"
    rec = McapRecorder(path, "ddr1", {"profile": "sim"})
    n = int(seconds * hz)
    for i in range(n):
        t = T0 + i * 1_000_000_000 // hz
        rec.add(t, contract.ESTIMATE, estimate(i, t, step=0.001))
    copy = tmp_path / "killed.mcap"
    shutil.copyfile(path, copy)  # what is on disk now: flushed chunks only
    return copy, n, rec


def test_a_chunk_is_on_disk_at_least_once_a_second(tmp_path):
    path, n, rec = unfinished(tmp_path, seconds=5.0, hz=100)
    c = read_contents(path)
    assert c.unfinished and c.whole_bytes <= c.size
    got = c.counts[next(cid for cid, (_, t) in c.topics.items() if t == contract.ESTIMATE)]
    # every estimate received more than 1 s before the last one is on disk (the last second
    # may still be in the open chunk): 5 s at 100 Hz -> at least 401 of 500
    assert 401 <= got < n
    assert (c.end_ns - c.start_ns) / 1e9 >= 3.99
    assert "unfinished recording" in c.recovered() and f"recovered {sum(c.counts.values())}" in (
        c.recovered()
    )
    rec.close()
    done = read_contents(tmp_path / "live.mcap")
    assert not done.unfinished and sum(done.counts.values()) > sum(c.counts.values())


def test_cut_anywhere_reads_up_to_the_last_whole_chunk_never_a_traceback(tmp_path):
    path, _, rec = unfinished(tmp_path, seconds=4.0)
    rec.close()
    data = (tmp_path / "live.mcap").read_bytes()
    whole = read_contents(path)
    counts = []
    for cut in range(len(MAGIC) + 1, len(data) - len(MAGIC), max(1, len(data) // 97)):
        part = tmp_path / "cut.mcap"
        part.write_bytes(data[:cut])
        try:
            c = read_contents(part)
        except RecordingError as exc:  # before the first chunk: nothing to recover
            assert "no channel of this project" in str(exc) or "not an MCAP" in str(exc)
            counts.append(0)
            continue
        assert c.unfinished
        counts.append(sum(c.counts.values()))
    assert counts == sorted(counts)  # the later the cut, the more is read
    assert counts[-1] >= sum(whole.counts.values())  # the finished file's summary is extra


def test_a_corrupt_chunk_of_an_unfinished_file_is_refused(tmp_path):
    path, _, _ = unfinished(tmp_path, seconds=4.0)
    bad = bytearray(path.read_bytes())
    for i in range(300, 340):  # inside the first chunk
        bad[i] ^= 0x55
    path.write_bytes(bytes(bad))
    with pytest.raises(RecordingError, match="corrupt or unreadable MCAP file"):
        read_contents(path)
    rc = replay.main([str(path), "--listen", f"tcp/127.0.0.1:{free_port()}", "--wait", "0"])
    assert rc == 2


def test_recover_writes_a_finished_indexed_copy(tmp_path):
    path, _, _ = unfinished(tmp_path, seconds=4.0)
    c = read_contents(path)
    out = tmp_path / "recovered.mcap"
    assert recover(path, out).unfinished
    with open(out, "rb") as f:
        reader = SeekingReader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == sum(c.counts.values())
        msgs = list(reader.iter_messages(topics=["ddr/ddr1/estimate"]))
        assert [m.sequence for _, _, m in msgs] == list(range(len(msgs)))
        assert [json.loads(m.data)["seq"] for _, _, m in msgs] == list(range(len(msgs)))
        assert [m.log_time for _, _, m in msgs] == [m.publish_time for _, _, m in msgs]
        assert reader.get_summary().metadata_indexes  # the run's metadata record came along
    again = read_contents(out)
    assert not again.unfinished and again.counts == c.counts


def test_replay_and_the_monitor_say_once_how_much_was_recovered(tmp_path, capsys):
    path, _, _ = unfinished(tmp_path, seconds=3.0)
    c = read_contents(path)
    ep = f"tcp/127.0.0.1:{free_port()}"
    assert replay.main([str(path), "--listen", ep, "--wait", "0", "--rate", "max"]) == 0
    io = capsys.readouterr()
    assert io.err.count("unfinished recording") == 1 and "Traceback" not in io.err
    ids = [cid for cid, (_, t) in c.topics.items() if t == contract.ESTIMATE]
    assert f"published {c.counts[ids[0]]} messages" in io.out  # the views are not replayed
    rc = monitor_main.main(["--plots", str(tmp_path / "plots"), "--from", str(path)])
    io = capsys.readouterr()
    assert rc == 0 and io.err.count("unfinished recording") == 1, io.err
    # --recover IN OUT
    out = tmp_path / "fixed.mcap"
    assert replay.main(["--recover", str(path), str(out)]) == 0
    assert f"recovered {sum(c.counts.values())} messages into {out}" in capsys.readouterr().out


def test_recover_needs_in_and_out(capsys):
    with pytest.raises(SystemExit) as exc:
        replay.main(["--recover", "in.mcap"])
    assert exc.value.code == 2 and "--recover takes IN.mcap OUT.mcap" in capsys.readouterr().err


def test_a_json_lines_recording_cut_mid_line_keeps_its_whole_lines(tmp_path):
    path = tmp_path / "run.jsonl"
    rec = Recording(path, "ddr1")
    c = Collector("ddr1", keep=False, record=rec.file)
    for i in range(10):
        c.add(T0 + i * MS, contract.ESTIMATE, estimate(i, T0 + i * MS, step=0.001))
    rec.close()
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 40])  # the last line cut short
    entries, note = open_recording(path)
    assert note is not None and "last line is left out" in note
    assert [m["seq"] for _, _, m in entries] == list(range(9))
    path.write_bytes(data)
    entries, note = open_recording(path)
    assert note is None and len(list(entries)) == 10
