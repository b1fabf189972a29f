"""Fixtures for the firmware_sim tests (loopback only, free ports); helpers in tests/support."""

from __future__ import annotations

import socket

import pytest
from support import free_port


@pytest.fixture
def udp_port() -> int:
    return free_port(socket.SOCK_DGRAM)


@pytest.fixture
def tcp_port() -> int:
    return free_port(socket.SOCK_STREAM)
