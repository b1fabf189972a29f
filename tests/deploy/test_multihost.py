"""multihost: a Python router and client sessions; one launcher per host group, on loopback."""

from __future__ import annotations

import json
import re
import signal
import subprocess
from pathlib import Path

from proc_util import pid_alive
from support import launch_argv, truth_hz, wait_until


def test_three_host_groups_meet_through_the_router(tmp_path: Path):
    common = launch_argv("multihost")  # the same free ports for every host group
    summary = tmp_path / "summary.json"

    def launch(group: str, *extra: str) -> subprocess.Popen:
        return subprocess.Popen(
            [*common, "--host-group", group, "--run-dir", str(tmp_path / group), *extra],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )

    control = launch("control", "--duration", "12", "--summary", str(summary))
    others: list[subprocess.Popen] = []
    outputs: dict[str, str] = {}
    try:
        log = tmp_path / "control" / "logs" / "launcher.log"
        assert wait_until(lambda: log.exists() and "router: ready" in log.read_text(), 60)
        others = [launch("vision"), launch("emulators")]
        _, outputs["control"] = control.communicate(timeout=120)
        assert control.returncode == 0, outputs["control"]
    finally:
        for p in [control, *others]:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for name, p in zip(("vision", "emulators"), others, strict=True):
            _, outputs[name] = p.communicate(timeout=60)
            assert p.returncode == 0, outputs[name]
    pids = [int(x) for err in outputs.values() for x in re.findall(r"started pid (\d+)", err)]
    assert len(pids) == 7
    assert wait_until(lambda: not any(pid_alive(p) for p in pids), 10)
    s = json.loads(summary.read_text())
    # truth for 2 s or more (the emulators join after the router is up), the loop for 3 s
    assert s["messages"]["sim/truth"] > 2 * truth_hz() and s["messages"]["gateway/sent"] > 100
    assert s["frames"]["received"] > 100  # from the bridge's status, through the router
    # The same tuning as sim (deploy/config/emulated.toml): STA on the circle within 20 mm.
    assert s["converged"] is True, s["reason"]
    assert s["e_max"] is not None and s["e_max"] <= 0.020, s
