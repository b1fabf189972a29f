"""The number check of the core's parameter objects: a real number, finite, within a bound."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from numbers import Real
from typing import Any


def check_numbers(
    obj: Any,
    names: Iterable[str],
    error: Callable[[str], Exception],
    rule: str = "> 0",
    ok: Callable[[float], bool] = lambda v: v > 0,
) -> None:
    """Each field ``names`` of ``obj`` must be a real number (not a bool), finite, with
    ``ok(value)`` true; otherwise ``error("<Class>.<name> must be a finite number <rule>, got
    <value>")`` is raised."""
    for name in names:
        value = getattr(obj, name)
        if (
            isinstance(value, bool)
            or not isinstance(value, Real)
            or not math.isfinite(value)
            or not ok(value)
        ):
            what = f"{type(obj).__name__}.{name}"
            raise error(f"{what} must be a finite number {rule}, got {value!r}")


def number_fault(value: Any, max_abs: float, kinds: Any = (int, float)) -> str | None:
    """Why ``value`` is no number a wire or message field can carry: ``"type"`` (not one of
    ``kinds``, or a bool), ``"nan"`` (not finite) or ``"range"`` (beyond +-``max_abs``); None
    when it is one."""
    if isinstance(value, bool) or not isinstance(value, kinds):
        return "type"
    if not math.isfinite(value):
        return "nan"
    if abs(value) > max_abs:
        return "range"
    return None
