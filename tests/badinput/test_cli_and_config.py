"""Bad command lines and config files for every process (DESIGN.md section 6).

Each console entry point's ``main(argv)`` runs in-process with a bad input and must return
(or exit with) status 2 and one stderr line naming the key or value, never a traceback. The
bus, the shells' run loop (``run_wall``) and the launcher's supervisor are replaced by a guard that
raises :class:`Reached`: an input that is wrongly accepted shows up as ``'reached'`` instead of
starting a process. A few cases run as real subprocesses, to see what a user sees.
"""

from __future__ import annotations

import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from support import REPO

import components.bus as bus
import components.controller.main as controller_main
import components.estimator.main as estimator_main
import components.gateway.main as gateway_main
import components.monitor.main as monitor_main
import components.runtime as runtime
import components.vision_bridge.main as bridge_main
import deploy.launcher as launcher
import deploy.wallrun as wallrun
import firmware_sim.camera_main as camera_main
import firmware_sim.main as firmware_main

NOT_UTF8 = b"\xff\xfe\x00 = 1\n"


class Reached(Exception):  # noqa: N818 - not an error: the input got through
    """The input was accepted: the process would have started."""


MAINS: dict[str, Callable] = {
    "gateway": gateway_main.main,
    "controller": controller_main.main,
    "estimator": estimator_main.main,
    "vision_bridge": bridge_main.main,
    "monitor": monitor_main.main,
    "firmware_sim": firmware_main.main,
    "camera_sim": camera_main.main,
    "launch": launcher.main,
}


@pytest.fixture
def guarded(monkeypatch):
    def refuse(*_a, **_k):
        raise Reached

    monkeypatch.setattr(bus, "open_node", refuse)
    monkeypatch.setattr(signal, "signal", lambda *_a: None)
    monkeypatch.setattr(runtime, "run_wall", refuse)  # every shell's loop (components.shell)
    monkeypatch.setattr(wallrun, "Supervisor", refuse)


def call(entry: str, argv: list[str], capsys) -> tuple[object, str]:
    """(exit status or 'reached', stderr) of ``entry``'s main(argv)."""
    try:
        rc = MAINS[entry](argv)
    except SystemExit as exc:
        rc = exc.code
    except Reached:
        rc = "reached"
    return rc, capsys.readouterr().err


def config_file(tmp_path: Path, content: str | bytes) -> str:
    path = tmp_path / "bad.toml"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    return str(path)


# (entry, argv, config file content or None -> '{cfg}' in argv, words the message must hold)
# fmt: off
CASES = [
    # ---------------------------------------------------------------- every process: bus flags
    *[(e, ["--connect", "foo"], None, "foo") for e in
      ("gateway", "controller", "estimator", "vision_bridge", "monitor", "firmware_sim")],
    ("camera_sim", ["--connect", "nowhere"], None, "nowhere"),
    ("gateway", ["--robot", "a/b"], None, "'a/b'"),
    ("controller", ["--robot", "r*"], None, "'r*'"),
    ("gateway", ["--zenoh-mode", "boss"], None, "boss"),
    ("gateway", ["--connect", "tcp/127.0.0.1:99999"], None, "99999"),
    ("estimator", ["--zenoh-config", "/nonexistent/z.json5"], None, "z.json5"),
    ("controller", ["--listen", "tcp/127.0.0.1:x"], None, "'tcp/127.0.0.1:x'"),
    ("vision_bridge", ["--connect", "tcp/:7447"], None, "'tcp/:7447'"),
    ("monitor", ["--zenoh-config", "/"], None, "'/'"),
    # ---------------------------------------------------------------- every process: config file
    *[(e, ["--config", "{cfg}"], "x = ", "not valid TOML") for e in
      ("gateway", "controller", "estimator", "vision_bridge", "monitor")],
    *[(e, ["--config", "{cfg}"], NOT_UTF8, "UTF-8") for e in
      ("gateway", "controller", "estimator", "vision_bridge", "firmware_sim", "camera_sim")],
    *[(e, ["--config", "/nonexistent/c.toml"], None, "/nonexistent/c.toml") for e in
      ("gateway", "controller", "estimator", "vision_bridge", "monitor", "firmware_sim",
       "camera_sim")],
    ("gateway", ["--config", "/"], None, "Is a directory"),
    ("firmware_sim", ["--config", "{cfg}", "--no-bus"], "[md25\n", "not valid TOML"),
    ("camera_sim", ["--config", "{cfg}"], "fps = = 3", "not valid TOML"),
    *[(e, ["--log-level", "LOUD"], None, "LOUD") for e in
      ("gateway", "controller", "estimator", "vision_bridge", "firmware_sim", "camera_sim")],
    # ---------------------------------------------------------------- ddr-gateway
    ("gateway", ["--watchdog-ms", "nan"], None, "watchdog_ms must be finite, got nan"),
    ("gateway", ["--watchdog-ms", "-1"], None, "watchdog_ms must be > 0"),
    ("gateway", ["--stop-rate-hz", "inf"], None, "stop_rate_hz must be finite, got inf"),
    ("gateway", ["--stop-rate-hz", "0"], None, "stop_rate_hz must be > 0"),
    ("gateway", ["--max-age-ms", "-1"], None, "max_age_ms must be >= 0"),
    ("gateway", ["--watchdog-ms", "soon"], None, "invalid float value: 'soon'"),
    ("gateway", ["--espino", "host:0"], None, "'host:0'"),
    ("gateway", ["--espino", "host:70000"], None, "'host:70000'"),
    ("gateway", ["--espino", ":8888"], None, "':8888'"),
    ("gateway", ["--espino", "a b:8888"], None, "'a b'"),
    ("gateway", ["--espino", "host:+88"], None, "'host:+88'"),
    ("gateway", ["--espino", "no-such-host.invalid:8888"], None, "no-such-host"),
    ("gateway", ["--config", "{cfg}"], "bogus = 1", "unknown key 'bogus'"),
    ("gateway", ["--config", "{cfg}"], "[gateway]\nwatchdog_ms = 'fast'", "watchdog_ms"),
    ("gateway", ["--config", "{cfg}"], "[gateway]\nwatchdog_ms = true", "got True"),
    ("gateway", ["--config", "{cfg}"], "[gateway]\nwatchdog_ms = nan", "got nan"),
    ("gateway", ["--config", "{cfg}"], "[gateway]\nmax_age_ms = -inf", "max_age_ms"),
    ("gateway", ["--config", "{cfg}"], "[gateway]\nw_sat_rpm = nan", "w_sat_rpm"),
    ("gateway", ["--config", "{cfg}"], "[gateway]\nv_sat = inf", "v_sat"),
    ("gateway", ["--config", "{cfg}"], "[gateway]\nfull_rpm = -200", "full_rpm"),
    ("gateway", ["--config", "{cfg}"], "[gateway]\nespino = 8888", "got 8888"),
    ("gateway", ["--config", "{cfg}"], "[gateway]\nespino = '127.0.0.1:x'", "'127.0.0.1:x'"),
    ("gateway", ["--config", "{cfg}"], "gateway = 5", "unknown key 'gateway'"),
    ("gateway", ["--saturation", "bogus"], None, "'bogus'"),
    ("gateway", ["--config", "{cfg}"], "[gateway]\nsaturation = 'bogus'",
     "gateway.saturation must be one of ('scale', 'clip'), got 'bogus'"),
    ("gateway", ["--config", "{cfg}"], "[gateway]\nsaturation = 5", "saturation"),
    # ---------------------------------------------------------------- ddr-controller
    ("controller", ["--stale-ms", "nan"], None, "stale_ms must be finite, got nan"),
    ("controller", ["--stale-ms", "-5"], None, "stale_ms must be > 0"),
    ("controller", ["--stop-rate-hz", "inf"], None, "stop_rate_hz"),
    ("controller", ["--law", "pid"], None, "'pid'"),
    ("controller", ["--radius", "inf"], None, "radius must be a finite number, got inf"),
    ("controller", ["--period", "0"], None, "period must be > 0"),
    ("controller", ["--center", "nan,0"], None, "center"),
    ("controller", ["--center", "1"], None, "expected X,Y"),
    ("controller", ["--gain", "k1=nan"], None, "gain k1"),
    ("controller", ["--gain", "k1=-1"], None, "gain k1"),
    ("controller", ["--gain", "bogus=1"], None, "bogus"),
    ("controller", ["--gain", "k1"], None, "NAME=X"),
    ("controller", ["--L", "inf"], None, "--L: controller.L must be finite"),
    ("controller", ["--h", "nan"], None, "--h: controller.h must be finite"),
    ("controller", ["--h", "-0.1"], None, "RobotParams.h"),
    ("controller", ["--config", "{cfg}"], "[controller]\nlaw = 5",
     "controller.law must be a string, got 5"),
    ("controller", ["--config", "{cfg}"], "[controller]\nd = nan", "controller.d must be finite"),
    ("controller", ["--config", "{cfg}"], "[controller]\nr = inf", "controller.r must be finite"),
    ("controller", ["--config", "{cfg}"], "[controller]\nd_right = nan", "d_right"),
    ("controller", ["--config", "{cfg}"], "[controller]\nrecovery = 'never'", "recovery"),
    ("controller", ["--config", "{cfg}"], "[controller]\nfirst_dt_ms = inf", "first_dt_ms"),
    ("controller", ["--config", "{cfg}"], "[controller]\nbogus = 1", "unknown key 'bogus'"),
    ("controller", ["--config", "{cfg}"], "[controller.gains]\nk1 = 'a'", "gain k1"),
    ("controller", ["--config", "{cfg}"], "[controller.gains]\nk1 = [1, 2, 3]", "gain k1"),
    ("controller", ["--config", "{cfg}"], "[controller.trajectory_params]\nradius = nan",
     "radius"),
    ("controller", ["--config", "{cfg}"], "[controller.trajectory_params]\nbogus = 1", "bogus"),
    ("controller", ["--config", "{cfg}"], "[controller]\ngains = 5", "gains"),
    ("controller", ["--config", "{cfg}"], "[controller]\ngains = false", "gains"),
    ("controller", ["--config", "{cfg}"], "[controller]\ntrajectory_params = 'x'",
     "trajectory_params"),
    ("controller", ["--config", "{cfg}"], "[controller]\nlaw = [1]", "controller.law"),
    ("controller", ["--config", "{cfg}"], "[controller]\ntrajectory = {a = 1}",
     "controller.trajectory"),
    # ---------------------------------------------------------------- ddr-estimator
    ("estimator", ["--coast-ms", "-1"], None, "coast_ms must be > 0"),
    ("estimator", ["--coast-ms", "nan"], None, "coast_ms must be finite, got nan"),
    ("estimator", ["--h", "inf"], None, "estimator.h must be finite, got inf"),
    ("estimator", ["--method", "ukf"], None, "'ukf'"),
    ("estimator", ["--config", "{cfg}"], "[estimator]\nr_xy = nan", "r_xy"),
    ("estimator", ["--config", "{cfg}"], "[estimator]\na_xy = -1", "a_xy"),
    ("estimator", ["--config", "{cfg}"], "[estimator]\na_theta = 'x'", "a_theta"),
    ("estimator", ["--config", "{cfg}"], "[estimator]\nlevant_l_xy = inf", "levant_l_xy"),
    ("estimator", ["--config", "{cfg}"], "[estimator]\nmethod = []", "method"),
    ("estimator", ["--config", "{cfg}"], "[estimator]\nbogus = 1", "unknown key 'bogus'"),
    # ---------------------------------------------------------------- ddr-vision-bridge
    ("vision_bridge", ["--udp-port", "70000"], None,
     "--udp-port: vision_bridge.udp_port must be in [0, 65535], got 70000"),
    ("vision_bridge", ["--udp-port", "-1"], None, "udp_port"),
    ("vision_bridge", ["--px-per-m", "0"], None, "px_per_m must be > 0"),
    ("vision_bridge", ["--px-per-m", "nan"], None, "px_per_m must be finite, got nan"),
    ("vision_bridge", ["--h-a", "inf"], None, "h_a must be finite, got inf"),
    ("vision_bridge", ["--fiducial", "-1"], None, "fiducial"),
    ("vision_bridge", ["--udp-host", ""], None, "udp_host"),
    ("vision_bridge", ["--udp-host", "a b"], None, "udp_host"),
    ("vision_bridge", ["--format", "jpeg"], None, "'jpeg'"),
    ("vision_bridge", ["--config", "{cfg}"], "[vision_bridge]\nudp_port = true", "got True"),
    ("vision_bridge", ["--config", "{cfg}"], "[vision_bridge]\ngate_max_hold = 0",
     "gate_max_hold"),
    ("vision_bridge", ["--config", "{cfg}"], "[vision_bridge]\ngate_xy_m = nan", "gate_xy_m"),
    ("vision_bridge", ["--config", "{cfg}"], "[vision_bridge]\nflip_y = 1", "flip_y"),
    ("vision_bridge", ["--config", "{cfg}"], "[vision_bridge]\nwidth_px = 1.5", "width_px"),
    ("vision_bridge", ["--config", "{cfg}"], "[vision_bridge]\ngate_reset_ms = -1",
     "gate_reset_ms"),
    ("vision_bridge", ["--config", "{cfg}"], "[vision_bridge]\ntheta_offset = inf",
     "theta_offset"),
    # ---------------------------------------------------------------- ddr-monitor
    ("monitor", ["--duration", "nan"], None, "--duration"),
    ("monitor", ["--duration", "-1"], None, "--duration"),
    ("monitor", ["--interval", "nan"], None, "--interval"),
    ("monitor", ["--interval", "inf"], None, "--interval"),
    ("monitor", ["--interval", "0"], None, "--interval"),
    ("monitor", ["--config", "{cfg}"], "[monitor]\nrate = 5", "rate"),
    ("monitor", ["--config", "{cfg}"], "rate = 5", "rate"),
    ("monitor", ["--config", "{cfg}"], "monitor = 5", "monitor must be a table"),
    ("monitor", ["--record", "/proc/no/such/dir/x.jsonl"], None, "/proc/no"),
    ("monitor", ["plot", "/nonexistent/r.jsonl", "--plots", "/tmp/never"], None, "r.jsonl"),
    ("monitor", ["plot", "{cfg}", "--plots", "/tmp/never"], "not json", "not JSON"),
    # ---------------------------------------------------------------- ddr-firmware-sim
    ("firmware_sim", ["--no-bus", "--udp-port", "70000"], None,
     "espino.udp_port must be in [0, 65535]"),
    ("firmware_sim", ["--no-bus", "--udp-port", "-1"], None, "udp_port"),
    ("firmware_sim", ["--no-bus", "--mode", "4"], None, "--mode"),
    ("firmware_sim", ["--no-bus", "--accel", "0"], None, "md25.accel must be in [1, 10], got 0"),
    ("firmware_sim", ["--no-bus", "--regulation", "maybe"], None, "'maybe'"),
    ("firmware_sim", ["--no-bus", "--physics-hz", "nan"], None, "physics_hz"),
    ("firmware_sim", ["--no-bus", "--truth-hz", "-1"], None, "truth_hz"),
    ("firmware_sim", ["--no-bus", "--truth-hz", "5000"], None, "must not exceed"),
    ("firmware_sim", ["--no-bus", "--i2c-hz", "inf"], None, "i2c_hz"),
    ("firmware_sim", ["--no-bus", "--x", "nan"], None, "--x: firmware_sim.x must be finite"),
    ("firmware_sim", ["--no-bus", "--h", "0"], None, "firmware_sim.body.h must be > 0"),
    ("firmware_sim", ["--no-bus", "--slip", "0.95", "0"], None, "slip[0] must be in [0, 0.9]"),
    ("firmware_sim", ["--no-bus", "--load-torque", "inf", "0"], None, "load_torque[0]"),
    ("firmware_sim", ["--no-bus", "--udp-host", "a b"], None, "espino.host"),
    ("firmware_sim", ["--no-bus", "--udp-host", ""], None, "espino.host"),
    ("firmware_sim", ["--no-bus", "--duration", "nan"], None, "--duration"),
    ("firmware_sim", ["--no-bus", "--duration", "-1"], None, "--duration"),
    ("firmware_sim", ["--no-bus", "--allow-from", "127.0.0.1:0"], None, "allow_from[0]"),
    ("firmware_sim", ["--no-bus", "--allow-from", "no-such-host.invalid"], None,
     "no-such-host.invalid"),
    ("firmware_sim", ["--no-bus", "--config", "{cfg}"], "bogus = 1",
     "firmware_sim: unknown key 'bogus'"),
    ("firmware_sim", ["--no-bus", "--config", "{cfg}"], "[md25]\nmode = 7",
     "md25.mode must be one of (0, 1, 2, 3)"),
    ("firmware_sim", ["--no-bus", "--config", "{cfg}"], "md25 = 5", "md25 must be a table"),
    ("firmware_sim", ["--no-bus", "--config", "{cfg}"], "[md25]\ntimeout_s = -2", "timeout_s"),
    ("firmware_sim", ["--no-bus", "--config", "{cfg}"], "[md25]\nregulation = 'on'",
     "md25.regulation must be true or false"),
    ("firmware_sim", ["--no-bus", "--config", "{cfg}"], "[body]\nr = nan", "firmware_sim.body.r"),
    ("firmware_sim", ["--no-bus", "--config", "{cfg}"], "[body]\npolarity = [1, 2]",
     "polarity"),
    ("firmware_sim", ["--no-bus", "--config", "{cfg}"], "[motor]\nR = inf", "firmware_sim.motor.R"),
    ("firmware_sim", ["--no-bus", "--config", "{cfg}"], "motor_scale = [1, 'a']",
     "motor_scale[1]"),
    ("firmware_sim", ["--no-bus", "--config", "{cfg}"], "[battery]\nstate_of_charge = nan",
     "state_of_charge"),
    ("firmware_sim", ["--no-bus", "--config", "{cfg}"], "[espino]\nallow_from = '127.0.0.1'",
     "allow_from must be a list"),
    ("firmware_sim", ["--no-bus", "--config", "{cfg}"], "[espino]\nudp_port = 8888.0",
     "udp_port must be an integer"),
    ("firmware_sim", ["--no-bus", "--config", "{cfg}"], "[firmware_sim]\nphysics_hz = inf",
     "physics_hz"),
    ("firmware_sim", ["--no-bus", "--disturbances", "{cfg}"],
     "[[disturbance]]\nkind = 'payload'\nat_s = 0\nfactor = -1", "disturbance[0].factor = -1"),
    ("firmware_sim", ["--no-bus", "--disturbances", "{cfg}"],
     "[[disturbance]]\nkind = 'gust'\nat_s = 0", "disturbance[0].kind = 'gust'"),
    ("firmware_sim", ["--no-bus", "--disturbances", "{cfg}"], "disturbance = 3",
     "must be an array of tables"),
    # ---------------------------------------------------------------- ddr-camera-sim
    ("camera_sim", ["--static", "0", "0", "0", "--fps", "nan"], None, "fps"),
    ("camera_sim", ["--static", "0", "0", "0", "--fps", "0"], None, "fps"),
    ("camera_sim", ["--static", "0", "0", "0", "--fps", "5000"], None, "fps must be in (0, 1000]"),
    ("camera_sim", ["--static", "0", "0", "0", "--port", "0"], None, "port must be in [1, 65535]"),
    ("camera_sim", ["--static", "0", "0", "0", "--m-port", "70000"], None, "m_port"),
    ("camera_sim", ["--static", "0", "0", "0", "--latency", "-1"], None, "latency_s"),
    ("camera_sim", ["--static", "0", "0", "0", "--loss-rate", "1"], None, "loss_rate"),
    ("camera_sim", ["--static", "0", "0", "0", "--loss-rate", "nan"], None, "loss_rate"),
    ("camera_sim", ["--static", "0", "0", "0", "--loss-burst", "0"], None, "loss_burst"),
    ("camera_sim", ["--static", "0", "0", "0", "--px-per-m", "-300"], None, "px_per_m"),
    ("camera_sim", ["--static", "0", "0", "0", "--host", "a b"], None, "camera_sim.host"),
    ("camera_sim", ["--static", "nan", "0", "0"], None, "--static"),
    ("camera_sim", ["--static", "0", "0", "0", "--duration", "nan"], None, "--duration"),
    ("camera_sim", ["--static", "0", "0", "0", "--duration", "-1"], None, "--duration"),
    ("camera_sim", ["--static", "0", "0", "0", "--occlude-at", "-1"], None, "occlude_at"),
    ("camera_sim", ["--static", "0", "0", "0", "--occlude-at", "1", "--occlude-for", "nan"],
     None, "occlude_for"),
    ("camera_sim", ["--static", "0", "0", "0", "--jump-at", "1"], None, "jump_m is zero"),
    ("camera_sim", ["--static", "0", "0", "0", "--jump-m", "1"], None, "DX,DY"),
    ("camera_sim", ["--static", "0", "0", "0", "--jump-at", "1", "--jump-m", "inf,0"], None,
     "jump_m[0]"),
    ("camera_sim", ["--static", "0", "0", "0", "--jump-frames", "0"], None, "jump_frames"),
    ("camera_sim", ["--config", "{cfg}"], "bogus = 1", "camera_sim: unknown key 'bogus'"),
    ("camera_sim", ["--config", "{cfg}"], "mapping = 5", "camera_sim.mapping must be a table"),
    ("camera_sim", ["--config", "{cfg}"], "preset = 'hd'", "'hd'"),
    ("camera_sim", ["--config", "{cfg}"], "seed = 1.5", "seed must be an integer"),
    ("camera_sim", ["--config", "{cfg}"], "fps = '30'", "fps must be a number"),
    ("camera_sim", ["--config", "{cfg}"], "[mapping]\npx_per_m = inf", "px_per_m"),
    ("camera_sim", ["--config", "{cfg}"], "[mapping]\nflip_y = 'no'", "flip_y"),
    ("camera_sim", ["--config", "{cfg}"], "[mapping]\nbogus = 0",
     "camera_sim.mapping: unknown key 'bogus'"),
    ("camera_sim", ["--config", "{cfg}"], "latency_s = nan", "latency_s"),
    ("camera_sim", ["--config", "{cfg}"], "m_rotate_rate = nan", "m_rotate_rate"),
    ("camera_sim", ["--config", "{cfg}"], "tuio = false", "enable tuio or m_frames"),
    ("camera_sim", ["--config", "{cfg}"], "empty_bundles = 'never'", "empty_bundles"),
    ("camera_sim", ["--config", "{cfg}"], "jump_at = 1\njump_m = [0.1, 0.2, 0.3, 0.4]",
     "jump_m"),
    ("camera_sim", ["--config", "{cfg}"], "[camera_sim]\noccclude_at = 1", "occclude_at"),
    # ---------------------------------------------------------------- deploy/launch
    ("launch", ["no-such-profile", "--dry-run"], None, "no-such-profile"),
    ("launch", ["sim", "--dry-run", "--port", "0"], None, "--port"),
    ("launch", ["sim", "--dry-run", "--duration", "-1"], None, "--duration"),
    ("launch", ["sim", "--dry-run", "--set", "bad"], None, "'bad'"),
    ("launch", ["sim", "--dry-run", "--law", "pid"], None, "'pid'"),
    ("launch", ["{cfg}", "--dry-run"], "x = ", "not valid TOML"),
    ("launch", ["{cfg}", "--dry-run"], "bogus = 1", "unknown tables ['bogus']"),
    ("launch", ["sim", "--dry-run", "--duration", "nan"], None, "--duration"),
    ("launch", ["sim", "--dry-run", "--grace", "inf"], None, "--grace"),
    ("launch", ["sim", "--dry-run", "--fps", "nan"], None, "--fps"),
    ("launch", ["sim", "--dry-run", "--fps", "-5"], None, "--fps"),
    ("launch", ["{cfg}", "--dry-run"], NOT_UTF8, "UTF-8"),
    ("launch", ["{cfg}", "--dry-run"], "profile = 5", "profile"),
    ("launch", ["{cfg}", "--dry-run"], "[vars]\nx = 2020-01-01", "[vars].x"),
    ("launch", ["{cfg}", "--dry-run"], "vars = 2020-01-01", "[vars]"),
    ("launch", ["{cfg}", "--dry-run"],
     "[[process]]\nname = 'a'\nentry = 'a:b'\nargs = ['x{']", "bad template 'x{'"),
    ("launch", ["{cfg}", "--dry-run"],
     "[[process]]\nname = 'a'\nentry = 'a:b'\nrate_hz = inf", "rate_hz"),
]
# fmt: on


@pytest.mark.parametrize(("entry", "argv", "content", "words"), CASES)
def test_bad_input_exits_2_naming_it(entry, argv, content, words, tmp_path, guarded, capsys):
    if content is not None:
        path = config_file(tmp_path, content)
        argv = [path if a == "{cfg}" else a for a in argv]
    rc, err = call(entry, argv, capsys)
    assert rc == 2, f"{entry} {argv}: exit {rc!r}, stderr {err!r}"
    assert "Traceback" not in err
    assert words in err, f"{entry} {argv}: {words!r} not in {err!r}"


# The guard itself: good inputs get through to the bus / run loop / supervisor.
# fmt: off
GOOD = [
    ("gateway", []), ("controller", ["--law", "cta"]), ("estimator", ["--method", "levant"]),
    ("vision_bridge", ["--format", "m"]), ("monitor", ["--duration", "1"]),
    ("firmware_sim", ["--no-bus", "--allow-from", "127.0.0.1:9000", "--allow-from", "localhost"]),
    ("camera_sim", ["--static", "0", "0", "0", "--jump-at", "1", "--jump-m", "0.3,0"]),
]
# fmt: on


@pytest.mark.parametrize(("entry", "argv"), GOOD)
def test_good_input_reaches_the_process(entry, argv, guarded, capsys):
    rc, err = call(entry, argv, capsys)
    assert rc == "reached", err


def test_launcher_dry_run_of_a_good_profile(guarded, capsys):
    rc = launcher.main(["sim", "--dry-run", "--law", "cta"])
    out = capsys.readouterr().out
    assert rc == 0 and "--law cta" in out, out


def test_shared_config_file_tables(tmp_path, guarded, capsys):
    """One file for several processes: each reads its own table."""
    path = config_file(
        tmp_path,
        "[gateway]\nwatchdog_ms = 100\n[firmware_sim.md25]\naccel = 3\n[camera_sim]\nfps = 60\n",
    )
    configs = []
    for module, value in (
        (firmware_main, lambda c: c.md25.accel),
        (camera_main, lambda c: c.fps),
        (gateway_main, lambda c: c.watchdog_ms),
    ):
        shell = module.SHELL
        configs.append(value(shell.config(shell.parse(["--config", path]))))
    assert configs == [3, 60.0, 100.0]


# ---------------------------------------------------------------- real subprocesses
# fmt: off
SUBPROCESS = [
    (["-m", "components.gateway.main", "--log-level", "LOUD"], "LOUD"),
    (["-m", "components.gateway.main", "--config", "{cfg}"], "not valid TOML"),
    (["-m", "firmware_sim.main", "--no-bus", "--config", "{cfg}"], "UTF-8"),
    (["-m", "firmware_sim.camera_main", "--static", "0", "0", "0", "--fps", "nan"], "fps"),
    (["-m", "components.monitor.main", "--interval", "nan"], "--interval"),
    (["-m", "deploy.launcher", "no-such-profile"], "no-such-profile"),
]
# fmt: on


@pytest.mark.parametrize(("argv", "words"), SUBPROCESS)
def test_subprocess_bad_input_exits_2(argv, words, tmp_path):
    content = NOT_UTF8 if "firmware_sim.main" in argv else "x = "
    path = config_file(tmp_path, content)
    argv = [path if a == "{cfg}" else a for a in argv]
    proc = subprocess.run(
        [sys.executable, *argv], cwd=REPO, capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    last = proc.stderr.strip().splitlines()[-1]  # argparse prints its usage lines before
    assert words in last and ": " in last, proc.stderr
