"""Parameters of the emulated hardware: frozen dataclasses with validation, loaded from TOML.

Every value has a unit in its name or its comment and a source (the MD25 documentation, the
EMG30 datasheet, the ESP8266 Arduino core, the thesis's table A.1, or "(estimate)" where nobody
published a figure).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from components.contract import fleet_robot_ids
from components.settings import (
    ConfigError,
    Flag,
    build,
    check,
    check_host,
    number_list,
    parse_hostport,
    rate_hz,
    setting,
)


def _source(text: object) -> None:
    """An ``allow_from`` source: ``"HOST"`` or ``"HOST:PORT"`` (``"[::1]:PORT"`` for IPv6)."""
    parse_hostport(text)


def _starts(text: str) -> list[list[float]]:
    """``x,y,theta;x,y,theta;...`` of ``--starts`` (one pose of point a per robot)."""
    poses = []
    for item in text.split(";"):
        try:
            pose = [float(v) for v in item.split(",")]
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected x,y,theta;x,y,theta;... (m, m, rad), got {text!r}"
            ) from None
        if len(pose) != 3:
            raise argparse.ArgumentTypeError(
                f"expected x,y,theta;x,y,theta;... (m, m, rad), got {item!r} in {text!r}"
            )
        poses.append(pose)
    return poses


def _extent(text: str) -> list[float]:
    """``W,H`` of ``--arena`` (m)."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected W,H in m, got {text!r}") from None
    if len(values) != 2:
        raise argparse.ArgumentTypeError(f"expected W,H in m, got {text!r}")
    return values


def _on_off(text: str) -> bool:
    """``on``/``off`` of a flag -> True/False."""
    if text not in ("on", "off"):
        raise argparse.ArgumentTypeError(f"expected on or off, got {text!r}")
    return text == "on"


def _jump(text: str) -> list[float]:
    """``DX,DY[,DTHETA]`` of ``--jump-m``."""
    return number_list(text, (2, 3), "DX,DY[,DTHETA]")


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

    R: float = setting(4.8, help="armature resistance", unit="ohm", above=0)
    L: float = setting(2.5e-3, help="armature inductance (estimate)", unit="H", above=0)
    Ke: float = setting(
        0.515, help="back-EMF constant at the output shaft", unit="V s/rad", above=0
    )
    Kt: float = setting(
        0.3824,
        help="torque constant at the output shaft (includes gearbox efficiency)",
        unit="N m/A",
        above=0,
    )
    b: float = setting(5.05e-4, help="viscous friction", unit="N m s/rad", minimum=0)
    Tc: float = setting(0.0463, help="Coulomb friction", unit="N m", minimum=0)
    J: float = setting(
        3.65e-4,
        help="inertia at the output shaft (rotor reflected + gearbox + hub)",
        unit="kg m^2",
        above=0,
    )
    gear_ratio: float = setting(
        30.0, help="informative: the constants above are output referred", above=0
    )
    counts_per_turn: int = setting(
        360, help="encoder counts per output-shaft turn (EMG30 datasheet)", minimum=1
    )

    def __post_init__(self) -> None:
        check(self, "motor")

    def scaled(self, factor: float) -> EMG30Params:
        """A unit differing from the nominal one: torque and EMF constants scaled by ``factor``."""
        if not (isinstance(factor, int | float) and math.isfinite(factor) and factor > 0):
            raise ConfigError(f"must be a finite number > 0, got {factor!r}", key="motor scale")
        return dataclasses.replace(self, Ke=self.Ke * factor, Kt=self.Kt * factor)


@dataclass(frozen=True)
class BodyParams:
    """The robot body. r and d from the thesis table A.1; d is the full distance between the
    wheels (thesis eq. 2.2: a2 = r/d, "d the distance between the wheels"), so the yaw rate is
    ``r (w_r - w_l) / d``. Mass and yaw inertia are estimates (not in the thesis): SLA 12 V 4 Ah
    battery (~1.4 kg) + MD25 + 2 EMG30 + chassis ~ 2.5 kg; a 0.30 x 0.25 m plate gives
    I_z = m (a^2 + b^2) / 12 ~ 0.03 kg m^2. Centre of mass at point a."""

    r: float = setting(0.05, help="wheel radius", unit="m", above=0)
    d: float = setting(0.275, help="distance between the wheels (full track)", unit="m", above=0)
    h: float = setting(
        0.1,
        help="point p offset for sim/truth p, ahead of point a (table A.1)",
        unit="m",
        above=0,
        flag=True,
    )
    mass: float = setting(2.5, help="mass (estimate)", unit="kg", above=0)
    inertia: float = setting(
        0.03, help="yaw inertia about point a (estimate)", unit="kg m^2", above=0
    )
    polarity: tuple[int, int] = setting(
        (-1, -1), help="motor mounting (right, left): MD25 sense -> robot", choices=(-1, 1)
    )

    def __post_init__(self) -> None:
        check(self, "body")


@dataclass(frozen=True)
class BatteryParams:
    """12 V 4 Ah sealed lead-acid battery (thesis A.2.2). With ``sag`` off the terminal voltage
    is ``nominal_v``. With ``sag`` on: open-circuit voltage falls linearly from ``v_full`` to
    ``v_empty`` with the charge drawn, minus ``r_internal`` times the total motor current
    (typical SLA figures, estimates)."""

    nominal_v: float = setting(12.0, help="terminal voltage without sag", unit="V", above=0)
    sag: bool = setting(
        False,
        help="12 V lead-acid battery with internal resistance and discharge",
        flag=Flag("--battery-sag", action="store_true"),
    )
    capacity_ah: float = setting(4.0, help="capacity", unit="Ah", above=0)
    v_full: float = setting(12.7, help="open-circuit voltage at 100 % charge", unit="V", above=0)
    v_empty: float = setting(
        11.8, help="open-circuit voltage at 0 % (50 % depth is the usual limit)", unit="V", above=0
    )
    r_internal: float = setting(0.05, help="internal resistance", unit="ohm", minimum=0)
    state_of_charge: float = setting(1.0, help="initial state of charge", minimum=0, maximum=1)
    logic_current: float = setting(
        0.1, help="drawn by MD25 logic + ESPino (only with sag)", unit="A", minimum=0
    )

    def __post_init__(self) -> None:
        check(self, "battery")


@dataclass(frozen=True)
class DisturbanceParams:
    """Optional disturbances, all off by default.

    * ``slip``: kinematic slip ratio per wheel (right, left), 0..0.9: the ground speed of a wheel
      is ``(1 - slip) r w`` (traction limits are not modelled).
    * ``load_torque``: constant external torque at each wheel (N m, robot sense: positive pushes
      the wheel forward), e.g. a slope or a matched disturbance.
    * ``rolling_resistance``: torque at each wheel opposing its motion (N m).
    """

    slip: tuple[float, float] = setting(
        (0.0, 0.0),
        help="wheel slip ratios",
        minimum=0,
        maximum=0.9,
        flag=Flag("", nargs=2, metavar=("R", "L")),
    )
    load_torque: tuple[float, float] = setting(
        (0.0, 0.0),
        help="external wheel torques (robot sense)",
        unit="N m",
        flag=Flag("", nargs=2, metavar=("R", "L")),
    )
    rolling_resistance: tuple[float, float] = setting(
        (0.0, 0.0), help="torque at each wheel opposing its motion", unit="N m", minimum=0
    )

    def __post_init__(self) -> None:
        check(self, "disturbance")


@dataclass(frozen=True)
class MD25Config:
    """MD25 boot configuration and emulation choices (MD25 documentation).

    ``mode``/``accel``/``regulation``/``timeout`` are what the ESPino firmware writes at boot.
    The regulator (UNCONFIRMED in the docs) is ours: every ``reg_period_s`` it measures the
    encoder rate over ``reg_window`` periods and sets duty = demand/128 (feed-forward, the same
    as regulation off) + PI on (target - measured) rad/s, target = demand/128 * ``full_rpm``.
    """

    mode: int = setting(0, help="MD25 mode register", choices=range(4), flag=True)
    accel: int = setting(5, help="MD25 acceleration register", minimum=1, maximum=10, flag=True)
    regulation: bool = setting(
        True,
        help="MD25 speed regulation",
        flag=Flag("", parse=_on_off, metavar="on|off"),
    )
    timeout: bool = setting(
        True, help="MD25 2 s timeout", flag=Flag("", parse=_on_off, metavar="on|off")
    )
    address: int = setting(0x58, help="7-bit I2C address (8-bit 0xB0)", choices=range(0x58, 0x60))
    revision: int = setting(
        4,
        help="software revision register 13 (>= 2 has the timeout commands)",
        minimum=0,
        maximum=255,
    )
    full_rpm: float = setting(
        200.0, help="wheel speed for demand 128 with regulation on", unit="rpm", above=0
    )
    reg_period_s: float = setting(0.01, help="regulator period", unit="s", above=0)
    reg_window: int = setting(5, help="regulator periods of the encoder rate", minimum=1)
    kp: float = setting(0.02, help="regulator P", unit="duty per rad/s", minimum=0)
    ki: float = setting(0.25, help="regulator I", unit="duty per rad", minimum=0)
    timeout_s: float = setting(2.0, help="I2C silence before the motors stop", unit="s", above=0)
    current_tau_s: float = setting(0.02, help="averaging of the current reading", unit="s", above=0)

    def __post_init__(self) -> None:
        check(self, "md25")


@dataclass(frozen=True)
class EspinoConfig:
    """The ESPino firmware. ``compat`` False (default): a datagram whose length is not 2 is
    counted and dropped. ``compat`` True: what a typical ``Udp.read(buf, 2)`` firmware does
    (ESP8266 Arduino core WiFiUDP): a longer datagram gives its first 2 bytes, a 1-byte
    datagram updates buf[0] and leaves buf[1] stale, an empty one is ignored (parsePacket()
    returns 0)."""

    udp_port: int = setting(
        8888, help="ESPino UDP port (0 = free port)", minimum=0, maximum=65535, flag=True
    )
    host: str = setting(
        "127.0.0.1", help="address the ESPino binds", check=check_host, flag="--udp-host"
    )
    compat: bool = setting(
        False,
        help="faithful read(buf,2) handling of datagrams that are not 2 bytes "
        "(default: count and drop them)",
        flag=Flag("--espino-compat", action="store_true"),
    )
    i2c_hz: float = setting(
        100_000.0,
        help="I2C clock (Wire default on the ESP8266)",
        unit="Hz",
        minimum=1_000,
        maximum=800_000,
        flag=True,
    )
    allow_from: tuple[str, ...] = setting(
        (),
        help="accept wheel packets only from this source (repeatable; default: any source); "
        "others are counted under rejected.source and dropped",
        check=_source,
        flag=Flag("", action="append", metavar="HOST[:PORT]"),
    )

    def __post_init__(self) -> None:
        check(self, "espino")


def _disturbance_table(table: dict) -> None:
    from firmware_sim.disturbance import parse

    parse([table], "disturbances")


@dataclass(frozen=True)
class SimConfig:
    """The whole emulated robot: physics step, truth rate, initial pose and its parts; and the
    arena that holds ``robots`` of them (:mod:`firmware_sim.arena`).

    The initial pose is point a. The thesis does not state the experiments' initial conditions
    (its simulations of the same circle start at x=-0.7, y=+0.7, theta=0); the default is the
    origin. With ``robots`` > 1 every robot has these parts, ``starts`` gives each one's pose
    (else robot 0 starts at x, y, theta and the others in a row along +x); the robots are
    ``r01``..``rNN`` (``components.contract.fleet_robot_ids``) on UDP ports ``udp_port + i``."""

    physics_hz: float = rate_hz(1000.0, "physics step rate", flag=True)
    truth_hz: float = rate_hz(200.0, "sim/truth publish rate", flag=True)
    x: float = setting(0.0, help="initial x of point a", unit="m", flag=True)
    y: float = setting(0.0, help="initial y of point a", unit="m", flag=True)
    theta: float = setting(0.0, help="initial heading", unit="rad", flag=True)
    robots: int = setting(
        1,
        help="robots in the arena: 1 is the single robot on --robot; N > 1 are r01..rNN, "
        "robot i's ESPino on --udp-port + i",
        minimum=1,
        maximum=999,
        flag=True,
    )
    starts: tuple[tuple[float, float, float], ...] = setting(
        (),
        help="each robot's start: point a and heading (m, m, rad); default: --x/--y/--theta "
        "for robot 0, the others in a row along +x",
        flag=Flag("", parse=_starts, metavar="X,Y,THETA;..."),
    )
    arena_m: tuple[float, float] = setting(
        (6.4, 4.0),
        help="the arena's floor, W,H, origin at its centre, walled",
        unit="m",
        above=0,
        flag=Flag("--arena", parse=_extent, metavar="W,H"),
    )
    body_radius: float = setting(
        0.17,
        help="a body's disc around point a, for contacts (estimate: half track + wheels)",
        unit="m",
        above=0,
    )
    seed: int = setting(0, help="random seed")
    disturbances: tuple[dict, ...] = setting(
        (),
        help="[[disturbances]] tables, each as a fault file's [[disturbance]] "
        "(firmware_sim/disturbance.py); times from the first step",
        check=_disturbance_table,
    )
    motor_scale: tuple[float, float] = setting(
        (1.0, 1.0), help="per-unit spread of Ke/Kt (right, left)", above=0
    )
    motor: EMG30Params = field(default_factory=EMG30Params)
    body: BodyParams = field(default_factory=BodyParams)
    battery: BatteryParams = field(default_factory=BatteryParams)
    disturbance: DisturbanceParams = field(default_factory=DisturbanceParams)
    md25: MD25Config = field(default_factory=MD25Config)
    espino: EspinoConfig = field(default_factory=EspinoConfig)

    def __post_init__(self) -> None:
        check(self, "firmware_sim")
        if self.truth_hz > self.physics_hz:
            raise ConfigError(
                f"({self.truth_hz:g}) must not exceed physics_hz ({self.physics_hz:g})",
                key="truth_hz",
                where="firmware_sim",
            )
        self._check_starts()

    def _check_starts(self) -> None:
        """``starts``: one per robot, inside the arena, no two bodies overlapping."""
        if not self.starts:
            return
        where, r = "firmware_sim", self.body_radius
        if len(self.starts) != self.robots:
            raise ConfigError(
                f"gives {len(self.starts)} poses for {self.robots} robots: one per robot",
                key="starts",
                where=where,
            )
        hw, hh = self.arena_m[0] / 2 - r, self.arena_m[1] / 2 - r
        for i, (x, y, _theta) in enumerate(self.starts):
            if abs(x) > hw or abs(y) > hh:
                raise ConfigError(
                    f"[{i}] = ({x:g}, {y:g}): the body leaves the {self.arena_m[0]:g} x "
                    f"{self.arena_m[1]:g} m arena (|x| <= {hw:g}, |y| <= {hh:g})",
                    key="starts",
                    where=where,
                )
            for j in range(i):
                xj, yj, _ = self.starts[j]
                if math.hypot(x - xj, y - yj) < 2 * r:
                    raise ConfigError(
                        f"[{j}] and [{i}] overlap: points a {math.hypot(x - xj, y - yj):.3f} m "
                        f"apart < {2 * r:g} m (two body radii)",
                        key="starts",
                        where=where,
                    )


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

    width_px: int = setting(640, help="image width", unit="px", minimum=1, flag=True)
    height_px: int = setting(480, help="image height", unit="px", minimum=1, flag=True)
    h_a: float = setting(318.0, help="pixel column of the world origin", unit="px", flag=True)
    k_a: float = setting(225.0, help="pixel row of the world origin", unit="px", flag=True)
    px_per_m: float = setting(300.0, help="scale", unit="px/m", above=0, flag=True)
    flip_y: bool = setting(
        True,
        help="image y = -world y",
        flag=Flag(
            "--no-flip-y",
            action="store_false",
            help="image y along world y (default: image y = -world y)",
        ),
    )

    def __post_init__(self) -> None:
        check(self, "mapping")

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

    preset: str = setting("realistic", help="realistic or ideal", choices=PRESETS, flag=True)
    robots: int = setting(
        1,
        help="fiducials filmed: 1 is the single robot's (class_id, its --robot's truth); N > 1 "
        "robots r01..rNN with fiducial ids 1..N, every one in each frame",
        minimum=1,
        maximum=999,
        flag=True,
    )
    max_datagram: int = setting(
        4096,
        help="TUIO packet capacity: a frame whose sets do not fit goes out in several bundles "
        "of the same fseq (TUIO11_CPP UdpSender: 4096 to localhost, 1500 otherwise)",
        unit="bytes",
        minimum=512,
        maximum=65507,
    )
    fps: float = setting(
        30.0,
        help="frame rate",
        unit="Hz",
        above=0,
        maximum=1000,
        flag=Flag("", help="frame rate (realistic 30, ideal 200)"),
    )
    class_id: int = setting(0, help="fiducial class id", minimum=0, maximum=2**31 - 1, flag=True)
    port: int = setting(3333, help="TUIO UDP port", minimum=1, maximum=65535, flag=True)
    host: str = setting("127.0.0.1", help="destination host", check=check_host, flag=True)
    source: str = setting("rtv@127.0.0.1", help="TUIO source of the bundles")
    tuio: bool = setting(
        True,
        help="send TUIO",
        flag=Flag("--no-tuio", action="store_false", help="do not send TUIO"),
    )
    m_frames: bool = setting(
        False,
        help="also send the thesis's 14-byte 'M' frames",
        flag=Flag("", action="store_true"),
    )
    m_port: int = setting(666, help="'M' frame UDP port", minimum=1, maximum=65535, flag=True)
    m_rotate_rate: float = setting(
        0.0, help="fraction of 'M' frames rotated (A.6)", minimum=0, below=1, flag=True
    )
    quant_px: float = setting(
        1.0, help="pixel quantisation step (0 = none)", unit="px", minimum=0, flag=True
    )
    noise_px: float = setting(0.3, help="position noise std", unit="px", minimum=0, flag=True)
    noise_rad: float = setting(0.005, help="angle noise std", unit="rad", minimum=0, flag=True)
    latency_s: float = setting(
        0.03, help="capture -> send delay", unit="s", minimum=0, flag="--latency"
    )
    latency_jitter_s: float = setting(
        0.0, help="std of the latency, order is kept", unit="s", minimum=0
    )
    loss_rate: float = setting(
        0.02,
        help="long-run fraction of frames without the fiducial",
        minimum=0,
        below=1,
        flag=True,
    )
    loss_burst: int = setting(3, help="frames per loss burst", minimum=1, flag=True)
    new_session_on_loss: bool = setting(
        True, help="a new session id when the fiducial is found again (reacTIVision)"
    )
    empty_bundles: str = setting(
        "once",
        help="once: one bundle with an empty alive list when the fiducial is lost; "
        "every_frame: one each frame",
        choices=("once", "every_frame"),
    )
    seed: int = setting(0, help="random seed", flag=True)
    # fault switches; times are seconds since the camera started streaming (its first frame)
    occlude_at: float | None = setting(
        None, help="hide the fiducial at S ...", unit="s", minimum=0, flag=Flag("", metavar="S")
    )
    occlude_robot: str = setting(
        "",
        help="... only robot rXX's fiducial (default: every fiducial) ...",
        flag=Flag("", metavar="rXX"),
    )
    occlude_for: float = setting(
        1.0, help="... for S seconds", unit="s", above=0, flag=Flag("", metavar="S")
    )
    occlude_every: float | None = setting(
        None,
        help="... and again every S seconds",
        unit="s",
        above=0,
        flag=Flag("", metavar="S"),
    )
    jump_at: float | None = setting(
        None,
        help="report an offset pose from S on ...",
        unit="s",
        minimum=0,
        flag=Flag("", metavar="S"),
    )
    jump_m: tuple[float, ...] = setting(
        (0.0, 0.0, 0.0),
        help="... offset by DX, DY metres (and DTHETA rad) ...",
        minimum=-100,
        maximum=100,
        flag=Flag("", parse=_jump, metavar="DX,DY[,DTHETA]"),
    )
    jump_frames: int = setting(1, help="... for N frames", minimum=1, flag=Flag("", metavar="N"))
    mapping: CameraMapping = field(default_factory=CameraMapping)

    def __post_init__(self) -> None:
        check(self, "camera_sim")
        if not (self.tuio or self.m_frames):
            raise ConfigError("enable tuio or m_frames (or both)", where="camera_sim")
        if self.m_frames and self.robots > 1:
            raise ConfigError(
                f"carry one fiducial: use TUIO for {self.robots} robots",
                key="m_frames",
                where="camera_sim",
            )
        if self.occlude_robot and self.occlude_robot not in fleet_robot_ids(self.robots):
            raise ConfigError(
                f"must be one of the camera's robots r01..{fleet_robot_ids(self.robots)[-1]}, "
                f"got {self.occlude_robot!r}",
                key="occlude_robot",
                where="camera_sim",
            )
        if self.occlude_every is not None and self.occlude_every <= self.occlude_for:
            raise ConfigError(
                f"must be longer than occlude_for ({self.occlude_for!r}), got "
                f"{self.occlude_every!r}",
                key="occlude_every",
                where="camera_sim",
            )
        if len(self.jump_m) not in (2, 3):
            raise ConfigError(
                f"must be [dx, dy] or [dx, dy, dtheta], got {self.jump_m!r}",
                key="jump_m",
                where="camera_sim",
            )
        if self.jump_at is not None and not any(self.jump_m):
            raise ConfigError(
                "is set but jump_m is zero: give the jump", key="jump_at", where="camera_sim"
            )

    @property
    def jump(self) -> tuple[float, float, float]:
        """(dx m, dy m, dtheta rad) of the jump fault."""
        dx, dy, *rest = self.jump_m
        return float(dx), float(dy), float(rest[0]) if rest else 0.0

    @classmethod
    def from_preset(cls, preset: str = "realistic", **overrides: Any) -> CameraConfig:
        """The named preset with keyword overrides (unknown keys are errors)."""
        return build(cls, {**preset_values(preset), **overrides}, "camera_sim")


def preset_values(preset: Any) -> dict[str, Any]:
    """The values of the camera preset ``preset`` (``realistic``: the declared defaults)."""
    if preset not in PRESETS:
        raise ConfigError(f"must be one of {PRESETS!r}, got {preset!r}", key="preset")
    values: dict[str, Any] = {"preset": preset}
    if preset == "ideal":
        values.update(
            fps=200.0,
            quant_px=0.0,
            noise_px=0.0,
            noise_rad=0.0,
            latency_s=0.0,
            latency_jitter_s=0.0,
            loss_rate=0.0,
        )
    return values
