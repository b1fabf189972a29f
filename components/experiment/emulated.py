"""Runs of the ``sim`` profile with emulated hardware the controller's model does not know.

:func:`with_settings` gives one process of a resolved profile its component's settings as an
object (the emulated robot's parameters, ``firmware_sim.config``; a controller's gains), in
place of its ``--config`` file; :func:`with_args` appends arguments to one process (argparse
keeps the last value, so they override the profile's).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

from deploy.profile import with_settings

__all__ = ["quiet", "with_args", "with_settings"]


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
