"""Formation files: a formation by name or from a TOML file, checked, as the fleet runs it.

The thin, reading side of :mod:`components.core.formation` (which is pure): the file is read
by the one TOML reader (:func:`components.settings.read_toml`) and every bad input is the one
:class:`~components.settings.ConfigError`, a line naming the file, the key and what was
expected (``hex.toml: formation.edges[3] names robot 7, which does not exist (robots 0..5)``).
"""

from __future__ import annotations

from pathlib import Path

from components.core.formation import (
    SHAPES,
    Formation,
    FormationError,
    formation_from_mapping,
    named_formation,
)
from components.settings import ConfigError, read_toml

__all__ = ["load_formation"]


def _config_error(exc: FormationError, source: str) -> ConfigError:
    where, _, key = (exc.key or "").rpartition(".")
    if not key:
        return ConfigError(exc.detail, source=source)
    return ConfigError(exc.detail, key=key, where=where, source=source)


def load_formation(spec: str, n: int, *, trajectory: str | None = None) -> Formation:
    """The formation ``spec`` for ``n`` robots: a name of :data:`SHAPES` (generated for any
    ``n``) or the path of a formation file (``*.toml``), whose counts must be ``n``.

    ``trajectory`` replaces the file's centre trajectory (the launcher's
    ``--set trajectory=...``). Raises :class:`ConfigError` naming ``spec`` and the key.
    """
    source = f"--formation {spec}" if spec in SHAPES else spec
    try:
        if spec in SHAPES:
            formation = named_formation(spec, n)
        elif spec.endswith(".toml") or Path(spec).exists():
            formation = formation_from_mapping(read_toml(spec), n)
        else:
            raise ConfigError(
                f"must be one of {list(SHAPES)} or a formation file (.toml), got {spec!r}",
                key="formation",
            )
        if trajectory is not None:
            formation = formation.with_trajectory(trajectory)
    except FormationError as exc:
        raise _config_error(exc, source) from None
    return formation
