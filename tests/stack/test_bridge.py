"""ddr-vision-bridge: TUIO and 'M' frames -> metres, unwrap, gate, lost, late/duplicate frames.

Hand mapping with the defaults (h_a = 318, k_a = 225, 300 px/m, flip_y): the world pose
(0.5 m, -0.2 m, 0.3 rad) is seen at u = 318 + 150 = 468 px, v = 225 + 60 = 285 px, camera
angle 2 pi - 0.3; TUIO sends x_n = 468/640 = 0.73125, y_n = 285/480 = 0.59375.
"""

from __future__ import annotations

import contextlib
import math
import queue
import socket
import time

import pytest
from support import free_port, wait_until

from components import bus
from components.core import wire
from components.settings import ConfigError
from components.vision_bridge.config import BridgeConfig
from components.vision_bridge.logic import BridgeLogic, FrameError

MODULE = "components.vision_bridge.main"
TAU = 2 * math.pi


def _tuio(
    fseq,
    u=468.0,
    v=285.0,
    angle=TAU - 0.3,
    session=7,
    class_id=0,
    alive=None,
    source="rtv@127.0.0.1",
):
    objs = [] if u is None else [wire.TuioObject(session, class_id, u / 640, v / 480, angle)]
    return wire.build_tuio(source, objs, fseq, alive=alive)


def test_tuio_set_maps_to_metres():
    logic = BridgeLogic(BridgeConfig())
    pose = logic.on_tuio(_tuio(1), 123)
    assert pose["valid"] and not pose["held"]
    assert (pose["x"], pose["y"], pose["theta"]) == pytest.approx((0.5, -0.2, 0.3), abs=1e-5)
    assert pose["t_capture"] == 123 and pose["seq"] == 1 and pose["n_fiducials"] == 1


def test_m_frame_maps_and_resyncs():
    logic = BridgeLogic(BridgeConfig(format="m"))
    frame = wire.encode_m_frame(468.0, 285.0, TAU - 0.3, 1)
    pose = logic.on_m_frame(frame, 1)
    assert (pose["x"], pose["y"], pose["theta"]) == pytest.approx((0.5, -0.2, 0.3), abs=1e-5)
    rotated = frame[5:] + frame[:5]  # fig. A.6: 'M' at index 9
    pose = logic.on_m_frame(rotated, 2)
    assert pose["resynced"] and pose["x"] == pytest.approx(0.5, abs=1e-5)
    lost = logic.on_m_frame(wire.encode_m_frame(0.0, 0.0, 0.0, 0), 3)
    assert not lost["valid"] and lost["held"] and lost["x"] == pytest.approx(0.5, abs=1e-5)
    with pytest.raises(FrameError) as err:
        logic.on_m_frame(b"\x00" * 14, 4)
    assert err.value.reason == "no_sync"


def test_theta_is_unwrapped_through_two_pi():
    logic = BridgeLogic(BridgeConfig())
    thetas = []
    # world theta 0, 0.4, ..., 8.0 rad (more than a turn); the camera sends (-theta) mod 2 pi
    for k in range(21):
        theta = 0.4 * k
        thetas.append(logic.on_tuio(_tuio(k + 1, 318.0, 225.0, (-theta) % TAU), k)["theta"])
    assert thetas == pytest.approx([0.4 * k for k in range(21)], abs=1e-5)


def test_gate_holds_an_outlier_and_flags_it():
    logic = BridgeLogic(BridgeConfig())
    logic.on_tuio(_tuio(1), 0)
    jump = logic.on_tuio(_tuio(2, u=468.0 + 90.0), 1)  # 0.3 m jump > 0.1 m threshold
    assert jump["held"] and jump["valid"] and jump["x"] == pytest.approx(0.5, abs=1e-5)
    ok = logic.on_tuio(_tuio(3, u=468.0 + 3.0), 2)  # 1 cm: accepted
    assert not ok["held"] and ok["x"] == pytest.approx(0.51, abs=1e-5)


def test_lost_marker_late_and_duplicate_frames():
    logic = BridgeLogic(BridgeConfig())
    logic.on_tuio(_tuio(200), 0)
    lost = logic.on_tuio(_tuio(201, u=None, alive=[]), 1)
    assert not lost["valid"] and lost["held"] and lost["n_fiducials"] == 0
    assert lost["x"] == pytest.approx(0.5, abs=1e-5)
    with pytest.raises(FrameError) as err:
        logic.on_tuio(_tuio(199), 2)  # late (TuioClient rule)
    assert err.value.reason == "late"
    with pytest.raises(FrameError) as err:
        logic.on_tuio(_tuio(201), 3)  # frame 201 already published
    assert err.value.reason == "duplicate"
    back = logic.on_tuio(_tuio(202, session=8), 4)  # new session id when re-found
    assert back["valid"] and back["seq"] == 3
    # A restarted tracker (fseq far behind) is accepted, like TuioClient's "> 100" rule.
    assert logic.on_tuio(_tuio(1, session=9), 5)["valid"]
    # Other markers and other profiles are not ours.
    assert not logic.on_tuio(_tuio(2, class_id=5, session=3), 6)["valid"]


def test_bad_datagrams_are_rejected_with_reasons():
    logic = BridgeLogic(BridgeConfig())
    with pytest.raises(FrameError) as err:
        logic.on_tuio(b"not osc at all", 0)
    assert err.value.reason == "not_bundle"
    with pytest.raises(FrameError):
        logic.on_tuio(_tuio(1)[:-4], 0)


@pytest.mark.parametrize(
    "bad",
    [
        dict(format="png"),
        dict(px_per_m=0.0),
        dict(udp_port=70000),
        dict(gate_max_hold=0),
        dict(flip_y="yes"),
        dict(latency_ms=-1.0),
        dict(latency_ms=2000.0),
    ],
)
def test_bad_config_is_refused(bad):
    with pytest.raises(ConfigError):
        BridgeConfig(**bad)


def _poses(hub):
    return hub.inbox(bus.POSE, maxsize=1000)


def _drain(inbox, n, timeout):
    got = []
    deadline = time.monotonic() + timeout
    while len(got) < n and time.monotonic() < deadline:
        with contextlib.suppress(queue.Empty):
            got.append(inbox.get(timeout=0.1)[1])
    return got


@pytest.mark.parametrize(("fmt", "latency_ms"), [("tuio", 0), ("m", 0), ("tuio", 40)])
def test_bridge_process_publishes_poses_from_udp(hub, procs, fmt, latency_ms):
    port = free_port(socket.SOCK_DGRAM)
    procs(
        "bridge", MODULE, *hub.args, "--format", fmt, "--udp-port", port, "--latency-ms", latency_ms
    )
    assert bus.wait_alive(hub, ["vision_bridge"], 20.0)
    inbox = _poses(hub)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def frame(k, u=468.0, count=1):
        if fmt == "tuio":
            return _tuio(k, u=u) if count else _tuio(k, u=None, alive=[])
        return wire.encode_m_frame(u, 285.0, TAU - 0.3, count)

    # Send until the route exists (the first poses may go nowhere).
    k = 0

    def first():
        nonlocal k
        k += 1
        tx.sendto(frame(k), ("127.0.0.1", port))
        return not inbox.empty()

    assert wait_until(first, 10.0, interval=0.05)
    time.sleep(0.3)  # let the in-flight poses land
    while not inbox.empty():
        inbox.get()
    t0 = time.time_ns()
    tx.sendto(frame(k + 1, u=471.0), ("127.0.0.1", port))  # 1 cm further in x
    tx.sendto(b"garbage", ("127.0.0.1", port))
    tx.sendto(frame(k + 2, count=0), ("127.0.0.1", port))  # marker lost
    got = _drain(inbox, 2, 5.0)
    t1 = time.time_ns()
    tx.close()
    assert len(got) == 2
    assert got[0]["valid"] and not got[0]["held"]
    assert (got[0]["x"], got[0]["y"], got[0]["theta"]) == pytest.approx((0.51, -0.2, 0.3), abs=1e-5)
    # t_capture: the receive time less the camera's latency
    latency_ns = latency_ms * 1_000_000
    assert t0 - latency_ns <= got[0]["t_capture"]
    assert got[0]["t_capture"] + latency_ns <= got[0]["t"] <= t1
    assert not got[1]["valid"] and got[1]["held"]
    assert got[1]["x"] == pytest.approx(0.51, abs=1e-5)
    status = bus.query_status(hub, "vision_bridge")
    assert status["counters"]["rejected"] == 1


def test_a_silent_camera_is_reported_in_the_log_and_status_then_heard_again(hub, procs):
    port = free_port(socket.SOCK_DGRAM)
    procs("bridge", MODULE, *hub.args, "--udp-port", port)
    assert bus.wait_alive(hub, ["vision_bridge"], 20.0)
    log = procs.logs / "bridge.log"
    said = f"nothing heard on tuio datagrams on udp 127.0.0.1:{port}"
    assert wait_until(lambda: said in log.read_text(), bus.SILENCE_S + 5.0), log.read_text()
    status = bus.query_status(hub, "vision_bridge")
    assert status["silent"]["camera"] > bus.SILENCE_S, status
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def send_and_check() -> bool:
        tx.sendto(_tuio(1), ("127.0.0.1", port))
        return "hearing tuio" in log.read_text()

    with contextlib.closing(tx):
        assert wait_until(send_and_check, 5.0), log.read_text()
    assert "camera" not in bus.query_status(hub, "vision_bridge")["silent"]
    assert log.read_text().count(said) == 1
