"""A wall-clock recording whose writer is SIGKILLed: the launcher's ``--record`` and a
``ddr-monitor --record`` beside it, both killed about 20 s in. Each file replays up to its last
whole chunk (exit 0, every recorded message published, at most ~1 s lost), ``--recover``
writes a copy the ``mcap`` seeking reader opens, and the monitor plots it."""

from __future__ import annotations

import contextlib
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import SeekingReader
from proc_util import pid_alive
from support import REPO, free_port, truth_hz, wait_until

from components.recording.mcap_file import read_contents

KILL_AFTER_S = 20.0


def _kill(pid: int) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.kill(pid, signal.SIGKILL)


@pytest.mark.slow
def test_sigkilled_recorders_leave_files_that_replay_and_recover(tmp_path: Path):
    port, tuio, espino = free_port(), free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_DGRAM)
    launched, monitored = tmp_path / "launch.mcap", tmp_path / "monitor.mcap"
    err_path = tmp_path / "launch.err"
    launcher_cmd = [
        str(REPO / "deploy" / "launch"), "sim", "--port", str(port),
        "--set", f"tuio_port={tuio}", "--set", f"espino_port={espino}",
        "--duration", "120", "--run-dir", str(tmp_path / "run"), "--record", str(launched),
    ]  # fmt: skip
    monitor_cmd = [
        sys.executable, "-m", "components.monitor.main", "--connect", f"tcp/127.0.0.1:{port}",
        "--record", str(monitored), "--quiet",
    ]  # fmt: skip
    children: list[int] = []
    with open(err_path, "w") as err:
        launcher = subprocess.Popen(launcher_cmd, stdout=subprocess.DEVNULL, stderr=err, cwd=REPO)
    monitor = None
    try:
        assert wait_until(lambda: "processes ready" in err_path.read_text(), 90, 0.2), (
            err_path.read_text()
        )
        monitor = subprocess.Popen(monitor_cmd, stdout=subprocess.DEVNULL, cwd=REPO)
        assert wait_until(lambda: monitored.exists() and monitored.stat().st_size > 20_000, 30)
        time.sleep(KILL_AFTER_S)  # the scenario: a recording about 20 s long, then the kill
        children = [int(p) for p in re.findall(r"started pid (\d+)", err_path.read_text())]
        t_kill = time.time_ns()
        _kill(launcher.pid)
        _kill(monitor.pid)
    finally:
        for p in (launcher, monitor):
            if p is not None:
                _kill(p.pid)
                p.wait(timeout=10)
        children += [int(p) for p in re.findall(r"started pid (\d+)", err_path.read_text())]
        for pid in set(children):  # the launcher's processes outlive it: end them by pid
            _kill(pid)
        assert wait_until(lambda: not any(pid_alive(p) for p in children), 10)
    assert len(set(children)) == 6

    for path in (launched, monitored):
        c = read_contents(path)
        assert c.unfinished, path
        # every message up to at least 1.5 s before the kill is in the whole chunks
        lost_s = (t_kill - c.end_ns) / 1e9
        print(
            f"\n{path.name}: {sum(c.counts.values())} messages recovered; the last "
            f"{lost_s:.2f} s before the kill lost"
        )
        assert lost_s <= 1.5, path
        topics = sum(n for cid, n in c.counts.items() if cid in c.topics)
        rp = subprocess.run(
            [sys.executable, "-m", "components.recording.replay", str(path), "--rate", "max",
             "--listen", f"tcp/127.0.0.1:{free_port()}", "--wait", "0"],
            capture_output=True, text=True, timeout=120, cwd=REPO,
        )  # fmt: skip
        assert rp.returncode == 0, rp.stderr
        assert rp.stderr.count("unfinished recording") == 1 and "Traceback" not in rp.stderr
        assert f"published {topics} messages" in rp.stdout, (rp.stdout, topics)
        assert topics > 20 * truth_hz()  # more than 20 s of sim/truth alone

        fixed = tmp_path / f"fixed-{path.name}"
        rc = subprocess.run(
            [sys.executable, "-m", "components.recording.replay", "--recover", str(path),
             str(fixed)],
            capture_output=True, text=True, timeout=120, cwd=REPO,
        )  # fmt: skip
        assert rc.returncode == 0, rc.stderr
        with open(fixed, "rb") as f:
            summary = SeekingReader(f, validate_crcs=True).get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == sum(c.counts.values())

        plots = subprocess.run(
            [sys.executable, "-m", "components.monitor.main", "--plots",
             str(tmp_path / f"plots-{path.stem}"), "--from", str(path)],
            capture_output=True, text=True, timeout=300, cwd=REPO,
        )  # fmt: skip
        assert plots.returncode == 0 and "xy.png" in plots.stdout, plots.stderr
        assert plots.stderr.count("unfinished recording") == 1
