"""Clocks that disagree: the ``sim`` profile on the wall clock with one host's wall clock moved by
libfaketime (+3 s or -3 s), first the controller's process, then the camera's and the bridge's.
No command is rejected as stale, the loop converges, and the summary finds the moved clock's
offset and reports the latency as on one clock.

Wall-clock runs of about 30 s each, marker ``skew``, left out of ``make test``: run with
``make test-skew``. libfaketime is the Debian package ``faketime``; it is installed when
missing, and the tests skip with the reason when it cannot be.
"""

from __future__ import annotations

import glob
import json
import shutil
import socket
import subprocess
from pathlib import Path

import pytest
from support import REPO, free_port

pytestmark = [
    pytest.mark.skew,
    pytest.mark.timeout(600),
]


def _libfaketime() -> str:
    """libfaketime (the single-threaded build: its multi-threaded one costs 5 us a clock read
    and stalled the processes more)."""
    found = glob.glob("/usr/lib/*/faketime/libfaketime.so.1")
    if not found and shutil.which("apt-get"):
        subprocess.run(
            ["apt-get", "install", "-y", "faketime"], capture_output=True, timeout=300, check=False
        )
        found = glob.glob("/usr/lib/*/faketime/libfaketime.so.1")
    if not found:
        pytest.skip("libfaketime not available (apt-get install -y faketime failed)")
    return found[0]


def _skewed_profile(tmp_path: Path, processes: tuple[str, ...], offset: str) -> Path:
    """``sim`` with ``processes`` run under libfaketime: their wall clock moved by ``offset``,
    their monotonic clock left alone (as on another host)."""
    lib = _libfaketime()
    env = (
        f'env = {{ LD_PRELOAD = "{lib}", FAKETIME = "{offset}", '
        'FAKETIME_DONT_FAKE_MONOTONIC = "1", FAKETIME_FORCE_MONOTONIC_FIX = "1" }\n'
    )
    text = (REPO / "deploy" / "profiles" / "sim.toml").read_text()
    for name in processes:
        line = f'role = "{name}"\n'
        assert line in text, name
        text = text.replace(line, line + env, 1)
    path = tmp_path / "sim-skewed.toml"
    path.write_text(text)
    return path


#: (processes under libfaketime, offset, whose clock offset the summary must find).
CASES = [
    (("controller",), "+3s", "controller"),
    (("controller",), "-3s", "controller"),
    (("camera-sim", "vision-bridge"), "+3s", "vision_bridge"),
    (("camera-sim", "vision-bridge"), "-3s", "vision_bridge"),
]
#: The bound on e_max: the profile's convergence bound, not the 20 mm of one clock, because
#: libfaketime itself stalls the processes it is loaded into (our inference: through the timed
#: waits and polls it intercepts, e.g. zenoh's blocking puts), so under load the controller
#: stops on "no fresh estimate" and the camera misses frames. Measured (20 s runs): at load 2,
#: e_max 3.3-4.4 mm in all four cases (one clock, `make run` then: 3.5 mm); at load 4-9 on 2
#: cores, 6-41 such stops and e_max 4-110 mm with libfaketime, 0 stops and 3.2 mm without it.
BOUND_M = 0.2


@pytest.mark.parametrize(("processes", "offset", "clock"), CASES)
def test_the_loop_tracks_with_one_hosts_clock_moved(tmp_path, processes, offset, clock):
    profile = _skewed_profile(tmp_path, processes, offset)
    summary = tmp_path / "summary.json"
    run_dir = tmp_path / "run"
    ports = (
        f"tuio_port={free_port(socket.SOCK_DGRAM)}",
        f"espino_port={free_port(socket.SOCK_DGRAM)}",
    )
    argv = [str(REPO / "deploy" / "launch"), str(profile), "--port", str(free_port())]
    for setting in ports:
        argv += ["--set", setting]
    p = subprocess.run(
        [*argv, "--duration", "20", "--summary", str(summary), "--run-dir", str(run_dir)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr[-3000:]
    s = json.loads(summary.read_text())
    print(
        f"\n{'+'.join(processes)} {offset}: e_rms {s['e_rms'] * 1e3:.2f} mm, "
        f"e_max {s['e_max'] * 1e3:.2f} mm, latency {s['latency_ms']}, clocks {s['clocks']}"
    )
    # the skewed clock was seen and every stamp moved onto the collector's clock
    skew_ms = float(offset[:-1]) * 1000
    assert s["clocks"]["agree"] is False and s["clocks"]["aligned"] is True
    assert s["clocks"]["offsets_ms"][clock] == pytest.approx(-skew_ms, abs=30)
    # the loop closed and tracked (BOUND_M: what libfaketime's own stalls leave of one clock)
    assert s["converged"] is True, s["reason"]
    assert s["e_max"] < BOUND_M
    # the latency is a measurement again: capture -> wheel datagram, 30 ms of it the camera's
    assert 25 < s["latency_ms"]["p50"] < 80, s["latency_ms"]
    # no command rejected as stale by the gateway, none judged against another host's clock
    gateway_log = (run_dir / "logs" / "gateway.log").read_text()
    assert "rejected input (stale" not in gateway_log
