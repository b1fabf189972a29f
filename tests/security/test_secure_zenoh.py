"""The secure profile's zenoh layer: TLS with mutual authentication and access control.

A router is opened from the config rendered by ``deploy/gen-certs`` on a free loopback port;
clients are real zenoh sessions with the rendered per-component configs. Allowed and refused
cases are both shown, and every refused case has a positive control in the same window (so a
"nothing arrived" is not just a slow link).
"""

from __future__ import annotations

import json
import os
import subprocess
import time

import pytest
import zenoh
from support import REPO, wait_until

from components import bus

GEN_CERTS = REPO / "deploy" / "gen-certs"
WHEELS = "ddr/ddr1/cmd/wheels"
PROBES = "ddr/ddr1/*/probe"
COMPONENTS = (
    "controller",
    "gateway",
    "vision_bridge",
    "estimator",
    "monitor",
    "firmware_sim",
    "camera_sim",
    "launcher",
)


def _config(certs, name: str, **over: object) -> zenoh.Config:
    d, _ = certs
    cfg = zenoh.Config.from_file(str(d / "zenoh" / f"{name}.json5"))
    # Fail fast instead of retrying forever, so a refused client shows as an error.
    cfg.insert_json5("connect/timeout_ms", "1500")
    cfg.insert_json5("connect/exit_on_failure", "true")
    for path, value in over.items():
        cfg.insert_json5(path.replace(".", "/"), json.dumps(value))
    return cfg


class Client:
    """A zenoh client session with channel subscribers (no callback threads)."""

    def __init__(self, cfg: zenoh.Config) -> None:
        self.session = zenoh.open(cfg)
        self.subs: dict[str, zenoh.Subscriber] = {}
        self.got: dict[str, list[bytes]] = {}

    def subscribe(self, keyexpr: str) -> None:
        self.subs[keyexpr] = self.session.declare_subscriber(keyexpr)
        self.got[keyexpr] = []

    def drain(self) -> dict[str, list[bytes]]:
        for k, sub in self.subs.items():
            while (s := sub.try_recv()) is not None:
                self.got[k].append(s.payload.to_bytes())
        return self.got

    def close(self) -> None:
        self.session.close()


@pytest.fixture
def gateway(certs, router):
    g = Client(_config(certs, "gateway"))
    g.subscribe(WHEELS)
    g.subscribe(PROBES)
    yield g
    g.close()


def _put_for(session: zenoh.Session, puts: list[tuple[str, bytes]], seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        for k, v in puts:
            session.put(k, v)
        time.sleep(0.05)


def test_gen_certs_chain_names_and_file_modes(certs):
    d, port = certs
    for name in ("router", *COMPONENTS):
        r = subprocess.run(
            ["openssl", "verify", "-CAfile", str(d / "ca.pem"), str(d / f"{name}.pem")],
            capture_output=True,
            text=True,
        )
        assert r.returncode == 0, r.stdout + r.stderr
        subject = subprocess.run(
            ["openssl", "x509", "-in", str(d / f"{name}.pem"), "-noout", "-subject"],
            capture_output=True,
            text=True,
        ).stdout
        assert f"CN = {name}" in subject
        assert (os.stat(d / f"{name}.key").st_mode & 0o077) == 0  # keys are private
    san = subprocess.run(
        ["openssl", "x509", "-in", str(d / "router.pem"), "-noout", "-ext", "subjectAltName"],
        capture_output=True,
        text=True,
    ).stdout
    assert "DNS:localhost" in san and "IP Address:127.0.0.1" in san
    r = subprocess.run(
        ["openssl", "verify", "-CAfile", str(d / "ca.pem"), str(d / "intruder.pem")],
        capture_output=True,
        text=True,
    )
    assert r.returncode != 0  # the intruder's certificate is not from our CA
    assert f"tls/localhost:{port}" in (d / "zenoh" / "router.json5").read_text()
    assert "@" + "CERTS@" not in (d / "zenoh" / "controller.json5").read_text()


def test_default_cert_dir_is_git_ignored():
    r = subprocess.run(["git", "check-ignore", "-q", "deploy/certs/controller.key"], cwd=REPO)
    assert r.returncode == 0


def test_gen_certs_rejects_a_bad_port(tmp_path):
    r = subprocess.run(
        [str(GEN_CERTS), str(tmp_path), "--port", "99999"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2 and "bad port" in r.stderr


def test_controller_certificate_drives_the_gateway(certs, gateway):
    ctl = Client(_config(certs, "controller"))
    try:
        ok = wait_until(
            lambda: (ctl.session.put(WHEELS, b"go"), gateway.drain()[WHEELS])[1],
            timeout=10.0,
            interval=0.1,
        )
    finally:
        ctl.close()
    print(f"\nallowed: controller -> cmd/wheels delivered {len(gateway.got[WHEELS])} times")
    assert ok
    assert set(gateway.got[WHEELS]) == {b"go"}


@pytest.mark.parametrize("identity", ["camera_sim", "monitor", "estimator", "gateway"])
def test_valid_certificate_of_another_identity_cannot_put_wheels(certs, gateway, identity):
    other = Client(_config(certs, identity))
    own = f"ddr/ddr1/{identity}/probe"
    try:
        # Positive control: the same session's own key arrives (it is connected and allowed).
        assert wait_until(
            lambda: (other.session.put(own, b"mine"), gateway.drain()[PROBES])[1],
            timeout=10.0,
            interval=0.1,
        )
        _put_for(other.session, [(WHEELS, b"evil"), (own, b"x")], seconds=1.5)
        time.sleep(0.3)
    finally:
        other.close()
    got = gateway.drain()
    print(
        f"\nrefused: {identity} -> cmd/wheels delivered {len(got[WHEELS])} times, "
        f"own key {len(got[PROBES])} times"
    )
    assert got[WHEELS] == []
    assert len(got[PROBES]) >= 10


def test_intruder_ca_certificate_is_refused(certs, router, gateway):
    # The intruder's certificate says CN=controller but is signed by another CA.
    with pytest.raises(zenoh.ZError):
        Client(_config(certs, "intruder"))
    assert gateway.drain()[WHEELS] == []


def test_client_without_certificate_is_refused(certs, router):
    d, port = certs
    cfg = zenoh.Config()  # trusts our CA, has no key or certificate of its own
    for path, value in {
        "mode": "client",
        "connect/endpoints": [f"tls/localhost:{port}"],
        "connect/timeout_ms": 3000,
        "connect/exit_on_failure": True,
        "scouting/multicast/enabled": False,
        "transport/link/tls/root_ca_certificate": str(d / "ca.pem"),
    }.items():
        cfg.insert_json5(path, json.dumps(value))
    with pytest.raises(zenoh.ZError):
        Client(cfg)


def test_client_that_forgets_enable_mtls_is_refused(certs, router):
    cfg = _config(certs, "controller")
    cfg.insert_json5("transport/link/tls/enable_mtls", "false")  # has a key, does not send it
    with pytest.raises(zenoh.ZError):
        Client(cfg)


def test_plain_tcp_to_the_tls_port_fails(certs, router):
    _, port = certs
    cfg = _config(certs, "controller")
    cfg.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    with pytest.raises(zenoh.ZError):
        Client(cfg)


def test_client_that_does_not_know_the_ca_is_refused(certs, router):
    d, _ = certs
    cfg = _config(certs, "controller")
    cfg.insert_json5(
        "transport/link/tls/root_ca_certificate", json.dumps(str(d / "intruder-ca.pem"))
    )
    with pytest.raises(zenoh.ZError):
        Client(cfg)


def test_controller_cannot_forge_the_truth(certs, router):
    mon = Client(_config(certs, "monitor"))
    mon.subscribe("ddr/ddr1/sim/truth")
    mon.subscribe("ddr/ddr1/reference")
    ctl = Client(_config(certs, "controller"))
    try:
        assert wait_until(
            lambda: (
                ctl.session.put("ddr/ddr1/reference", b"ref"),
                mon.drain()["ddr/ddr1/reference"],
            )[1],
            timeout=10.0,
            interval=0.1,
        )
        _put_for(ctl.session, [("ddr/ddr1/sim/truth", b"fake")], seconds=1.0)
        time.sleep(0.3)
        forged = mon.drain()["ddr/ddr1/sim/truth"]
    finally:
        ctl.close()
        mon.close()
    assert forged == []


def _node(certs, component: str) -> bus.Node:
    d, _ = certs
    opts = bus.BusOptions(mode="client", zenoh_config=str(d / "zenoh" / f"{component}.json5"))
    return bus.open_node(component, opts, {"secure": True})


def _wheel_msg(seq: int) -> dict:
    return dict(
        seq=seq,
        t_capture=time.time_ns(),
        t=time.time_ns(),
        kind="velocity",
        right=1.0,
        left=1.0,
        law="sta",
        e1=[0.0, 0.0],
        e2=None,
    )


def test_bus_nodes_work_through_the_access_control(certs, router):
    """The real bus seam: liveliness, status queries and cmd/wheels from the controller only."""
    with (
        _node(certs, "gateway") as gw,
        _node(certs, "controller") as ctl,
        _node(certs, "camera_sim") as cam,
        _node(certs, "monitor") as mon,
    ):
        inbox = gw.inbox(bus.CMD_WHEELS)
        assert bus.wait_alive(mon, ["gateway", "controller", "camera_sim"], timeout=10.0)
        status = bus.query_status(mon, "gateway", timeout=3.0)
        assert status is not None and status["component"] == "gateway"
        pub_cam = cam.publisher(bus.CMD_WHEELS)
        for i in range(10):
            pub_cam.put(_wheel_msg(1000 + i))
            time.sleep(0.05)
        pub = ctl.publisher(bus.CMD_WHEELS)
        seq = iter(range(1, 10_000))
        assert wait_until(
            lambda: (pub.put(_wheel_msg(next(seq))), not inbox.empty())[1],
            timeout=10.0,
            interval=0.1,
        )
        time.sleep(0.3)
        seqs = []
        while not inbox.empty():
            seqs.append(inbox.get_nowait()[1]["seq"])
    print(f"\nbus: gateway got seqs {seqs[:5]}..., none from camera_sim")
    assert seqs and all(s < 1000 for s in seqs)
