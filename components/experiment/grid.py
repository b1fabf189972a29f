"""The grids of ``ddr-experiment tune`` and the points of ``disturbance --point``: which keys a
law's ``[controller]`` table may set, how ``KEY=a:b:n[:log],...`` is read, and the table of one
point (one module, so that both commands read a point alike)."""

from __future__ import annotations

import math
from dataclasses import fields

import numpy as np

from components import contract
from components.core.laws import make_law
from components.experiment.robot import UsageError

__all__ = ["TABLE_KEYS", "grid_keys", "parse_grid", "point_table"]


#: Grid keys of the ``[controller]`` table itself; the others are ``[controller.gains]``.
TABLE_KEYS = ("L", "predict_ms", "emf", "coulomb_v")


def grid_keys(law: str, setup: str = "ddr-smc") -> list[str]:
    """The keys a grid of ``law`` may set in ``setup`` (the thesis's loop has no prediction
    and no motor compensation)."""
    keys = [f.name for f in fields(type(make_law(law).gains))] + ["L"]
    if setup == "thesis":
        return keys
    if contract.LAWS[law].command == "velocity":
        keys.append("predict_ms")
    else:
        keys += ["emf", "coulomb_v"]
    return keys


def _values(key: str, text: str) -> list[float]:
    parts = text.split(":")
    bad = UsageError(f"grid {key}={text!r}: expected a:b:n, a:b:n:log or a number")
    if len(parts) not in (1, 3, 4) or (len(parts) == 4 and parts[3] != "log"):
        raise bad
    try:
        if len(parts) == 1:
            return [float(parts[0])]
        a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise bad from None
    if n < 1:
        raise UsageError(f"grid {key}={text}: n = {n} gives no point")
    if n == 1:
        return [a]
    if len(parts) == 4:
        if a <= 0 or b <= 0:
            raise UsageError(f"grid {key}={text}: a log grid needs a, b > 0")
        return [float(v) for v in np.geomspace(a, b, n)]
    return [float(v) for v in np.linspace(a, b, n)]


def parse_grid(text: str, law: str, setup: str = "ddr-smc") -> dict[str, list[float]]:
    """``k1=a:b:n,k2=...`` -> values per key; UsageError (one line) for a bad or empty grid."""
    valid = grid_keys(law, setup)
    grid: dict[str, list[float]] = {}
    for item in (s.strip() for s in text.split(",")):
        if not item:
            continue
        key, sep, spec = item.partition("=")
        key = key.strip()
        if not sep:
            raise UsageError(f"grid item {item!r}: expected KEY=a:b:n")
        if key not in valid:
            raise UsageError(
                f"unknown grid key {key!r} for {law} ({setup}); valid: {','.join(valid)}"
            )
        values = [round(v, 6) for v in _values(key, spec.strip())]
        if any(not math.isfinite(v) or v < 0 for v in values):
            raise UsageError(f"grid {item!r}: values must be finite and >= 0")
        grid[key] = values
    if not grid:
        raise UsageError(f"empty grid {text!r}; keys for {law}: {','.join(valid)}")
    return grid


def point_table(point: dict[str, float]) -> dict:
    """The ``[controller]`` table of a grid point (``L``, ``predict_ms`` and the gains)."""
    table: dict = {k: point[k] for k in TABLE_KEYS if k in point}
    gains = {k: v for k, v in point.items() if k not in TABLE_KEYS}
    if gains:
        table["gains"] = gains
    return table
