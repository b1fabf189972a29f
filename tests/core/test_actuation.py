"""Eq. A.1 bytes at the boundaries, hand-derived (thesis appendix A.2.1)."""

import math

import numpy as np
import pytest

from components.core.actuation import (
    SATURATION_MODES,
    ActuationError,
    ActuationParams,
    byte_to_speed,
    byte_to_volts,
    speed_to_byte,
    volts_to_byte,
    wheels_to_bytes,
)

RPM = 2 * math.pi / 60  # rad/s per rpm


def test_zero_speed_is_stop_byte():
    assert speed_to_byte(0.0) == (128, False)
    assert speed_to_byte(-0.0) == (128, False)


def test_plus_w_sat_gives_64():
    # 128 - 128 * 100 / 200 = 64
    assert speed_to_byte(100 * RPM) == (64, False)


def test_minus_w_sat_gives_192_rounded_half_away():
    # 128 - 127 * (-100) / 200 = 191.5 -> offset -63.5 rounds away from zero to -64 -> 192
    assert speed_to_byte(-100 * RPM) == (192, False)


def test_beyond_w_sat_saturates():
    assert speed_to_byte(150 * RPM) == (64, True)
    assert speed_to_byte(-1e6) == (192, True)
    assert speed_to_byte(1e300) == (64, True)


def test_forward_speed_gives_byte_below_128():
    byte, _ = speed_to_byte(1.0)  # 1 rad/s = 9.549 rpm -> 128 - 6.11 -> 122
    assert byte == 122


def test_tiny_speeds_round_to_stop():
    # |offset| < 0.5 <=> |W| < 0.5 * 200/128 = 0.78125 rpm
    assert speed_to_byte(0.78 * RPM)[0] == 128
    assert speed_to_byte(-0.78 * RPM)[0] == 128  # 127*0.78/200 = 0.495
    assert speed_to_byte(0.79 * RPM)[0] == 127
    assert speed_to_byte(1e-12)[0] == 128


def test_full_scale_params_reach_0_and_255():
    p = ActuationParams(w_sat_rpm=200.0)
    assert speed_to_byte(200 * RPM, p) == (0, False)
    assert speed_to_byte(-200 * RPM, p) == (255, False)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "1.0", None, True, 1j])
def test_non_finite_or_non_number_speed_raises(bad):
    with pytest.raises(ActuationError):
        speed_to_byte(bad)
    with pytest.raises(ActuationError):
        volts_to_byte(bad)


def test_actuation_error_is_value_error():
    assert issubclass(ActuationError, ValueError)


def test_vectorised_matches_scalar():
    u = np.array([0.0, 100 * RPM, -100 * RPM, 5.0, -5.0, 50.0])
    bytes_, sat = speed_to_byte(u)
    assert bytes_.tolist() == [speed_to_byte(float(x))[0] for x in u]
    assert sat.tolist() == [False, False, False, False, False, True]


def test_vectorised_nan_raises():
    with pytest.raises(ActuationError):
        speed_to_byte(np.array([0.0, np.nan]))


def test_volts_to_byte():
    assert volts_to_byte(0.0) == (128, False)
    assert volts_to_byte(12.0) == (0, False)  # 128 - 128 * 12/12
    assert volts_to_byte(-12.0) == (255, False)  # 128 + 127
    assert volts_to_byte(6.0) == (64, False)
    assert volts_to_byte(-6.0) == (192, False)  # 128 + 63.5 -> 192
    assert volts_to_byte(20.0) == (0, True)
    p = ActuationParams(v_sat=6.0)
    assert volts_to_byte(9.0, p) == (64, True)


def test_byte_to_speed_inverse():
    assert byte_to_speed(128) == 0.0
    assert byte_to_speed(64) == pytest.approx(100 * RPM)
    assert byte_to_speed(0) == pytest.approx(200 * RPM)
    assert byte_to_speed(255) == pytest.approx(-200 * RPM)
    assert byte_to_volts(0) == pytest.approx(12.0)
    assert byte_to_volts(255) == pytest.approx(-12.0)


def test_round_trip_all_bytes_full_scale():
    p = ActuationParams(w_sat_rpm=200.0)
    b = np.arange(256)
    back, _ = speed_to_byte(byte_to_speed(b, p), p)
    assert back.tolist() == b.tolist()


@pytest.mark.parametrize("bad", [-1, 256, 1.5, math.nan, "a", True])
def test_bad_byte_raises(bad):
    with pytest.raises(ActuationError):
        byte_to_speed(bad)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"w_sat_rpm": 0.0},
        {"w_sat_rpm": 300.0},
        {"full_rpm": math.nan},
        {"v_full": -1.0},
        {"v_sat": 13.0},
        {"v_sat": "12"},
    ],
)
def test_bad_params_raise(kwargs):
    with pytest.raises(ActuationError):
        ActuationParams(**kwargs)


def test_scalar_fast_path_equals_the_array_path():
    # Plain floats take a pure-Python path; numpy scalars and arrays the vectorised one.
    # Every byte boundary (offset k + 0.5) and its neighbours, both signs, both maps.
    p = ActuationParams()
    halves = [(k + 0.5) * 200.0 / 128.0 for k in range(-130, 130)]
    halves += [(k + 0.5) * 200.0 / 127.0 for k in range(-130, 130)]
    rpm = np.array([w + d for w in halves for d in (-1e-9, 0.0, 1e-9)] + [0.0, -0.0, 1e300])
    u = rpm / RPM
    b_arr, s_arr = speed_to_byte(u, p)
    assert [speed_to_byte(float(x), p) for x in u] == list(
        zip(b_arr.tolist(), s_arr.tolist(), strict=True)
    )
    assert [speed_to_byte(np.float32(x), p)[0] for x in u[:50]] == [
        speed_to_byte(float(np.float32(x)), p)[0] for x in u[:50]
    ]
    v = rpm * 12.0 / 200.0
    b_arr, s_arr = volts_to_byte(v, p)
    assert [volts_to_byte(float(x), p) for x in v] == list(
        zip(b_arr.tolist(), s_arr.tolist(), strict=True)
    )
    assert speed_to_byte(3) == speed_to_byte(3.0) and volts_to_byte(-6) == (192, False)
    assert isinstance(speed_to_byte(1.0)[0], int) and isinstance(speed_to_byte(1.0)[1], bool)


# ---- wheel pairs: saturation that keeps the path's curvature (this project's choice)
# W_SAT = 100 rpm, full scale 200 rpm; right 30 rad/s = 286.5 rpm, left 15 rad/s = 143.2 rpm.


def _dist(pair):
    b1, b2, _ = pair
    return abs(b1 - 128), abs(b2 - 128)


def test_pair_scale_keeps_the_2_to_1_ratio():
    # scale: factor 100/286.5 -> 100 and 50 rpm -> offsets 64 and 32 -> bytes 64, 96
    assert wheels_to_bytes(30.0, 15.0) == (64, 96, True)
    assert wheels_to_bytes(30.0, 15.0, saturation="scale") == (64, 96, True)
    assert _dist(wheels_to_bytes(30.0, 15.0)) == (64, 32)  # 2:1


def test_pair_clip_is_eq_a1_per_wheel():
    # clip: both beyond 100 rpm -> both 64, the ratio becomes 1:1 (a straight line)
    assert wheels_to_bytes(30.0, 15.0, saturation="clip") == (64, 64, True)
    assert _dist(wheels_to_bytes(30.0, 15.0, saturation="clip")) == (64, 64)
    assert wheels_to_bytes(30.0, 15.0, saturation="clip")[:2] == (
        speed_to_byte(30.0)[0],
        speed_to_byte(15.0)[0],
    )


def test_pair_voltage_scale_and_clip():
    # V_SAT = V_FULL = 12 V: 24 V, 12 V -> scale: 12, 6 V -> offsets 128, 64 -> bytes 0, 64
    assert wheels_to_bytes(24.0, 12.0, kind="voltage") == (0, 64, True)
    assert _dist(wheels_to_bytes(24.0, 12.0, kind="voltage")) == (128, 64)  # 2:1
    assert wheels_to_bytes(24.0, 12.0, kind="voltage", saturation="clip") == (0, 0, True)
    p = ActuationParams(v_sat=6.0)  # 12 V, 3 V -> scale: 6, 1.5 V -> offsets 64, 16
    assert wheels_to_bytes(12.0, 3.0, p, kind="voltage") == (64, 112, True)
    # clip: only the right wheel is cut (12 -> 6 V), the left keeps 3 V: 4:1 becomes 2:1
    assert wheels_to_bytes(12.0, 3.0, p, kind="voltage", saturation="clip") == (64, 96, True)


def test_pair_opposite_signs_keep_the_signed_ratio():
    # 30, -15 rad/s -> 100, -50 rpm -> offsets 64, -31.75 -> -32: bytes 64, 160
    assert wheels_to_bytes(30.0, -15.0) == (64, 160, True)
    assert wheels_to_bytes(-30.0, 15.0) == (192, 96, True)  # -100 rpm -> 192, +50 -> 96
    assert wheels_to_bytes(-15.0, 30.0) == (160, 64, True)  # the larger wheel is the left
    assert wheels_to_bytes(30.0, -15.0, saturation="clip") == (64, 192, True)
    # turning on the spot stays on the spot
    assert wheels_to_bytes(40.0, -40.0) == wheels_to_bytes(40.0, -40.0, saturation="clip")


def test_pair_one_wheel_zero():
    assert wheels_to_bytes(30.0, 0.0) == (64, 128, True)
    assert wheels_to_bytes(0.0, -30.0) == (128, 192, True)
    assert wheels_to_bytes(30.0, 0.0, saturation="clip") == (64, 128, True)


def test_pair_huge_finite_commands_keep_the_ratio():
    assert wheels_to_bytes(1e300, 5e299) == (64, 96, True)
    assert wheels_to_bytes(1.7e308, -1.7e308) == (64, 192, True)


@pytest.mark.parametrize(
    ("right", "left"),
    [(0.0, 0.0), (100 * RPM, -100 * RPM), (50 * RPM, -25 * RPM), (1.0, 7.3), (-10.4, 10.4)],
)
@pytest.mark.parametrize("kind", ["velocity", "voltage"])
def test_pair_below_the_limit_scale_equals_clip(right, left, kind):
    scaled = wheels_to_bytes(right, left, kind=kind)
    assert scaled == wheels_to_bytes(right, left, kind=kind, saturation="clip")
    assert scaled[2] is False
    one = speed_to_byte if kind == "velocity" else volts_to_byte
    assert scaled[:2] == (one(right)[0], one(left)[0])


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "1.0", None, True, [1.0, 2.0]])
@pytest.mark.parametrize("saturation", ["scale", "clip"])
@pytest.mark.parametrize("kind", ["velocity", "voltage"])
def test_pair_rejects_non_finite_or_non_numbers(bad, saturation, kind):
    for right, left in ((bad, 1.0), (40.0, bad)):  # a beyond-limit partner does not hide it
        with pytest.raises(ActuationError):
            wheels_to_bytes(right, left, kind=kind, saturation=saturation)


def test_pair_rejects_unknown_mode_or_kind():
    with pytest.raises(ActuationError, match=r"saturation.*'bogus'"):
        wheels_to_bytes(1.0, 1.0, saturation="bogus")
    with pytest.raises(ActuationError, match=r"kind.*'torque'"):
        wheels_to_bytes(1.0, 1.0, kind="torque")
    assert SATURATION_MODES == ("scale", "clip")
