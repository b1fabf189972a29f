"""Control laws nu = law(e1[, e2]) of the thesis, per channel (x, y).

Relative degree 1 (eq. 3.16, e1' = nu + rho): STA (eq. 3.17), SGN (eq. 3.49), LIN (eq. 3.48).
Relative degree 2 (eq. 4.18, e2' = nu + rho): CTA (eq. 4.19), TWA (eq. 4.33), BER (eq. 4.32).

Every law is a small class built from frozen per-channel gains, with explicit integrator
states, ``reset()`` and ``update(dt, e1, e2=None) -> nu`` (arrays of shape ``(2,)`` or
``(2, ...)`` for a batch of scenarios). ``step(dt, ex, ey, vx, vy)`` is the same math on
the two channels separately; it only uses operators that work on Python floats and on
numpy arrays alike, so the simulator's plain-float loop runs exactly this code.
Integrators are discretised with forward Euler: the output at sample k uses eta_k and
eta_{k+1} = eta_k + dt * eta'_k.

``bound(e1, e2=None)`` is an upper bound of |nu| per channel at the given errors with the
current integrator state: after ``reset()`` (eta = 0) the output cannot exceed it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import ClassVar

import numpy as np

from components import contract

__all__ = [
    "BER",
    "CTA",
    "LAW_NAMES",
    "LIN",
    "SGN",
    "STA",
    "TWA",
    "Gains",
    "Law",
    "LawError",
    "make_law",
    "sig",
]


class LawError(ValueError):
    """Unknown law, bad gain, or a call that the law's relative degree does not allow."""


def sgn(x):
    """sign(x) with sign(0) = 0, for floats (fast path) and arrays."""
    if type(x) is float:
        return (x > 0.0) - (x < 0.0)
    return np.sign(x)


def sig(x, gamma: float):
    """Signed power [x]^gamma = |x|^gamma sign(x) (eq. 3.17); [x]^0 = sign(x)."""
    if gamma == 0:
        return sgn(x)
    if type(x) is float:
        return _copysign(abs(x) ** gamma, x)
    return np.sign(x) * np.abs(x) ** gamma


_copysign = math.copysign
_THIRD = 1.0 / 3.0


def _pair(name: str, value) -> tuple[float, float]:
    if isinstance(value, int | float) and not isinstance(value, bool):
        value = (value, value)
    try:
        x, y = (float(v) for v in value)
    except (TypeError, ValueError):
        raise LawError(f"gain {name} must be a number or a pair (x, y), got {value!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)) or x < 0 or y < 0:
        raise LawError(f"gain {name} must be finite and >= 0, got {value!r}")
    return x, y


def _sgn(v: float) -> float:
    """[v]^0: the sign of ``v`` (0 at 0), as a float."""
    return (v > 0) * 1.0 - (v < 0) * 1.0


@dataclass(frozen=True)
class Gains:
    """Base of the per-channel gain sets: every field is a pair (x channel, y channel).

    ``SCALE`` gives, for each gain, the power of the disturbance constant L it is multiplied
    by in the homogeneous scaling of section 4.2 (e.g. CTA: k1 L^(2/3), k2 L^(1/2), k3 L, k4 L).
    """

    SCALE: ClassVar[dict[str, float]] = {}

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, _pair(f.name, getattr(self, f.name)))

    def scaled(self, L) -> Gains:
        """Gains for disturbance constant L (scalar or per channel) (section 4.2)."""
        Lx, Ly = _pair("L", L)
        out = {}
        for f in fields(self):
            kx, ky = getattr(self, f.name)
            power = self.SCALE.get(f.name, 0.0)
            out[f.name] = (kx * Lx**power, ky * Ly**power)
        return type(self)(**out)


class Law:
    """Base class of the six laws; subclasses define ``_step`` and ``_bound``."""

    name = "law"
    relative_degree = 1
    gains_type = Gains

    def __init__(self, gains: Gains | None = None) -> None:
        gains = self.gains_type() if gains is None else gains
        if not isinstance(gains, self.gains_type):
            raise LawError(f"{self.name} needs {self.gains_type.__name__}, got {gains!r}")
        self.gains = gains
        # flat gains (k1x, k1y, k2x, k2y, ...) for the per-sample code
        self._k = tuple(v for f in fields(gains) for v in getattr(gains, f.name))
        self.reset()

    def reset(self) -> None:
        """Zero the integrator states."""

    @property
    def state(self) -> dict:
        """Integrator states (copy), for logs and tests."""
        return {}

    def step(self, dt: float, ex, ey, vx=None, vy=None):
        """One sample on separate channels: returns (nu_x, nu_y). Floats or arrays."""
        if self.relative_degree == 2 and (vx is None or vy is None):
            raise LawError(f"{self.name} has relative degree 2 and needs the velocity error e2")
        return self._step(dt, ex, ey, vx, vy)

    def update(self, dt: float, e1, e2=None) -> np.ndarray:
        """One sample: nu [m/s or m/s^2] from e1 [m] (and e2 [m/s]), shape like e1."""
        if not (dt > 0 and math.isfinite(dt)):
            raise LawError(f"dt must be a finite number > 0, got {dt!r}")
        e1 = np.asarray(e1, dtype=float)
        if e1.shape[:1] != (2,):
            raise LawError(f"e1 must have shape (2, ...), got {e1.shape}")
        if e2 is None:
            vx = vy = None
        else:
            e2 = np.asarray(e2, dtype=float)
            if e2.shape != e1.shape:
                raise LawError(f"e2 must have the shape of e1 {e1.shape}, got {e2.shape}")
            vx, vy = e2[0], e2[1]
        nux, nuy = self.step(dt, e1[0], e1[1], vx, vy)
        return np.stack([np.asarray(nux, float), np.asarray(nuy, float)])

    def bound(self, e1, e2=None) -> np.ndarray:
        """Upper bound of |nu| per channel at errors e1 (, e2) with the current state."""
        e1 = np.abs(np.asarray(e1, dtype=float))
        e2 = np.zeros_like(e1) if e2 is None else np.abs(np.asarray(e2, dtype=float))
        return np.stack([self._bound(i, e1[i], e2[i]) for i in range(2)])

    def _step(self, dt, ex, ey, vx, vy):  # pragma: no cover - abstract
        raise NotImplementedError

    def _bound(self, i, a1, a2):  # pragma: no cover - abstract
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.gains!r})"


# ---------------------------------------------------------------- relative degree 1


@dataclass(frozen=True)
class STAGains(Gains):
    """STA gains (eq. 3.17): k1 [m^(1/2)/s], k2 [m/s^2]. Scaling: k1 L^(1/2), k2 L."""

    k1: tuple[float, float] = (1.0, 1.0)
    k2: tuple[float, float] = (0.5, 0.5)
    SCALE: ClassVar[dict[str, float]] = {"k1": 0.5, "k2": 1.0}


class _Integral(Law):
    """A law with an integral eta per channel (STA, CTA) and its optional clamp.

    ``eta_max`` (default: none; m/s for STA, m/s^2 for CTA) holds each channel's integral
    within +-eta_max, a clamping anti-windup (this project's choice, for the formation mode):
    eta estimates the bounded disturbance the law rejects, so a bound above that disturbance
    keeps the law's convergence, while a long phase of large error (metres, in a formation's
    first seconds) would otherwise wind eta up by its gain every second and drive the robot
    past its point.
    """

    def __init__(self, gains: Gains | None = None, eta_max: float = math.inf) -> None:
        if not eta_max > 0:
            raise LawError(f"eta_max must be > 0, got {eta_max!r}")
        self.eta_max = float(eta_max)
        super().__init__(gains)

    def reset(self) -> None:
        self.eta_x = self.eta_y = 0.0

    @property
    def state(self) -> dict:
        return {"eta": (self.eta_x, self.eta_y)}

    def _clamp(self) -> None:
        """The anti-windup clamp (class doc): |eta| <= eta_max."""
        if self.eta_max < math.inf:
            m = self.eta_max
            self.eta_x = np.clip(self.eta_x, -m, m)
            self.eta_y = np.clip(self.eta_y, -m, m)


class STA(_Integral):
    """Super-Twisting Algorithm (eq. 3.17): nu = -K1 [e1]^(1/2) + eta, eta' = -K2 [e1]^0;
    ``eta_max`` [m/s]: :class:`_Integral`."""

    name = "sta"
    relative_degree = 1
    gains_type = STAGains

    def _step(self, dt, ex, ey, vx, vy):
        k1x, k1y, k2x, k2y = self._k
        sx, sy = _sgn(ex), _sgn(ey)  # [e1]^0
        eta_x, eta_y = self.eta_x, self.eta_y
        # eq. 3.17: nu = -K1 [e1]^(1/2) + eta
        nux = eta_x - k1x * abs(ex) ** 0.5 * sx
        nuy = eta_y - k1y * abs(ey) ** 0.5 * sy
        # eq. 3.17: eta' = -K2 [e1]^0 (forward Euler)
        self.eta_x = eta_x - dt * k2x * sx
        self.eta_y = eta_y - dt * k2y * sy
        self._clamp()
        return nux, nuy

    def _bound(self, i, a1, a2):
        eta = np.abs((self.eta_x, self.eta_y)[i])
        return self.gains.k1[i] * a1**0.5 + eta


@dataclass(frozen=True)
class SGNGains(Gains):
    """SGN gain (eq. 3.49): k1 [m/s]. Scaling: k1 L."""

    k1: tuple[float, float] = (0.3, 0.3)
    SCALE: ClassVar[dict[str, float]] = {"k1": 1.0}


class SGN(Law):
    """First-order sliding mode (eq. 3.49): nu = -K1 [e1]^0."""

    name = "sgn"
    relative_degree = 1
    gains_type = SGNGains

    def _step(self, dt, ex, ey, vx, vy):
        k1x, k1y = self._k
        # eq. 3.49: nu = -K1 [e1]^0
        return k1x * ((ex < 0) * 1.0 - (ex > 0) * 1.0), k1y * ((ey < 0) * 1.0 - (ey > 0) * 1.0)

    def _bound(self, i, a1, a2):
        return self.gains.k1[i] + 0.0 * a1


@dataclass(frozen=True)
class LINGains(Gains):
    """LIN (PID) gains (eq. 3.48): k1 [1/s], k2 [1/s^2], k3 [-]. Not scaled by L."""

    k1: tuple[float, float] = (2.0, 2.0)
    k2: tuple[float, float] = (1.0, 1.0)
    k3: tuple[float, float] = (0.1, 0.1)


class LIN(Law):
    """Linear PID (eq. 3.48): nu = -K1 e1 - K2 eta - K3 e1', eta' = e1.

    e1' is the backward difference (e1_k - e1_{k-1}) / dt (zero on the first sample after a
    reset), or the given ``e2`` when one is passed.
    """

    name = "lin"
    relative_degree = 1
    gains_type = LINGains

    def reset(self) -> None:
        self.eta_x = self.eta_y = 0.0
        self.prev_x = self.prev_y = None

    @property
    def state(self) -> dict:
        return {"eta": (self.eta_x, self.eta_y), "prev": (self.prev_x, self.prev_y)}

    def _step(self, dt, ex, ey, vx, vy):
        k1x, k1y, k2x, k2y, k3x, k3y = self._k
        if vx is None:
            vx = 0.0 * ex if self.prev_x is None else (ex - self.prev_x) / dt
            vy = 0.0 * ey if self.prev_y is None else (ey - self.prev_y) / dt
        self.prev_x, self.prev_y = ex, ey
        # eq. 3.48: nu = -K1 e1 - K2 eta - K3 e1'
        nux = -k1x * ex - k2x * self.eta_x - k3x * vx
        nuy = -k1y * ey - k2y * self.eta_y - k3y * vy
        # eq. 3.48: eta' = e1
        self.eta_x = self.eta_x + dt * ex
        self.eta_y = self.eta_y + dt * ey
        return nux, nuy

    def _bound(self, i, a1, a2):
        g = self.gains
        eta = np.abs((self.eta_x, self.eta_y)[i])
        return g.k1[i] * a1 + g.k2[i] * eta + g.k3[i] * a2


# ---------------------------------------------------------------- relative degree 2


@dataclass(frozen=True)
class CTAGains(Gains):
    """CTA gains (eq. 4.19). Scaling (section 4.2): k1 L^(2/3), k2 L^(1/2), k3 L, k4 L."""

    k1: tuple[float, float] = (3.0, 3.0)
    k2: tuple[float, float] = (2.5, 2.5)
    k3: tuple[float, float] = (0.23, 0.23)
    k4: tuple[float, float] = (0.11, 0.11)
    SCALE: ClassVar[dict[str, float]] = {"k1": 2.0 / 3.0, "k2": 0.5, "k3": 1.0, "k4": 1.0}


class CTA(_Integral):
    """Continuous Twisting Algorithm (eq. 4.19).

    nu = -K1 [e1]^(1/3) - K2 [e2]^(1/2) + eta,  eta' = -K3 [e1]^0 - K4 [e2]^0;
    ``eta_max`` [m/s^2]: :class:`_Integral`.
    """

    name = "cta"
    relative_degree = 2
    gains_type = CTAGains

    def _step(self, dt, ex, ey, vx, vy):
        k1x, k1y, k2x, k2y, k3x, k3y, k4x, k4y = self._k
        sx, sy = _sgn(ex), _sgn(ey)  # [e1]^0
        svx, svy = _sgn(vx), _sgn(vy)  # [e2]^0
        eta_x, eta_y = self.eta_x, self.eta_y
        # eq. 4.19: nu = -K1 [e1]^(1/3) - K2 [e2]^(1/2) + eta
        nux = eta_x - k1x * abs(ex) ** _THIRD * sx - k2x * abs(vx) ** 0.5 * svx
        nuy = eta_y - k1y * abs(ey) ** _THIRD * sy - k2y * abs(vy) ** 0.5 * svy
        # eq. 4.19: eta' = -K3 [e1]^0 - K4 [e2]^0 (forward Euler)
        self.eta_x = eta_x - dt * (k3x * sx + k4x * svx)
        self.eta_y = eta_y - dt * (k3y * sy + k4y * svy)
        self._clamp()
        return nux, nuy

    def _bound(self, i, a1, a2):
        g = self.gains
        eta = np.abs((self.eta_x, self.eta_y)[i])
        return g.k1[i] * a1 ** (1.0 / 3.0) + g.k2[i] * a2**0.5 + eta


@dataclass(frozen=True)
class TWAGains(Gains):
    """TWA gains (eq. 4.33): k1 > k2 > 0 [m/s^2]. Scaling: k1 L, k2 L."""

    k1: tuple[float, float] = (0.6, 0.6)
    k2: tuple[float, float] = (0.3, 0.3)
    SCALE: ClassVar[dict[str, float]] = {"k1": 1.0, "k2": 1.0}


class TWA(Law):
    """Twisting Algorithm (eq. 4.33): nu = -K1 [e1]^0 - K2 [e2]^0."""

    name = "twa"
    relative_degree = 2
    gains_type = TWAGains

    def _step(self, dt, ex, ey, vx, vy):
        k1x, k1y, k2x, k2y = self._k
        sx, sy = _sgn(ex), _sgn(ey)  # [e1]^0
        svx, svy = _sgn(vx), _sgn(vy)  # [e2]^0
        # eq. 4.33: nu = -K1 [e1]^0 - K2 [e2]^0
        return -k1x * sx - k2x * svx, -k1y * sy - k2y * svy

    def _bound(self, i, a1, a2):
        return self.gains.k1[i] + self.gains.k2[i] + 0.0 * a1


@dataclass(frozen=True)
class BERGains(Gains):
    """BER gains (eq. 4.32). Scaling: k1 L^(2/3), k2 L^(1/2)."""

    k1: tuple[float, float] = (1.5, 1.5)
    k2: tuple[float, float] = (1.5, 1.5)
    SCALE: ClassVar[dict[str, float]] = {"k1": 2.0 / 3.0, "k2": 0.5}


class BER(Law):
    """Homogeneous law without sliding modes (eq. 4.32): nu = -K1 [e1]^(1/3) - K2 [e2]^(1/2)."""

    name = "ber"
    relative_degree = 2
    gains_type = BERGains

    def _step(self, dt, ex, ey, vx, vy):
        k1x, k1y, k2x, k2y = self._k
        sx, sy = _sgn(ex), _sgn(ey)  # [e1]^0
        svx, svy = _sgn(vx), _sgn(vy)  # [e2]^0
        # eq. 4.32: nu = -K1 [e1]^(1/3) - K2 [e2]^(1/2)
        nux = -k1x * abs(ex) ** _THIRD * sx - k2x * abs(vx) ** 0.5 * svx
        nuy = -k1y * abs(ey) ** _THIRD * sy - k2y * abs(vy) ** 0.5 * svy
        return nux, nuy

    def _bound(self, i, a1, a2):
        g = self.gains
        return g.k1[i] * a1 ** (1.0 / 3.0) + g.k2[i] * a2**0.5


_LAWS = {cls.name: cls for cls in (STA, SGN, LIN, CTA, TWA, BER)}
#: The contract's law names (:data:`components.contract.LAW_NAMES`); every one has a class here
#: of the registry's relative degree (tests/core/test_contract.py).
LAW_NAMES = contract.LAW_NAMES


def make_law(name: str, L=None, eta_max: float | None = None, **gains) -> Law:
    """Build a law by name (sta|sgn|lin|cta|twa|ber) with optional gains.

    Parameters
    ----------
    name : str
        Law name.
    L : float or (float, float), optional
        Disturbance constant per channel; when given, the gains (defaults or the ones
        passed) are taken as the normalised gains of L = 1 and scaled homogeneously
        (section 4.2).
    eta_max : float, optional
        STA and CTA only: the bound of the integral (:class:`_Integral`).
    **gains
        Gain fields of the law's gain class (e.g. ``k1=(1.0, 1.0)``); unknown names raise
        :class:`LawError`.
    """
    try:
        cls = _LAWS[name]
    except KeyError:
        raise LawError(f"unknown law {name!r}; expected one of {', '.join(_LAWS)}") from None
    allowed = {f.name for f in fields(cls.gains_type)}
    unknown = set(gains) - allowed
    if unknown:
        raise LawError(
            f"unknown gain(s) {sorted(unknown)} for {name!r}; expected {sorted(allowed)}"
        )
    g = cls.gains_type(**gains)
    if L is not None:
        g = g.scaled(L)
    if eta_max is None:
        return cls(g)
    if not issubclass(cls, _Integral):
        raise LawError(f"eta_max bounds the STA's and the CTA's integral; {name!r} takes none")
    return cls(g, eta_max=eta_max)
