"""The compiled physics (firmware_sim/batch.py, compiled.py) against the reference step:
the same floats, bit for bit, for one robot over thousands of steps (both wheels turning, a
wheel at rest, a reversal; the MD25's ramp, its regulator on and off, its timeout) and for an
arena whose robots collide, one of them disturbed."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from components.contract import fleet_robot_ids
from firmware_sim.arena import Arena, compiled_kernels
from firmware_sim.body import World
from firmware_sim.config import MD25Config, SimConfig
from firmware_sim.disturbance import Disturbance

pytest.importorskip("numba")

# MD25 speed bytes (mode 0: 128 stops, above it the motor turns one way, below the other)
# from each step on: both wheels turning at different speeds, the right one stopped (it
# comes to rest and stays there, held by stiction), then both reversed
SCHEDULE = {0: (150, 170), 1503: (128, 170), 3007: (90, 100)}  # off the regulator grid
STEPS = 4500
# I2C writes (register, byte) from each step on, for the MD25's ramp, regulator and timeout:
# a slow ramp (accel 1: a step of 1 every 25 ms), regulation off (command 0x30) with new
# speeds, regulation on again (0x31: integrals reset), then 2 s of silence (the timeout stops
# the motors and sets the speed registers to 128), and traffic again
BOARD_SCHEDULE = {
    0: ((14, 1), (0, 160), (1, 175)),
    1211: ((16, 0x30), (0, 100), (1, 140)),
    2333: ((16, 0x31), (0, 170), (1, 165)),
    5100: ((14, 10), (0, 120), (1, 90)),
}
BOARD_STEPS = 6300


def _command(world: World, speeds: tuple[int, int]) -> None:
    world.bus.write_register(world.md25.address, 0, speeds[0])
    world.bus.write_register(world.md25.address, 1, speeds[1])


def _writes(world: World, writes: tuple[tuple[int, int], ...]) -> None:
    for register, byte in writes:
        world.bus.write_register(world.md25.address, register, byte)


def _state(world: World) -> dict:
    """The truth message and what it leaves out (battery current, the MD25's duties, its ramp,
    regulator and timers)."""
    md = world.md25
    return {
        **world.truth(0),
        "steps": world.steps,
        "battery_current": world.battery.current,
        "duty": list(md.duty),
        "demand": list(md.demand),
        "integral": list(md._integral),
        "measured_rate": list(md.measured_rate),
        "reg_hist": list(md._reg_hist),
        "timers": md.timers(),
        "timed_out": md.timed_out,
        "counters": dict(md.counters),
    }


def test_compiled_kernel_is_importable_where_numba_is():
    assert compiled_kernels() is not None


@pytest.mark.parametrize("reg_period_s", [0.01, 0.05])
def test_compiled_steps_match_the_world_step_bit_for_bit(reg_period_s):
    # a regulator period longer than the ramp's 25 ms: the ramp's timer alone is due
    cfg = SimConfig(md25=MD25Config(reg_period_s=reg_period_s))
    reference, arena = World(cfg), Arena(cfg, ("ddr1",))
    assert arena._rows is not None  # the compiled path
    seen = {"right_at_rest": 0, "reversed": 0, "compared": 0}
    chunks = (7, 13, 1, 20)  # uneven advances: the kernel stops between them
    k, c = 0, 0
    while k < STEPS:
        if k in SCHEDULE:
            _command(reference, SCHEDULE[k])
            _command(arena.observe(0), SCHEDULE[k])  # as a wheel datagram does
            arena.board_changed(0)
        n = min(chunks[c % len(chunks)], STEPS - k, *(s - k for s in SCHEDULE if s > k))
        c += 1
        for _ in range(n):
            reference.step()
        done, contacts = arena.advance(n)
        assert (done, contacts) == (n, [])
        k += n
        if c % 2 == 0 or k == STEPS:
            got = _state(arena.observe(0))
            assert got == _state(reference), f"after step {k}"
            seen["compared"] += 1
            w_r, w_l = got["wheel_speed"]
            seen["right_at_rest"] += w_r == 0.0 and w_l != 0.0 and k > 1500
            seen["reversed"] += k > 3000 and w_r > 0.0 and w_l > 0.0
    # the run went through the three regimes (the first two bytes > 128 drive it backwards)
    assert seen["compared"] > 200 and seen["right_at_rest"] > 20 and seen["reversed"] > 20
    assert reference.x != 0.0 and reference.md25.counters["timeouts"] == 0


@pytest.mark.parametrize("reg_window", [5, 1])
def test_compiled_md25_ramp_regulator_and_timeout_match_the_reference_bit_for_bit(reg_window):
    cfg = SimConfig(md25=MD25Config(reg_window=reg_window))
    reference, arena = World(cfg), Arena(cfg, ("ddr1",))
    assert arena._rows is not None  # the compiled path
    seen = {"ramping": 0, "regulation_off": 0, "timed_out": 0, "compared": 0}
    chunks = (11, 3, 29, 1)
    k, c = 0, 0
    while k < BOARD_STEPS:
        if k in BOARD_SCHEDULE:
            _writes(reference, BOARD_SCHEDULE[k])
            _writes(arena.observe(0), BOARD_SCHEDULE[k])
            arena.board_changed(0)
        n = min(chunks[c % len(chunks)], BOARD_STEPS - k, *(s - k for s in BOARD_SCHEDULE if s > k))
        c += 1
        for _ in range(n):
            reference.step()
        assert arena.advance(n) == (n, [])
        k += n
        assert arena.truth(0, k) == reference.truth(k), f"after step {k}"
        got = _state(arena.observe(0))
        assert got == _state(reference), f"after step {k}"
        seen["compared"] += 1
        md = reference.md25
        seen["ramping"] += md.demand != md.target
        seen["regulation_off"] += not md.regulation and md.demand != [0, 0]
        seen["timed_out"] += md.timed_out
    md = reference.md25
    assert seen["ramping"] > 50 and seen["regulation_off"] > 20 and seen["timed_out"] > 20
    assert md.counters["timeouts"] == 1 and not md.timed_out and md.demand == md.target
    assert len(md._reg_hist) == reg_window + 1


def test_compiled_arena_matches_the_plain_one_with_contacts_and_a_disturbed_robot():
    # r01 and r02 drive into each other, r03 drifts towards the wall, r04 drives alone
    starts = ((-1.0, 0.0, 0.0), (-0.3, 0.05, math.pi), (2.0, 1.0, 0.0), (0.0, -1.2, 0.0))
    cfg = SimConfig(robots=4, starts=starts)
    ids = fleet_robot_ids(4)
    drift = (Disturbance("drift", robot="r03", speed_mps=0.4, direction_deg=90.0),)
    compiled, plain = Arena(cfg, ids, drift), Arena(cfg, ids, drift, compiled=False)
    speeds = ((100, 100), (100, 100), (140, 140), (110, 150))
    for arena in (compiled, plain):
        for i, s in enumerate(speeds):
            _command(arena.world(i), s)
    for k in range(150):
        got = [compiled.advance(20), plain.advance(20)]
        assert got[0] == got[1], f"call {k}"
        if k % 10 == 0:
            assert [_state(w) for w in compiled.worlds] == [_state(w) for w in plain.worlds]
    walls = [c for c in plain.contacts if c.b == "wall"]
    assert compiled.contacts == plain.contacts and len(plain.contacts) > len(walls) > 0
    assert compiled.steps == plain.steps > 2900 and compiled.t == plain.t


def test_without_numba_each_robot_runs_the_plain_step_and_says_so_once():
    # numba made unimportable in a child interpreter: two arenas, one warning, the same floats
    code = """
import logging, sys
sys.modules["numba"] = None
logging.basicConfig(level=logging.WARNING, format="%(message)s")
from firmware_sim.arena import Arena
from firmware_sim.body import World
from firmware_sim.config import MD25Config, SimConfig
arenas = [Arena(SimConfig(), ("ddr1",)), Arena(SimConfig(), ("ddr1",))]
world = World(SimConfig())
for w in (arenas[0].world(0), world):
    w.bus.write_register(w.md25.address, 0, 150)
    w.bus.write_register(w.md25.address, 1, 170)
arenas[0].advance(500)
for _ in range(500):
    world.step()
print(arenas[0]._rows is None, arenas[0].world(0).truth(0) == world.truth(0))
"""
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    assert out.stdout.split() == ["True", "True"]
    warnings = [line for line in out.stderr.splitlines() if "numba is not importable" in line]
    assert len(warnings) == 1 and "plain Python physics step" in warnings[0]
