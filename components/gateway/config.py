"""Gateway parameters (``[gateway]`` table of ``--config FILE``, overridden by flags)."""

from __future__ import annotations

from dataclasses import dataclass

from components.core.actuation import SATURATION_MODES, ActuationError, ActuationParams
from components.settings import ConfigError, Flag, check, parse_hostport, rate_hz, setting, span_ms

#: The ESPino's UDP port when ``espino`` gives none (its firmware's).
ESPINO_PORT = 8888


def _espino(text: str) -> None:
    parse_hostport(text, ESPINO_PORT)


@dataclass(frozen=True)
class GatewayConfig:
    """Parameters of ``ddr-gateway``; each field's declaration gives its flag, unit and help.

    ``max_age_ms``: a command that arrived this much later than the fastest delivery of the
    last 5 s (a stale backlog after a freeze or a partition) is rejected, judged by the
    gateway's own monotonic receive times against the differences of the controller's ``t``
    stamps, so hosts whose clocks disagree are fine
    (:class:`components.core.clocksync.DelayFloor`). ``w_sat_rpm``, ``full_rpm``, ``v_full``,
    ``v_sat``: eq. A.1 and the voltage map, see
    :class:`components.core.actuation.ActuationParams`. ``saturation``: how a wheel pair
    beyond W_SAT (V_SAT) is limited: ``"scale"`` (default, this project's choice) divides both
    wheels by the same factor, keeping their ratio and so the path's curvature; ``"clip"``
    clips each wheel on its own, as the thesis's eq. A.1 does
    (:func:`components.core.actuation.wheels_to_bytes`).
    """

    espino: str = setting(
        "127.0.0.1:8888",
        help="wheel-packet destination, the ESPino (real or emulated)",
        check=_espino,
        flag=Flag("", metavar="HOST:PORT"),
    )
    watchdog_ms: float = span_ms(200.0, "stop after this long without a command", flag=True)
    stop_rate_hz: float = rate_hz(10.0, "stop packet rate while stale", flag=True)
    max_age_ms: float = setting(
        1000.0,
        help="reject commands delivered this much later than the fastest of the last 5 s "
        "(judged on this process's clock, never against the sender's), 0 = off",
        unit="ms",
        minimum=0,
        flag=True,
    )
    w_sat_rpm: float = setting(100.0, help="eq. A.1 W_SAT", unit="rpm")
    full_rpm: float = setting(200.0, help="wheel speed of byte 255 (eq. A.1)", unit="rpm")
    v_full: float = setting(12.0, help="voltage of byte 255 (voltage map)", unit="V")
    v_sat: float = setting(12.0, help="voltage saturation V_SAT", unit="V")
    saturation: str = setting(
        "scale",
        help="beyond W_SAT/V_SAT: scale both wheels (keeps the curvature) or clip each "
        "(thesis eq. A.1)",
        choices=SATURATION_MODES,
        flag=True,
    )

    def __post_init__(self) -> None:
        check(self, "gateway")
        try:
            self.actuation  # noqa: B018 - validates the eq. A.1 parameters
        except ActuationError as exc:
            raise ConfigError(str(exc), where="gateway") from None

    @property
    def address(self) -> tuple[str, int]:
        return parse_hostport(self.espino, ESPINO_PORT)

    @property
    def actuation(self) -> ActuationParams:
        return ActuationParams(
            w_sat_rpm=self.w_sat_rpm, full_rpm=self.full_rpm, v_full=self.v_full, v_sat=self.v_sat
        )
