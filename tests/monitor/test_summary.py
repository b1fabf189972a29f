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


# -- convergence: did the loop close? -------------------------------------------------------------
def loop(*, sent_moving: bool = True, moved: bool = True, dy: float = 0.0) -> list:
    """A 40 s line run: commands, the gateway's packets, and truth following p_d + (0, dy)."""
    msgs = [ref(t) for t in range(0, 41, 5)]
    for k in range(5):
        msgs.append(("cmd/wheels", {"seq": k, "t": k * S, "stopped": False}))
        msgs.append(("gateway/sent", {"seq": k, "t": k * S, "stopped": not sent_moving}))
    msgs += [truth(t, 0.0, dy) if moved else still(t) for t in range(0, 41, 5)]
    return msgs


def still(t_s: float) -> tuple[str, dict]:
    return "sim/truth", {"t": int(t_s * S), "p": [0.0, 0.0]}


def judge(msgs: list, bound: float | None = 0.2) -> dict:
    return summarize(msgs, law="sta", trajectory="line", duration=40.0, converge_bound_m=bound)


def test_a_run_that_tracks_converged():
    s = judge(loop(dy=0.05))
    assert s["converged"] is True
    # no pose or estimate in this stream: the commands downstream show those links carried
    assert s["reason"].startswith(
        "loop closed: 5 commands other than stop, 5 wheel packets other than stop left the gateway"
    )
    assert "e_max 0.050 m over the second half <= bound 0.20 m" in s["reason"]


def test_without_a_bound_the_run_is_not_judged():
    s = judge(loop(moved=False), bound=None)
    assert s["converged"] is None and "not judged" in s["reason"]
    assert summarize(loop(), law="sta", trajectory="line", duration=40.0)["converged"] is None


def test_tracking_diverged_names_e_max_and_the_bound():
    s = judge(loop(dy=1.4))
    assert s["converged"] is False
    assert s["reason"] == "tracking diverged: e_max 1.40 m over the second half > bound 0.20 m"


def test_the_robot_never_moved():
    s = judge(loop(moved=False))
    assert s["converged"] is False
    assert s["reason"].startswith("the robot never moved (sim/truth); tracking diverged")


def test_every_command_rejected_and_nothing_sent():
    s = judge(loop(sent_moving=False, moved=False))
    assert s["converged"] is False
    assert s["reason"].startswith("every command was rejected by the gateway (5 commands")
    no_gateway = [m for m in loop(moved=False) if m[0] != "gateway/sent"]
    s = judge(no_gateway)
    assert s["reason"].startswith(
        "no wheel packet other than stop left the gateway (gateway -> ESPino link carried nothing)"
    )
    assert s["converged"] is False


def test_checks_without_data_are_skipped_not_failed():
    # real: no truth; the error is the estimate's
    msgs = [m for m in loop() if m[0] != "sim/truth"]
    msgs += [("estimate", {"t_capture": 30 * S, "t": 30 * S, "p": [3.0, 0.0]})]
    s = judge(msgs)
    assert s["converged"] is True
    assert s["reason"].endswith("; not checked: robot motion (no sim/truth)")
    # no position sample in the second half either
    s = judge([m for m in loop() if m[0] != "sim/truth"])
    assert s["converged"] is True
    assert "not checked: robot motion (no sim/truth), tracking (no position sample" in s["reason"]
    # a reference that never asks the robot to move (regulation at the start point)
    msgs = [("reference", {"t": t * S, "p_d": [0.0, 0.0]}) for t in (0, 10)]
    msgs += [m for m in loop(moved=False) if m[0] != "reference"]
    s = judge(msgs)
    assert s["converged"] is True and "robot motion (the reference did not ask" in s["reason"]


# -- the first silent link, from the components' status counters ------------------------------
def status(**counters: dict) -> dict:
    """Status replies as the components give them (only what the links read)."""
    cam = counters.pop("camera", {"tuio_sent": 300, "m_sent": 0})
    espino = counters.pop("espino", {"datagrams": 5})
    out = {name: {"counters": c} for name, c in counters.items()}
    out["camera_sim"] = {"counters": {}, "camera": cam, "config": {"port": 3333}}
    out["vision_bridge"].setdefault("config", {"udp_port": 3333})
    out["gateway"]["espino"] = "127.0.0.1:8888"
    out["firmware_sim"] = {"counters": {}, "espino": espino, "udp_port": 8888}
    return out


def upstream(poses: int, estimates: int, commands: int) -> list:
    msgs = [ref(t) for t in range(0, 41, 5)]
    msgs += [("vision/pose", {"t": k * S, "held": False}) for k in range(poses)]
    msgs += [
        ("estimate", {"t": k * S, "t_capture": k * S, "p": [0.0, 0.0]}) for k in range(estimates)
    ]
    msgs += [("cmd/wheels", {"t": k * S, "stopped": False}) for k in range(commands)]
    msgs += [("cmd/wheels", {"t": k * S, "stopped": True}) for k in range(3)]
    return msgs + [still(t) for t in range(0, 41, 5)]


@pytest.mark.parametrize(
    ("bridge", "msgs", "gateway", "espino", "first"),
    [
        (0, upstream(0, 0, 0), 0, 0,
         "the vision bridge heard no camera datagram on udp 3333: the camera sends to port 3333"),
        (300, upstream(300, 0, 0), 0, 0, "the estimator published no estimate"),
        (300, upstream(300, 300, 0), 0, 0,
         "the controller sent no command other than stop on cmd/wheels"),
        (300, upstream(300, 300, 5), 0, 0,
         "no wheel packet other than stop left the gateway (gateway -> ESPino link carried "
         "nothing)"),
        (300, [*upstream(300, 300, 5), ("gateway/sent", {"t": S, "stopped": False})], 5, 0,
         "the ESPino heard no wheel packet on udp 8888: the gateway sends to 127.0.0.1:8888"),
        (300, [*upstream(300, 300, 5), ("gateway/sent", {"t": S, "stopped": False})], 5, 5,
         "the robot never moved (sim/truth)"),
    ],
)  # fmt: skip
def test_the_reason_names_the_first_silent_link(bridge, msgs, gateway, espino, first):
    st = status(
        vision_bridge={"received": bridge},
        gateway={"sent": gateway},
        espino={"datagrams": espino},
    )
    s = summarize(
        msgs, law="sta", trajectory="line", duration=40.0, converge_bound_m=0.2, status=st
    )
    assert s["converged"] is False
    assert s["reason"].startswith(first + ";") or s["reason"] == first, s["reason"]
    # only the first silent link is named: what is downstream of it is its consequence
    assert s["reason"].count("heard no") + s["reason"].count("never moved") <= 1
    assert s["links"]["camera"] == {"sent": 300, "received": bridge}
    assert s["links"]["wheels"] == {"sent": gateway, "received": espino}
