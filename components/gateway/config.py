"""Gateway parameters (``[gateway]`` table of ``--config FILE``, overridden by flags)."""

from __future__ import annotations

from dataclasses import dataclass

from components.core.actuation import SATURATION_MODES, ActuationError, ActuationParams
from components.shell import ConfigError, check_number, parse_hostport


@dataclass(frozen=True)
class GatewayConfig:
    """Parameters of ``ddr-gateway``.

    Attributes
    ----------
    espino : str
        ``HOST:PORT`` of the ESPino (real or emulated) wheel-packet listener.
    watchdog_ms : float
        No valid command for this long -> send stop (128, 128). Default 200 ms.
    stop_rate_hz : float
        While stale, repeat the stop packet at this rate. Default 10 Hz.
    max_age_ms : float
        Reject a command that arrived this much later than the fastest delivery of the last
        5 s (a stale backlog after a freeze or a partition), judged by the gateway's own
        monotonic receive times against the differences of the controller's ``t`` stamps, so
        hosts whose clocks disagree are fine (:class:`components.core.clocksync.DelayFloor`);
        0 disables the check. Default 1000 ms.
    w_sat_rpm, full_rpm, v_full, v_sat : float
        Eq. A.1 and the voltage map, see :class:`components.core.actuation.ActuationParams`.
    saturation : str
        How a wheel pair beyond W_SAT (V_SAT) is limited: ``"scale"`` (default, this project's
        choice) divides both wheels by the same factor, keeping their ratio and so the path's
        curvature; ``"clip"`` clips each wheel on its own, as the thesis's eq. A.1 does. See
        :func:`components.core.actuation.wheels_to_bytes`.
    """

    espino: str = "127.0.0.1:8888"
    watchdog_ms: float = 200.0
    stop_rate_hz: float = 10.0
    max_age_ms: float = 1000.0
    w_sat_rpm: float = 100.0
    full_rpm: float = 200.0
    v_full: float = 12.0
    v_sat: float = 12.0
    saturation: str = "scale"

    def __post_init__(self) -> None:
        parse_hostport(self.espino, 8888)
        if not isinstance(self.saturation, str) or self.saturation not in SATURATION_MODES:
            raise ConfigError(
                f"gateway.saturation must be one of {SATURATION_MODES}, got {self.saturation!r}"
            )
        check_number("gateway", "watchdog_ms", self.watchdog_ms, positive=True)
        check_number("gateway", "stop_rate_hz", self.stop_rate_hz, positive=True)
        check_number("gateway", "max_age_ms", self.max_age_ms, minimum=0.0)
        try:
            self.actuation  # noqa: B018 - validates the eq. A.1 parameters
        except ActuationError as exc:
            raise ConfigError(f"gateway: {exc}") from None

    @property
    def address(self) -> tuple[str, int]:
        return parse_hostport(self.espino, 8888)

    @property
    def actuation(self) -> ActuationParams:
        return ActuationParams(
            w_sat_rpm=self.w_sat_rpm, full_rpm=self.full_rpm, v_full=self.v_full, v_sat=self.v_sat
        )
