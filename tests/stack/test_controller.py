"""ddr-controller: time base, stale estimate -> stop, recovery resets integrators; the process.

Two routes that must agree: the controller's command after a (re)start equals the command of
a freshly built TrackingController (integrators at 0) fed the same sample.
"""

from __future__ import annotations

import math
import time

import pytest
from support import first_match, wait_until

from components import bus
from components.controller.config import ControllerConfig
from components.controller.logic import ControllerLogic, EstimateError
from components.settings import ConfigError

MODULE = "components.controller.main"
T0 = 5_000_000_000
DT_NS = 10_000_000


def _est(k, p=(0.75, 0.02), theta=math.pi / 2, stale=False, t0=T0):
    return dict(
        seq=k,
        t_capture=t0 + k * DT_NS,
        t=t0 + k * DT_NS,
        a=[p[0], p[1] - 0.1],
        theta=theta,
        a_dot=[0.0, 0.0],
        theta_dot=0.0,
        p=list(p),
        p_dot=[0.0, 0.07],
        method="kf",
        stale=stale,
    )


def _fresh(config, t_ref, dt, msg):
    tracker = config.make_tracker()
    return tracker.update(t_ref, dt, msg["p"], msg["theta"], msg["p_dot"], msg["theta_dot"])


def test_reference_time_starts_at_first_estimate():
    cfg = ControllerConfig()
    logic = ControllerLogic(cfg)
    cmd, ref = logic.on_estimate(_est(0), 0.0)
    assert ref["t_ref"] == 0.0 and ref["t"] == T0
    # circle R = 0.7, T = 60 at t = 0: p_d = (0.7, 0), p_d' = (0, 0.7 * 2 pi / 60)
    assert ref["p_d"] == pytest.approx([0.7, 0.0])
    assert ref["p_d_dot"] == pytest.approx([0.0, 0.7 * 2 * math.pi / 60])
    assert cmd["e1"] == pytest.approx([0.05, 0.02])
    expected = _fresh(cfg, 0.0, cfg.first_dt_ms / 1000, _est(0))
    assert (cmd["right"], cmd["left"]) == (expected.right, expected.left)
    assert cmd["kind"] == "velocity" and cmd["law"] == "sta" and cmd["e2"] is None
    _, ref = logic.on_estimate(_est(50), 0.5)
    assert ref["t_ref"] == pytest.approx(0.5)  # camera time, not arrival time
    # STA integrator after two steps (k2 = 0.5), eta = -k2 (sgn(e1_0) dt_0 + sgn(e1_1) dt_1):
    # x: e1 = +0.05 twice; y: e1 = +0.02, then 0.02 - 0.7 sin(2 pi 0.5 / 60) = -0.0166 < 0
    assert logic.tracker.law.state["eta"] == pytest.approx((-0.5 * 0.51, -0.5 * 0.01 + 0.25))


def test_stale_estimate_stops_then_recovery_resets_integrators():
    cfg = ControllerConfig(stale_ms=150, stop_rate_hz=20)
    logic = ControllerLogic(cfg)
    for k in range(100):
        logic.on_estimate(_est(k), k * 0.01)
    assert logic.on_tick(0.99 + 0.149) is None  # still fresh
    stop = logic.on_tick(0.99 + 0.151)
    assert stop["stopped"] and (stop["right"], stop["left"]) == (0.0, 0.0)
    assert "no fresh estimate" in stop["reason"] and stop["kind"] == "velocity"
    assert logic.on_tick(1.16) is None  # then at 20 Hz
    assert logic.on_tick(1.191)["stopped"]
    # Estimates return: tracking resumes where the reference stopped, integrators at 0.
    t_ref_stop = logic.t_ref
    assert t_ref_stop == pytest.approx(0.99)
    msg = _est(300)
    cmd, ref = logic.on_estimate(msg, 3.0)
    assert ref["t_ref"] == pytest.approx(t_ref_stop)
    expected = _fresh(cfg, t_ref_stop, cfg.first_dt_ms / 1000, msg)
    assert (cmd["right"], cmd["left"]) == (expected.right, expected.left)
    assert logic.starts == 2 and logic.on_tick(3.0) is None


def test_restart_recovery_restarts_the_reference_time():
    logic = ControllerLogic(ControllerConfig(recovery="restart"))
    for k in range(100):
        logic.on_estimate(_est(k), k * 0.01)
    logic.on_estimate(_est(100, stale=True), 1.0)  # estimator says stale: stop now
    assert not logic.tracking and "stale" in logic.on_tick(1.0)["reason"]
    _, ref = logic.on_estimate(_est(400), 4.0)
    assert ref["t_ref"] == 0.0 and ref["p_d"] == pytest.approx([0.7, 0.0])


def test_waiting_controller_sends_stops_and_voltage_laws_command_volts():
    logic = ControllerLogic(ControllerConfig(law="cta"))
    stop = logic.on_tick(0.0)
    assert stop["kind"] == "voltage" and stop["stopped"] and "first estimate" in stop["reason"]
    cmd, _ = logic.on_estimate(_est(0), 0.0)
    assert cmd["kind"] == "voltage" and cmd["e2"] == pytest.approx(
        [0.0, 0.07 - 0.7 * 2 * math.pi / 60]
    )


def test_out_of_order_estimate_is_rejected():
    logic = ControllerLogic(ControllerConfig())
    logic.on_estimate(_est(5), 0.0)
    with pytest.raises(EstimateError) as err:
        logic.on_estimate(_est(5), 0.01)
    assert err.value.reason == "order"


@pytest.mark.parametrize("law", ["sta", "cta"])
@pytest.mark.parametrize("p_dot", [[0.1], [0.1, 0.2, 0.3], "ab", [0.1, math.nan]])
def test_estimate_with_a_bad_p_dot_is_rejected(law, p_dot):
    # a p' that is not a pair is a counted rejection whatever the law, never another
    # exception; a non-finite one only for the laws that use it (the voltage laws)
    logic = ControllerLogic(ControllerConfig(law=law))
    msg = _est(0)
    msg["p_dot"] = p_dot
    if law == "sta" and p_dot == [0.1, math.nan]:
        assert logic.on_estimate(msg, 0.0) is not None  # not read by a velocity law
        return
    with pytest.raises(EstimateError) as err:
        logic.on_estimate(msg, 0.0)
    assert err.value.reason == "tracking"


@pytest.mark.parametrize(
    "bad",
    [
        dict(law="pid"),
        dict(trajectory="spiral"),
        dict(gains={"k9": 1.0}),
        dict(stale_ms=0),
        dict(recovery="maybe"),
        dict(trajectory_params={"radius": -1}),
    ],
)
def test_bad_config_is_refused(bad):
    with pytest.raises(ConfigError):
        ControllerConfig(**bad)


def _get(inbox, pred, timeout):
    t, item = first_match(inbox, lambda item: pred(*item), timeout)
    return t, None if item is None else item[1]


def test_controller_process_stops_on_stale_estimate_and_restarts(hub, procs, tmp_path):
    cfg_file = tmp_path / "controller.toml"
    cfg_file.write_text('[controller]\nlaw = "sta"\n[controller.gains]\nk1 = [1.5, 1.5]\n')
    procs(
        "controller",
        MODULE,
        *hub.args,
        "--config",
        cfg_file,
        "--trajectory",
        "circle",
        "--radius",
        "0.7",
        "--period",
        "60",
        "--stale-ms",
        "150",
        "--stop-rate-hz",
        "20",
    )
    assert bus.wait_alive(hub, ["controller"], 20.0)
    inbox = hub.inbox(bus.CMD_WHEELS, bus.REFERENCE, maxsize=5000)
    pub = hub.publisher(bus.ESTIMATE)
    # While waiting for estimates it holds the wheels.
    _, msg = _get(inbox, lambda t, m: t == bus.CMD_WHEELS, 5.0)
    assert msg["stopped"] and "first estimate" in msg["reason"]

    t0 = time.time_ns()
    k = 0

    def send():
        nonlocal k
        pub.put(_est(k, t0=t0))
        k += 1

    assert wait_until(
        lambda: (
            send(),
            _get(inbox, lambda t, m: t == bus.CMD_WHEELS and not m["stopped"], 0.02)[1],
        )[1],
        10.0,
    )
    for _ in range(30):
        send()
        time.sleep(0.01)
    t_last = time.monotonic()
    last_seq = k - 1
    _, last_ref = _get(
        inbox, lambda t, m: t == bus.REFERENCE and m["t"] == t0 + last_seq * DT_NS, 5.0
    )
    assert last_ref is not None
    t_stop, stop = _get(inbox, lambda t, m: t == bus.CMD_WHEELS and m["stopped"], 3.0)
    assert stop is not None and "no fresh estimate" in stop["reason"]
    assert (stop["right"], stop["left"]) == (0.0, 0.0)
    assert 0.1 <= t_stop - t_last <= 0.5, t_stop - t_last
    status = bus.query_status(hub, "controller")
    assert not status["tracking"] and status["starts"] == 1

    # Estimates return after a pause: integrators reset, the reference resumes.
    msg = _est(k + 100, t0=t0)
    pub.put(msg)
    _, cmd = _get(inbox, lambda t, m: t == bus.CMD_WHEELS and not m["stopped"], 5.0)
    assert cmd is not None and cmd["seq"] == msg["seq"]
    cfg = ControllerConfig(gains={"k1": [1.5, 1.5]})
    expected = _fresh(cfg, last_ref["t_ref"], cfg.first_dt_ms / 1000, msg)
    assert (cmd["right"], cmd["left"]) == pytest.approx((expected.right, expected.left), rel=1e-12)
    assert bus.query_status(hub, "controller")["starts"] == 2


def test_delay_compensation_tracks_the_reference_at_capture_plus_tau():
    cfg = ControllerConfig(predict_ms=50.0)
    logic = ControllerLogic(cfg)
    cmd0, ref0 = logic.on_estimate(_est(0), 0.0)
    # no command acts yet: the pose is the measured one, the reference is p_d(0.05)
    assert ref0["t"] == T0 + 50_000_000 and ref0["t_ref"] == pytest.approx(0.05)
    expected = _fresh(cfg, 0.05, cfg.first_dt_ms / 1000, _est(0))
    assert (cmd0["right"], cmd0["left"]) == (expected.right, expected.left)
    # 10 ms later: the first command, held for 10 ms, moves the predicted pose on
    _, ref1 = logic.on_estimate(_est(1), 0.01)
    assert ref1["t"] == T0 + DT_NS + 50_000_000
    px, py, theta = logic.predictor.predict(0.01, (0.75, 0.02), math.pi / 2)
    v = cfg.r / 2 * (cmd0["right"] + cmd0["left"])  # eq. 2.2
    om = cfg.r / cfg.d * (cmd0["right"] - cmd0["left"])
    # heading +y: a moves along +y at v, p = a + h (cos, sin) theta turns about a (eq. 3.2)
    assert (px, py, theta) == pytest.approx(
        (0.75 - cfg.h * om * 0.01, 0.02 + v * 0.01, math.pi / 2 + om * 0.01), rel=1e-9
    )
    # a restart forgets the commands of the previous tracking
    logic.on_estimate(_est(2, stale=True), 0.02)
    logic.on_estimate(_est(3), 0.03)
    assert len(logic.predictor._history) == 1


def test_delay_compensation_is_refused_for_voltage_laws():
    with pytest.raises(ConfigError, match="wheel-speed laws"):
        ControllerConfig(law="cta", predict_ms=50.0)
    for bad in (-1.0, 1001.0, math.nan):
        with pytest.raises(ConfigError, match="predict_ms"):
            ControllerConfig(predict_ms=bad)
