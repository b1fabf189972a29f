"""The fault model of a UDP link: loss, duplication, reordering and delay (pure).

Used by the UDP fault proxy (``deploy/faultproxy.py``, wall clock) and by simulated links
(simulated clock). Nothing here reads a clock or touches a socket: the arrival time of each
datagram is an argument and the randomness is seeded, so one seed gives one run.

Per datagram, in this order (:class:`FaultModel`):

- ``loss``: dropped with probability ``loss``;
- ``dup``: sent twice with probability ``dup`` (the copy gets its own delay);
- ``delay_ms`` / ``jitter_ms``: each copy leaves ``delay_ms + U(-jitter_ms, +jitter_ms)``
  (clipped at 0) after arrival; a jitter larger than the packet gap also reorders;
- ``reorder``: with probability ``reorder`` the datagram is held back and released right after
  the next datagram that is forwarded (so the two swap), or after ``reorder_hold_ms`` if no
  other datagram comes.

A :class:`FaultSchedule` switches the settings over time: piecewise constant phases
``[start_s, end_s)``, the ``base`` settings outside every phase.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
import random
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any


class FaultConfigError(ValueError):
    """A fault parameter, schedule or command-line value is invalid."""


@dataclass(frozen=True)
class FaultParams:
    """Fault settings for one link.

    Parameters
    ----------
    loss, dup, reorder : float
        Probabilities in [0, 1] per datagram.
    delay_ms : float
        Constant one-way delay added by the link, milliseconds, >= 0.
    jitter_ms : float
        Half-width of the uniform delay jitter, milliseconds, >= 0.
    reorder_hold_ms : float
        Longest time a held-back datagram waits for a successor, milliseconds, > 0.
    """

    loss: float = 0.0
    dup: float = 0.0
    reorder: float = 0.0
    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    reorder_hold_ms: float = 100.0

    def __post_init__(self) -> None:
        for name in ("loss", "dup", "reorder"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not 0.0 <= value <= 1.0:
                raise FaultConfigError(f"{name} must be a probability in [0, 1], got {value!r}")
        for name in ("delay_ms", "jitter_ms", "reorder_hold_ms"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not 0.0 <= value < 1e6:
                raise FaultConfigError(f"{name} must be >= 0 ms, got {value!r}")
        if self.reorder_hold_ms <= 0.0:
            raise FaultConfigError(f"reorder_hold_ms must be > 0, got {self.reorder_hold_ms!r}")


#: The field names of :class:`FaultParams`.
PARAM_FIELDS = frozenset(f.name for f in dataclasses.fields(FaultParams))
#: A schedule file's key of each FaultParams field: the fault file's words (``duplicate``).
FILE_KEYS = {("duplicate" if name == "dup" else name): name for name in PARAM_FIELDS}


@dataclass(frozen=True)
class Phase:
    """Fault settings applied for ``start_s <= t < end_s`` (seconds, schedule time)."""

    start_s: float
    end_s: float
    params: FaultParams


class FaultSchedule:
    """Piecewise-constant fault settings over time; ``base`` outside every phase."""

    def __init__(self, base: FaultParams, phases: Sequence[Phase] = ()) -> None:
        for ph in phases:
            if not ph.end_s > ph.start_s >= 0.0:
                raise FaultConfigError(
                    f"phase needs 0 <= start_s < end_s, got {ph.start_s!r}..{ph.end_s!r}"
                )
        self.base = base
        self.phases = tuple(sorted(phases, key=lambda ph: ph.start_s))

    def at(self, t: float) -> FaultParams:
        """Settings in force at ``t`` seconds (the first matching phase wins)."""
        for ph in self.phases:
            if ph.start_s <= t < ph.end_s:
                return ph.params
        return self.base

    def shifted(self, dt: float) -> FaultSchedule:
        """The same schedule with every phase ``dt >= 0`` seconds later (time 0 moved to dt)."""
        if not (math.isfinite(dt) and dt >= 0.0):
            raise FaultConfigError(f"a schedule can only be shifted later, got {dt!r}")
        return FaultSchedule(
            self.base,
            [Phase(ph.start_s + dt, ph.end_s + dt, ph.params) for ph in self.phases],
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, FaultSchedule):
            return NotImplemented
        return (self.base, self.phases) == (other.base, other.phases)

    def __repr__(self) -> str:
        return f"FaultSchedule(base={self.base!r}, phases={list(self.phases)!r})"

    @classmethod
    def from_tables(
        cls, tables: Sequence[Mapping[str, Any]], base: FaultParams, source: str = "schedule"
    ) -> FaultSchedule:
        """Phases from parsed ``[[phase]]`` tables (``start_s``, ``stop_s``, any FaultParams
        field under its file key, :data:`FILE_KEYS`); unset fields inherit ``base``; errors
        name ``source`` and the phase."""
        phases = []
        for i, table in enumerate(tables):
            if not isinstance(table, Mapping):
                raise FaultConfigError(f"phase {i} in {source} is not a table")
            bad = set(table) - set(FILE_KEYS) - {"start_s", "stop_s"}
            if bad:
                raise FaultConfigError(f"unknown key(s) in phase {i} of {source}: {sorted(bad)}")
            if "start_s" not in table:
                raise FaultConfigError(f"phase {i} of {source} needs start_s")
            fields = {FILE_KEYS[k]: v for k, v in table.items() if k in FILE_KEYS}
            try:
                params = dataclasses.replace(base, **fields)
                start = float(table["start_s"])
                end = float(table.get("stop_s", float("inf")))
            except (TypeError, ValueError) as exc:
                raise FaultConfigError(f"phase {i} of {source}: {exc}") from exc
            phases.append(Phase(start, end, params))
        return cls(base, phases)


class FaultModel:
    """Decides the fate of each datagram; pure (time in, seeded randomness).

    Use :meth:`on_packet` when a datagram arrives and :meth:`due` to collect the datagrams
    whose release time has come; :meth:`next_deadline` tells a socket loop how long it may
    sleep. ``counters`` counts ``received``, ``forwarded`` (datagrams sent, copies included),
    ``dropped``, ``duplicated``, ``reordered`` and ``delayed`` (copies released later than
    their arrival). ``schedule`` may be replaced between datagrams (it is read once per
    datagram).
    """

    def __init__(self, schedule: FaultSchedule | FaultParams, seed: int = 0) -> None:
        if isinstance(schedule, FaultParams):
            schedule = FaultSchedule(schedule)
        self.schedule = schedule
        self._rng = random.Random(seed)
        self._queue: list[tuple[float, int, bytes]] = []
        self._seq = 0
        self._held: tuple[float, list[bytes]] | None = None  # (deadline, copies)
        self.counters: Counter[str] = Counter()

    def _push(self, t_release: float, data: bytes) -> None:
        heapq.heappush(self._queue, (t_release, self._seq, data))
        self._seq += 1

    def on_packet(self, now: float, data: bytes) -> None:
        """Take in a datagram that arrived at ``now`` seconds (schedule time)."""
        p = self.schedule.at(now)
        # Always draw the same number of variates per datagram: a seeded run stays
        # reproducible whatever the settings.
        u_loss, u_dup, u_reorder, j1, j2 = (self._rng.random() for _ in range(5))
        self.counters["received"] += 1
        if u_loss < p.loss:
            self.counters["dropped"] += 1
            return
        copies = 2 if u_dup < p.dup else 1
        if copies == 2:
            self.counters["duplicated"] += 1
        releases = []
        for u in (j1, j2)[:copies]:
            d_ms = max(0.0, p.delay_ms + (2.0 * u - 1.0) * p.jitter_ms)
            if d_ms > 0.0:
                self.counters["delayed"] += 1
            releases.append(now + d_ms / 1000.0)
        if u_reorder < p.reorder and self._held is None:
            self.counters["reordered"] += 1
            self._held = (now + p.reorder_hold_ms / 1000.0, [data] * copies)
            return
        for t_rel in releases:
            self._push(t_rel, data)
        if self._held is not None:
            # The held datagram leaves right after this one (same time, later sequence).
            _, held = self._held
            self._held = None
            for copy in held:
                self._push(max(releases), copy)

    def next_deadline(self) -> float | None:
        """Earliest time something is to be released, or None when nothing is pending."""
        times = []
        if self._queue:
            times.append(self._queue[0][0])
        if self._held is not None:
            times.append(self._held[0])
        return min(times) if times else None

    def due(self, now: float) -> list[bytes]:
        """Datagrams to send at ``now``, in order; removes them from the model."""
        if self._held is not None and self._held[0] <= now:
            deadline, held = self._held
            self._held = None
            for copy in held:
                self._push(deadline, copy)
        out = []
        while self._queue and self._queue[0][0] <= now:
            _, _, data = heapq.heappop(self._queue)
            out.append(data)
            self.counters["forwarded"] += 1
        return out

    def pending(self) -> int:
        """Datagrams still waiting (queued or held)."""
        held = len(self._held[1]) if self._held is not None else 0
        return len(self._queue) + held

    def flush(self) -> list[bytes]:
        """Everything still pending, in release order (used on shutdown)."""
        return self.due(float("inf"))
