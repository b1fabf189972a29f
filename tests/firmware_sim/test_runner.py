"""Real-time runner: truth stamps keep the robot's timeline through a stall of the process."""

from __future__ import annotations

import itertools
import math

import pytest

from firmware_sim.body import World
from firmware_sim.camera import LatestTruth
from firmware_sim.config import SimConfig
from firmware_sim.runner import RealTimeRunner


class StallingClock:
    """Monotonic clock that advances 0.1 ms per reading and stalls once for ``stall_s``."""

    def __init__(self, stall_at: float, stall_s: float) -> None:
        self.t = 100.0
        self.stall_at, self.stall_s = 100.0 + stall_at, stall_s
        self.stalled = False

    def __call__(self) -> float:
        self.t += 1e-4
        if not self.stalled and self.t >= self.stall_at:
            self.stalled = True
            self.t += self.stall_s
        return self.t


def test_truth_stamps_are_the_step_slots_not_the_publication_times(monkeypatch):
    clock = StallingClock(stall_at=0.2, stall_s=0.03)  # 30 ms: caught up, no re-anchoring
    sleep = lambda s: setattr(clock, "t", clock.t + s)  # noqa: E731 - sleeping moves the clock
    monkeypatch.setattr("firmware_sim.runner.time.sleep", sleep)
    wall0 = 1_700_000_000_000_000_000
    stamps: list[int] = []
    world = World(SimConfig())
    runner = RealTimeRunner(
        world,
        monotonic=clock,
        wall_ns=lambda: wall0 + int((clock.t - 100.0) * 1e9),
    )
    runner.on_truth = lambda m: (stamps.append(m["t"]), runner.stop() if len(stamps) >= 100 else 0)
    runner.run()
    assert clock.stalled and runner.overruns == 0
    gaps = {round(b - a) for a, b in itertools.pairwise(stamps)}
    # 200 Hz truth: every stamp 5 ms after the previous, through the stall and the catch-up
    assert gaps == {5_000_000}
    # and the stamps are the wall times of the sim states (sim time = steps * dt)
    assert stamps[-1] - stamps[0] == pytest.approx((len(stamps) - 1) * 0.005 * 1e9, abs=1)


def test_camera_films_the_pose_at_its_capture_instant():
    now = {"ns": 0}
    truth = LatestTruth(monotonic=lambda: now["ns"] / 1e9, wall_ns=lambda: now["ns"])
    # robot driving at (0.1, -0.05) m/s, turning at 0.5 rad/s, truth every 5 ms
    for k in range(3):
        t = k * 5_000_000
        truth.update({"t": t, "x": 0.1 * t / 1e9, "y": -0.05 * t / 1e9, "theta": 0.5 * t / 1e9})
    now["ns"] = 10_000_000 + 4_000_000  # 4 ms after the last truth sample
    x, y, theta = truth.get()
    assert (x, y, theta) == pytest.approx((0.1 * 0.014, -0.05 * 0.014, 0.5 * 0.014), abs=1e-12)


def test_camera_extrapolation_unwraps_theta_and_is_bounded():
    now = {"ns": 0}
    truth = LatestTruth(
        monotonic=lambda: now["ns"] / 1e9, wall_ns=lambda: now["ns"], max_extrapolate_s=0.02
    )
    truth.update({"t": 0, "x": 0.0, "y": 0.0, "theta": math.pi - 0.001})
    truth.update({"t": 5_000_000, "x": 0.0, "y": 0.0, "theta": -math.pi + 0.001})  # +2 mrad
    now["ns"] = 5_000_000 + 300_000_000  # 0.3 s without truth: held after 20 ms
    _, _, theta = truth.get()
    assert theta == pytest.approx(-math.pi + 0.001 + 0.4 * 0.02, abs=1e-9)  # 0.4 rad/s x 20 ms
