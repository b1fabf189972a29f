"""EMG30 model against its datasheet (Devantech EMG30 specification)."""

from __future__ import annotations

import math

import pytest

from firmware_sim.config import EMG30Params
from firmware_sim.emg30 import EMG30, MotorRig

RPM = math.pi / 30
RATED_TORQUE = 1.5 * 9.80665 / 100  # 1.5 kg cm in N m


def settle(
    load: float, volts: float = 12.0, params: EMG30Params | None = None, seconds: float = 3.0
) -> MotorRig:
    rig = MotorRig(params)
    for _ in range(round(seconds / 1e-3)):
        rig.step(volts, 1e-3, load)
    return rig


def test_no_load_speed_and_current_within_5_percent():
    rig = settle(0.0)
    assert rig.omega == pytest.approx(216 * RPM, rel=0.05)
    assert rig.motor.current == pytest.approx(0.150, rel=0.05)


def test_rated_torque_speed_and_current_within_10_percent():
    rig = settle(RATED_TORQUE)
    assert rig.omega == pytest.approx(170 * RPM, rel=0.10)
    assert rig.motor.current == pytest.approx(0.530, rel=0.10)


def test_stall_current_within_5_percent():
    rig = settle(10.0)  # far beyond the stall torque: the shaft never moves
    assert rig.omega == 0.0
    assert rig.motor.current == pytest.approx(2.5, rel=0.05)


def test_fitted_steady_state_matches_hand_derivation():
    # w = (V - R i)/Ke with i = (b w + Tc)/Kt  =>  w = (V Kt - R Tc) / (Ke Kt + R b)
    p = EMG30Params()
    w = (12 * p.Kt - p.R * p.Tc) / (p.Ke * p.Kt + p.R * p.b)
    assert settle(0.0).omega == pytest.approx(w, rel=1e-3)
    assert w / RPM == pytest.approx(209.2, abs=0.2)


def test_electrical_time_constant_is_l_over_r():
    m = EMG30()
    tau = m.params.L / m.params.R
    m.electrical_step(12.0, 0.0, tau)  # locked rotor, one time constant
    assert m.current == pytest.approx(2.5 * (1 - math.exp(-1)), rel=1e-9)


def test_encoder_gives_360_counts_per_output_turn():
    m = EMG30()
    assert m.counts(2 * math.pi) == 360
    assert m.counts(-2 * math.pi) == -360
    assert m.counts(2 * math.pi / 360 * 0.5) == 0


def test_two_units_may_differ():
    slow = EMG30Params().scaled(1.05)  # 5 % larger Ke, Kt -> about 5 % slower
    assert settle(0.0, params=slow).omega < settle(0.0).omega * 0.97


def test_coulomb_friction_holds_a_small_drive():
    p = EMG30Params()
    v_hold = 0.9 * p.Tc / p.Kt * p.R  # current 0.9 Tc/Kt: torque below Coulomb friction
    assert settle(0.0, volts=v_hold, seconds=0.5).omega == 0.0
