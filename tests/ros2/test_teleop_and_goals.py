"""Teleop, goals and plans on the emulated robot: the whole ``sim`` profile on the simulated
clock, with ``cmd/vel``, ``cmd/plan`` and ``cmd/mode`` put on its bus at chosen times (what
the ROS 2 bridge puts there; tests/ros2/test_bridge.py checks that it does)."""

from __future__ import annotations

import math
import sys

import pytest

from components import contract
from components.controller.commands import Teleop, plan_trajectory
from components.core.robot import RobotParams
from components.monitor.collect import Collector
from deploy.profile import load_profile, resolve, resolve_vars
from deploy.simrun import SimRun

ROBOT = "ddr1"


def sim_run(law: str) -> tuple[SimRun, Collector]:
    profile = load_profile("sim")
    values = resolve_vars(profile, {"law": law, "seed": 0})
    procs = resolve(profile, values, sys.executable)
    collector = Collector(ROBOT, keep=True, messages=True)
    return SimRun(procs, ROBOT, 0, None, collector=collector), collector


def every(sim: SimRun, start: float, end: float, period: float, fn) -> None:
    k = 0
    while start + k * period < end:
        sim.clock.call_at(start + k * period, fn)
        k += 1


def truths(collector: Collector, epoch: int) -> list[tuple[float, dict]]:
    return [((m["t"] - epoch) / 1e9, m) for t, m in collector.messages() if t == contract.TRUTH]


# ---------------------------------------------------------------- the pure parts


def test_teleop_wheel_speeds_are_eq_2_2_inverted():
    tele = Teleop(RobotParams(r=0.05, d=0.272), 0.5, 50.0, 20.0)
    tele.on_cmd({"t": 1, "v": 0.2, "omega": 0.5, "source": "t"}, mono=10.0)
    cmd = tele.on_tick(10.0, seq=3)
    # w_r = (v + w d/2) / r = (0.2 + 0.068) / 0.05, w_l = (0.2 - 0.068) / 0.05
    assert (cmd["right"], cmd["left"]) == pytest.approx((5.36, 2.64))
    assert cmd["law"] == "teleop" and not cmd["stopped"] and cmd["kind"] == "velocity"


def test_teleop_is_stale_after_500_ms_of_its_own_receive_clock():
    tele = Teleop(RobotParams(), 0.5, 50.0, 20.0)
    tele.on_cmd({"t": 0, "v": 0.1, "omega": 0.0, "source": "t"}, mono=1.0)
    assert not tele.on_tick(1.0, 0)["stopped"]
    assert tele.on_tick(1.01, 0) is None  # next one 20 ms later
    assert not tele.on_tick(1.5, 0)["stopped"]  # 500 ms old: still fresh
    assert tele.next_deadline(1.5) == pytest.approx(1.5 + 1e-6)
    halt = tele.on_tick(1.5 + 1e-6, 0)
    assert halt["stopped"] and halt["right"] == halt["left"] == 0.0
    assert "500 ms" in halt["reason"]


def test_a_goal_is_regulation_and_a_plan_is_timed_by_its_speed():
    goal = plan_trajectory({"kind": "goal", "x": [0.9], "y": [0.2], "speed": 0.1})
    assert goal.name == "regulation" and list(goal(100.0).p) == [0.9, 0.2]
    plan = plan_trajectory(
        {"kind": "plan", "x": [0.0, 0.3, 0.3], "y": [0.0, 0.0, 0.4], "speed": 0.1}
    )
    assert plan.duration == pytest.approx(7.0)  # 0.7 m at 0.1 m/s
    assert list(plan(5.0).p) == pytest.approx([0.3, 0.2])
    assert list(plan(5.0).p_dot) == pytest.approx([0.0, 0.1])
    assert list(plan(9.0).p_dot) == [0.0, 0.0]


# ---------------------------------------------------------------- on the emulated robot


def test_cmd_vel_moves_the_emulated_robot_within_200ms_and_silence_stops_it():
    sim, collector = sim_run("teleop")
    pub = sim.observer.publisher(contract.CMD_VEL)
    clock = sim.clock
    vel = {"v": 0.15, "omega": 0.0, "source": "test"}
    every(sim, 1.0, 3.0, 0.1, lambda: pub.put({**vel, "t": clock.now_ns()}))  # 10 Hz for 2 s
    sim.start()
    sim.run(5.0, lambda: False)
    status = sim.status("controller")
    sim.stop()
    epoch = clock.epoch_ns
    wheels = [
        ((m["t"] - epoch) / 1e9, m) for t, m in collector.messages() if t == contract.CMD_WHEELS
    ]
    driving = [t for t, m in wheels if not m["stopped"]]
    assert driving and min(driving) == pytest.approx(1.0, abs=0.01)
    last_cmd = 2.9  # the last cmd/vel; teleop goes stale 0.5 s after it arrives
    first_stop = min(t for t, m in wheels if m["stopped"] and t > last_cmd)
    assert last_cmd + 0.5 < first_stop <= last_cmd + 0.5 + 1 / 50 + 0.01
    truth = truths(collector, epoch)
    moving = [t for t, m in truth if min(m["wheel_speed"]) > 0.2]
    assert moving and min(moving) - 1.0 < 0.2  # the wheels turn within 200 ms
    # 0.15 m/s for ~2.4 s, straight ahead (theta0 = pi/2: along +y)
    start = next(m for t, m in truth if t >= 0.9)
    end = truth[-1][1]
    assert end["y"] - start["y"] == pytest.approx(0.15 * 2.4, rel=0.15)
    assert abs(end["x"] - start["x"]) < 0.02
    assert max(abs(w) for w in end["wheel_speed"]) < 0.05  # stopped
    assert status["mode"] == "teleop" and status["teleop_commands"] == 20


def _reach(kind: str, xs: list[float], ys: list[float], duration: float) -> tuple[float, dict]:
    sim, collector = sim_run("sta")
    pub = sim.observer.publisher(contract.CMD_PLAN)
    clock = sim.clock
    msg = {"kind": kind, "x": xs, "y": ys, "speed": 0.1}
    clock.call_at(2.0, lambda: pub.put({**msg, "t": clock.now_ns()}))
    sim.start()
    sim.run(duration, lambda: False)
    status = sim.status("controller")
    sim.stop()
    truth = truths(collector, clock.epoch_ns)
    end = truth[-1][1]
    return math.dist(end["p"], (xs[-1], ys[-1])), status


def test_a_goal_is_reached_within_20mm():
    err, status = _reach("goal", [0.9], [0.2], 14.0)
    assert err < 0.020
    assert status["trajectory"] == "regulation" and status["mode"] == "tracking"


def test_a_plan_is_reached_within_20mm():
    # from point p's start (0.7, 0.0), 0.5 m of path at 0.1 m/s: 5 s, then the hold
    err, status = _reach("plan", [0.7, 0.7, 0.4], [0.0, 0.2, 0.2], 14.0)
    assert err < 0.020
    assert status["trajectory"] == "plan"


def test_a_tracking_controller_ignores_cmd_vel_and_counts_it_until_switched_to_teleop():
    sim, collector = sim_run("sta")
    clock = sim.clock
    vel = sim.observer.publisher(contract.CMD_VEL)
    mode = sim.observer.publisher(contract.CMD_MODE)
    every(
        sim,
        1.0,
        2.0,
        0.1,
        lambda: vel.put({"v": 0.1, "omega": 0.0, "source": "t", "t": clock.now_ns()}),
    )
    clock.call_at(2.5, lambda: mode.put({"mode": "teleop", "t": clock.now_ns()}))
    every(
        sim,
        3.0,
        3.5,
        0.1,
        lambda: vel.put({"v": 0.1, "omega": 0.0, "source": "t", "t": clock.now_ns()}),
    )
    sim.start()
    sim.run(4.0, lambda: False)
    status = sim.status("controller")
    sim.stop()
    assert status["counters"]["ignored.cmd_vel"] == 10
    assert status["teleop_commands"] == 5 and status["mode"] == "teleop"
    laws = [
        (m["t"] - clock.epoch_ns) / 1e9
        for t, m in collector.messages()
        if t == contract.CMD_WHEELS and m["law"] == "teleop" and not m["stopped"]
    ]
    assert laws and min(laws) >= 3.0
