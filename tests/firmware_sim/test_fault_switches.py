"""Fault switches of the emulators: camera occlusion and jump, ESPino source allow-list."""

from __future__ import annotations

import contextlib
import math
import socket
import time

import pytest
from pythonosc.osc_bundle import OscBundle
from support import wait_until

from components.runtime import WallThread
from components.settings import ConfigError
from firmware_sim.camera import CameraModel, CameraSim
from firmware_sim.camera_main import SHELL as CAMERA
from firmware_sim.config import CameraConfig, CameraMapping, EspinoConfig, SimConfig
from firmware_sim.main import SHELL as FIRMWARE
from firmware_sim.main import FirmwareSim

MAP = CameraMapping()
POSE = (0.1, -0.2, 0.4)


def bundle(dgram: bytes) -> dict[str, list]:
    """python-osc parse of one reacTIVision bundle: {command: params}."""
    assert OscBundle.dgram_is_bundle(dgram)
    return {m.params[0]: m.params[1:] for m in OscBundle(dgram)}


def world_of(set_params: list) -> tuple[float, float, float]:
    _sid, _cls, x_n, y_n, angle = set_params[:5]
    return MAP.to_world(x_n * 640, y_n * 480, angle)


def wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def stream(cfg: CameraConfig, port: int, seconds: float) -> tuple[list[bytes], dict[int, float]]:
    """Run a real camera on UDP for ``seconds``: (datagrams received, fseq -> capture t)."""
    times: dict[int, float] = {}
    got: list[bytes] = []
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:
        rx.bind(("127.0.0.1", port))
        rx.settimeout(0.05)
        cam = CameraSim(
            CameraModel(cfg), static=POSE, on_frame=lambda o: times.update({o.fseq: o.t})
        )
        host = WallThread(cam).start()
        end = time.monotonic() + seconds
        try:
            while time.monotonic() < end:
                with contextlib.suppress(TimeoutError):
                    got.append(rx.recvfrom(65536)[0])
        finally:
            host.stop()
        try:
            while True:
                got.append(rx.recvfrom(65536)[0])
        except TimeoutError:
            pass
    return got, times


# ------------------------------------------------------------------ camera: occlusion
def test_occlusion_window_over_udp(udp_port):
    fps, at, dur = 50.0, 0.3, 0.4
    cfg = CameraConfig.from_preset("ideal", fps=fps, port=udp_port, occlude_at=at, occlude_for=dur)
    got, times = stream(cfg, udp_port, 1.2)
    period = 1.0 / fps
    frames = [bundle(d) for d in got]
    with_set = [(times[b["fseq"][0]], b) for b in frames if "set" in b]
    without = [(times[b["fseq"][0]], b) for b in frames if "set" not in b]
    # no set for the fiducial inside [at, at + for)
    assert all(not (at <= t < at + dur) for t, _ in with_set)
    before = [t for t, _ in with_set if t < at]
    after = [t for t, _ in with_set if t >= at + dur]
    assert before and after
    assert at - period <= max(before) < at  # visible up to the last frame before the window
    assert at + dur <= min(after) < at + dur + period  # and again from the first one after it
    # one bundle with an empty alive (reacTIVision's 'lost'), then nothing while occluded
    assert len(without) == 1
    t_lost, lost = without[0]
    assert at <= t_lost < at + period and lost["alive"] == []
    # a new session id when the fiducial reappears
    sids = (
        {b["set"][0] for t, b in with_set if t < at},
        {b["set"][0] for t, b in with_set if t > at},
    )
    assert sids == ({1}, {2})
    assert all(world_of(b["set"]) == pytest.approx(POSE, abs=1e-5) for _, b in with_set)


def test_occlusion_frames_in_the_model():
    cfg = CameraConfig.from_preset("ideal", fps=10.0, occlude_at=1.0, occlude_for=0.5)
    cam = CameraModel(cfg)
    seen = [cam.capture(k / 10, POSE) for k in range(30)]
    hidden = [round(o.t, 3) for o in seen if not o.visible]
    assert hidden == [1.0, 1.1, 1.2, 1.3, 1.4]  # [1.0, 1.5) at 10 fps
    assert cam.occluded_frames == 5 and all(o.occluded for o in seen if not o.visible)
    # M frames: count 0 while occluded
    m = CameraModel(CameraConfig.from_preset("ideal", m_frames=True, occlude_at=0.0))
    assert m.m_frame(m.capture(0.0, POSE))[-1] == 0


def test_a_repeated_occlusion_hides_the_same_window_every_period():
    cfg = CameraConfig.from_preset(
        "ideal", fps=10.0, occlude_at=1.0, occlude_for=0.5, occlude_every=2.0
    )
    cam = CameraModel(cfg)
    seen = [cam.capture(k / 10, POSE) for k in range(60)]
    hidden = [round(o.t, 3) for o in seen if not o.visible]
    # [1.0, 1.5), [3.0, 3.5), [5.0, 5.5) at 10 fps
    assert hidden == [round(a + k / 10, 3) for a in (1.0, 3.0, 5.0) for k in range(5)]
    with pytest.raises(ConfigError, match="occlude_every must be longer than occlude_for"):
        CameraConfig.from_preset("ideal", occlude_at=1.0, occlude_for=2.0, occlude_every=2.0)
    args = CAMERA.parse(["--occlude-at", "1", "--occlude-every", "7", "--static", "0", "0", "0"])
    assert CAMERA.config(args).occlude_every == 7.0


# ------------------------------------------------------------------ camera: jump
def test_jump_frames_over_udp(udp_port):
    fps, at = 50.0, 0.2
    jump = (0.3, -0.1, 0.5)
    cfg = CameraConfig.from_preset(
        "ideal", fps=fps, port=udp_port, jump_at=at, jump_m=jump, jump_frames=2
    )
    got, times = stream(cfg, udp_port, 0.8)
    sets = [(times[b["fseq"][0]], world_of(b["set"])) for b in map(bundle, got) if "set" in b]
    jumped = [(t, p) for t, p in sets if abs(p[0] - POSE[0]) > 1e-3]
    assert len(jumped) == 2
    assert at <= jumped[0][0] < at + 1.0 / fps  # the first frame at or after jump_at
    expect = (POSE[0] + 0.3, POSE[1] - 0.1, wrap(POSE[2] + 0.5))
    for _, p in jumped:
        assert p == pytest.approx(expect, abs=1e-5)
    normal = [p for t, p in sets if (t, p) not in jumped]
    assert len(normal) == len(sets) - 2
    assert all(p == pytest.approx(POSE, abs=1e-5) for p in normal)


def test_jump_skips_lost_frames_and_has_two_component_form():
    cfg = CameraConfig.from_preset("ideal", fps=10.0, jump_at=0.5, jump_m=(0.2, 0.0))
    assert cfg.jump == (0.2, 0.0, 0.0)
    cam = CameraModel(cfg)
    obs = [cam.capture(k / 10, POSE if k != 5 else None) for k in range(10)]
    assert [o.jumped for o in obs] == [False] * 6 + [True] + [False] * 3  # frame 5 was empty
    assert MAP.to_world(obs[6].u, obs[6].v, obs[6].angle) == pytest.approx(
        (0.3, -0.2, 0.4), abs=1e-9
    )


# ------------------------------------------------------------------ camera: switches
def test_camera_fault_flags_and_toml(tmp_path):
    argv = ["--occlude-at", "2", "--occlude-for", "1.5", "--jump-at", "4"]
    argv += ["--jump-m", "0.3,0.1,0.2", "--jump-frames", "3", "--static", "0", "0", "0"]
    args = CAMERA.parse(argv)
    cfg = CAMERA.config(args)
    assert (cfg.occlude_at, cfg.occlude_for, cfg.jump_at, cfg.jump_frames) == (2.0, 1.5, 4.0, 3)
    assert cfg.jump == (0.3, 0.1, 0.2)
    toml = tmp_path / "cam.toml"
    toml.write_text("occlude_at = 5.0\nocclude_for = 0.25\njump_at = 1\njump_m = [0.5, 0.0]\n")
    cfg = CAMERA.config(CAMERA.parse(["--config", str(toml), "--jump-frames", "2"]))
    assert (cfg.occlude_at, cfg.occlude_for, cfg.jump_at, cfg.jump_m, cfg.jump_frames) == (
        5.0,
        0.25,
        1.0,
        (0.5, 0.0),
        2,
    )


@pytest.mark.parametrize(
    ("overrides", "words"),
    [
        ({"occlude_at": -1.0}, "occlude_at"),
        ({"occlude_at": math.nan}, "occlude_at"),
        ({"occlude_at": 1.0, "occlude_for": 0.0}, "occlude_for"),
        ({"occlude_for": math.inf}, "occlude_for"),
        ({"jump_at": 1.0}, "jump_m is zero"),
        ({"jump_at": 1.0, "jump_m": (0.1,)}, "jump_m"),
        ({"jump_at": 1.0, "jump_m": (0.1, math.nan)}, "jump_m[1]"),
        ({"jump_frames": 0}, "jump_frames"),
    ],
)
def test_bad_fault_values_are_config_errors(overrides, words):
    with pytest.raises(ConfigError, match=words.replace("[", r"\[").replace("]", r"\]")):
        CameraConfig.from_preset("ideal", **overrides)


# ------------------------------------------------------------------ ESPino: --allow-from
def test_allow_from_only_the_allowed_source_moves_the_wheels():
    with (
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as good,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as bad,
    ):
        good.bind(("127.0.0.1", 0))
        bad.bind(("127.0.0.1", 0))
        good_port = good.getsockname()[1]
        assert bad.getsockname()[1] != good_port
        args = FIRMWARE.parse(
            ["--no-bus", "--udp-port", "0", "--allow-from", f"127.0.0.1:{good_port}"]
        )
        cfg = FIRMWARE.config(args)
        assert cfg.espino.allow_from == (f"127.0.0.1:{good_port}",)
        host = WallThread(FirmwareSim(cfg)).start()
        sim = host.component
        try:
            addr = ("127.0.0.1", sim.port)
            c = sim.firmware.counters
            for _ in range(5):
                bad.sendto(bytes([64, 64]), addr)  # full forward, from a stranger
            assert wait_until(lambda: c["rejected.source"] == 5, 5.0)
            time.sleep(0.2)
            assert sim.world.md25.speed == [128, 128] and sim.world.w == [0.0, 0.0]
            assert c["accepted"] == 0
            good.sendto(bytes([64, 64]), addr)
            assert wait_until(lambda: sim.world.md25.speed == [64, 64], 5.0)
            assert wait_until(lambda: min(sim.world.w) > 1.0, 10.0)
            bad.sendto(bytes([128, 128]), addr)  # a stranger cannot stop it either
            assert wait_until(lambda: c["rejected.source"] == 6, 5.0)
            assert sim.world.md25.speed == [64, 64]
            st = sim.status()
            assert st["espino"]["rejected.source"] == 6 and st["espino"]["accepted"] == 1
            assert st["espino"]["datagrams"] == 7 and "rejected.length" not in st["espino"]
            assert st["allow_from"] == [f"127.0.0.1:{good_port}"]
            good.sendto(bytes([128, 128]), addr)
            assert wait_until(lambda: sim.world.md25.speed == [128, 128], 5.0)
        finally:
            host.stop()


def test_allow_from_host_only_accepts_any_port_of_that_host():
    cfg = SimConfig(espino=EspinoConfig(udp_port=0, allow_from=("localhost",)))
    fw = FirmwareSim(cfg).firmware  # no socket until the component starts
    assert fw.allowed(("127.0.0.1", 40000)) and fw.allowed(("127.0.0.1", 1))
    assert not fw.allowed(("127.0.0.2", 40000)) and not fw.allowed(None)
    any_fw = FirmwareSim(SimConfig(espino=EspinoConfig(udp_port=0))).firmware
    assert any_fw.allowed(("10.1.2.3", 5)) and any_fw.allowed(None)


@pytest.mark.parametrize(
    ("value", "words"),
    [
        ("127.0.0.1:0", "with 1 <= PORT <= 65535, got '127.0.0.1:0'"),
        ("127.0.0.1:99999", "with 1 <= PORT <= 65535, got '127.0.0.1:99999'"),
        ("127.0.0.1:", "got '127.0.0.1:'"),
        ("127.0.0.1:abc", "with 1 <= PORT <= 65535"),
        ("", "allow_from.0. must be 'HOST:PORT'"),
        ("bad host", "host name or address"),
        ("[::1", "HOST:PORT"),
    ],
)
def test_bad_allow_from_is_a_config_error(value, words):
    with pytest.raises(ConfigError, match=words):
        EspinoConfig(allow_from=(value,))


def test_unresolvable_allow_from_is_exit_2(capsys):
    from firmware_sim.main import main

    rc = main(["--no-bus", "--allow-from", "no-such-host.invalid:9"])
    assert rc == 2
    assert "no-such-host.invalid" in capsys.readouterr().err
