"""SimClock: events in time order (ties in scheduling order), cancelled ones skipped and not
counted, time stopped at ``until`` and carried on by the next run, ``stop`` asked between
events."""

from __future__ import annotations

from components.clock import SimClock


def test_events_run_in_time_order_then_scheduling_order_and_cancelled_ones_are_not_counted():
    clock = SimClock()
    seen: list[tuple[str, float]] = []

    def note(name: str) -> None:
        seen.append((name, clock.monotonic()))

    clock.call_at(0.002, note, "b")
    clock.call_at(0.001, note, "a")
    clock.call_at(0.002, note, "c")  # same instant as b, scheduled after it
    clock.call_at(0.0015, note, "gone").cancel()
    clock.call_at(0.5, note, "late")
    clock.run(until=0.1)
    assert seen == [("a", 0.001), ("b", 0.002), ("c", 0.002)]
    assert clock.events == 3  # the cancelled timer is dropped, the late one still pending
    assert clock.monotonic() == 0.1  # time ends at until, with no event there
    clock.run(until=1.0)
    assert seen[-1] == ("late", 0.5)
    assert clock.events == 4 and clock.monotonic() == 1.0


def test_stop_is_asked_before_each_event_and_ends_the_run_there():
    clock = SimClock()
    ran: list[int] = []
    for i in range(5):
        clock.call_at(0.001 * (i + 1), ran.append, i)
    clock.run(until=1.0, stop=lambda: len(ran) == 2)
    assert ran == [0, 1] and clock.events == 2
    assert clock.monotonic() == 0.002  # stopped at the last event run, not at until
    clock.run()  # the rest, all of it (until None)
    assert ran == [0, 1, 2, 3, 4] and clock.events == 5
