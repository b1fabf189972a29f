"""ddr-estimator: p and p-dot by eq. 3.1-3.2, coasting, stale flag, restart; the process.

Hand values: point a moving at a' = (0.1, 0) m/s with theta = pi/2 fixed (theta' = 0) gives
p = a + h (cos, sin) = a + (0, 0.1) and p' = a' = (0.1, 0). With theta' = 0.5 rad/s at
theta = pi/2, eq. 3.2 adds h theta' (-sin, cos) = (-0.05, 0): p' = (0.05, 0).
"""

from __future__ import annotations

import math
import queue
import time

import pytest
from support import wait_until

from components import bus
from components.estimator.config import EstimatorConfig
from components.estimator.logic import EstimatorLogic, PoseError
from components.settings import ConfigError

MODULE = "components.estimator.main"
DT_NS = 10_000_000  # 100 Hz camera


def _pose(k, x, y, theta, valid=True, held=False, t0=1_000_000_000):
    return dict(
        seq=k,
        t_capture=t0 + k * DT_NS,
        t=t0 + k * DT_NS,
        x=x,
        y=y,
        theta=theta,
        n_fiducials=1 if valid else 0,
        valid=valid,
        held=held,
    )


def _run(logic, n, vx=0.1, theta0=math.pi / 2, wz=0.0, start=0):
    body = None
    for k in range(start, start + n):
        t = k * DT_NS / 1e9
        body, _ = logic.on_pose(_pose(k, 0.2 + vx * t, -0.1, theta0 + wz * t))
    return body


@pytest.mark.parametrize("method", ["kf", "levant"])
def test_estimate_gives_p_and_p_dot_of_eq_3_1_3_2(method):
    logic = EstimatorLogic(EstimatorConfig(method=method))
    body = _run(logic, 300)  # 3 s at 100 Hz
    t = 299 * DT_NS / 1e9
    a = (0.2 + 0.1 * t, -0.1)
    assert body["a"] == pytest.approx(a, abs=1e-3)
    assert body["p"] == pytest.approx((a[0], a[1] + 0.1), abs=1e-3)
    assert body["p_dot"] == pytest.approx((0.1, 0.0), abs=5e-3)
    assert body["method"] == method and body["seq"] == 299 and not body["stale"]


def test_rotation_enters_p_dot():
    logic = EstimatorLogic(EstimatorConfig())
    body = _run(logic, 300, vx=0.0, wz=0.5)
    theta = math.pi / 2 + 0.5 * 2.99
    assert body["theta_dot"] == pytest.approx(0.5, abs=5e-3)
    # eq. 3.2 at theta: p' = h theta' (-sin, cos)
    assert body["p_dot"] == pytest.approx(
        (-0.05 * math.sin(theta), 0.05 * math.cos(theta)), abs=2e-3
    )


@pytest.mark.parametrize("method", ["kf", "levant"])
def test_body_is_robot_point_p_and_p_dot_of_its_a_and_theta(method):
    # the body's plain-float p and p' against the core's eq. 3.1-3.2, on a turning robot
    from components.core.robot import p_dot, point_p

    logic = EstimatorLogic(EstimatorConfig(method=method))
    for k in range(120):
        t = k * DT_NS / 1e9
        body, _ = logic.on_pose(_pose(k, 0.2 + 0.1 * t, -0.1, 1.0 + 0.8 * t))
        h = logic.config.h
        assert body["p"] == pytest.approx(point_p(body["a"], body["theta"], h).tolist(), abs=1e-12)
        assert body["p_dot"] == pytest.approx(
            p_dot(body["a_dot"], body["theta"], body["theta_dot"], h).tolist(), abs=1e-12
        )


def test_coasts_then_flags_stale_then_restarts():
    logic = EstimatorLogic(EstimatorConfig(coast_ms=200))
    _run(logic, 100)
    events = []
    for k in range(100, 130):  # 300 ms without the marker
        body, event = logic.on_pose(_pose(k, 0.0, 0.0, 0.0, valid=False, held=True))
        events.append((event, body["stale"]))
    # 100 ms per 10 frames: frames up to 200 ms after the last measurement (k = 99) coast.
    assert events[:20] == [("coasted", False)] * 20
    assert events[20:] == [("stale", True)] * 10
    # Coasting predicted along the motion: a_x kept growing at 0.1 m/s.
    body, event = logic.on_pose(_pose(130, 0.5, 0.5, 0.0))
    assert event == "restarted" and not body["stale"]
    assert body["a"] == pytest.approx((0.5, 0.5))  # restarted from the measurement
    assert body["a_dot"] == pytest.approx((0.0, 0.0))


def test_out_of_order_pose_is_rejected():
    logic = EstimatorLogic(EstimatorConfig())
    logic.on_pose(_pose(5, 0.0, 0.0, 0.0))
    with pytest.raises(PoseError) as err:
        logic.on_pose(_pose(4, 0.0, 0.0, 0.0))
    assert err.value.reason == "order"


def test_nothing_before_the_first_fix():
    logic = EstimatorLogic(EstimatorConfig())
    assert logic.on_pose(_pose(1, 0.0, 0.0, 0.0, valid=False)) == (None, "no_fix")


@pytest.mark.parametrize(
    "bad", [dict(method="ukf"), dict(h=0.0), dict(coast_ms=-1.0), dict(r_xy=0.0)]
)
def test_bad_config_is_refused(bad):
    with pytest.raises(ConfigError):
        EstimatorConfig(**bad)


def test_estimator_process_publishes_p_and_p_dot(hub, procs):
    procs("estimator", MODULE, *hub.args, "--coast-ms", "200")
    assert bus.wait_alive(hub, ["estimator"], 20.0)
    inbox = hub.inbox(bus.ESTIMATE, maxsize=2000)
    pub = hub.publisher(bus.POSE)
    t0 = time.time_ns()
    k = 0

    def send():
        nonlocal k
        t = k * DT_NS / 1e9
        pub.put(_pose(k, 0.2 + 0.1 * t, -0.1, math.pi / 2, t0=t0))
        k += 1
        return not inbox.empty()

    assert wait_until(send, 10.0, interval=0.01)
    for _ in range(300):
        send()
        time.sleep(0.002)
    last = None
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        try:
            _, msg = inbox.get(timeout=0.2)
        except queue.Empty:
            break
        last = msg
        if msg["seq"] == k - 1:
            break
    assert last is not None and last["seq"] == k - 1
    t = (k - 1) * DT_NS / 1e9
    assert last["t_capture"] == t0 + (k - 1) * DT_NS  # carried unchanged
    assert last["p"] == pytest.approx((0.2 + 0.1 * t, 0.0), abs=2e-3)
    assert last["p_dot"] == pytest.approx((0.1, 0.0), abs=1e-2)
    status = bus.query_status(hub, "estimator")
    # One estimate for every pose that arrived and was not dropped as stale by the inbox
    # (state topics are latest-value-wins), and nearly all of them arrived.
    counters = status["counters"]
    assert counters["published"] + counters.get("dropped", 0) == counters["received"]
    assert counters["received"] >= 0.9 * k
