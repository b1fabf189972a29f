"""deploy/launch with small dummy processes: duration, signals, failures, bus readiness, summary."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from proc_util import pid_alive
from support import REPO, free_port, wait_until

LAUNCH = REPO / "deploy" / "launch"

# A child that records its pid (and its grandchild's) and sleeps until terminated.
PIDS_CHILD = """
import os, subprocess, sys, time
run = sys.argv[1]
g = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
open(os.path.join(run, sys.argv[2] + ".pids"), "w").write(f"{os.getpid()} {g.pid}")
while True:
    time.sleep(0.1)
"""

# A child on the bus: holds its liveliness token and publishes a known tracking error.
BUS_CHILD = """
import signal, sys, threading, time
from components import bus
stop = threading.Event()
signal.signal(signal.SIGTERM, lambda *_: stop.set())
opts = bus.BusOptions(robot=sys.argv[1], connect=(sys.argv[2],), listen=("tcp/127.0.0.1:0",))
with bus.open_node("fake_robot", opts) as node:
    ref = node.publisher("reference")
    truth = node.publisher("sim/truth")
    sent = node.publisher("gateway/sent")
    t0 = time.time_ns()
    seq = 0
    while not stop.wait(0.02):
        t = time.time_ns()
        s = (t - t0) / 1e9
        ref.put({"t": t, "p_d": [0.1 * s, 0.0], "p_d_dot": [0.1, 0.0], "p_d_ddot": [0.0, 0.0],
                 "trajectory": "line"})
        truth.put({"t": t, "x": 0.1 * s, "y": 0.01, "theta": 0.0, "p": [0.1 * s, 0.01],
                   "wheel_speed": [0.0, 0.0], "current": [0.0, 0.0], "voltage": [0.0, 0.0],
                   "encoder": [0, 0], "md25": []})
        sent.put({"seq": seq, "t_capture": t - 2_000_000, "t": t, "bytes": [120, 120],
                  "saturated": False, "stopped": False})
        seq += 1
"""


def braces(code: str) -> str:
    """``code`` as a profile template word: literal braces doubled, JSON-quoted for TOML."""
    return json.dumps(code.replace("{", "{{").replace("}", "}}"))


def profile(tmp_path: Path, body: str, name: str = "test") -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(body)
    return path


def dummy_profile(tmp_path: Path, extra: str = "") -> Path:
    code = braces(PIDS_CHILD)
    return profile(
        tmp_path,
        f"""
[vars]
robot = "ddr1"
[[process]]
name = "one"
command = ["{sys.executable}", "-c", {code}, "{{run_dir}}", "one"]
produces = ["estimate"]
ready = "started"
[[process]]
name = "two"
command = ["{sys.executable}", "-c", {code}, "{{run_dir}}", "two"]
consumes = ["estimate"]
ready = "started"
{extra}
""",
    )


@pytest.fixture
def launch():
    """Start ``deploy/launch`` with args; at teardown stop whatever is still running."""
    started: list[subprocess.Popen] = []

    def start(*args: str) -> subprocess.Popen:
        p = subprocess.Popen(
            [str(LAUNCH), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        started.append(p)
        return p

    yield start
    for p in started:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)  # the launcher stops its own children
            try:
                p.communicate(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.communicate()


def pids_written(run_dir: Path) -> bool:
    files = [run_dir / f"{n}.pids" for n in ("one", "two")]
    return all(f.exists() and len(f.read_text().split()) == 2 for f in files)


def read_pids(run_dir: Path, names: tuple[str, ...]) -> list[int]:
    out = []
    for n in names:
        out += [int(x) for x in (run_dir / f"{n}.pids").read_text().split()]
    return out


def finish(p: subprocess.Popen, timeout: float = 60) -> tuple[int, str, str]:
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
        pytest.fail(f"launcher did not exit:\n{err}")
    return p.returncode, out, err


def _three_seconds(launch, prof: Path, port: int, tmp_path: Path, summary: Path, *extra: str):
    """The launcher running profile ``prof`` for 3 s on bus port ``port``, its run directory
    under ``tmp_path`` and its summary written to ``summary``."""
    run = str(tmp_path / "run")
    args = ["--port", str(port), "--duration", "3", "--run-dir", run, "--summary", str(summary)]
    return launch(str(prof), *args, *extra)


def test_duration_stops_every_process_and_grandchild(tmp_path: Path, launch):
    run = tmp_path / "run"
    rc, _, err = finish(
        launch(str(dummy_profile(tmp_path)), "--duration", "1", "--run-dir", str(run))
    )
    assert rc == 0, err
    pids = read_pids(run, ("one", "two"))
    assert len(pids) == 4
    assert wait_until(lambda: not any(pid_alive(p) for p in pids), 5)
    assert (run / "logs" / "one.log").exists() and (run / "logs" / "launcher.log").exists()
    assert "duration 1.0 s reached" in err


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_stops_everything_cleanly(tmp_path: Path, launch, sig: int):
    run = tmp_path / "run"
    p = launch(str(dummy_profile(tmp_path)), "--run-dir", str(run))
    assert wait_until(lambda: pids_written(run), 30)
    pids = read_pids(run, ("one", "two"))
    p.send_signal(sig)
    rc, _, err = finish(p)
    assert rc == 0, err
    assert wait_until(lambda: not any(pid_alive(x) for x in pids), 5)


def test_children_die_with_a_killed_launcher(tmp_path: Path, launch):
    run = tmp_path / "run"
    p = launch(str(dummy_profile(tmp_path)), "--run-dir", str(run))
    assert wait_until(lambda: pids_written(run), 30)
    pids = read_pids(run, ("one", "two"))
    p.kill()
    finish(p)
    children = [pids[0], pids[2]]
    # PR_SET_PDEATHSIG: the children get SIGTERM when the launcher dies.
    assert wait_until(lambda: not any(pid_alive(x) for x in children), 10)
    for x in (pids[1], pids[3]):  # grandchildren are orphaned in this case: clean them up
        if pid_alive(x):
            os.kill(x, signal.SIGKILL)


def test_a_critical_process_that_keeps_crashing_fails_the_run(tmp_path: Path, launch):
    extra = f"""
[[process]]
name = "crash"
command = ["{sys.executable}", "-c", "import sys, time; time.sleep(0.2); sys.exit(5)"]
ready = "started"
max_restarts = 2
backoff_s = 0.1
"""
    run = tmp_path / "run"
    t0 = time.monotonic()
    rc, _, err = finish(launch(str(dummy_profile(tmp_path, extra)), "--run-dir", str(run)))
    assert rc == 1
    assert time.monotonic() - t0 < 60
    assert "crash: exited with 5; restart limit 2 reached" in err
    assert (run / "logs" / "crash.log").read_text().count("=== ") == 3
    pids = read_pids(run, ("one", "two"))
    assert wait_until(lambda: not any(pid_alive(x) for x in pids), 5)


def test_bad_profile_is_exit_2(tmp_path: Path, launch):
    rc, _, err = finish(launch(str(profile(tmp_path, "[[process]]\nname = 'x'\n"))))
    assert rc == 2 and "exactly one of 'entry'" in err


def test_alive_readiness_and_summary_over_the_bus(tmp_path: Path, launch):
    port = free_port()
    code = braces(BUS_CHILD)
    prof = profile(
        tmp_path,
        f"""
[profile]
name = "fake"
[bus]
mode = "peer"
listen = ["tcp/127.0.0.1:{{port}}"]
[vars]
robot = "ddr1"
law = "sta"
trajectory = "line"
[[process]]
name = "fake-robot"
component = "fake_robot"
command = ["{sys.executable}", "-c", {code}, "{{robot}}", "tcp/127.0.0.1:{{port}}"]
produces = ["reference", "sim/truth", "gateway/sent", "vision/pose", "estimate", "cmd/wheels"]
ready = "alive"
ready_timeout_s = 30
""",
    )
    summary = tmp_path / "summary.json"
    record = tmp_path / "rec.jsonl"
    plots = tmp_path / "plots"
    rc, _out, err = finish(
        _three_seconds(
            launch, prof, port, tmp_path, summary, "--record", str(record), "--plots", str(plots)
        ),
        timeout=120,
    )
    assert rc == 0, err
    assert "fake-robot: ready" in err
    s = json.loads(summary.read_text())
    # truth = reference + (0, 0.01) at the same instants: a constant 10 mm error.
    assert s["samples"] > 10
    assert s["e_max"] == pytest.approx(0.01, abs=1e-6)
    assert s["e_rms"] == pytest.approx(0.01, abs=1e-6)
    assert s["latency_ms"]["p50"] == pytest.approx(2.0, abs=1e-6)
    assert s["law"] == "sta" and s["trajectory"] == "line" and s["restarts"] == 0
    assert s["duration"] >= 3.0
    lines = record.read_text().splitlines()
    first = json.loads(lines[0])
    assert set(first) == {"t", "key", "msg"} and first["key"].startswith("ddr/ddr1/")
    assert {"xy.png", "outputs.png", "wheels.png", "errors.png"} <= {
        p.name for p in plots.iterdir()
    }


def test_a_crash_is_restarted_and_counted_in_the_summary(tmp_path: Path, launch):
    marker = tmp_path / "crashed-once"
    code = braces(
        "import os, sys, time\n"
        f"m = {str(marker)!r}\n"
        "if not os.path.exists(m):\n"
        "    open(m, 'w').close()\n"
        "    time.sleep(0.3)\n"
        "    sys.exit(9)\n"
        "while True:\n"
        "    time.sleep(0.1)\n"
    )
    prof = profile(
        tmp_path,
        f"""
[bus]
listen = ["tcp/127.0.0.1:{{port}}"]
[vars]
robot = "ddr1"
law = "sta"
trajectory = "circle"
[[process]]
name = "flaky"
command = ["{sys.executable}", "-c", {code}]
produces = ["estimate"]
ready = "started"
backoff_s = 0.1
""",
    )
    summary = tmp_path / "s.json"
    rc, _, err = finish(_three_seconds(launch, prof, free_port(), tmp_path, summary))
    assert rc == 0, err
    assert "flaky: exited with 9; restart in 0.10 s" in err
    s = json.loads(summary.read_text())
    assert s["restarts"] == 1
    assert s["samples"] == 0 and s["e_max"] is None  # nothing tracked in this run


def test_a_taken_port_is_a_clear_start_error(tmp_path: Path, launch):
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        prof = profile(
            tmp_path,
            f"""
[bus]
listen = ["tcp/127.0.0.1:{{port}}"]
[[process]]
name = "sleeper"
command = ["{sys.executable}", "-c", "import time; time.sleep(600)"]
""",
        )
        rc, _, err = finish(
            launch(str(prof), "--port", str(port), "--run-dir", str(tmp_path / "run"))
        )
    assert rc == 1
    assert "the launcher's bus session: cannot open zenoh session" in err
    pids = [int(p) for p in re.findall(r"started pid (\d+)", err)]
    assert pids and wait_until(lambda: not any(pid_alive(p) for p in pids), 5)
