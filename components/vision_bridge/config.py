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

from components.contract import fleet_fiducial, fleet_robot_ids
from components.core.estimation import EstimationError, GateParams
from components.settings import ConfigError, Flag, check, check_host, delay_ms, setting, span_ms

FORMATS = ("tuio", "m")


def _pairs(text: str) -> list[str]:
    """``ID=ROBOT,ID=ROBOT,...`` of ``--fiducials``."""
    return [item.strip() for item in text.split(",") if item.strip()]


def _pair(item: object) -> None:
    """One ``ID=ROBOT`` entry: a fiducial id >= 0 and a robot id (a plain key segment)."""
    fid, sep, rid = str(item).partition("=")
    if not (sep and fid.strip().isdigit() and rid.strip()) or any(c in rid for c in "/*?$# "):
        raise ConfigError(f"must be ID=ROBOT (a fiducial id and a robot id), got {item!r}")


DEFAULT_PORTS = {"tuio": 3333, "m": 666}


@dataclass(frozen=True)
class BridgeConfig:
    """Parameters of ``ddr-vision-bridge``; each field's declaration gives its flag, unit and help.

    ``latency_ms`` is the camera's latency, capture to datagram: ``t_capture`` is the receive
    time minus it, so every later stage knows when the pose was true (reacTIVision on a
    LifeCam: about 30 ms, this project's estimate, the thesis gives no latency; firmware_sim's
    ``realistic`` camera: 30 ms). The gate (fig. A.8) holds the last value through larger
    jumps between frames than its thresholds; after ``gate_max_hold`` consecutive held frames
    a reading is accepted whatever the jump; after the fiducial was lost for
    ``gate_reset_ms`` the gate restarts (the robot may reappear elsewhere).
    """

    format: str = setting(
        "tuio", help="tuio, or m for the thesis's 14-byte 'M' frames", choices=FORMATS, flag=True
    )
    udp_host: str = setting("127.0.0.1", help="address to listen on", check=check_host, flag=True)
    udp_port: int | None = setting(
        None,
        help="UDP port (default 3333 for tuio, 666 for m)",
        minimum=0,
        maximum=65535,
        flag=True,
    )
    fiducial: int = setting(0, help="fiducial id of the robot's marker", minimum=0, flag=True)
    robots: int = setting(
        1,
        help="robots under the camera: N > 1 maps fiducial i+1 to robot r01..rNN's vision/pose "
        "(the fleet's naming rule); 1: the single robot on --robot, marker --fiducial",
        minimum=1,
        maximum=999,
        flag=True,
    )
    fiducials: tuple[str, ...] = setting(
        (),
        help="fiducial id -> robot: each fiducial's pose on ddr/<robot>/vision/pose "
        "(overrides the naming rule of --robots)",
        check=_pair,
        flag=Flag("", parse=_pairs, metavar="ID=ROBOT,..."),
    )
    width_px: int = setting(
        640, help="image width, for TUIO's normalised x", unit="px", minimum=1, flag=True
    )
    height_px: int = setting(
        480, help="image height, for TUIO's normalised y", unit="px", minimum=1, flag=True
    )
    h_a: float = setting(318.0, help="centring h_a (appendix A.3.3)", unit="px", flag=True)
    k_a: float = setting(225.0, help="centring k_a (appendix A.3.3)", unit="px", flag=True)
    px_per_m: float = setting(300.0, help="scale", unit="px/m", above=0, flag=True)
    flip_y: bool = setting(True, help="image y grows downwards while world y grows upwards")
    theta_offset: float = setting(0.0, help="added to the raw angle", unit="rad")
    gate_xy_m: float = setting(0.1, help="gate threshold of x, y (fig. A.8)", unit="m", above=0)
    gate_theta_rad: float = setting(
        0.5, help="gate threshold of theta (fig. A.8)", unit="rad", above=0
    )
    gate_max_hold: int = setting(
        10, help="held frames after which a reading is accepted", minimum=1
    )
    gate_reset_ms: float = span_ms(500.0, "lost this long, the gate restarts")
    latency_ms: float = delay_ms(
        0.0, "camera latency, capture to datagram: t_capture = receive time - it", flag=True
    )

    def __post_init__(self) -> None:
        check(self, "vision_bridge")
        try:
            self.gate  # noqa: B018 - validates
        except EstimationError as exc:
            raise ConfigError(str(exc), where="vision_bridge") from None
        fleet = self.fleet  # validates the mapping
        if fleet is not None and self.format != "tuio":
            raise ConfigError(
                "'M' frames carry one fiducial: several robots need format tuio",
                key="format",
                where="vision_bridge",
            )
        if self.fiducials and self.robots not in (1, len(self.fiducials)):
            raise ConfigError(
                f"maps {len(self.fiducials)} fiducials for {self.robots} robots (--robots)",
                key="fiducials",
                where="vision_bridge",
            )

    @property
    def fleet(self) -> dict[int, str] | None:
        """Fiducial id -> robot id of a fleet's bridge (None: the single robot's bridge).

        ``fiducials`` when given, else with ``robots`` > 1 the naming rule (fiducial i+1 is
        robot r01..rNN). A fiducial id given twice, or a robot given two fiducials, is a
        :class:`ConfigError`."""
        if not self.fiducials:
            if self.robots == 1:
                return None
            ids = fleet_robot_ids(self.robots)
            return {fleet_fiducial(i): rid for i, rid in enumerate(ids)}
        mapping: dict[int, str] = {}
        for item in self.fiducials:
            fid_text, _, rid = item.partition("=")
            fid, rid = int(fid_text), rid.strip()
            if fid in mapping:
                raise ConfigError(
                    f"gives fiducial {fid} twice ({mapping[fid]}, {rid}): one robot per fiducial",
                    key="fiducials",
                    where="vision_bridge",
                )
            if rid in mapping.values():
                raise ConfigError(
                    f"gives robot {rid} two fiducials: one fiducial per robot",
                    key="fiducials",
                    where="vision_bridge",
                )
            mapping[fid] = rid
        return mapping

    @property
    def port(self) -> int:
        return DEFAULT_PORTS[self.format] if self.udp_port is None else self.udp_port

    @property
    def gate(self) -> GateParams:
        return GateParams(
            thresholds=(self.gate_xy_m, self.gate_xy_m, self.gate_theta_rad),
            max_hold=self.gate_max_hold,
        )
