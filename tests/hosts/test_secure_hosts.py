"""secure across three network stacks: TLS, mTLS and access control between
namespaces, with certificates made for the control host's address (deploy/gen-certs --host)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from netns import ROOT, Network, run_profile_on_hosts

from components.monitor.collect import load_recording

PROBE = Path(__file__).resolve().parent / "probe.py"
pytestmark = pytest.mark.hosts


def _certs(tmp: Path, host: str) -> Path:
    d = tmp / "certs"
    subprocess.run(
        [str(ROOT / "deploy" / "gen-certs"), str(d), "--host", host, "--port", "7447"],
        check=True,
        capture_output=True,
        timeout=120,
    )
    # A client with no certificate at all: the intruder's config without its key pair.
    text = (d / "zenoh" / "intruder.json5").read_text()
    text = re.sub(r"\s*connect_(private_key|certificate): [^\n]*", "", text)
    (d / "zenoh" / "nocert.json5").write_text(
        text.replace("enable_mtls: true", "enable_mtls: false")
    )
    return d


def test_secure_across_hosts_refuses_strangers_and_forgers_and_tracks(
    network: Network, tmp_path: Path
):
    certs = _certs(tmp_path, network.addr("control"))
    endpoint = f"tls/{network.addr('control')}:7447"
    # (host, zenoh config, seq of its forged cmd/wheels)
    probes = {
        "intruder": ("vision", "intruder.json5", 987_654),  # another CA's certificate
        "nocert": ("vision", "nocert.json5", 987_655),  # no certificate
        "camera_sim": ("emulators", "camera_sim.json5", 987_656),  # valid, another component
    }
    results: dict[str, dict] = {}

    def during() -> None:
        procs = {
            name: network.spawn(
                host,
                [sys.executable, str(PROBE), str(certs / "zenoh" / cfg), endpoint, "4", str(seq)],
                stdout=subprocess.PIPE,
                text=True,
            )
            for name, (host, cfg, seq) in probes.items()
        }
        for name, p in procs.items():
            out, _ = p.communicate(timeout=60)
            results[name] = json.loads(out.strip().splitlines()[-1])

    run = run_profile_on_hosts(network, tmp_path, "secure", duration=14, certs=certs, during=during)
    assert run.returncodes == {"control": 0, "vision": 0, "emulators": 0}, run.outputs
    print(f"\nsecure across hosts: probes {results}")
    # A host without a valid certificate cannot join: it hears nothing.
    for name in ("intruder", "nocert"):
        assert not results[name]["opened"] and results[name]["received"] == 0, results
    # A valid certificate of another component joins (it hears the robot) but cannot put
    # cmd/wheels: no forged command reached anyone, the gateway sent none.
    assert results["camera_sim"]["opened"] and results["camera_sim"]["received"] > 50, results
    assert results["camera_sim"]["puts"] > 30, results
    forged = {seq for _, _, seq in probes.values()}
    entries = load_recording(run.record)
    seen = [
        (topic, m["seq"])
        for _, topic, m in entries
        if topic in ("cmd/wheels", "gateway/sent") and m["seq"] in forged
    ]
    assert seen == []
    s = run.summary
    assert s["converged"] is True, s["reason"]
    assert s["messages"]["gateway/sent"] > 100
    assert s["e_max"] <= 0.020, s
