"""Runs of the ``sim`` profile with emulated hardware the controller's model does not know.

:func:`firmware_toml` writes the emulated robot's parameters (``firmware_sim.config``) as the
TOML file that ``ddr-firmware-sim --config`` reads; :func:`with_args` appends arguments to one
process of a resolved profile (argparse keeps the last value, so they override the profile's).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["firmware_toml", "quiet", "with_args"]


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        if not math.isfinite(v):
            raise ValueError(f"not a finite number: {v!r}")
        return repr(v)
    if isinstance(v, tuple | list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise ValueError(f"no TOML form for {v!r}")


def firmware_toml(params: Mapping[str, Any]) -> str:
    """``{"motor_scale": [..], "body": {"r": ..}, ...}`` -> TOML text (numbers and lists)."""
    top = [f"{k} = {_value(v)}" for k, v in params.items() if not isinstance(v, Mapping)]
    tables = [
        "\n".join([f"[{k}]", *(f"{kk} = {_value(vv)}" for kk, vv in v.items())])
        for k, v in params.items()
        if isinstance(v, Mapping)
    ]
    return "\n".join([*top, *tables]) + "\n"


def with_args(procs: Sequence[Any], name: str, extra: Sequence[str]) -> list[Any]:
    """``procs`` (resolved processes) with ``extra`` appended to the command line of ``name``."""
    if not any(p.spec.name == name for p in procs):
        raise ValueError(f"no process {name!r} in the profile")
    return [
        dataclasses.replace(p, argv=(*p.argv, *extra)) if p.spec.name == name else p for p in procs
    ]


def quiet(procs: Sequence[Any]) -> list[Any]:
    """Every process logging warnings only (an experiment runs many of them)."""
    return [dataclasses.replace(p, argv=(*p.argv, "--log-level", "WARNING")) for p in procs]
