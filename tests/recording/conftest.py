"""Fixtures of the recording tests."""

from __future__ import annotations

import signal

import pytest


@pytest.fixture(autouse=True)
def keep_signal_handlers():
    """replay.main installs SIGINT/SIGTERM handlers: give pytest its own back."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    yield
    for s, h in saved.items():
        signal.signal(s, h)
