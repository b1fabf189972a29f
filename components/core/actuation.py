"""Wheel command -> MD25 mode-0 speed byte (thesis appendix A.2.1, eq. A.1) and back.

The thesis converts a wheel control input u (rad/s, at the output shaft) to rpm,
saturates it to +-W_SAT and maps it to an MD25 mode-0 register value (0..255, 128 = stop):

    W = u * 60 / (2 pi)                                   (fig. A.5)
    W <- clip(W, -W_SAT, +W_SAT),  W_SAT = 100 rpm
    PWM = 128 - 128 W / 200   if W >= 0                   (eq. A.1, as intended)
    PWM = 128 - 127 W / 200   if W <  0

The conditions printed with eq. A.1 are garbled ("0 >= W <= +W_SAT" and a second branch
"128 + 127 W / 200" that would send negative and positive speeds to the same side of 128).
The intended mapping is recovered from the MD25 register range: mode 0 spans 0..255 with
128 = stop, so the side below 128 has 128 steps (0..127) and the side above has 127 steps
(129..255). Full scale (200 rpm, the EMG30's measured maximum) must land on 0 for one sign
and on 255 for the other. With the first branch ``128 - 128 W/200`` for W >= 0 (W = 200 -> 0),
the second branch must be ``128 - 127 W/200`` for W < 0 (W = -200 -> 255): this is the only
reading that is continuous at W = 0, monotonic, and fills exactly the byte range. A positive
(forward) wheel speed therefore gives a byte *below* 128, which the MD25 documentation calls
reverse; that the thesis's motors are mounted so that this turns the wheels forward is this
project's inference from eq. A.1 (the thesis does not say; DESIGN.md section 4).

Rounding: the offset ``o = 128 W/200`` (or ``127 W/200``) is rounded to the nearest integer
with halves rounded *away from zero*, then ``byte = 128 - round(o)``; so the mapping is
odd-symmetric about 128 in the offset and e.g. -W_SAT = -100 rpm -> 128 + 63.5 -> 192, while
+W_SAT -> 64 exactly. Tiny speeds (|o| < 0.5, i.e. |W| < 0.78 rpm) give 128 (stop).

The voltage commands of thesis section 4.4 ("after a rescaling only eq. A.1 is needed") use
the same map with V_FULL volts in place of 200 rpm and V_SAT in place of W_SAT.

Saturation of a wheel *pair* (:func:`wheels_to_bytes`, what the gateway uses) is this
project's choice, not the thesis's: eq. A.1 clips each wheel on its own, which changes the
ratio of the two wheel speeds and so the curvature of the path whenever one wheel exceeds the
limit. Mode ``"scale"`` (the default) divides both wheels by the same factor so that the larger
one (in magnitude) lands on the limit and the ratio, signs included, is kept (the
curvature-preserving limit ros2_controllers users ask for); mode ``"clip"`` is eq. A.1's
per-wheel clip. Both report ``saturated`` when either wheel exceeded the limit.

Non-finite input (NaN, +-inf) raises :class:`ActuationError` and never becomes a byte.
Every function accepts a scalar (returns Python ``int``/``float``/``bool``) or an array-like
(returns numpy arrays of the same shape).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from components.core.checks import check_numbers

__all__ = [
    "RPM_PER_RAD_S",
    "SATURATION_MODES",
    "STOP_BYTE",
    "ActuationError",
    "ActuationParams",
    "byte_to_speed",
    "byte_to_volts",
    "speed_to_byte",
    "volts_to_byte",
    "wheels_to_bytes",
]

STOP_BYTE = 128
RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)
SATURATION_MODES = ("scale", "clip")  # this project's choice first (default); eq. A.1's second
COMMAND_KINDS = ("velocity", "voltage")


class ActuationError(ValueError):
    """A command or parameter that cannot be turned into (or read from) an MD25 byte."""


@dataclass(frozen=True)
class ActuationParams:
    """Parameters of eq. A.1.

    Attributes
    ----------
    w_sat_rpm : float
        Saturation W_SAT of the wheel speed, rpm (thesis: 100). 0 < w_sat_rpm <= full_rpm.
    full_rpm : float
        Wheel speed at full scale of the MD25 register (byte 0 or 255), rpm (thesis: 200).
    v_full : float
        Voltage at full scale (byte 0 or 255), V (battery nominal 12 V).
    v_sat : float
        Saturation of voltage commands, V. 0 < v_sat <= v_full.
    """

    w_sat_rpm: float = 100.0
    full_rpm: float = 200.0
    v_full: float = 12.0
    v_sat: float = 12.0

    def __post_init__(self) -> None:
        check_numbers(self, ("w_sat_rpm", "full_rpm", "v_full", "v_sat"), ActuationError)
        if self.w_sat_rpm > self.full_rpm:
            raise ActuationError(
                f"ActuationParams.w_sat_rpm={self.w_sat_rpm!r} exceeds full_rpm={self.full_rpm!r}"
            )
        if self.v_sat > self.v_full:
            raise ActuationError(
                f"ActuationParams.v_sat={self.v_sat!r} exceeds v_full={self.v_full!r}"
            )


def _as_float_array(value, what: str) -> tuple[np.ndarray, bool]:
    """Return (float array, is_scalar); reject non-numbers and non-finite values."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged sequences
        raise ActuationError(f"{what} must be a number, got {value!r}") from exc
    if raw.dtype.kind not in "iuf":  # bool, complex, str, object, ...
        raise ActuationError(f"{what} must be a real number, got {value!r}")
    arr = raw.astype(float)
    if not np.all(np.isfinite(arr)):
        raise ActuationError(f"{what} must be finite, got {value!r}")
    return arr, arr.ndim == 0


def _round_half_away(x: np.ndarray) -> np.ndarray:
    # round to nearest, halves away from zero (np.rint would round halves to even)
    return np.sign(x) * np.floor(np.abs(x) + 0.5)


def _scalar_to_byte(w: float, sat: float, full: float) -> tuple[int, bool]:
    """The scalar path of :func:`_to_byte` in plain floats (a gateway converts two numbers per
    command; numpy costs about 50 us per call on scalars). Same operations, same order, so the
    same result as the array path (tested on every byte boundary)."""
    saturated = abs(w) > sat  # |W| > W_SAT
    w = min(max(w, -sat), sat)  # W <- sat(W)
    offset = 128.0 * w / full if w >= 0 else 127.0 * w / full
    rounded = math.floor(abs(offset) + 0.5)  # halves away from zero
    byte = 128 - (rounded if offset > 0 else -rounded if offset < 0 else 0)  # eq. A.1
    return min(max(byte, 0), 255), saturated


def _plain_number(value) -> float | None:
    """``value`` as float if it is a plain finite Python int/float, else None (slow path)."""
    if type(value) is float or type(value) is int:
        v = float(value)
        if math.isfinite(v):
            return v
    return None


def _to_byte(value, sat: float, full: float, what: str):
    v = _plain_number(value)
    if v is not None:
        return _scalar_to_byte(v, sat, full)
    arr, scalar = _as_float_array(value, what)
    saturated = np.abs(arr) > sat  # |W| > W_SAT
    w = np.clip(arr, -sat, sat)  # W <- sat(W)
    offset = np.where(w >= 0, 128.0 * w / full, 127.0 * w / full)
    byte = 128 - _round_half_away(offset)  # eq. A.1
    byte = np.clip(byte, 0, 255).astype(np.int64)
    if scalar:
        return int(byte), bool(saturated)
    return byte, saturated


def _from_byte(byte, full: float):
    arr = np.asarray(byte)
    integral = arr.dtype.kind in "iu" or (
        arr.dtype.kind == "f" and np.all(np.isfinite(arr)) and np.all(arr == np.round(arr))
    )
    if not integral or np.any(arr < 0) or np.any(arr > 255):
        raise ActuationError(f"byte must be an integer 0..255, got {byte!r}")
    offset = 128.0 - arr.astype(float)
    # inverse of eq. A.1: W = (128 - PWM) * 200/128 below 128, (128 - PWM) * 200/127 above
    w = np.where(offset >= 0, offset * full / 128.0, offset * full / 127.0)
    return (float(w), True) if arr.ndim == 0 else (w, False)


def speed_to_byte(u_rad_s, params: ActuationParams = ActuationParams()):
    """Wheel speed u (rad/s) -> (MD25 mode-0 byte, saturated) by eq. A.1.

    ``saturated`` is True when |W| > W_SAT (the command was clipped).
    E.g. 0 -> (128, False); +100 rpm -> (64, False); -100 rpm -> (192, False);
    +150 rpm -> (64, True).

    Raises
    ------
    ActuationError
        If ``u_rad_s`` is not a finite number (or array of finite numbers).
    """
    u = _plain_number(u_rad_s)
    if u is not None:
        rpm = min(max(u, -1e9), 1e9) * RPM_PER_RAD_S  # W = u 60 / (2 pi)
        return _scalar_to_byte(rpm, params.w_sat_rpm, params.full_rpm)
    arr, _ = _as_float_array(u_rad_s, "wheel speed")
    # clip far beyond any saturation first, so that a huge finite speed cannot overflow
    rpm = np.clip(arr, -1e9, 1e9) * RPM_PER_RAD_S  # W = u 60 / (2 pi)
    return _to_byte(rpm, params.w_sat_rpm, params.full_rpm, "wheel speed")


def volts_to_byte(v, params: ActuationParams = ActuationParams()):
    """Motor voltage V (robot's sense) -> (MD25 byte, saturated): eq. A.1 with V_FULL, V_SAT.

    byte = 128 - 128 V / V_FULL (V >= 0), 128 - 127 V / V_FULL (V < 0), |V| <= V_SAT.
    """
    return _to_byte(v, params.v_sat, params.v_full, "voltage")


def byte_to_speed(byte, params: ActuationParams = ActuationParams()):
    """MD25 byte -> wheel speed (rad/s) that eq. A.1 maps to this byte (inverse, no saturation).

    byte < 128 -> positive speed: W = (128 - byte) * full_rpm / 128;
    byte > 128 -> negative speed: W = (128 - byte) * full_rpm / 127.
    """
    w, scalar = _from_byte(byte, params.full_rpm)
    u = w / RPM_PER_RAD_S
    return float(u) if scalar else u


def byte_to_volts(byte, params: ActuationParams = ActuationParams()):
    """MD25 byte -> voltage (V, robot's sense) that :func:`volts_to_byte` maps to it."""
    v, scalar = _from_byte(byte, params.v_full)
    return float(v) if scalar else v


def _finite_scalar(value, what: str) -> float:
    v = _plain_number(value)
    if v is not None:
        return v
    arr, scalar = _as_float_array(value, what)
    if not scalar:
        raise ActuationError(f"{what} must be a single number, got {value!r}")
    return float(arr)


def wheels_to_bytes(
    right,
    left,
    params: ActuationParams = ActuationParams(),
    *,
    kind: str = "velocity",
    saturation: str = "scale",
) -> tuple[int, int, bool]:
    """One wheel pair -> (byte motor 1 = right, byte motor 2 = left, saturated).

    ``kind`` is ``"velocity"`` (rad/s, eq. A.1 with W_SAT) or ``"voltage"`` (V, the voltage
    map with V_SAT). ``saturated`` is True when either wheel exceeded the limit.

    ``saturation`` is this project's choice (see the module docstring): ``"scale"`` (default)
    divides both wheels by max(|right|, |left|) / limit when that exceeds 1, so the larger one
    lands on the limit and right/left (signs included) is kept, up to the byte's rounding;
    ``"clip"`` clips each wheel on its own as the thesis's eq. A.1 does, which changes the
    ratio (and so the path's curvature). Below the limit both modes give the same bytes as
    :func:`speed_to_byte` / :func:`volts_to_byte`.

    E.g. right 30 rad/s, left 15 rad/s, W_SAT = 100 rpm: ``"scale"`` -> (64, 96, True)
    (100 and 50 rpm, offsets 64:32 = 2:1); ``"clip"`` -> (64, 64, True).

    Raises
    ------
    ActuationError
        If a wheel is not a finite number, or ``kind`` / ``saturation`` is unknown.
    """
    if saturation not in SATURATION_MODES:
        raise ActuationError(f"saturation must be one of {SATURATION_MODES}, got {saturation!r}")
    if kind == "velocity":
        to_byte, sat, full, scale, what = (
            speed_to_byte,
            params.w_sat_rpm,
            params.full_rpm,
            RPM_PER_RAD_S,
            "wheel speed",
        )
    elif kind == "voltage":
        to_byte, sat, full, scale, what = volts_to_byte, params.v_sat, params.v_full, 1.0, "voltage"
    else:
        raise ActuationError(f"kind must be one of {COMMAND_KINDS}, got {kind!r}")
    r, lft = _finite_scalar(right, what), _finite_scalar(left, what)
    if saturation == "scale":
        peak = max(abs(r), abs(lft))
        if peak * scale > sat:  # |W| > W_SAT (rpm) or |V| > V_SAT, as the per-wheel maps test
            # r / peak is in [-1, 1] (no overflow for huge finite commands) and exactly +-1 for
            # the larger wheel, which so lands exactly on the limit
            b1, _ = _scalar_to_byte((r / peak) * sat, sat, full)
            b2, _ = _scalar_to_byte((lft / peak) * sat, sat, full)
            return b1, b2, True
    b1, s1 = to_byte(r, params)  # motor 1 = right wheel
    b2, s2 = to_byte(lft, params)  # motor 2 = left wheel
    return b1, b2, s1 or s2
