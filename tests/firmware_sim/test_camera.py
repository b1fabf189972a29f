"""Camera emulator: TUIO 1.1 bundles parsed with python-osc and 'M' frames decoded as the thesis
does find the true pose within the quantisation; frame rate and loss rate are as set."""

from __future__ import annotations

import math
import random
import socket
import struct
import subprocess
import sys
import time

import pytest
from pythonosc.osc_bundle import OscBundle
from support import free_port, stop, wait_until

from components.runtime import WallThread
from firmware_sim.camera import CameraModel, CameraSim
from firmware_sim.config import CameraConfig, CameraMapping

MAP = CameraMapping()


def parse(dgram: bytes) -> list[list]:
    assert OscBundle.dgram_is_bundle(dgram)
    msgs = list(OscBundle(dgram))
    assert all(m.address == "/tuio/2Dobj" for m in msgs)
    return [m.params for m in msgs]


def pose_from_set(params: list) -> tuple[float, float, float]:
    _, _sid, _cls, x_n, y_n, angle = params[:6]
    return MAP.to_world(x_n * 640, y_n * 480, angle)


def decode_m(data: bytes) -> tuple[float, float, float, int]:
    """Thesis A.3.3: find 'M' (77) at AUX, reorder data[AUX:] + data[:AUX], unpack."""
    aux = data.index(77)
    frame = data[aux:] + data[:aux]
    _, x, y, th, n = struct.unpack("<cfffB", frame)
    return x, y, th, n


def wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def test_ideal_bundle_has_reactivision_layout_and_the_exact_pose():
    cam = CameraModel(CameraConfig.from_preset("ideal", class_id=5))
    msgs = parse(cam.tuio_bundle(cam.capture(0.0, (0.3, -0.2, 1.0))))
    assert [m[0] for m in msgs] == ["source", "alive", "set", "fseq"]
    assert msgs[0] == ["source", "rtv@127.0.0.1"]
    assert msgs[1] == ["alive", 1] and msgs[3] == ["fseq", 1]
    s = msgs[2]
    assert s[1:3] == [1, 5] and len(s) == 11
    assert s[3] == pytest.approx((318 + 90) / 640, abs=1e-7)
    assert s[4] == pytest.approx((225 + 60) / 480, abs=1e-7)
    assert s[5] == pytest.approx(2 * math.pi - 1.0, abs=1e-6)
    x, y, th = pose_from_set(s)
    assert (x, y, th) == pytest.approx((0.3, -0.2, 1.0), abs=1e-5)


def test_realistic_pose_is_within_half_a_pixel():
    cfg = CameraConfig.from_preset("realistic", noise_px=0.0, noise_rad=0.0, loss_rate=0.0)
    cam = CameraModel(cfg)
    rng = random.Random(1)
    half_px = 0.5 / MAP.px_per_m
    for k in range(200):
        pose = (rng.uniform(-0.9, 0.9), rng.uniform(-0.7, 0.7), rng.uniform(-10, 10))
        x, y, th = pose_from_set(parse(cam.tuio_bundle(cam.capture(k / 30, pose)))[2])
        assert abs(x - pose[0]) <= half_px + 1e-6 and abs(y - pose[1]) <= half_px + 1e-6
        assert abs(wrap(th - pose[2])) < 1e-5
        u = x * MAP.px_per_m + MAP.h_a
        assert abs(u - round(u)) < 1e-3  # on the pixel grid


def test_noise_has_the_configured_spread():
    cfg = CameraConfig.from_preset(
        "realistic", noise_px=2.0, quant_px=0.0, loss_rate=0.0, noise_rad=0.01
    )
    cam = CameraModel(cfg)
    obs = [cam.capture(k / 30, (0.0, 0.0, 0.0)) for k in range(4000)]
    us = [o.u - MAP.h_a for o in obs]
    std = math.sqrt(sum(u * u for u in us) / len(us))
    assert std == pytest.approx(2.0, rel=0.05)
    angles = [wrap(o.angle) for o in obs]
    assert math.sqrt(sum(a * a for a in angles) / len(angles)) == pytest.approx(0.01, rel=0.05)


def test_angle_is_wrapped_into_0_2pi():
    cam = CameraModel(CameraConfig.from_preset("ideal"))
    for th in (-7.0, -math.pi, 0.0, 3.0, 7.0, 20.0):
        a = cam.capture(0.0, (0.0, 0.0, th)).angle
        assert 0.0 <= a < 2 * math.pi
        assert wrap(-a - th) == pytest.approx(0.0, abs=1e-12)


def test_loss_rate_and_burst_length_are_as_set():
    cam = CameraModel(CameraConfig.from_preset("realistic", loss_rate=0.1, loss_burst=3, seed=7))
    lost = [not cam.capture(k / 30, (0.0, 0.0, 0.0)).visible for k in range(30000)]
    assert sum(lost) / len(lost) == pytest.approx(0.1, abs=0.01)
    runs, n = [], 0
    for x in [*lost, False]:
        if x:
            n += 1
        elif n:
            runs.append(n)
            n = 0
    assert all(r % 3 == 0 for r in runs)  # bursts of 3 (back to back ones merge)
    assert sum(r == 3 for r in runs) / len(runs) > 0.85


def test_lost_fiducial_sends_one_empty_bundle_then_nothing_and_a_new_session():
    cam = CameraModel(CameraConfig.from_preset("ideal"))
    seen = cam.capture(0.0, (0.0, 0.0, 0.0))
    assert seen.session_id == 1 and parse(cam.tuio_bundle(seen))[1] == ["alive", 1]
    gone = cam.capture(0.01, None)
    assert parse(cam.tuio_bundle(gone, first_lost=True)) == [
        ["source", "rtv@127.0.0.1"],
        ["alive"],
        ["fseq", 2],
    ]
    assert cam.tuio_bundle(cam.capture(0.02, None), first_lost=False) is None
    back = cam.capture(0.03, (0.0, 0.0, 0.0))
    assert back.session_id == 2 and back.fseq == 4  # fseq counts every camera frame
    assert parse(cam.tuio_bundle(back))[1] == ["alive", 2]  # the new session's alive
    out = CameraModel(CameraConfig.from_preset("ideal")).capture(0.0, (5.0, 0.0, 0.0))
    assert not out.visible  # outside the image


def test_m_frames_decode_to_pixels_and_count():
    cfg = CameraConfig.from_preset(
        "realistic", noise_px=0.0, noise_rad=0.0, loss_rate=0.0, m_frames=True
    )
    cam = CameraModel(cfg)
    obs = cam.capture(0.0, (0.25, 0.1, 0.5))
    frame = cam.m_frame(obs)
    assert len(frame) == 14 and frame[0] == 77
    u, v, a, n = decode_m(frame)
    assert (u, v, n) == (393.0, 195.0, 1)  # 318 + 75, 225 - 30
    assert MAP.to_world(u, v, a) == pytest.approx((0.25, 0.1, 0.5), abs=1e-6)
    assert decode_m(cam.m_frame(cam.capture(0.1, None)))[3] == 0


def test_rotated_m_frames_resync_as_fig_a6():
    cfg = CameraConfig.from_preset("ideal", m_frames=True, m_rotate_rate=0.5, seed=3)
    cam = CameraModel(cfg)
    pose = (0.25, 0.1, 0.5)
    plain = struct.pack("<cfffB", b"M", *MAP.to_pixels(*pose), 1)
    assert plain.count(77) == 1  # no 'M' byte inside the floats for this pose
    frames = [cam.m_frame(cam.capture(k, pose)) for k in range(200)]
    rotated = [f for f in frames if f[0] != 77]
    assert 70 < len(rotated) < 130
    for f in frames:
        assert decode_m(f) == decode_m(plain)


def _receive(sock: socket.socket, seconds: float) -> list[tuple[float, bytes]]:
    out, end = [], time.monotonic() + seconds
    sock.settimeout(0.05)
    while time.monotonic() < end:
        try:
            data, _ = sock.recvfrom(65536)
        except TimeoutError:
            continue
        out.append((time.monotonic(), data))
    return out


def test_real_udp_frame_rate_and_pose(udp_port):
    m_port = free_port(socket.SOCK_DGRAM)
    cfg = CameraConfig.from_preset("ideal", fps=50.0, port=udp_port, m_frames=True, m_port=m_port)
    with (
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as mrx,
    ):
        rx.bind(("127.0.0.1", udp_port))
        mrx.bind(("127.0.0.1", m_port))
        cam = WallThread(CameraSim(CameraModel(cfg), static=(-0.4, 0.3, 2.0))).start()
        try:
            got = _receive(rx, 1.5)
        finally:
            cam.stop()
        mrx.settimeout(1.0)
        m = decode_m(mrx.recvfrom(64)[0])
    assert 45 <= len(got) <= 90  # 50 fps for 1.5 s, generous for a shared machine
    fseqs = [parse(d)[-1][1] for _, d in got]
    assert fseqs == list(range(fseqs[0], fseqs[0] + len(fseqs)))
    span = got[-1][0] - got[0][0]
    assert (len(got) - 1) / span == pytest.approx(50.0, rel=0.3)
    assert pose_from_set(parse(got[-1][1])[2]) == pytest.approx((-0.4, 0.3, 2.0), abs=1e-5)
    assert MAP.to_world(m[0], m[1], m[2]) == pytest.approx((-0.4, 0.3, 2.0), abs=1e-5)


def test_loss_over_udp_matches_the_runner_counters(udp_port):
    cfg = CameraConfig.from_preset(
        "realistic", fps=100.0, port=udp_port, loss_rate=0.3, loss_burst=2, latency_s=0.0
    )
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:
        rx.bind(("127.0.0.1", udp_port))
        cam = WallThread(CameraSim(CameraModel(cfg), static=(0.0, 0.0, 0.0))).start()
        got = _receive(rx, 1.0)
        cam.stop()
        got += _receive(rx, 0.2)
    counters = cam.component.counters
    sets = sum(1 for _, d in got if any(p[0] == "set" for p in parse(d)))
    assert sets == counters["frames"] - counters["lost_frames"]
    assert counters["lost_frames"] > 0


def test_console_script_films_the_truth_from_zenoh(udp_port, tcp_port):
    from components.bus import TRUTH, BusOptions, open_node, wait_alive

    endpoint = f"tcp/127.0.0.1:{tcp_port}"
    with (
        open_node("test_truth", BusOptions(listen=(endpoint,))) as node,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx,
    ):
        rx.bind(("127.0.0.1", udp_port))
        rx.settimeout(0.1)
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "firmware_sim.camera_main",
                "--connect",
                endpoint,
                "--preset",
                "ideal",
                "--fps",
                "50",
                "--port",
                str(udp_port),
                "--log-level",
                "WARNING",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        try:
            assert wait_alive(node, ["camera_sim"], timeout=20.0)
            pub = node.publisher(TRUTH)
            truth = {
                "t": time.time_ns(),
                "x": 0.2,
                "y": -0.1,
                "theta": -0.3,
                "p": [0.0, 0.0],
                "wheel_speed": [0.0, 0.0],
                "current": [0.0, 0.0],
                "voltage": [0.0, 0.0],
                "encoder": [0, 0],
                "md25": [0] * 17,
            }
            found: list = []

            def filmed() -> bool:
                pub.put({**truth, "t": time.time_ns()})
                try:
                    data, _ = rx.recvfrom(65536)
                except TimeoutError:
                    return False
                sets = [p for p in parse(data) if p[0] == "set"]
                if sets:
                    found.append(pose_from_set(sets[0]))
                return bool(found)

            assert wait_until(filmed, timeout=20.0, interval=0.0)
            assert found[0] == pytest.approx((0.2, -0.1, -0.3), abs=1e-5)
        finally:
            rc = stop(proc)
    assert rc == 0, proc.stderr.read().decode()


def _reference_bundle(cam, obs):
    """The TUIO bundle built by python-osc's builders: the route the camera's bytes must match."""
    from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
    from pythonosc.osc_message_builder import OscMessageBuilder

    def msg(*args):
        b = OscMessageBuilder(address="/tuio/2Dobj")
        for value, tag in args:
            b.add_arg(value, tag)
        return b.build()

    bb = OscBundleBuilder(IMMEDIATELY)
    bb.add_content(msg(("source", "s"), (cam.config.source, "s")))
    bb.add_content(msg(("alive", "s"), *([(obs.session_id, "i")] if obs.visible else [])))
    if obs.visible:
        args = (obs.x_n, obs.y_n, obs.angle, obs.X, obs.Y, obs.A, obs.m, obs.r)
        bb.add_content(
            msg(
                ("set", "s"),
                (obs.session_id, "i"),
                (cam.config.class_id, "i"),
                *((v, "f") for v in args),
            )
        )
    bb.add_content(msg(("fseq", "s"), (obs.fseq, "i")))
    return bb.build().dgram


@pytest.mark.parametrize("source", ["rtv@127.0.0.1", "abc", "reacTIVision"])
def test_tuio_bundle_bytes_equal_python_osc_builders(source):
    cam = CameraModel(CameraConfig.from_preset("realistic", seed=4, class_id=7, source=source))
    pose = (0.3, -0.2, 1.0)
    seen = set()
    for k in range(60):
        obs = cam.capture(k / 30, None if 20 <= k < 25 else (pose[0] + 0.01 * k, *pose[1:]))
        seen.add(obs.visible)
        assert cam.tuio_bundle(obs) == _reference_bundle(cam, obs), k
    assert seen == {True, False}
