"""Typed errors of the emulated hardware."""

from __future__ import annotations


class ConfigError(ValueError):
    """A parameter, config-file key or command-line value is invalid; the message names it."""


class I2CError(RuntimeError):
    """Misuse of the emulated I2C bus (e.g. a read of zero bytes), not a NACK (those are codes)."""
