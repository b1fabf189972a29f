"""Fixtures of the security tests: certificates from deploy/gen-certs and a secure router."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
import zenoh
from support import REPO, free_port

GEN_CERTS = REPO / "deploy" / "gen-certs"


@pytest.fixture(scope="session")
def certs(tmp_path_factory) -> tuple[Path, int]:
    """Certificates and rendered zenoh configs for a free port: (directory, port)."""
    d = tmp_path_factory.mktemp("certs")
    port = free_port()
    subprocess.run(
        [str(GEN_CERTS), str(d), "--port", str(port)], check=True, capture_output=True, timeout=120
    )
    return d, port


@pytest.fixture(scope="session")
def router(certs):
    """The secure router (TLS, mTLS, access control) from the rendered router.json5."""
    d, _ = certs
    session = zenoh.open(zenoh.Config.from_file(str(d / "zenoh" / "router.json5")))
    yield session
    session.close()
