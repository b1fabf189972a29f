"""The firmware's physics against its clock (deterministic, on the simulated clock): truth
stamps are the step slots and keep the robot's timeline through a stall of the process; a wheel
datagram acts from the first physics step after it arrived. And the camera's view of truth."""

from __future__ import annotations

import itertools
import math

import pytest

from components.bus import Node
from components.clock import SIM_EPOCH_NS, SimClock
from components.contract import TRUTH
from components.restart import RestartPolicy
from components.runtime import SimRuntime, Spec
from components.simbus import MemoryBus, SimNetwork
from firmware_sim.arena import Arena, Contact
from firmware_sim.body import World
from firmware_sim.camera import LatestTruth
from firmware_sim.config import EspinoConfig, SimConfig
from firmware_sim.espino import EspinoFirmware
from firmware_sim.main import FirmwareSim

PERIOD_NS = 5_000_000  # 200 Hz truth at 1 kHz physics (the defaults)


def _runtime(cfg: SimConfig) -> tuple[SimClock, SimRuntime, FirmwareSim]:
    clock = SimClock()
    # no jitter on the bus or the link: the tests below read exact hop and link delays
    rt = SimRuntime(clock, MemoryBus(clock, jitter_s=0.0), SimNetwork(clock, jitter_s=0.0))
    rt.add("fw", lambda: Spec(FirmwareSim(cfg), None), RestartPolicy())
    fw = rt.start("fw")
    return clock, rt, fw


def test_truth_stamps_are_the_step_slots_not_the_publication_times():
    clock, rt, fw = _runtime(SimConfig(espino=EspinoConfig(udp_port=0)))
    got: list[tuple[int, int]] = []  # (received at, stamp)
    listener = Node("test", rt.bus.transport(), clock=clock)
    listener.subscribe(TRUTH, lambda m: got.append((clock.now_ns(), m["t"])))
    # the process stalls for 30 ms in the middle of a truth period (SIGSTOP ... SIGCONT)
    clock.call_at(0.2025, rt.freeze, "fw")
    clock.call_at(0.2325, rt.thaw, "fw")
    clock.run(until=0.5)
    stamps = [t for _, t in got]
    assert len(stamps) == 99  # 0.5 s at 200 Hz; the one published at 0.5 s arrives a hop later
    # every stamp 5 ms after the previous, through the stall and the catch-up, each the end
    # of a step slot: the first truth is the state after step 5 (5 ms after the start)
    gaps = {b - a for a, b in itertools.pairwise(stamps)}
    assert gaps == {PERIOD_NS}
    assert stamps == [SIM_EPOCH_NS + (k + 1) * PERIOD_NS for k in range(99)]
    # every truth arrives one bus hop after its stamp, but those the stall held back: they were
    # published at the thaw, stamped with their slots
    hop_ns = round(rt.bus.hop_s * 1e9)
    held = [t for at, t in got if at - t > hop_ns]
    assert [t - SIM_EPOCH_NS for t in held] == [k * PERIOD_NS for k in range(41, 47)]
    assert all(at == SIM_EPOCH_NS + 232_500_000 + hop_ns for at, t in got if t in held)
    # and the stamps are the sim states' times (sim time = steps * dt)
    st = fw.stats()
    assert st["steps"] == 500 and st["sim_time_s"] == pytest.approx(0.5)
    assert st["truth_published"] == 100 and st["late_5ms"] == 1
    assert st["max_late_ms"] == pytest.approx(27.5, abs=1e-6)  # slot 0.205 s handled at 0.2325 s


def _trace_speeds(arena: Arena) -> list[list[int]]:
    """The MD25 speed registers each step of ``arena``'s robot 0 starts from (index k: step
    k + 1): those at the start of each :meth:`Arena.advance`, for each of its steps (only an
    I2C transaction, between two calls, writes them)."""
    trace: list[list[int]] = []
    advance = arena.advance

    def traced(n: int) -> tuple[int, list[Contact]]:
        speed = list(arena.world(0).md25.speed)
        done, contacts = advance(n)
        trace.extend([speed] * done)
        return done, contacts

    arena.advance = traced
    return trace


def _replay(cfg: SimConfig, command: bytes, before_step: int, steps: int) -> World:
    """The same world stepped by hand, ``command`` handled just before step ``before_step``."""
    world = World(cfg)
    fw = EspinoFirmware(world.bus, cfg.md25.address, cfg.espino.compat, world.lock)
    fw.setup(cfg.md25)
    for k in range(1, steps + 1):
        if k == before_step:
            assert fw.handle_datagram(command)
        world.step()
    return world


def test_a_wheel_datagram_mid_period_acts_from_the_next_physics_step():
    cfg = SimConfig(espino=EspinoConfig(udp_port=0))
    clock, rt, fw = _runtime(cfg)
    gateway = rt.net.socket(("127.0.0.1", 0))
    forward = bytes([64, 64])
    # sent at 12.3 ms, arrives 0.1 ms later (the unnamed link's delay): mid truth period, in
    # the slot of step 13 (12-13 ms)
    clock.call_at(0.0123, gateway.sendto, forward, ("127.0.0.1", fw.port))
    trace = _trace_speeds(fw.arena)
    seen = {}
    clock.call_at(0.01245, lambda: seen.update(steps=fw.world.steps, speed=fw.world.md25.speed))
    clock.run(until=0.06)
    # on arrival the world was stepped to the present (12 steps, not only to the last truth
    # period at 10 ms) and the command written: step 13 is the first to run with it
    assert seen == {"steps": 12, "speed": [64, 64]}
    assert trace[:12] == [[128, 128]] * 12 and trace[12:] == [[64, 64]] * 48
    assert fw.firmware.counters["accepted"] == 1 and fw.world.steps == 60
    assert fw.ticks == 12  # one per truth period (5 ... 60 ms); the datagram's is not one
    # bit for bit the world that got the command between steps 12 and 13
    assert fw.world.truth(0) == _replay(cfg, forward, 13, 60).truth(0)
    assert fw.world.w[0] > 0


@pytest.mark.parametrize("skew_s", [-3.0, 0.0, 3.0])
def test_camera_films_the_pose_at_its_capture_instant(skew_s):
    """The same pose whatever the firmware host's clock says (its stamps ``skew_s`` off)."""
    now = {"ns": 0}
    truth = LatestTruth(monotonic=lambda: now["ns"] / 1e9)
    # robot driving at (0.1, -0.05) m/s, turning at 0.5 rad/s, truth every 5 ms
    for k in range(3):
        t = k * 5_000_000
        now["ns"] = t  # each sample arrives when it was true
        pose = {"x": 0.1 * t / 1e9, "y": -0.05 * t / 1e9, "theta": 0.5 * t / 1e9}
        truth.update({"t": t + round(skew_s * 1e9), **pose})
    now["ns"] = 10_000_000 + 4_000_000  # 4 ms after the last truth sample
    x, y, theta = truth.get()
    assert (x, y, theta) == pytest.approx((0.1 * 0.014, -0.05 * 0.014, 0.5 * 0.014), abs=1e-12)


def test_camera_extrapolation_unwraps_theta_and_is_bounded():
    now = {"ns": 0}
    truth = LatestTruth(monotonic=lambda: now["ns"] / 1e9, max_extrapolate_s=0.02)
    truth.update({"t": 0, "x": 0.0, "y": 0.0, "theta": math.pi - 0.001})
    now["ns"] = 5_000_000
    truth.update({"t": 5_000_000, "x": 0.0, "y": 0.0, "theta": -math.pi + 0.001})  # +2 mrad
    now["ns"] = 5_000_000 + 300_000_000  # 0.3 s without truth: held after 20 ms
    _, _, theta = truth.get()
    assert theta == pytest.approx(-math.pi + 0.001 + 0.4 * 0.02, abs=1e-9)  # 0.4 rad/s x 20 ms
