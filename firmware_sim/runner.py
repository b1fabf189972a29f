"""Real-time runner: steps a :class:`~firmware_sim.body.World` at its fixed dt against a clock.

Deadline scheduling: step k is due at ``t0 + k dt``; the runner sleeps until the deadline, steps
once and counts the step *late* when it finishes after the next deadline (it missed its slot).
``spin_s`` > 0 sleeps until ``spin_s`` before the deadline and yields in a loop for the rest
(less wake-up jitter for a little CPU). When the runner falls more than ``max_lag_s`` behind it
stops catching up, re-anchors the schedule and counts an *overrun* (sim time then lags wall time
by the skipped amount). Every ``physics_hz / truth_hz`` steps ``on_truth(world.truth(t_ns))`` is
called (the publisher), with ``t_ns`` the wall time of the end of the step's slot (not of the
publication): after a stall of the process the steps that catch up carry the times their states
belong to, so ``sim/truth`` (and the camera filming it) keeps the robot's true timeline.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from firmware_sim.body import World

log = logging.getLogger(__name__)


class RealTimeRunner:
    def __init__(
        self,
        world: World,
        on_truth: Callable[[dict[str, Any]], None] | None = None,
        truth_hz: float | None = None,
        monotonic: Callable[[], float] = time.monotonic,
        wall_ns: Callable[[], int] = time.time_ns,
        max_lag_s: float = 0.1,
        spin_s: float = 0.0,
    ) -> None:
        self.world = world
        self.on_truth = on_truth
        hz = truth_hz if truth_hz is not None else world.config.truth_hz
        self.truth_every = max(1, round(world.config.physics_hz / hz))
        self._mono = monotonic
        self._wall = wall_ns
        self.max_lag_s = max_lag_s
        self.spin_s = spin_s  # sleep until deadline - spin_s, then poll (less jitter, more CPU)
        self.steps = 0
        self.late = 0
        self.late_5ms = 0  # steps that finished more than 5 ms after their slot
        self.overruns = 0
        self.truth_published = 0
        self.truth_errors = 0
        self.max_late_s = 0.0
        self.cpu_s = 0.0
        self.elapsed_s = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self.run, name="physics", daemon=True)

    def start(self) -> RealTimeRunner:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=2.0)

    def stats(self) -> dict[str, Any]:
        rate = self.steps / self.elapsed_s if self.elapsed_s > 0 else 0.0
        return {
            "steps": self.steps,
            "late": self.late,
            "overruns": self.overruns,
            "late_fraction": self.late / self.steps if self.steps else 0.0,
            "late_5ms": self.late_5ms,
            "max_late_ms": 1e3 * self.max_late_s,
            "step_rate_hz": rate,
            "truth_published": self.truth_published,
            "truth_errors": self.truth_errors,
            "cpu_s": self.cpu_s,
            "elapsed_s": self.elapsed_s,
            "cpu_fraction": self.cpu_s / self.elapsed_s if self.elapsed_s > 0 else 0.0,
            "sim_time_s": self.world.t,
        }

    def run(self, duration: float | None = None) -> None:
        """Run until :meth:`stop` (or ``duration`` wall seconds); blocking."""
        world, dt, mono = self.world, self.world.dt, self._mono
        cpu0 = time.thread_time()
        t_start = mono()
        wall_offset_ns = self._wall() - int(t_start * 1e9)  # wall = mono + offset
        deadline = t_start
        end = None if duration is None else t_start + duration
        while not self._stop.is_set():
            now = mono()
            if end is not None and now >= end:
                break
            wait = deadline - now
            if wait > self.spin_s:
                time.sleep(wait - self.spin_s)
            while self.spin_s > 0 and mono() < deadline:
                time.sleep(0)
            world.step()
            self.steps += 1
            if self.steps % self.truth_every == 0 and self.on_truth is not None:
                self._publish(wall_offset_ns + int((deadline + dt) * 1e9))
            done = mono()
            lateness = done - (deadline + dt)
            if lateness > 0:
                self.late += 1
                if lateness > 0.005:
                    self.late_5ms += 1
                self.max_late_s = max(self.max_late_s, lateness)
            deadline += dt
            if done - deadline > self.max_lag_s:
                self.overruns += 1
                deadline = done
            if self.steps % 100 == 0:
                self.elapsed_s = mono() - t_start
                self.cpu_s = time.thread_time() - cpu0
        self.elapsed_s = mono() - t_start
        self.cpu_s = time.thread_time() - cpu0

    def _publish(self, t_ns: int) -> None:
        try:
            self.on_truth(self.world.truth(t_ns))
            self.truth_published += 1
        except (ValueError, RuntimeError, OSError) as exc:  # a failed put must not stop physics
            self.truth_errors += 1
            if self.truth_errors <= 5:
                log.warning("truth publish failed: %s: %s", type(exc).__name__, exc)
