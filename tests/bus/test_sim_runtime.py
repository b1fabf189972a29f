"""SimRuntime as the supervisor of the simulated clock: a component that raises dies of it,
as its process would, and the restart policy decides what happens next."""

from __future__ import annotations

from components.clock import SimClock
from components.restart import RestartPolicy
from components.runtime import SimRuntime, Spec
from components.simbus import MemoryBus, SimNetwork


class Flaky:
    """Ticks every 0.1 s and raises on its third tick; counts its lives."""

    name = "flaky"
    lives = 0

    def start(self, ctx) -> None:
        Flaky.lives += 1
        self.ticks = 0

    def tick(self, mono: float) -> float:
        self.ticks += 1
        if self.ticks == 3:
            raise RuntimeError("a bug")
        return mono + 0.1

    def close(self) -> None:
        pass


def test_a_crashing_component_is_restarted_by_its_policy_then_down_for_good():
    Flaky.lives = 0
    clock = SimClock()
    rt = SimRuntime(clock, MemoryBus(clock), SimNetwork(clock))
    rt.add("flaky", lambda: Spec(Flaky(), None), RestartPolicy(max_restarts=2, backoff_s=0.5))
    rt.start("flaky")
    clock.run(until=10.0)
    # crash at 0.2 s, restart at 0.7 s, crash at 0.9 s, restart at 1.9 s (backoff doubled),
    # crash at 2.1 s: restart limit reached
    assert Flaky.lives == 3 and rt.restarts == 2
    assert rt.down() == {"flaky": "failed"}
    assert rt.component("flaky") is None
    assert rt.bus.tokens("ddr/ddr1/alive/*") == []  # its liveliness token is gone
