"""Parameters: validation, TOML loading, command-line options."""

from __future__ import annotations

import math

import pytest

from components.bus import BusOptions
from components.settings import ConfigError, build
from firmware_sim import camera_main
from firmware_sim import main as fw_main
from firmware_sim.config import (
    CameraConfig,
    CameraMapping,
    MD25Config,
    SimConfig,
)


def test_unknown_key_is_an_error_naming_it():
    with pytest.raises(ConfigError, match=r"md25: unknown key 'acel'"):
        build(SimConfig, {"md25": {"acel": 3}}, "firmware_sim")


def test_bad_values_are_errors():
    with pytest.raises(ConfigError, match="accel"):
        MD25Config(accel=11)
    with pytest.raises(ConfigError, match="mode"):
        MD25Config(mode=4)
    with pytest.raises(ConfigError, match="truth_hz"):
        SimConfig(truth_hz=2000.0)
    with pytest.raises(ConfigError, match="regulation"):
        build(SimConfig, {"md25": {"regulation": "yes"}}, "x")


def test_toml_file_and_command_line(tmp_path):
    f = tmp_path / "fw.toml"
    f.write_text(
        "physics_hz = 500.0\nx = -0.7\n[md25]\naccel = 3\n[disturbance]\nslip = [0.1, 0.0]\n"
    )
    args = fw_main.SHELL.parse(
        [
            "--config",
            str(f),
            "--mode",
            "1",
            "--zenoh-mode",
            "client",
            "--regulation",
            "off",
            "--timeout",
            "off",
            "--udp-port",
            "0",
            "--y",
            "0.7",
        ]
    )
    cfg = fw_main.SHELL.config(args)
    assert cfg.physics_hz == 500.0 and cfg.x == -0.7 and cfg.y == 0.7
    assert cfg.md25 == MD25Config(mode=1, accel=3, regulation=False, timeout=False)
    assert cfg.disturbance.slip == (0.1, 0.0)
    assert BusOptions.from_args(args).mode == "client"


def test_firmware_bad_option_exits_2(capsys):
    with pytest.raises(SystemExit) as exit_:
        fw_main.main(["--no-bus", "--mode", "9"])
    assert exit_.value.code == 2
    assert fw_main.main(["--no-bus", "--accel", "0"]) == 2
    assert "accel" in capsys.readouterr().err


def test_camera_presets_and_options(tmp_path):
    ideal = CameraConfig.from_preset("ideal")
    assert ideal.fps == 200.0 and ideal.noise_px == 0.0 and ideal.latency_s == 0.0
    assert ideal.quant_px == 0.0 and ideal.loss_rate == 0.0
    f = tmp_path / "cam.toml"
    f.write_text("loss_burst = 4\n[mapping]\npx_per_m = 250.0\n")
    args = camera_main.SHELL.parse(
        ["--config", str(f), "--fps", "60", "--m-frames", "--no-flip-y", "--class-id", "7"]
    )
    cfg = camera_main.SHELL.config(args)
    assert (cfg.preset, cfg.fps, cfg.loss_burst, cfg.class_id, cfg.m_frames) == (
        "realistic",
        60.0,
        4,
        7,
        True,
    )
    assert cfg.mapping == CameraMapping(px_per_m=250.0, flip_y=False)
    with pytest.raises(ConfigError, match=r"camera_sim: unknown key 'bogus'"):
        CameraConfig.from_preset("ideal", bogus=1)


def test_mapping_round_trip_and_hand_values():
    mp = CameraMapping()
    u, v, a = mp.to_pixels(0.1, 0.2, 0.5)
    assert (u, v) == pytest.approx((348.0, 165.0))  # 318 + 30, 225 - 60
    assert a == pytest.approx(2 * math.pi - 0.5)
    assert mp.to_world(u, v, a) == pytest.approx((0.1, 0.2, 0.5))
    flat = CameraMapping(flip_y=False)
    assert flat.to_pixels(0.1, 0.2, -0.5) == pytest.approx((348.0, 285.0, 2 * math.pi - 0.5))
