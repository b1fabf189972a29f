"""Parameters of the emulated hardware: frozen dataclasses with validation, loaded from TOML.

Every value has a unit in its name or its comment and a source (the MD25 documentation, the
EMG30 datasheet, the ESP8266 Arduino core, the thesis's table A.1, or "(estimate)" where nobody
published a figure).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_type_hints

from firmware_sim.errors import ConfigError


def _positive(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ConfigError(f"{name} must be a finite number > 0, got {value!r}")


def _non_negative(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
        raise ConfigError(f"{name} must be a finite number >= 0, got {value!r}")


def _finite(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value)):
        raise ConfigError(f"{name} must be a finite number, got {value!r}")


def _pair(name: str, value: tuple, check=_finite) -> None:
    if not (isinstance(value, tuple | list) and len(value) == 2):
        raise ConfigError(f"{name} must be a pair [right, left], got {value!r}")
    for i, v in enumerate(value):
        check(f"{name}[{i}]", v)


def _host(name: str, value: object) -> None:
    """A host name or address: a non-empty string without spaces, ':' only inside [IPv6]."""
    if not (isinstance(value, str) and value and value.isprintable()) or any(
        c.isspace() for c in value
    ):
        raise ConfigError(f"{name} must be a host name or address, got {value!r}")
    if len(value) > 253:
        raise ConfigError(f"{name} is longer than 253 characters: {value[:40]!r}...")


def parse_source(name: str, text: object) -> tuple[str, int | None]:
    """``"HOST"`` or ``"HOST:PORT"`` (``"[::1]:PORT"`` for IPv6) -> (host, port or None)."""
    if not isinstance(text, str):
        raise ConfigError(f"{name} must be 'HOST' or 'HOST:PORT', got {text!r}")
    host, port_s = text, ""
    if text.startswith("["):
        end = text.find("]")
        if end < 0 or (end + 1 < len(text) and text[end + 1] != ":"):
            raise ConfigError(f"{name} must be 'HOST' or 'HOST:PORT', got {text!r}")
        host, port_s = text[1:end], text[end + 2 :]
    elif text.count(":") == 1:
        host, port_s = text.split(":")
        if not port_s:
            raise ConfigError(f"{name}: missing port after ':' in {text!r}")
    _host(name, host)
    if port_s == "":
        return host, None
    if not (port_s.isdigit() and 0 < int(port_s) <= 65535):
        raise ConfigError(f"{name}: port must be 1..65535, got {port_s!r} in {text!r}")
    return host, int(port_s)


@dataclass(frozen=True)
class EMG30Params:
    """One EMG30 gear motor, referred to the output shaft (after the 30:1 gearbox).

    Fitted to the EMG30 datasheet (Devantech: 12 V, no load 216 rpm / 150 mA, rated
    1.5 kg cm at 170 rpm / 530 mA, stall 2.5 A):

    * ``R = 12 V / 2.5 A = 4.8 ohm`` (stall current exact);
    * ``Ke = 0.515 V s/rad`` splits the datasheet's inconsistent no-load (0.499) and rated
      (0.531) back-EMF constants, so both speeds are off by 3.2 % (209 and 175 rpm);
    * ``Kt = 0.3824 N m/A`` and ``Tc = 0.0463 N m`` make both currents exact
      (``Kt (i1 - i0) = tau_rated + b (w1 - w0)``, ``Tc = Kt i0 - b w0``); Kt < Ke is read as a
      gearbox efficiency of Kt/Ke = 0.74 (torque-proportional loss);
    * ``b = 5.05e-4 N m s/rad`` viscous friction (one author's value derived from the datasheet
      in a public MATLAB vehicle model, ``CONFIG_MODEL.m``; not a vendor figure);
    * ``J = 3.65e-4 kg m^2`` (that model's identified value; an estimate for us);
    * ``L = 2.5 mH`` estimate (not published; small 12 V motors are 1-5 mH).
    """

    R: float = 4.8  # ohm
    L: float = 2.5e-3  # henry (estimate)
    Ke: float = 0.515  # V s/rad at the output shaft
    Kt: float = 0.3824  # N m/A at the output shaft (includes gearbox efficiency)
    b: float = 5.05e-4  # N m s/rad viscous
    Tc: float = 0.0463  # N m Coulomb
    J: float = 3.65e-4  # kg m^2 at the output shaft (rotor reflected + gearbox + hub)
    gear_ratio: float = 30.0  # informative: constants above are already output referred
    counts_per_turn: int = 360  # encoder counts per output-shaft turn (EMG30 datasheet)

    def __post_init__(self) -> None:
        for name in ("R", "L", "Ke", "Kt", "J", "gear_ratio"):
            _positive(f"EMG30Params.{name}", getattr(self, name))
        for name in ("b", "Tc"):
            _non_negative(f"EMG30Params.{name}", getattr(self, name))
        if not (isinstance(self.counts_per_turn, int) and self.counts_per_turn > 0):
            raise ConfigError(
                f"EMG30Params.counts_per_turn must be an int > 0, got {self.counts_per_turn!r}"
            )

    def scaled(self, factor: float) -> EMG30Params:
        """A unit differing from the nominal one: torque and EMF constants scaled by ``factor``."""
        _positive("motor scale factor", factor)
        return dataclasses.replace(self, Ke=self.Ke * factor, Kt=self.Kt * factor)


@dataclass(frozen=True)
class BodyParams:
    """The robot body. r and d from the thesis table A.1; d is the full distance between the
    wheels (thesis eq. 2.2: a2 = r/d, "d the distance between the wheels"), so the yaw rate is
    ``r (w_r - w_l) / d``. Mass and yaw inertia are estimates (not in the thesis): SLA 12 V 4 Ah
    battery (~1.4 kg) + MD25 + 2 EMG30 + chassis ~ 2.5 kg; a 0.30 x 0.25 m plate gives
    I_z = m (a^2 + b^2) / 12 ~ 0.03 kg m^2. Centre of mass at point a."""

    r: float = 0.05  # m wheel radius
    d: float = 0.275  # m distance between the wheels (full track)
    h: float = 0.1  # m offset of point p ahead of point a (table A.1)
    mass: float = 2.5  # kg (estimate)
    inertia: float = 0.03  # kg m^2 yaw inertia about point a (estimate)
    polarity: tuple[int, int] = (-1, -1)  # motor mounting (right, left): MD25 sense -> robot

    def __post_init__(self) -> None:
        for name in ("r", "d", "h", "mass", "inertia"):
            _positive(f"BodyParams.{name}", getattr(self, name))
        if not (len(self.polarity) == 2 and all(p in (-1, 1) for p in self.polarity)):
            raise ConfigError(f"BodyParams.polarity must be two of +1/-1, got {self.polarity!r}")


@dataclass(frozen=True)
class BatteryParams:
    """12 V 4 Ah sealed lead-acid battery (thesis A.2.2). With ``sag`` off the terminal voltage
    is ``nominal_v``. With ``sag`` on: open-circuit voltage falls linearly from ``v_full`` to
    ``v_empty`` with the charge drawn, minus ``r_internal`` times the total motor current
    (typical SLA figures, estimates)."""

    nominal_v: float = 12.0  # V without sag
    sag: bool = False
    capacity_ah: float = 4.0
    v_full: float = 12.7  # V open circuit at 100 % charge
    v_empty: float = 11.8  # V open circuit at 0 % (50 % depth is the usual limit)
    r_internal: float = 0.05  # ohm
    state_of_charge: float = 1.0  # initial, 0..1
    logic_current: float = 0.1  # A drawn by MD25 logic + ESPino (only with sag)

    def __post_init__(self) -> None:
        for name in ("nominal_v", "capacity_ah", "v_full", "v_empty"):
            _positive(f"BatteryParams.{name}", getattr(self, name))
        for name in ("r_internal", "logic_current"):
            _non_negative(f"BatteryParams.{name}", getattr(self, name))
        if not (0.0 <= self.state_of_charge <= 1.0):
            raise ConfigError(
                f"BatteryParams.state_of_charge must be in [0, 1], got {self.state_of_charge!r}"
            )
        if not isinstance(self.sag, bool):
            raise ConfigError(f"BatteryParams.sag must be a bool, got {self.sag!r}")


@dataclass(frozen=True)
class DisturbanceParams:
    """Optional disturbances, all off by default.

    * ``slip``: kinematic slip ratio per wheel (right, left), 0..0.9: the ground speed of a wheel
      is ``(1 - slip) r w`` (traction limits are not modelled).
    * ``load_torque``: constant external torque at each wheel (N m, robot sense: positive pushes
      the wheel forward), e.g. a slope or a matched disturbance.
    * ``rolling_resistance``: torque at each wheel opposing its motion (N m).
    """

    slip: tuple[float, float] = (0.0, 0.0)
    load_torque: tuple[float, float] = (0.0, 0.0)
    rolling_resistance: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        _pair("DisturbanceParams.slip", self.slip)
        if not all(0.0 <= s <= 0.9 for s in self.slip):
            raise ConfigError(f"DisturbanceParams.slip must be in [0, 0.9], got {self.slip!r}")
        _pair("DisturbanceParams.load_torque", self.load_torque)
        _pair("DisturbanceParams.rolling_resistance", self.rolling_resistance, _non_negative)


@dataclass(frozen=True)
class MD25Config:
    """MD25 boot configuration and emulation choices (MD25 documentation).

    ``mode``/``accel``/``regulation``/``timeout`` are what the ESPino firmware writes at boot.
    The regulator (UNCONFIRMED in the docs) is ours: every ``reg_period_s`` it measures the
    encoder rate over ``reg_window`` periods and sets duty = demand/128 (feed-forward, the same
    as regulation off) + PI on (target - measured) rad/s, target = demand/128 * ``full_rpm``.
    """

    mode: int = 0
    accel: int = 5
    regulation: bool = True
    timeout: bool = True
    address: int = 0x58  # 7-bit (8-bit 0xB0)
    revision: int = 4  # software revision register 13 (>= 2 has the timeout commands)
    full_rpm: float = 200.0  # wheel rpm for demand 128 with regulation on (geduino hint ~195)
    reg_period_s: float = 0.01
    reg_window: int = 5
    kp: float = 0.02  # duty per rad/s
    ki: float = 0.25  # duty per rad
    timeout_s: float = 2.0
    current_tau_s: float = 0.02  # averaging of the current reading

    def __post_init__(self) -> None:
        if self.mode not in (0, 1, 2, 3):
            raise ConfigError(f"MD25Config.mode must be 0..3, got {self.mode!r}")
        if not (isinstance(self.accel, int) and 1 <= self.accel <= 10):
            raise ConfigError(f"MD25Config.accel must be an int 1..10, got {self.accel!r}")
        for name in ("regulation", "timeout"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"MD25Config.{name} must be a bool, got {getattr(self, name)!r}")
        if self.address not in range(0x58, 0x60):
            raise ConfigError(f"MD25Config.address must be 7-bit 0x58..0x5F, got {self.address!r}")
        if not (isinstance(self.revision, int) and 0 <= self.revision <= 255):
            raise ConfigError(f"MD25Config.revision must be 0..255, got {self.revision!r}")
        for name in ("full_rpm", "reg_period_s", "timeout_s", "current_tau_s"):
            _positive(f"MD25Config.{name}", getattr(self, name))
        for name in ("kp", "ki"):
            _non_negative(f"MD25Config.{name}", getattr(self, name))
        if not (isinstance(self.reg_window, int) and self.reg_window >= 1):
            raise ConfigError(f"MD25Config.reg_window must be an int >= 1, got {self.reg_window!r}")


@dataclass(frozen=True)
class EspinoConfig:
    """The ESPino firmware. ``compat`` False (default): a datagram whose length is not 2 is
    counted and dropped. ``compat`` True: what a typical ``Udp.read(buf, 2)`` firmware does
    (ESP8266 Arduino core WiFiUDP): a longer datagram gives its first 2 bytes, a 1-byte
    datagram updates buf[0] and leaves buf[1] stale, an empty one is ignored (parsePacket()
    returns 0)."""

    udp_port: int = 8888
    host: str = "127.0.0.1"
    compat: bool = False
    i2c_hz: float = 100_000.0  # Wire default on the ESP8266 (ESP8266 Arduino core)
    allow_from: tuple[str, ...] = ()  # "HOST" or "HOST:PORT" sources; empty = any source

    def __post_init__(self) -> None:
        if isinstance(self.udp_port, bool) or not (
            isinstance(self.udp_port, int) and 0 <= self.udp_port <= 65535
        ):
            raise ConfigError(f"EspinoConfig.udp_port must be 0..65535, got {self.udp_port!r}")
        _host("EspinoConfig.host", self.host)
        if not isinstance(self.allow_from, tuple | list):
            raise ConfigError(
                f"EspinoConfig.allow_from must be a list of 'HOST[:PORT]', got {self.allow_from!r}"
            )
        for i, item in enumerate(self.allow_from):
            parse_source(f"EspinoConfig.allow_from[{i}]", item)
        _positive("EspinoConfig.i2c_hz", self.i2c_hz)
        if not (1_000 <= self.i2c_hz <= 800_000):
            raise ConfigError(f"EspinoConfig.i2c_hz must be 1 kHz..800 kHz, got {self.i2c_hz!r}")


@dataclass(frozen=True)
class SimConfig:
    """The whole emulated robot: physics step, truth rate, initial pose and its parts.

    The initial pose is point a. The thesis does not state the experiments' initial conditions
    (its simulations of the same circle start at x=-0.7, y=+0.7, theta=0); the default is the
    origin."""

    physics_hz: float = 1000.0
    truth_hz: float = 200.0
    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    seed: int = 0
    motor_scale: tuple[float, float] = (1.0, 1.0)  # per-unit spread of Ke/Kt (right, left)
    motor: EMG30Params = field(default_factory=EMG30Params)
    body: BodyParams = field(default_factory=BodyParams)
    battery: BatteryParams = field(default_factory=BatteryParams)
    disturbance: DisturbanceParams = field(default_factory=DisturbanceParams)
    md25: MD25Config = field(default_factory=MD25Config)
    espino: EspinoConfig = field(default_factory=EspinoConfig)

    def __post_init__(self) -> None:
        _positive("SimConfig.physics_hz", self.physics_hz)
        _positive("SimConfig.truth_hz", self.truth_hz)
        if self.truth_hz > self.physics_hz:
            raise ConfigError(
                f"SimConfig.truth_hz ({self.truth_hz}) must not exceed "
                f"physics_hz ({self.physics_hz})"
            )
        for name in ("x", "y", "theta"):
            _finite(f"SimConfig.{name}", getattr(self, name))
        _pair("SimConfig.motor_scale", self.motor_scale, _positive)


@dataclass(frozen=True)
class CameraMapping:
    """World metres (point a, right-handed, theta counter-clockwise) -> camera.

    Pixels (640 x 480, image y grows downwards as in reacTIVision)::

        u = h_a + px_per_m * x
        v = k_a - px_per_m * y        (flip_y True, default: world y up = image up)
        v = k_a + px_per_m * y        (flip_y False)
        angle = (-theta) mod 2 pi     (flip_y True: the image angle turns the other way)
        angle = theta mod 2 pi        (flip_y False)

    TUIO normalised coordinates are ``x_n = u / width_px``, ``y_n = v / height_px``; 'M' frames
    carry u, v in pixels. h_a = 318, k_a = 225 are the thesis's centring (appendix A.3.3), so the
    inverse is ``x = (u - h_a) / px_per_m``, ``y = (k_a - v) / px_per_m`` (flip) and
    ``theta = -angle`` (then unwrapped). 300 px/m keeps the thesis's +-0.7 m circle and its
    (-0.7, 0.7) start inside the image (about 2.13 m x 1.60 m visible)."""

    width_px: int = 640
    height_px: int = 480
    h_a: float = 318.0
    k_a: float = 225.0
    px_per_m: float = 300.0
    flip_y: bool = True

    def __post_init__(self) -> None:
        for name in ("width_px", "height_px"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v > 0):
                raise ConfigError(f"CameraMapping.{name} must be an int > 0, got {v!r}")
        _finite("CameraMapping.h_a", self.h_a)
        _finite("CameraMapping.k_a", self.k_a)
        _positive("CameraMapping.px_per_m", self.px_per_m)

    def to_pixels(self, x: float, y: float, theta: float) -> tuple[float, float, float]:
        """World (m, m, rad) -> (u px, v px, angle rad in [0, 2 pi))."""
        u = self.h_a + self.px_per_m * x
        if self.flip_y:
            v = self.k_a - self.px_per_m * y
            angle = (-theta) % (2 * math.pi)
        else:
            v = self.k_a + self.px_per_m * y
            angle = theta % (2 * math.pi)
        return u, v, angle

    def to_world(self, u: float, v: float, angle: float) -> tuple[float, float, float]:
        """Inverse of :meth:`to_pixels` (theta in (-pi, pi], wrapped)."""
        x = (u - self.h_a) / self.px_per_m
        if self.flip_y:
            y = (self.k_a - v) / self.px_per_m
            theta = -angle
        else:
            y = (v - self.k_a) / self.px_per_m
            theta = angle
        theta = math.atan2(math.sin(theta), math.cos(theta))
        return x, y, theta


PRESETS = ("realistic", "ideal")


@dataclass(frozen=True)
class CameraConfig:
    """LifeCam Studio + reacTIVision (thesis A.1, A.3). ``realistic`` defaults (estimates:
    30 fps, 1 px quantisation, 0.3 px and 0.005 rad noise, 30 ms processing latency, 2 % lost
    frames in bursts of 3). ``ideal``: 200 Hz, no noise, no quantisation, no latency, no loss.
    ``empty_bundles`` 'once' sends one bundle with an empty alive list when the fiducial is lost
    and nothing while it stays lost (reacTIVision); 'every_frame' sends one each frame."""

    preset: str = "realistic"
    fps: float = 30.0
    class_id: int = 0
    port: int = 3333
    host: str = "127.0.0.1"
    source: str = "rtv@127.0.0.1"
    tuio: bool = True
    m_frames: bool = False
    m_port: int = 666
    m_rotate_rate: float = 0.0  # fraction of 'M' frames sent rotated (fig. A.6)
    quant_px: float = 1.0  # pixel quantisation step (0 = none)
    noise_px: float = 0.3  # std of Gaussian position noise, pixels
    noise_rad: float = 0.005  # std of Gaussian angle noise
    latency_s: float = 0.03  # capture -> send
    latency_jitter_s: float = 0.0  # std, order is kept
    loss_rate: float = 0.02  # long-run fraction of frames without the fiducial
    loss_burst: int = 3  # frames per loss burst
    new_session_on_loss: bool = True  # reacTIVision gives a new session id when re-found
    empty_bundles: str = "once"
    seed: int = 0
    # fault switches; times are seconds since the camera started streaming (its first frame)
    occlude_at: float | None = None  # the fiducial disappears at this time ...
    occlude_for: float = 1.0  # ... for this long (frames captured in [at, at + for))
    occlude_every: float | None = None  # ... and again every this many seconds (None: once)
    jump_at: float | None = None  # the first frame(s) captured at or after this time ...
    jump_m: tuple[float, ...] = (0.0, 0.0, 0.0)  # ... report the pose + (dx m, dy m[, dtheta])
    jump_frames: int = 1  # ... for this many visible frames
    mapping: CameraMapping = field(default_factory=CameraMapping)

    def __post_init__(self) -> None:
        if self.preset not in PRESETS:
            raise ConfigError(f"CameraConfig.preset must be one of {PRESETS}, got {self.preset!r}")
        _positive("CameraConfig.fps", self.fps)
        if self.fps > 1000:
            raise ConfigError(f"CameraConfig.fps must be <= 1000, got {self.fps!r}")
        if not (isinstance(self.class_id, int) and 0 <= self.class_id < 2**31):
            raise ConfigError(f"CameraConfig.class_id must be an int >= 0, got {self.class_id!r}")
        for name in ("port", "m_port"):
            v = getattr(self, name)
            if not (isinstance(v, int) and 0 < v <= 65535):
                raise ConfigError(f"CameraConfig.{name} must be 1..65535, got {v!r}")
        for name in ("quant_px", "noise_px", "noise_rad", "latency_s", "latency_jitter_s"):
            _non_negative(f"CameraConfig.{name}", getattr(self, name))
        for name in ("loss_rate", "m_rotate_rate"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and 0.0 <= v < 1.0):
                raise ConfigError(f"CameraConfig.{name} must be in [0, 1), got {v!r}")
        if not (isinstance(self.loss_burst, int) and self.loss_burst >= 1):
            raise ConfigError(
                f"CameraConfig.loss_burst must be an int >= 1, got {self.loss_burst!r}"
            )
        if self.empty_bundles not in ("once", "every_frame"):
            raise ConfigError(
                f"CameraConfig.empty_bundles must be 'once' or 'every_frame', got "
                f"{self.empty_bundles!r}"
            )
        if not (self.tuio or self.m_frames):
            raise ConfigError("CameraConfig: enable tuio or m_frames (or both)")
        _host("CameraConfig.host", self.host)
        if not isinstance(self.source, str):
            raise ConfigError(f"CameraConfig.source must be a string, got {self.source!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise ConfigError(f"CameraConfig.seed must be an integer, got {self.seed!r}")
        for name in ("occlude_at", "jump_at"):
            if getattr(self, name) is not None:
                _non_negative(f"CameraConfig.{name}", getattr(self, name))
        _positive("CameraConfig.occlude_for", self.occlude_for)
        if self.occlude_every is not None:
            _positive("CameraConfig.occlude_every", self.occlude_every)
            if self.occlude_every <= self.occlude_for:
                raise ConfigError(
                    f"CameraConfig.occlude_every must be longer than occlude_for "
                    f"({self.occlude_for!r}), got {self.occlude_every!r}"
                )
        if not (isinstance(self.jump_m, tuple | list) and len(self.jump_m) in (2, 3)):
            raise ConfigError(
                f"CameraConfig.jump_m must be [dx, dy] or [dx, dy, dtheta], got {self.jump_m!r}"
            )
        for i, v in enumerate(self.jump_m):
            _finite(f"CameraConfig.jump_m[{i}]", v)
            if isinstance(v, bool):
                raise ConfigError(f"CameraConfig.jump_m[{i}] must be a number, got {v!r}")
        if abs(self.jump_m[0]) > 100 or abs(self.jump_m[1]) > 100:
            raise ConfigError(f"CameraConfig.jump_m must be within +-100 m, got {self.jump_m!r}")
        if self.jump_at is not None and not any(self.jump_m):
            raise ConfigError("CameraConfig.jump_at is set but jump_m is zero: give the jump")
        if isinstance(self.jump_frames, bool) or not (
            isinstance(self.jump_frames, int) and self.jump_frames >= 1
        ):
            raise ConfigError(
                f"CameraConfig.jump_frames must be an int >= 1, got {self.jump_frames!r}"
            )

    @property
    def jump(self) -> tuple[float, float, float]:
        """(dx m, dy m, dtheta rad) of the jump fault."""
        dx, dy, *rest = self.jump_m
        return float(dx), float(dy), float(rest[0]) if rest else 0.0

    @classmethod
    def from_preset(cls, preset: str = "realistic", **overrides: Any) -> CameraConfig:
        """The named preset with keyword overrides (unknown keys are errors)."""
        if preset not in PRESETS:
            raise ConfigError(f"camera preset must be one of {PRESETS}, got {preset!r}")
        base: dict[str, Any] = {"preset": preset}
        if preset == "ideal":
            base.update(
                fps=200.0,
                quant_px=0.0,
                noise_px=0.0,
                noise_rad=0.0,
                latency_s=0.0,
                latency_jitter_s=0.0,
                loss_rate=0.0,
            )
        base.update(overrides)
        return from_mapping(cls, base, "camera")


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return get_type_hints(cls)


def from_mapping(cls: type, data: dict[str, Any], where: str) -> Any:
    """Build dataclass ``cls`` from a (TOML) mapping; nested dataclasses from sub-tables.
    Unknown keys and wrong types are :class:`ConfigError` naming the key and value."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where} must be a table, got {data!r}")
    hints = _hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key not in names:
            raise ConfigError(f"unknown key {where}.{key} (= {value!r}); known: {sorted(names)}")
        hint = hints[key]
        if dataclasses.is_dataclass(hint):
            kwargs[key] = (
                value if isinstance(value, hint) else from_mapping(hint, value, f"{where}.{key}")
            )
            continue
        kwargs[key] = _coerce(hint, value, f"{where}.{key}")
    try:
        return cls(**kwargs)
    except TypeError as exc:  # pragma: no cover - dataclass signature mismatch
        raise ConfigError(f"{where}: {exc}") from exc


def _coerce(hint: Any, value: Any, name: str) -> Any:
    origin = typing.get_origin(hint)
    if origin in (types.UnionType, typing.Union):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if value is None:
            return None
        return _coerce(args[0], value, name)
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{name} must be true/false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{name} must be an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{name} must be a number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{name} must be a string, got {value!r}")
        return value
    if origin is tuple and len(hint.__args__) == 2 and hint.__args__[1] is Ellipsis:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{name} must be a list, got {value!r}")
        return tuple(_coerce(hint.__args__[0], v, f"{name}[{i}]") for i, v in enumerate(value))
    if origin is tuple:
        if not isinstance(value, list | tuple) or len(value) != len(hint.__args__):
            raise ConfigError(f"{name} must be a list of {len(hint.__args__)}, got {value!r}")
        return tuple(
            _coerce(h, v, f"{name}[{i}]")
            for i, (h, v) in enumerate(zip(hint.__args__, value, strict=True))
        )
    return value  # pragma: no cover


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; a missing file or bad syntax is a ConfigError naming the file."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except OSError as exc:
        raise ConfigError(f"cannot read config file {path}: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"bad TOML in {path}: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"bad TOML in {path} (not UTF-8): {exc}") from None


def component_table(data: dict[str, Any], component: str) -> dict[str, Any]:
    """The ``[component]`` table of a shared TOML file, or the whole file without one (the
    convention of every process, see components/shell.py)."""
    table = data.get(component)
    return dict(table) if isinstance(table, dict) else data


LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL")


def log_level(text: str) -> str:
    """argparse type for ``--log-level``: a logging level name (any case)."""
    import argparse

    if not isinstance(text, str) or text.upper() not in LOG_LEVELS:
        raise argparse.ArgumentTypeError(f"expected one of {', '.join(LOG_LEVELS)}, got {text!r}")
    return text.upper()


def finite_float(text: str) -> float:
    """argparse type: a finite number (``nan``/``inf`` are refused)."""
    import argparse

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def seconds(text: str) -> float:
    """argparse type: a finite duration >= 0 s."""
    import argparse

    value = finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected seconds >= 0, got {text!r}")
    return value
