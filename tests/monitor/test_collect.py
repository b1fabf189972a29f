"""Collector: decoding, rejection, rates, the live line, JSON Lines recordings, plots."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import pytest

from components.contract import CMD_VEL
from components.core import messages
from components.monitor.collect import _TOPIC_CACHE, Collector, RecordingError, load_recording
from components.monitor.main import main as monitor_main
from components.monitor.plots import make_plots

S = 1_000_000_000


def cmd(t: int, e1=(0.003, 0.004)) -> dict:
    return {
        "seq": 1,
        "t_capture": t - 5_000_000,
        "t": t,
        "kind": "velocity",
        "right": 1.5,
        "left": -0.25,
        "law": "sta",
        "e1": list(e1),
        "e2": None,
    }


def sent(t: int) -> dict:
    return {
        "seq": 1,
        "t_capture": t - 2_500_000,
        "t": t,
        "bytes": [100, 130],
        "saturated": False,
        "stopped": False,
    }


def test_valid_messages_are_kept_and_bad_ones_counted():
    c = Collector("ddr1", messages=True)
    c.on_raw("ddr/ddr1/cmd/wheels", messages.encode("cmd/wheels", cmd(10 * S)), 10 * S)
    c.on_raw("ddr/ddr1/cmd/wheels", b"\xc1not msgpack", 10 * S)
    bad = dict(cmd(10 * S), right=float("nan"))
    import msgpack

    c.on_raw("ddr/ddr1/cmd/wheels", msgpack.packb(bad), 10 * S)
    c.on_raw("ddr/other/cmd/wheels", messages.encode("cmd/wheels", cmd(10 * S)), 10 * S)
    assert c.counters["received"] == 1
    assert c.counters["rejected"] == 2
    assert c.counters["rejected.nan"] == 1 and c.counters["rejected.msgpack"] == 1
    assert [t for t, _ in c.messages()] == ["cmd/wheels"]


def test_topic_of_a_key_names_the_loops_topics_only_and_its_memory_is_bounded():
    c = Collector("ddr1")
    assert c.topic("ddr/ddr1/estimate") == "estimate"
    assert c.topic("ddr/ddr1/estimate") == "estimate"  # the second time from memory
    assert c.topic("ddr/ddr2/estimate") is None  # another robot's
    assert c.topic(f"ddr/ddr1/{CMD_VEL}") is None  # a command topic: not the loop's
    for i in range(1000):  # a peer publishing under many names
        assert c.topic(f"ddr/ddr1/x{i}") == f"x{i}"
    assert len(c._topics) <= _TOPIC_CACHE


def test_rates_over_the_window_and_the_status_line():
    c = Collector("ddr1", window_s=2.0)
    for k in range(40):  # 20 Hz for 2 s
        t = 10 * S + k * 50_000_000
        c.add(t, "vision/pose", {"t": t})
    now = 10 * S + 39 * 50_000_000
    # Window [now - 2 s, now] holds 40 samples spanning 1.95 s -> 40 / 2 s = 20 Hz.
    assert c.rate("vision/pose", now) == pytest.approx(20.0)
    assert c.rate("estimate", now) == 0.0
    c.add(now, "cmd/wheels", cmd(now))
    c.add(now, "gateway/sent", sent(now))
    line = c.status_line(
        now,
        alive={"gateway", "controller"},
        expected=["controller", "gateway", "estimator"],
        elapsed_s=3.0,
    )
    assert "pose  20Hz" in line
    assert "lat   2.50ms" in line  # t - t_capture = 2.5 ms
    assert "|e1|    5.0mm" in line  # hypot(3, 4) mm
    assert "R  +1.50 L  -0.25 rad/s" in line
    assert "bytes (100, 130)" in line
    assert "alive 2/3 missing estimator" in line


def test_recording_round_trip_and_bad_lines(tmp_path: Path):
    buf = io.StringIO()
    c = Collector("ddr1", record=buf)
    c.add(5 * S, "cmd/wheels", cmd(5 * S))
    c.add(6 * S, "gateway/sent", sent(6 * S))
    line = json.loads(buf.getvalue().splitlines()[0])
    assert line == {"t": 5 * S, "key": "ddr/ddr1/cmd/wheels", "msg": cmd(5 * S)}
    path = tmp_path / "rec.jsonl"
    path.write_text(buf.getvalue())
    entries = load_recording(path)
    assert [(t, topic) for t, topic, _ in entries] == [
        (5 * S, "cmd/wheels"),
        (6 * S, "gateway/sent"),
    ]
    path.write_text('{"t": 1, "key": "ddr/ddr1/x"}\n')
    with pytest.raises(RecordingError, match=r"rec.jsonl:1: expected"):
        load_recording(path)
    path.write_text("{oops\n")
    with pytest.raises(RecordingError, match="not JSON"):
        load_recording(path)


def circle_run(n: int = 300) -> list[tuple[int, str, dict]]:
    """A synthetic run on the thesis circle (R = 0.7 m, T = 60 s) at 10 Hz."""
    out = []
    w = 2 * math.pi / 60
    for k in range(n):
        t = 100 * S + k * S // 10
        s = k / 10
        pd = [0.7 * math.cos(w * s), 0.7 * math.sin(w * s)]
        p = [pd[0] + 0.005, pd[1]]
        out.append(
            (
                t,
                "reference",
                {"t": t, "p_d": pd, "p_d_dot": [0, 0], "p_d_ddot": [0, 0], "trajectory": "circle"},
            )
        )
        out.append((t, "sim/truth", {"t": t, "p": p, "theta": w * s, "x": p[0], "y": p[1]}))
        out.append((t, "estimate", {"t": t, "p": p, "theta": w * s}))
        out.append((t, "cmd/wheels", cmd(t, e1=(0.005, 0.0))))
        out.append((t, "gateway/sent", sent(t)))
    return out


def test_plots_are_written(tmp_path: Path):
    paths = make_plots(circle_run(), tmp_path)
    names = {p.name for p in paths}
    assert names == {
        "xy.png",
        "outputs.png",
        "theta.png",
        "errors.png",
        "errors_converged.png",
        "wheels.png",
    }
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000
    assert make_plots([], tmp_path / "empty") == []


def test_plot_command_from_a_recording(tmp_path: Path, capsys):
    rec = tmp_path / "run.jsonl"
    with rec.open("w") as f:
        for t, topic, msg in circle_run():
            f.write(json.dumps({"t": t, "key": f"ddr/ddr1/{topic}", "msg": msg}) + "\n")
    summary = tmp_path / "s.json"
    rc = monitor_main(
        ["plot", str(rec), "--plots", str(tmp_path / "plots"), "--summary", str(summary)]
    )
    assert rc == 0
    assert "xy.png" in capsys.readouterr().out
    s = json.loads(summary.read_text())
    # Truth is the reference shifted by 5 mm in x at every instant.
    assert s["e_max"] == pytest.approx(0.005, abs=1e-9)
    assert s["law"] == "sta" and s["trajectory"] == "circle"
    assert s["duration"] == pytest.approx(29.9)
    assert monitor_main(["plot", str(tmp_path / "missing.jsonl"), "--plots", str(tmp_path)]) == 2
