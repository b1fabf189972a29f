"""The one clock object that process shells take time from (DESIGN.md section 7).

The core never reads a clock; shells ask a clock object, so that a simulated clock published on
the bus (like ROS's ``/clock``) can later replace the wall clock without touching the core.
"""

from __future__ import annotations

import time


class WallClock:
    """Wall-clock time for stamps and a monotonic clock for periods and deadlines."""

    def now_ns(self) -> int:
        """Wall-clock time in integer nanoseconds (``time.time_ns()``), for message stamps."""
        return time.time_ns()

    def monotonic(self) -> float:
        """Monotonic seconds, for periods, timeouts and watchdogs."""
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        """Sleep for ``seconds`` (non-positive values return at once)."""
        if seconds > 0:
            time.sleep(seconds)
