"""Loop-delay compensation: the predicted pose is where a robot with delayed inputs will be, and
STA with the predictor tracks through a delay that makes it chatter without."""

from __future__ import annotations

import bisect
import math
import random

import numpy as np
import pytest

from components.core.laws import make_law
from components.core.prediction import DelayPredictor
from components.core.robot import RobotParams
from components.core.tracking import TrackingController
from components.core.trajectories import make_trajectory

ROBOT = RobotParams()


class DelayedRobot:
    """Kinematic robot (eq. 2.1-2.3, point p at h) whose wheels take the commands ``delay``
    late, integrated with 1 ms steps; commands are held from their time to the next."""

    def __init__(self, delay: float, x=0.7, y=-0.1, theta=math.pi / 2, step=1e-3) -> None:
        self.delay, self.step = delay, step
        self.x, self.y, self.theta, self.t = x, y, theta, 0.0
        self.commands: list[tuple[float, float, float]] = []  # (t issued, right, left)

    def command(self, t: float, right: float, left: float) -> None:
        self.commands.append((t, right, left))

    def _wheels(self, t: float) -> tuple[float, float]:
        k = bisect.bisect_right(self.commands, (t - self.delay + 1e-12, math.inf, math.inf))
        return self.commands[k - 1][1:] if k else (0.0, 0.0)

    def advance(self, t_end: float) -> None:
        while self.t < t_end - 1e-12:
            dt = min(self.step, t_end - self.t)
            right, left = self._wheels(self.t)
            v, om = ROBOT.a1 * (right + left), ROBOT.a2 * (right - left)
            # midpoint heading: exact to second order in dt
            th = self.theta + 0.5 * om * dt
            self.x += v * math.cos(th) * dt
            self.y += v * math.sin(th) * dt
            self.theta += om * dt
            self.t += dt

    def p(self) -> tuple[float, float]:
        return (
            self.x + ROBOT.h * math.cos(self.theta),
            self.y + ROBOT.h * math.sin(self.theta),
        )


def test_zero_delay_is_the_measured_pose():
    pred = DelayPredictor(0.0, ROBOT)
    pred.record(0.0, 3.0, -3.0, 0.0)
    assert pred.predict(0.05, (0.1, 0.2), 0.3) == (0.1, 0.2, 0.3)


def test_history_holds_only_the_commands_of_the_window():
    off = DelayPredictor(0.0, ROBOT)  # the default controller: nothing is kept
    on = DelayPredictor(0.05, ROBOT)
    for k in range(10_000):  # 50 s at 200 Hz
        for pred in (off, on):
            pred.predict(k * 0.005, (0.0, 0.0), 0.0)
            pred.record(k * 0.005, 1.0, 1.0, 0.0)
    assert len(off._history) == 0
    assert len(on._history) <= 0.05 / 0.005 + 2  # the window and the command before it


def test_straight_line_moves_on_by_the_commands_not_yet_acting():
    pred = DelayPredictor(0.05, ROBOT)
    for k in range(20):  # 2 rad/s on both wheels at heading 0, every 5 ms
        pred.record(k * 0.005, 2.0, 2.0, 0.0)
    px, py, theta = pred.predict(0.1, (0.3, 0.0), 0.0)
    assert px == pytest.approx(0.3 + 0.05 * 2.0 * ROBOT.r)  # v = r w for 50 ms
    assert (py, theta) == pytest.approx((0.0, 0.0), abs=1e-15)


def test_prediction_matches_a_robot_whose_inputs_are_delayed():
    delay, period = 0.06, 0.005
    rng = random.Random(4)
    robot = DelayedRobot(delay)
    pred = DelayPredictor(delay, ROBOT)
    errors = []
    right, left = 1.5, 1.0
    for k in range(400):
        t = k * period
        robot.advance(t)
        p, theta = robot.p(), robot.theta
        px, py, th = pred.predict(t, p, theta)
        if t > delay:
            future = DelayedRobot(delay, robot.x, robot.y, robot.theta)
            future.t, future.commands = t, list(robot.commands)
            future.advance(t + delay)
            fx, fy = future.p()
            errors.append(math.hypot(px - fx, py - fy))
        right += rng.gauss(0, 0.1)  # a wandering command, as a chattering law gives
        left += rng.gauss(0, 0.1)
        robot.command(t, right, left)
        pred.record(t, right, left, th)
    # exact but for the heading change inside each 5 ms hold: < 0.05 mm over 60 ms
    assert max(errors) < 5e-5


def _track(delay_plant: float, predict: float, seconds: float = 20.0) -> float:
    """Max |p - p_d| over the second half, STA (live gains) on the thesis circle, 200 Hz."""
    law = make_law("sta", k1=0.3, k2=0.036)
    tracker = TrackingController(law, make_trajectory("circle", radius=0.7, period=60.0))
    pred = DelayPredictor(predict, ROBOT)
    robot = DelayedRobot(delay_plant)
    errs = []
    period = 0.005
    for k in range(int(seconds / period)):
        t = k * period
        robot.advance(t)
        px, py, th = pred.predict(t, robot.p(), robot.theta)
        cmd = tracker.update(t + predict, period, (px, py), th)
        # speed byte resolution of the MD25 (eq. A.1): 200/128 rpm
        q = 200.0 / 128 * 2 * math.pi / 60
        right, left = round(cmd.right / q) * q, round(cmd.left / q) * q
        robot.command(t, right, left)
        pred.record(t, right, left, th)
        if t > seconds / 2:
            ref = tracker.trajectory(t)
            p = robot.p()
            errs.append(math.hypot(p[0] - ref.p[0], p[1] - ref.p[1]))
    return float(np.max(errs))


def test_predictor_removes_the_delay_limit_cycle():
    without = _track(0.06, 0.0)
    with_prediction = _track(0.06, 0.06)
    no_delay = _track(0.0, 0.0)
    # a 60 ms input delay makes STA chatter (0.53 mm); the predictor brings it back to the
    # no-delay case (both 0.025 mm: the speed byte's resolution)
    assert without > 5.0 * with_prediction, (without, with_prediction)
    assert with_prediction < 1.5 * no_delay, (with_prediction, no_delay)


def test_bad_delay_is_refused():
    for bad in (-0.01, math.nan, math.inf, "0.05"):
        with pytest.raises(ValueError):
            DelayPredictor(bad, ROBOT)
