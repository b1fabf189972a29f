"""The namespace harness's fixtures: ``network`` (three hosts) and ``fleet_network`` (the
fleet's two), each removed after the test."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

_HERE = str(Path(__file__).resolve().parent)
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)

from netns import FLEET_GROUPS, GROUPS, Network, skip_reason  # noqa: E402


def _hosts(groups):
    """A network of ``groups`` on a bridge (skipped where namespaces cannot be made), removed
    afterwards."""
    reason = skip_reason()
    if reason is not None:
        pytest.skip(reason)
    net = Network(groups)
    try:
        yield net
    finally:
        net.close()


@pytest.fixture
def network():
    """Three hosts (control, vision, emulators) on a bridge; everything removed afterwards."""
    yield from _hosts(GROUPS)


@pytest.fixture
def fleet_network():
    """The fleet's two hosts (a: the arena, b) on a bridge; everything removed afterwards."""
    yield from _hosts(FLEET_GROUPS)
