"""Stamps from another host's clock, judged without trusting that clock (pure; no I/O).

Hosts' wall clocks can be seconds apart (no NTP, a board without a real-time clock), so a
process never compares another host's ``t`` stamp with its own wall clock. What it can use is
the difference ``d = receive time - stamp`` of each message from one sender, with the receive
time on its own monotonic clock: ``d`` is the two clocks' offset (constant, whatever it is)
plus the message's delay. The smallest ``d`` of a recent window is the offset plus the
fastest delivery; a message's ``d`` above it is how much later than that delivery it arrived
(this project's own method: the minimum of the one-way differences, as delay-based congestion
control estimates a path's base delay). A step of the sender's clock backwards raises every
``d`` by the step until the window has forgotten the older ones.
"""

from __future__ import annotations

from collections import deque

__all__ = ["DelayFloor"]


class DelayFloor:
    """The delay of each message beyond the fastest delivery of the last ``window_s``.

    Parameters
    ----------
    window_s : float
        How long a fast delivery counts as the floor (seconds of receive time).
    """

    def __init__(self, window_s: float) -> None:
        if not window_s > 0:
            raise ValueError(f"window_s must be > 0, got {window_s!r}")
        self._window_ns = int(window_s * 1e9)
        # (receive ns, d ns) with increasing d: the front is the window's minimum.
        self._floor: deque[tuple[int, int]] = deque()

    def reset(self) -> None:
        self._floor.clear()

    def excess_s(self, stamp_ns: int, receive_mono_s: float) -> float:
        """Seconds by which the message stamped ``stamp_ns`` (sender's clock), received at
        ``receive_mono_s`` (this process's monotonic clock), arrived later than the fastest
        delivery of the window, itself included (so >= 0; 0 for the first message)."""
        recv = round(receive_mono_s * 1e9)
        d = recv - int(stamp_ns)
        floor = self._floor
        while floor and floor[-1][1] >= d:
            floor.pop()
        floor.append((recv, d))
        while floor[0][0] < recv - self._window_ns:
            floor.popleft()
        return (d - floor[0][1]) / 1e9
