"""Shared fixtures; helpers live in ``support.py``."""

from __future__ import annotations

import pytest
from support import free_port


@pytest.fixture
def zenoh_port() -> int:
    """A free TCP port for a test's zenoh endpoint."""
    return free_port()
