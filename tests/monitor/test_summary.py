"""Run summary on synthetic message streams with hand-computed answers."""

from __future__ import annotations

import json

import pytest

from components.monitor.summary import frames_from_status, latency_ms, summarize, tracking_error

S = 1_000_000_000  # ns per s


def ref(t_s: float) -> tuple[str, dict]:
    # p_d moves along x at 0.1 m/s: p_d(t) = (0.1 t, 0).
    return "reference", {
        "t": int(t_s * S),
        "p_d": [0.1 * t_s, 0.0],
        "p_d_dot": [0.1, 0.0],
        "p_d_ddot": [0.0, 0.0],
        "trajectory": "line",
    }


def truth(t_s: float, dx: float, dy: float) -> tuple[str, dict]:
    return "sim/truth", {"t": int(t_s * S), "p": [0.1 * t_s + dx, dy]}


def stream() -> list[tuple[str, dict]]:
    msgs = [ref(t) for t in (0, 10, 20, 30, 40)]
    # Reference span 0..40 s: the second half is 20..40 s.
    msgs += [
        truth(5, 1.0, 1.0),  # first half: not used
        truth(20, 0.003, 0.004),  # |e| = 0.005
        truth(25, 0.0, 0.01),  # p_d interpolated at 25 s = (2.5, 0): |e| = 0.01
        truth(35, 0.006, -0.008),  # |e| = 0.01
        truth(40, 0.0, 0.0),  # |e| = 0
        truth(45, 1.0, 1.0),  # after the last reference: not used
    ]
    return msgs


def test_error_over_the_second_half_against_the_interpolated_reference():
    s = summarize(stream(), law="sta", trajectory="line", duration=40.0, restarts=1)
    assert s["samples"] == 4
    # rms = sqrt((0.005^2 + 0.01^2 + 0.01^2 + 0) / 4) = sqrt(56.25e-6) = 0.0075
    assert s["e_rms"] == pytest.approx(0.0075, abs=1e-9)
    assert s["e_max"] == pytest.approx(0.01, abs=1e-9)
    assert s["error_source"] == "sim/truth"
    assert s["tracked_s"] == pytest.approx(40.0)
    assert (s["law"], s["trajectory"], s["duration"], s["restarts"]) == ("sta", "line", 40.0, 1)
    json.dumps(s)  # serialisable as is


def test_without_truth_the_estimate_is_used():
    msgs = [m for m in stream() if m[0] != "sim/truth"]
    # the pose was true at t_capture = 30 s; published at 30.5 s (p_d(30.5) would give 0.03)
    msgs += [("estimate", {"t_capture": 30 * S, "t": 30 * S + S // 2, "p": [3.0 + 0.02, 0.0]})]
    s = summarize(msgs, law="cta", trajectory="line", duration=40.0)
    assert s["error_source"] == "estimate"
    assert s["samples"] == 1
    assert s["e_max"] == pytest.approx(0.02, abs=1e-9)
    assert s["e_rms"] == pytest.approx(0.02, abs=1e-9)


def test_no_reference_gives_no_error():
    assert tracking_error([], [truth(1, 0, 0)[1]]) == {
        "samples": 0,
        "e_rms": None,
        "e_max": None,
        "tracked_s": 0.0,
    }


def test_latency_percentiles_skip_stop_packets():
    sent = [
        {"t": 10 * S + k * 1_000_000, "t_capture": 10 * S, "stopped": False}
        for k in (1, 2, 3, 4, 5)
    ]
    sent.append({"t": 20 * S + 100_000_000, "t_capture": 20 * S, "stopped": True})
    sent.append({"t": 30 * S, "t_capture": 0, "stopped": False})  # no capture stamp
    lat = latency_ms(sent)
    # 1..5 ms: median 3; p99 = 4 + 0.96 * (5 - 4) = 4.96 (linear interpolation); max 5.
    assert lat["p50"] == pytest.approx(3.0)
    assert lat["p99"] == pytest.approx(4.96)
    assert lat["max"] == pytest.approx(5.0)
    assert latency_ms([]) == {"p50": None, "p99": None, "max": None}


def test_frames_from_poses_or_from_the_bridge_status():
    poses = [("vision/pose", {"t": k, "held": k in (2, 5)}) for k in range(6)]
    s = summarize(poses, law="sta", trajectory="circle", duration=1.0)
    assert s["frames"] == {"received": 6, "held": 2, "rejected": None}
    status = {"counters": {"frames": 9, "held": 2, "rejected": 3, "published": 9}}
    assert frames_from_status(status) == {"received": 9, "held": 2, "rejected": 3}
    assert frames_from_status(None) is None
    s = summarize(
        poses, law="sta", trajectory="circle", duration=1.0, frames=frames_from_status(status)
    )
    assert s["frames"] == {"received": 9, "held": 2, "rejected": 3}
