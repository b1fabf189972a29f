"""The controller stops while the gateway (its actuator) is gone, and resumes cleanly.

Without it, a controller whose gateway died keeps integrating the error of a robot that cannot
move (the reference runs on): STA's eta grows by k2 per second, and the restarted gateway gets
a wound-up command.
"""

from __future__ import annotations

import math

import pytest

from components.controller.config import ControllerConfig
from components.controller.logic import ControllerLogic
from components.settings import ConfigError

T0 = 5_000_000_000
DT_NS = 10_000_000


def _est(k):
    return dict(
        seq=k,
        t_capture=T0 + k * DT_NS,
        t=T0 + k * DT_NS,
        a=[0.75, -0.08],
        theta=math.pi / 2,
        a_dot=[0.0, 0.0],
        theta_dot=0.0,
        p=[0.75, 0.02],
        p_dot=[0.0, 0.07],
        method="kf",
        stale=False,
    )


def test_gateway_loss_stops_tracking_and_its_return_restarts_with_integrators_reset():
    cfg = ControllerConfig()
    logic = ControllerLogic(cfg)
    logic.on_alive("gateway", True, 0.0)
    for k in range(100):  # 1 s of tracking
        assert logic.on_estimate(_est(k), k * 0.01) is not None
    assert logic.tracker.law.state["eta"] != (0.0, 0.0)
    logic.on_alive("estimator", False, 1.0)  # not the actuator: ignored
    assert logic.tracking
    logic.on_alive("gateway", False, 1.0)
    assert not logic.tracking and logic.actuator_down
    halt = logic.on_tick(1.0)
    assert halt["stopped"] and (halt["right"], halt["left"]) == (0.0, 0.0)
    assert "gateway is not alive" in halt["reason"]
    # Fresh estimates while the gateway is gone give no command and no reference.
    assert all(logic.on_estimate(_est(k), k * 0.01) is None for k in range(100, 300))
    assert logic.t_ref == pytest.approx(0.99)  # the reference time stood still
    logic.on_alive("gateway", True, 3.0)
    cmd, ref = logic.on_estimate(_est(300), 3.0)
    assert logic.starts == 2 and not cmd["stopped"]
    assert ref["t_ref"] == pytest.approx(0.99)  # recovery "resume"
    # Integrators restarted: one STA step of k2 = 0.5 for first_dt 10 ms from eta = 0.
    fresh = cfg.make_tracker()
    expected = fresh.update(0.99, 0.01, [0.75, 0.02], math.pi / 2)
    assert (cmd["right"], cmd["left"]) == (expected.right, expected.left)


def test_gateway_never_seen_does_not_block_and_empty_actuator_disables():
    logic = ControllerLogic(ControllerConfig())
    assert logic.on_estimate(_est(0), 0.0) is not None  # no token seen yet: tracks
    off = ControllerLogic(ControllerConfig(actuator=""))
    off.on_estimate(_est(0), 0.0)
    off.on_alive("gateway", False, 0.1)
    assert off.tracking and off.on_estimate(_est(1), 0.1) is not None


def test_actuator_must_be_a_name():
    with pytest.raises(ConfigError, match="actuator"):
        ControllerConfig(actuator=3)
