"""A run whose loop never closed fails loudly, on the simulated clock.

The ``sim`` profile judges convergence (``converge_bound_m = 0.2``): the summary's
``converged`` and ``reason`` (:func:`components.monitor.summary.convergence`), and the
launcher's exit status 1 when it did not converge, with the summary still written.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

from support import REPO


def run(tmp_path: Path, *args: str) -> tuple[int, str, dict]:
    summary = tmp_path / "summary.json"
    p = subprocess.run(
        [
            sys.executable, "-m", "deploy.launcher", "sim", "--clock", "sim", "--duration", "10",
            "--summary", str(summary), "--run-dir", str(tmp_path / "run"), *args,
        ],
        cwd=REPO, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    return p.returncode, p.stderr, json.loads(summary.read_text())


def unused_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_sta_converges_and_exits_0(tmp_path: Path):
    rc, err, s = run(tmp_path, "--law", "sta")
    assert rc == 0, err
    assert s["converged"] is True and s["reason"].startswith("loop closed: ")
    assert "the robot moved" in s["reason"] and "<= bound 0.20 m" in s["reason"]


def test_twa_diverges_and_exits_1_with_the_summary_written(tmp_path: Path):
    # without its tuning file (no motor compensation, the laws' offline gains) TWA's volts stay
    # below the motors' breakaway and the robot never moves (what the tuning files fix)
    rc, err, s = run(tmp_path, "--law", "twa", "--set", "controller_config=")
    assert rc == 1
    assert s["converged"] is False and s["e_max"] > 0.2
    assert (
        f"tracking diverged: e_max {s['e_max']:.2f} m over the second half > bound 0.20 m"
        in (s["reason"])
    )
    assert f"the loop never closed: {s['reason']}" in err


def test_a_gateway_sending_where_nobody_listens_names_the_espinos_silent_port(tmp_path: Path):
    # the simulated network drops datagrams to an address nobody bound
    port = unused_udp_port()
    rc, err, s = run(tmp_path, "--set", f"gateway_dest_port={port}")
    assert rc == 1
    assert s["converged"] is False
    # the first silent link, named from the components' own counters
    silent = f"the ESPino heard no wheel packet on udp 8888: the gateway sends to 127.0.0.1:{port}"
    assert s["reason"].startswith(silent), s["reason"]
    assert s["links"]["wheels"]["sent"] > 0 and s["links"]["wheels"]["received"] == 0
    assert silent in err
