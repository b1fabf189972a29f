"""A router address that does not resolve or is not reachable: each launcher says so within its
readiness timeout and exits 1, and nothing it started keeps retrying; a process started by hand
says so in its log."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from proc_util import pid_alive
from support import REPO, free_port, wait_until

READY_TIMEOUT_S = 2


@pytest.fixture
def profile(tmp_path: Path) -> Path:
    """``multihost`` with a short readiness timeout on each host group's first process."""
    text = (REPO / "deploy" / "profiles" / "multihost.toml").read_text()
    for first in ("router", "vision-bridge"):
        line = f'role = "{first}"\n'
        assert line in text
        text = text.replace(line, f"{line}ready_timeout_s = {READY_TIMEOUT_S}\n", 1)
    path = tmp_path / "multihost.toml"
    path.write_text(text)
    return path


def _launch(profile: Path, tmp_path: Path, group: str, *sets: str) -> tuple[int, str, float]:
    argv = [str(REPO / "deploy" / "launch"), str(profile), "--host-group", group]
    for s in sets:
        argv += ["--set", s]
    t0 = time.monotonic()
    p = subprocess.run(
        [*argv, "--duration", "5", "--run-dir", str(tmp_path / group)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    return p.returncode, p.stderr, time.monotonic() - t0


def test_a_router_host_that_does_not_resolve_is_refused_at_once(profile, tmp_path):
    rc, err, took = _launch(profile, tmp_path, "vision", "router=tcp/no-such-host.invalid:7447")
    assert rc == 1, err
    assert (
        "router tcp/no-such-host.invalid:7447: host 'no-such-host.invalid' does not resolve" in err
    )
    assert "started pid" not in err  # nothing was started
    assert took < READY_TIMEOUT_S + 10


def test_a_router_nobody_serves_fails_within_the_readiness_timeout(profile, tmp_path):
    dead = f"tcp/127.0.0.1:{free_port()}"
    rc, err, took = _launch(profile, tmp_path, "vision", f"router={dead}")
    assert rc == 1, err
    assert f"router {dead} not reachable after {READY_TIMEOUT_S} s" in err
    assert "Connection refused" in err and "started pid" not in err
    assert READY_TIMEOUT_S <= took < READY_TIMEOUT_S + 10


def test_the_control_group_says_its_router_is_not_reachable_and_stops_it(profile, tmp_path):
    """The router listens on one port, the clients are told another: the router's readiness
    fails, the launcher exits 1 and the router it started is gone."""
    dead, listen = f"tcp/127.0.0.1:{free_port()}", f"tcp/127.0.0.1:{free_port()}"
    rc, err, _ = _launch(profile, tmp_path, "control", f"router={dead}", f"router_listen={listen}")
    assert rc == 1, err
    assert f"router: not ready after {READY_TIMEOUT_S}" in err
    assert f"nothing accepts connections at {dead}" in err
    pids = [int(x) for x in re.findall(r"started pid (\d+)", err)]
    assert len(pids) == 1  # the router only: the clients were never started
    assert wait_until(lambda: not any(pid_alive(p) for p in pids), 10)


def test_a_client_started_by_hand_says_it_cannot_reach_its_router(tmp_path):
    dead = f"tcp/127.0.0.1:{free_port()}"
    log = tmp_path / "gateway.log"
    argv = [sys.executable, "-m", "components.gateway.main", "--zenoh-mode", "client"]
    with log.open("w") as out:
        p = subprocess.Popen(
            [*argv, "--connect", dead],
            stdout=out,
            stderr=subprocess.STDOUT,
        )
    try:
        assert wait_until(lambda: "not reachable yet" in log.read_text(), 20)
        assert (
            f"router ['{dead}'] not reachable yet (nothing accepts connections" in log.read_text()
        )
        p.send_signal(signal.SIGTERM)  # while it waits: it stops at once
        assert p.wait(timeout=5) != 0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


def test_a_fleet_machine_whose_peer_is_not_up_names_the_variable_to_set(tmp_path):
    # the fleet's second machine (group b) joins the arena machine's peer at bus_connect; with
    # nobody listening there it says which peer and which variable, within the timeout
    text = (REPO / "deploy" / "profiles" / "fleet.toml").read_text()
    line = 'role = "gateway"\n'
    assert line in text
    path = tmp_path / "fleet.toml"
    path.write_text(text.replace(line, f"{line}ready_timeout_s = {READY_TIMEOUT_S}\n", 1))
    dead = f"tcp/127.0.0.1:{free_port()}"
    rc, err, took = _launch(
        path, tmp_path, "b", "robots=2", "bus_listen=", f"bus_connect={dead}", f"endpoint={dead}"
    )
    assert rc == 1, err
    assert f"peer {dead} not reachable after {READY_TIMEOUT_S} s" in err
    assert "--set bus_connect=tcp/<host>:<port> its address?" in err
    assert "started pid" not in err
    assert took < READY_TIMEOUT_S + 10
