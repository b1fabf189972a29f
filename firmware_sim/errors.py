"""Typed errors of the emulated hardware (a bad parameter is the stack's one
:class:`~components.settings.ConfigError`)."""

from __future__ import annotations


class I2CError(RuntimeError):
    """Misuse of the emulated I2C bus (e.g. a read of zero bytes), not a NACK (those are codes)."""
