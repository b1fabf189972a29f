"""The clock seam (DESIGN.md section 7): the one module that reads time or sleeps.

Components never call :mod:`time`; they ask a :class:`Clock`. Two implementations:

* :class:`WallClock`: the machine's clocks, for processes that run in real time over zenoh;
* :class:`SimClock`: simulated time and a discrete-event scheduler. Everything that would wait
  (a frame period, a watchdog, a bus hop, a datagram in flight) is an event at a simulated
  instant; :meth:`SimClock.run` executes them in time order, as fast as the CPU allows
  (``speed=None``) or paced against the wall clock (``speed=1.0`` is real time). Events at the
  same instant run in the order they were scheduled, so a run is deterministic.

Stamps: ``now_ns()`` is wall-clock time in integer nanoseconds (the bus's ``t`` fields);
``monotonic()`` is seconds for periods, timeouts and deadlines. On the simulated clock
``now_ns()`` is a fixed epoch (:data:`SIM_EPOCH_NS`) plus the simulated time, so stamps look
like wall-clock stamps and a run's messages are bit-identical from one run to the next.
"""

from __future__ import annotations

import heapq
import threading
import time
from collections.abc import Callable
from typing import Any, Protocol

#: ``now_ns()`` of the simulated clock at simulated time 0: 2026-01-01T00:00:00Z (our choice;
#: any fixed value keeps runs reproducible).
SIM_EPOCH_NS = 1_767_225_600 * 1_000_000_000


class Clock(Protocol):
    """What a component may know about time: what both clocks do. A component never blocks;
    it returns its next deadline from :meth:`~components.runtime.Component.tick`."""

    def now_ns(self) -> int:
        """Wall-clock time in integer nanoseconds, for message stamps."""
        ...

    def monotonic(self) -> float:
        """Monotonic seconds, for periods, timeouts and watchdogs."""
        ...


class WallClock:
    """Wall-clock time for stamps and a monotonic clock for periods and deadlines; also
    :meth:`sleep` and :meth:`wait`, for the wall-clock loops (the runtime, the tools), which
    take a :class:`WallClock` by name."""

    def now_ns(self) -> int:
        return time.time_ns()

    def monotonic(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds)

    def wait(
        self, event: threading.Event | threading.Condition, timeout: float | None = None
    ) -> bool:
        """Wait for ``event`` (or a held condition) at most ``timeout`` seconds; True if set."""
        return event.wait(timeout)


#: CPU seconds of the calling thread (for per-component cost figures): the function itself,
#: not a wrapper, as the runtime's meter reads it twice per metered step.
cpu_seconds: Callable[[], float] = time.thread_time


def stopwatch() -> Callable[[], float]:
    """A function returning the wall seconds elapsed since this call (for elapsed figures)."""
    t0 = time.perf_counter()
    return lambda: time.perf_counter() - t0


class Timer:
    """A scheduled call on a :class:`SimClock`; :meth:`cancel` before it runs to drop it."""

    __slots__ = ("args", "cancelled", "fn", "t_ns")

    def __init__(self, t_ns: int, fn: Callable[..., Any], args: tuple) -> None:
        self.t_ns = t_ns
        self.fn = fn
        self.args = args
        self.cancelled = False

    def cancel(self) -> None:
        self.cancelled = True


class SimClock:
    """Simulated time with a discrete-event scheduler (integer nanoseconds inside).

    Parameters
    ----------
    speed : float or None
        ``None`` runs events as fast as possible; ``X > 0`` keeps simulated time at most X
        times ahead of the wall clock (``1.0``: real time).
    epoch_ns : int
        ``now_ns()`` at simulated time 0.
    """

    def __init__(self, speed: float | None = None, epoch_ns: int = SIM_EPOCH_NS) -> None:
        if speed is not None and not speed > 0:
            raise ValueError(f"speed must be > 0 or None (as fast as possible), got {speed!r}")
        self.speed = speed
        self.epoch_ns = epoch_ns
        self._t_ns = 0
        self._heap: list[tuple[int, int, Timer]] = []
        self._seq = 0
        self.events = 0

    # -- the Clock protocol -----------------------------------------------------------------
    def now_ns(self) -> int:
        return self.epoch_ns + self._t_ns

    def monotonic(self) -> float:
        return self._t_ns / 1e9

    # -- scheduling -------------------------------------------------------------------------
    def call_at(self, mono: float, fn: Callable[..., Any], *args: Any) -> Timer:
        """Run ``fn(*args)`` at monotonic time ``mono`` (now if it is in the past)."""
        # _push inlined: the runtime calls this after most events
        t_ns = round(mono * 1e9)
        if t_ns < self._t_ns:
            t_ns = self._t_ns
        timer = Timer(t_ns, fn, args)
        heapq.heappush(self._heap, (t_ns, self._seq, timer))
        self._seq += 1
        return timer

    def call_later(self, delay: float, fn: Callable[..., Any], *args: Any) -> Timer:
        """Run ``fn(*args)`` ``delay`` seconds from now."""
        return self._push(self._t_ns + max(0, round(delay * 1e9)), fn, args)

    def _push(self, t_ns: int, fn: Callable[..., Any], args: tuple) -> Timer:
        timer = Timer(t_ns, fn, args)
        heapq.heappush(self._heap, (t_ns, self._seq, timer))
        self._seq += 1
        return timer

    def run(self, until: float | None = None, stop: Callable[[], bool] | None = None) -> None:
        """Run events in time order up to monotonic time ``until`` (all of them if None).

        ``stop()`` is asked between events; the event it stops before stays due for the next
        run. Time ends at ``until`` even when no event is there, so a run of 60 s reads 60 s
        at the end.
        """
        end_ns = None if until is None else round(until * 1e9)
        wall0 = time.perf_counter()
        sim0 = self._t_ns
        heap, pop, speed = self._heap, heapq.heappop, self.speed
        # locals and one count at the end: this loop runs once per event of the run
        last_ns = (1 << 63) if end_ns is None else end_ns
        events = 0
        try:
            while heap:
                if heap[0][0] > last_ns:
                    break
                entry = pop(heap)
                t_ns, _, timer = entry
                if timer.cancelled:
                    continue
                if stop is not None and stop():
                    heapq.heappush(heap, entry)  # not run: still due for a later run
                    return
                if speed is not None:
                    ahead = (t_ns - sim0) / 1e9 / speed - (time.perf_counter() - wall0)
                    if ahead > 0:
                        time.sleep(ahead)
                self._t_ns = t_ns
                events += 1
                timer.fn(*timer.args)
        finally:
            self.events += events
        if end_ns is not None and end_ns > self._t_ns:
            self._t_ns = end_ns
