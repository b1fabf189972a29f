"""Estimator parameters (``[estimator]`` table of ``--config FILE``, overridden by flags)."""

from __future__ import annotations

from dataclasses import dataclass

from components.core.estimation import (
    EstimationError,
    KalmanParams,
    LevantParams,
)
from components.shell import ConfigError, check_number

METHODS = ("kf", "levant")


@dataclass(frozen=True)
class EstimatorConfig:
    """Parameters of ``ddr-estimator``.

    Attributes
    ----------
    method : str
        ``kf`` (default: the thesis's discrete Kalman filter, eq. 3.53-3.54) or ``levant``
        (the second-order differentiator of eq. 3.51).
    h : float
        Offset of point p from point a [m] (eq. 3.1). Default 0.1.
    coast_ms : float
        Through lost (``valid: false``) or held frames the estimator predicts only, for at
        most this long after the last real measurement; beyond it each estimate is published
        with ``stale: true`` (the last good values, frozen) until a real measurement returns,
        which restarts the filter from that measurement. Default 200 ms.
    a_xy, a_theta, r_xy, r_theta, p0_velocity : float
        Kalman tuning, see :class:`components.core.estimation.KalmanParams`.
    levant_l_xy, levant_l_theta : float
        Levant's L for x, y [m/s^3] and theta [rad/s^3].
    """

    method: str = "kf"
    h: float = 0.1
    coast_ms: float = 200.0
    a_xy: float = KalmanParams.a_xy
    a_theta: float = KalmanParams.a_theta
    r_xy: float = KalmanParams.r_xy
    r_theta: float = KalmanParams.r_theta
    p0_velocity: float = KalmanParams.p0_velocity
    levant_l_xy: float = 1.0
    levant_l_theta: float = 10.0

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ConfigError(f"estimator.method must be one of {METHODS}, got {self.method!r}")
        for name in ("h", "coast_ms"):
            check_number("estimator", name, getattr(self, name), positive=True)
        try:
            self.kalman  # noqa: B018 - validates
            self.levant  # noqa: B018
        except EstimationError as exc:
            raise ConfigError(f"estimator: {exc}") from None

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
