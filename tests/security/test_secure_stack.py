"""The whole emulated stack under the secure profile: the loop runs through the TLS router, and
a component with a valid certificate of another identity cannot drive the robot."""

from __future__ import annotations

import subprocess
import time

import msgpack
import pytest
from support import REPO, free_port, launch_argv, stop, velocity_command, wait_until

from components import bus

COMPONENTS = ("gateway", "estimator", "controller", "vision_bridge", "firmware_sim", "camera_sim")

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]


def test_secure_stack_runs_and_ignores_a_wrong_identity(certs, tmp_path):
    d, _ = certs
    port = free_port()
    ep = f"tls/localhost:{port}"
    log = open(tmp_path / "launch.log", "w")  # noqa: SIM115 - closed below
    launch = subprocess.Popen(
        launch_argv("secure", "--run-dir", str(tmp_path), f"--set=certs={d}", port=port),
        cwd=REPO,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    sent: list[dict] = []

    def on_sent(_key: str, payload: bytes, _t: int) -> None:
        sent.append(msgpack.unpackb(payload, raw=False))

    try:
        opts = bus.BusOptions(
            mode="client", connect=(ep,), zenoh_config=str(d / "zenoh" / "monitor.json5")
        )
        with bus.open_node("monitor", opts) as mon:
            mon.subscribe_raw("ddr/ddr1/gateway/sent", on_sent)
            assert bus.wait_alive(mon, COMPONENTS, timeout=90.0), mon.alive()
            # The loop runs: the controller's commands reach the gateway through the router.
            assert wait_until(lambda: any(not m["stopped"] for m in sent), timeout=60.0)
            attacker = bus.BusOptions(
                mode="client", connect=(ep,), zenoh_config=str(d / "zenoh" / "camera_sim.json5")
            )
            with bus.open_node("camera_sim", attacker) as cam:
                pub = cam.publisher(bus.CMD_WHEELS)
                end = time.monotonic() + 2.0
                while time.monotonic() < end:
                    pub.put(velocity_command(987_654, -5.0))
                    time.sleep(0.05)
            time.sleep(0.5)
            status = bus.query_status(mon, "gateway", timeout=3.0)
    finally:
        stop(launch, timeout=30)
        log.close()
    moving = [m for m in sent if not m["stopped"]]
    forged = [m for m in sent if m["seq"] == 987_654]
    print(
        f"\nsecure stack: {len(moving)} commanded packets from the controller, "
        f"{len(forged)} from the attacker; gateway counters "
        f"{status and status['counters']}"
    )
    assert moving
    assert forged == []
    assert launch.returncode == 0, (tmp_path / "launch.log").read_text()[-3000:]
