"""Vision-bridge parameters (``[vision_bridge]`` table of ``--config FILE``, overridden by flags).

The camera -> world mapping inverts the camera's (thesis appendix A.3.3 centring and a scale;
the defaults agree with ``firmware_sim``'s camera emulator ``CameraMapping``)::

    u = x_n * width_px,  v = y_n * height_px             (TUIO: normalised; 'M' frames: pixels)
    x = (u - h_a) / px_per_m
    y = (k_a - v) / px_per_m,  theta_raw = -angle        (flip_y = true: image y grows down)
    y = (v - k_a) / px_per_m,  theta_raw = +angle        (flip_y = false)
    theta_raw += theta_offset                            (fiducial mounted rotated)

then theta is unwrapped (fig. A.7) and x, y, theta pass the threshold gate (fig. A.8).
"""

from __future__ import annotations

from dataclasses import dataclass

from components.core.estimation import EstimationError, GateParams
from components.shell import ConfigError, check_host, check_number

FORMATS = ("tuio", "m")
DEFAULT_PORTS = {"tuio": 3333, "m": 666}


@dataclass(frozen=True)
class BridgeConfig:
    """Parameters of ``ddr-vision-bridge``.

    Attributes
    ----------
    format : str
        ``tuio`` (TUIO 1.1 ``/tuio/2Dobj`` from reacTIVision) or ``m`` (the thesis's 14-byte
        'M' frames).
    udp_host : str
        Address to bind the UDP listener to (default 127.0.0.1).
    udp_port : int or None
        UDP port; None -> 3333 for tuio, 666 for m.
    fiducial : int
        Fiducial (TUIO class) id of the robot's marker. Default 0.
    width_px, height_px : int
        Image size, for TUIO's normalised coordinates.
    h_a, k_a : float
        Centring of appendix A.3.3 [px] (thesis: 318, 225).
    px_per_m : float
        Scale [px per metre] (camera emulator default 300).
    flip_y : bool
        Image y grows downwards while world y grows upwards (reacTIVision), default true.
    theta_offset : float
        Added to the raw angle [rad].
    gate_xy_m, gate_theta_rad : float
        Thresholds of the gate (fig. A.8): larger jumps between frames hold the last value.
    gate_max_hold : int
        After this many consecutive held frames a reading is accepted whatever the jump.
    gate_reset_ms : float
        After the fiducial was lost for this long, the gate restarts (the first reading is
        accepted): the robot may reappear elsewhere.
    latency_ms : float
        The camera's latency, capture to datagram [ms] (default 0), 0-1000: ``t_capture`` is
        the receive time minus it, so every later stage knows when the pose was true
        (reacTIVision on a LifeCam: about 30 ms, this project's estimate, the thesis gives no
        latency; firmware_sim's ``realistic`` camera: 30 ms).
    """

    format: str = "tuio"
    udp_host: str = "127.0.0.1"
    udp_port: int | None = None
    fiducial: int = 0
    width_px: int = 640
    height_px: int = 480
    h_a: float = 318.0
    k_a: float = 225.0
    px_per_m: float = 300.0
    flip_y: bool = True
    theta_offset: float = 0.0
    gate_xy_m: float = 0.1
    gate_theta_rad: float = 0.5
    gate_max_hold: int = 10
    gate_reset_ms: float = 500.0
    latency_ms: float = 0.0

    def __post_init__(self) -> None:
        where = "vision_bridge"
        if self.format not in FORMATS:
            raise ConfigError(f"{where}.format must be one of {FORMATS}, got {self.format!r}")
        check_host(f"{where}.udp_host", self.udp_host)
        if self.udp_port is not None and not (
            isinstance(self.udp_port, int)
            and not isinstance(self.udp_port, bool)
            and 0 <= self.udp_port < 65536
        ):
            raise ConfigError(f"{where}.udp_port must be 0..65535, got {self.udp_port!r}")
        for name in ("fiducial", "width_px", "height_px", "gate_max_hold"):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, int)
                or v < (0 if name == "fiducial" else 1)
            ):
                raise ConfigError(f"{where}.{name} must be a positive integer, got {v!r}")
        for name in ("h_a", "k_a", "theta_offset"):
            check_number(where, name, getattr(self, name))
        for name in ("px_per_m", "gate_xy_m", "gate_theta_rad", "gate_reset_ms"):
            check_number(where, name, getattr(self, name), positive=True)
        check_number(where, "latency_ms", self.latency_ms, minimum=0.0, maximum=1000.0)
        if not isinstance(self.flip_y, bool):
            raise ConfigError(f"{where}.flip_y must be true or false, got {self.flip_y!r}")
        try:
            self.gate  # noqa: B018 - validates
        except EstimationError as exc:
            raise ConfigError(f"{where}: {exc}") from None

    @property
    def port(self) -> int:
        return DEFAULT_PORTS[self.format] if self.udp_port is None else self.udp_port

    @property
    def gate(self) -> GateParams:
        return GateParams(
            thresholds=(self.gate_xy_m, self.gate_xy_m, self.gate_theta_rad),
            max_hold=self.gate_max_hold,
        )
