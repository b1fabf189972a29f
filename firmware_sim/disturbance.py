"""Disturbances of the emulated world over time: drift, slope, slip patch, push, payload, torque.

Declared as ``[[disturbance]]`` tables of a fault file (``deploy/profiles/README.md``,
"Faults") and read by ``ddr-firmware-sim --disturbances FILE``; :func:`parse` checks the
tables, :class:`Disturbances` gives the physics step (``firmware_sim.body.World.step``) what
each one does at time t. Times are seconds of the emulator's own time (its first step is 0);
a disturbance acts for ``at_s <= t < at_s + for_s`` (``for_s`` omitted: to the end of the run).
In an arena of several robots (``--robots N``) a table acts on every robot, or on the one its
``robot = "rXX"`` key names (:mod:`firmware_sim.arena`).
A periodic one (``frequency_hz`` > 0) scales its magnitude by ``sin(2 pi f (t - at_s))``.

What each kind does to the body of ``firmware_sim.body`` (centre of mass at point a, wheels
that neither skid sideways nor lose traction; this project's model):

* ``drift``: a ground velocity (a conveyor, a current) of ``speed_mps`` towards
  ``direction_deg`` (world frame, counter-clockwise from +x) added to point a's motion; the
  wheels do not feel it.
* ``slope``: gravity along ``direction_deg`` (the downhill direction) at ``angle_deg``: the
  force ``m g sin(alpha)`` on the body, of which the part along the heading,
  ``m g sin(alpha) cos(direction - theta)``, reaches each wheel as the torque
  ``r m g sin(alpha) cos(direction - theta) / 2``; the part across it is held by the wheels.
* ``slip_patch``: while point a is inside ``region = [x0, y0, x1, y1]`` (m) the slip ratio of
  each wheel is ``slip = [right, left]`` (ground speed ``(1 - s) r w``).
* ``push``: an impulse ``impulse_ns`` (N s) towards ``direction_deg`` at point a, once at
  ``at_s``: its part along the heading, P, changes the wheel speeds by
  ``M^-1 [r P / 2, r P / 2]`` (M the wheels' inertia matrix with the body's mass and yaw
  inertia reflected); the part across the heading is held by the wheels.
* ``payload``: the body's mass and yaw inertia times ``factor`` while active.
* ``torque``: a load torque per wheel, ``torque_nm = [right, left]`` (N m, robot sense:
  positive pushes the wheel forward).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from components.settings import ConfigError

__all__ = ["FIELDS", "GRAVITY", "KINDS", "Disturbance", "Disturbances", "parse"]

#: Standard gravity, m/s^2.
GRAVITY = 9.80665
KINDS = ("drift", "slope", "slip_patch", "push", "payload", "torque")
_COMMON = ("kind", "at_s", "robot")
#: Keys of each kind's table (besides ``kind`` and ``at_s``); ``push`` has no duration.
FIELDS: dict[str, tuple[str, ...]] = {
    "drift": ("for_s", "speed_mps", "direction_deg", "frequency_hz"),
    "slope": ("for_s", "angle_deg", "direction_deg", "frequency_hz"),
    "slip_patch": ("for_s", "region", "slip"),
    "push": ("impulse_ns", "direction_deg"),
    "payload": ("for_s", "factor"),
    "torque": ("for_s", "torque_nm", "frequency_hz"),
}
_REQUIRED = {
    "drift": ("speed_mps",),
    "slope": ("angle_deg",),
    "slip_patch": ("region", "slip"),
    "push": ("impulse_ns",),
    "payload": ("factor",),
    "torque": ("torque_nm",),
}
_MAX_S = 1e9
_MAX_SLIP = 0.9  # as firmware_sim.config.DisturbanceParams.slip
#: A time counts as reached this close to it: the physics' time is a float sum of its steps.
_TOL_S = 1e-9


@dataclass(frozen=True)
class Disturbance:
    """One checked ``[[disturbance]]`` table (the fields its kind does not use keep defaults)."""

    kind: str
    at_s: float = 0.0
    for_s: float = math.inf
    speed_mps: float = 0.0
    angle_deg: float = 0.0
    direction_deg: float = 0.0
    frequency_hz: float = 0.0
    region: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    slip: tuple[float, float] = (0.0, 0.0)
    impulse_ns: float = 0.0
    factor: float = 1.0
    torque_nm: tuple[float, float] = (0.0, 0.0)
    robot: str = ""  # the robot it acts on in an arena of several; "" = every robot

    def active(self, t: float) -> bool:
        return self.at_s <= t + _TOL_S < self.at_s + self.for_s

    def wave(self, t: float) -> float:
        """1 for a constant disturbance, ``sin(2 pi f (t - at_s))`` for a periodic one."""
        if self.frequency_hz <= 0.0:
            return 1.0
        return math.sin(2.0 * math.pi * self.frequency_hz * (t - self.at_s))

    def describe(self) -> str:
        """One line for logs."""
        keys = ("at_s", *(("robot",) if self.robot else ()), *FIELDS[self.kind])
        parts = [
            f"{k} {getattr(self, k)!r}" for k in keys if k != "for_s" or self.for_s != math.inf
        ]
        return f"disturbance {self.kind}: " + ", ".join(parts)


class _Check:
    def __init__(self, where: str) -> None:
        self.where = where

    def error(self, key: str, value: Any, reason: str) -> ConfigError:
        text = repr(value)
        text = text if len(text) <= 80 else text[:77] + "..."
        return ConfigError(f"{self.where}.{key} = {text}: {reason}")

    def number(self, key: str, value: Any, low: float = -math.inf, high: float = math.inf) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, value, "must be a number")
        v = float(value)
        if not math.isfinite(v):
            raise self.error(key, value, "must be a finite number")
        if v < low:
            reason = "a negative duration is refused" if key.endswith("_s") else ""
            raise self.error(key, value, f"must be >= {low:g}" + (f" ({reason})" if reason else ""))
        if v > high:
            raise self.error(key, value, f"must be <= {high:g}")
        return v

    def numbers(self, key: str, value: Any, n: int, what: str, **bounds: float) -> tuple:
        if not isinstance(value, list | tuple) or len(value) != n:
            raise self.error(key, value, f"must be {what}")
        return tuple(self.number(f"{key}[{i}]", v, **bounds) for i, v in enumerate(value))


def _one(path: str, i: int, raw: Any) -> Disturbance:
    c = _Check(f"{path}: disturbance[{i}]")
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: disturbance[{i}] = {raw!r}: must be a table ([[disturbance]])")
    kind = raw.get("kind")
    if kind not in KINDS:
        reason = "missing (required)" if kind is None else "unknown kind"
        raise c.error("kind", kind, f"{reason} (known: {', '.join(KINDS)})")
    known = (*_COMMON, *FIELDS[kind])
    for key, value in raw.items():
        if key not in known:
            raise c.error(key, value, f"unknown key for {kind} (known: {', '.join(known)})")
    for key in ("at_s", *_REQUIRED[kind]):
        if key not in raw:
            raise ConfigError(f"{c.where}.{key}: missing (required for {kind})")
    out: dict[str, Any] = {"kind": kind, "at_s": c.number("at_s", raw["at_s"], 0.0, _MAX_S)}
    if "robot" in raw:
        if not isinstance(raw["robot"], str) or not raw["robot"]:
            raise c.error("robot", raw["robot"], "must be a robot id (r01, ...)")
        out["robot"] = raw["robot"]
    if "for_s" in raw:
        out["for_s"] = c.number("for_s", raw["for_s"], 0.0, _MAX_S)
        if out["for_s"] == 0.0:
            raise c.error("for_s", raw["for_s"], "must be > 0 s (omit it: to the end of the run)")
    for key in ("speed_mps", "direction_deg"):
        if key in raw:
            out[key] = c.number(key, raw[key], -1e3, 1e3)
    if "angle_deg" in raw:
        out["angle_deg"] = c.number("angle_deg", raw["angle_deg"], -45.0, 45.0)
    if "frequency_hz" in raw:
        out["frequency_hz"] = c.number("frequency_hz", raw["frequency_hz"], 0.0, 100.0)
    if "impulse_ns" in raw:
        out["impulse_ns"] = c.number("impulse_ns", raw["impulse_ns"], -1e3, 1e3)
    if "factor" in raw:
        factor = c.number("factor", raw["factor"], high=100.0)
        if factor <= 0.0:
            raise c.error("factor", raw["factor"], "must be > 0 (mass and inertia times it)")
        out["factor"] = factor
    if "torque_nm" in raw:
        out["torque_nm"] = c.numbers(
            "torque_nm", raw["torque_nm"], 2, "a pair [right, left] of N m", low=-10.0, high=10.0
        )
    if "slip" in raw:
        out["slip"] = c.numbers(
            "slip", raw["slip"], 2, "a pair [right, left] in [0, 0.9]", low=0.0, high=_MAX_SLIP
        )
    if "region" in raw:
        region = c.numbers("region", raw["region"], 4, "[x0, y0, x1, y1] in m", low=-1e3, high=1e3)
        if not (region[2] > region[0] and region[3] > region[1]):
            raise c.error("region", raw["region"], "must have x1 > x0 and y1 > y0")
        out["region"] = region
    return Disturbance(**out)


def parse(tables: Any, path: str) -> tuple[Disturbance, ...]:
    """The ``[[disturbance]]`` tables of fault file ``path``, checked.

    Raises :class:`ConfigError` naming the file, the table and key, and the value: an unknown
    kind or key, a missing key, a negative time, a slip outside [0, 0.9], a factor <= 0, a
    region without area, a value that is not a finite number.
    """
    if not isinstance(tables, list):
        raise ConfigError(f"{path}: disturbance = {tables!r}: must be an array of tables")
    return tuple(_one(path, i, raw) for i, raw in enumerate(tables))


class Disturbances:
    """What the declared disturbances do at time t, for the physics step.

    ``mass`` and ``inertia`` are the body's own (before any payload); ``r`` the wheel radius.
    """

    def __init__(self, items: Sequence[Disturbance], mass: float, r: float) -> None:
        self.items = tuple(items)
        self.mass, self.r = mass, r
        self._pushes = sorted((d for d in items if d.kind == "push"), key=lambda d: d.at_s)
        self._next_push = 0

    def payload(self, t: float) -> float:
        """Product of the active payload factors (1 without any)."""
        k = 1.0
        for d in self.items:
            if d.kind == "payload" and d.active(t):
                k *= d.factor
        return k

    def wheel_torques(self, t: float, theta: float, mass: float) -> tuple[float, float]:
        """Extra load torque at each wheel (N m, robot sense) from slopes and torques."""
        tr = tl = 0.0
        for d in self.items:
            if not d.active(t):
                continue
            if d.kind == "torque":
                s = d.wave(t)
                tr += d.torque_nm[0] * s
                tl += d.torque_nm[1] * s
            elif d.kind == "slope":
                alpha = math.radians(d.angle_deg * d.wave(t))
                along = math.cos(math.radians(d.direction_deg) - theta)
                per_wheel = self.r * mass * GRAVITY * math.sin(alpha) * along / 2.0
                tr += per_wheel
                tl += per_wheel
        return tr, tl

    def slip(self, t: float, x: float, y: float) -> tuple[float, float] | None:
        """The slip ratios of the last active patch point a is inside, None outside all."""
        out = None
        for d in self.items:
            if d.kind == "slip_patch" and d.active(t):
                x0, y0, x1, y1 = d.region
                if x0 <= x <= x1 and y0 <= y <= y1:
                    out = d.slip
        return out

    def drift(self, t: float) -> tuple[float, float]:
        """Ground velocity (m/s, world frame) added to point a."""
        vx = vy = 0.0
        for d in self.items:
            if d.kind == "drift" and d.active(t):
                v = d.speed_mps * d.wave(t)
                a = math.radians(d.direction_deg)
                vx += v * math.cos(a)
                vy += v * math.sin(a)
        return vx, vy

    def pushes(self, t: float, theta: float) -> float:
        """Impulse along the heading (N s) of the pushes due by t, each given once."""
        total = 0.0
        while (
            self._next_push < len(self._pushes) and self._pushes[self._next_push].at_s <= t + _TOL_S
        ):
            d = self._pushes[self._next_push]
            total += d.impulse_ns * math.cos(math.radians(d.direction_deg) - theta)
            self._next_push += 1
        return total
