"""Estimator parameters (``[estimator]`` table of ``--config FILE``, overridden by flags)."""

from __future__ import annotations

from dataclasses import dataclass

from components.core.estimation import (
    EstimationError,
    KalmanParams,
    LevantParams,
)
from components.settings import ConfigError, check, setting, span_ms

METHODS = ("kf", "levant")


@dataclass(frozen=True)
class EstimatorConfig:
    """Parameters of ``ddr-estimator``; each field's declaration gives its flag, unit and help.

    ``method`` ``kf`` is the thesis's discrete Kalman filter (eq. 3.53-3.54), ``levant`` the
    second-order differentiator of eq. 3.51. Through lost (``valid: false``) or held frames
    the estimator predicts only, for at most ``coast_ms`` after the last real measurement;
    beyond it each estimate is published with ``stale: true`` (the last good values, frozen)
    until a real measurement returns, which restarts the filter from that measurement.
    """

    method: str = setting("kf", help="kf or levant", choices=METHODS, flag=True)
    h: float = setting(0.1, help="point-p offset h (eq. 3.1)", unit="m", above=0, flag=True)
    coast_ms: float = span_ms(
        200.0, "predict-only time through lost frames before stale", flag=True
    )
    a_xy: float = setting(KalmanParams.a_xy, help="Kalman: acceleration noise of x, y")
    a_theta: float = setting(KalmanParams.a_theta, help="Kalman: acceleration noise of theta")
    r_xy: float = setting(KalmanParams.r_xy, help="Kalman: measurement noise of x, y")
    r_theta: float = setting(KalmanParams.r_theta, help="Kalman: measurement noise of theta")
    p0_velocity: float = setting(KalmanParams.p0_velocity, help="Kalman: initial rate variance")
    levant_l_xy: float = setting(1.0, help="Levant's L for x, y", unit="m/s^3")
    levant_l_theta: float = setting(10.0, help="Levant's L for theta", unit="rad/s^3")

    def __post_init__(self) -> None:
        check(self, "estimator")
        try:
            self.kalman  # noqa: B018 - validates
            self.levant  # noqa: B018
        except EstimationError as exc:
            raise ConfigError(str(exc), where="estimator") from None

    @property
    def kalman(self) -> KalmanParams:
        return KalmanParams(
            a_xy=self.a_xy,
            a_theta=self.a_theta,
            r_xy=self.r_xy,
            r_theta=self.r_theta,
            p0_velocity=self.p0_velocity,
        )

    @property
    def levant(self) -> LevantParams:
        return LevantParams(L=(self.levant_l_xy, self.levant_l_xy, self.levant_l_theta))
