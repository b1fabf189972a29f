"""Pose filtering and velocity estimation (thesis section 3.5 "Filtering", appendix A.3.3).

* :class:`PoseKalman`: the discrete Kalman filter of eq. 3.52-3.54 (a double integrator per
  signal, process noise covariance Q_k = a [[dt^3/3, dt^2/2], [dt^2/2, dt]]) applied to each of
  x, y, theta ("the same KF is applied to each signal") with ``filterpy``'s ``KalmanFilter``;
  variable dt and a predict-only (coasting) step for lost frames. :func:`kf_step` is the same
  step as a pure numpy function (one signal), tested to agree with the filterpy form.
* :class:`LevantDifferentiator`: Levant's second-order sliding-mode differentiator (eq. 3.51).
* :class:`Unwrapper`: the theta unwrap of fig. A.7 (Simulink Unwrap, tolerance pi), streaming.
* :class:`OutlierGate`: the threshold error correction of fig. A.8, with a maximum hold.

Pure: no clocks, time steps come in as arguments (seconds). Non-finite input raises
:class:`EstimationError`. Feed :class:`PoseKalman` an *unwrapped* theta.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Integral, Real
from typing import NamedTuple

import numpy as np

__all__ = [
    "EstimationError",
    "GateParams",
    "GateResult",
    "KalmanParams",
    "LevantDifferentiator",
    "LevantParams",
    "OutlierGate",
    "PoseEstimate",
    "PoseKalman",
    "Unwrapper",
    "inv_diagonal",
    "kf_step",
]


class EstimationError(ValueError):
    """Bad parameter, time step or measurement given to an estimator."""


def _positive(obj, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, bool) or not isinstance(value, Real):
            raise EstimationError(f"{type(obj).__name__}.{name} must be a number: {value!r}")
        if not (math.isfinite(value) and value > 0):
            raise EstimationError(f"{type(obj).__name__}.{name} must be finite > 0: {value!r}")


def _dt(dt) -> float:
    if isinstance(dt, bool) or not isinstance(dt, Real) or not math.isfinite(dt) or dt < 0:
        raise EstimationError(f"time step must be a finite number >= 0 s, got {dt!r}")
    return float(dt)


def _finite3(z, what: str) -> tuple[float, float, float]:
    """Three finite numbers as a tuple of floats (plain-Python fast path of :func:`_finite`)."""
    if (type(z) is tuple or type(z) is list) and len(z) == 3:
        a, b, c = z
        # each a float or an int (not a bool): written out, a generator costs more
        if (
            (type(a) is float or type(a) is int)
            and (type(b) is float or type(b) is int)
            and (type(c) is float or type(c) is int)
        ):
            a, b, c = float(a), float(b), float(c)
            if math.isfinite(a) and math.isfinite(b) and math.isfinite(c):
                return a, b, c
    arr = _finite(z, (3,), what)
    return float(arr[0]), float(arr[1]), float(arr[2])


def _finite(z, shape: tuple[int, ...] | None, what: str) -> np.ndarray:
    try:
        arr = np.asarray(z, dtype=float)
    except (TypeError, ValueError) as exc:
        raise EstimationError(f"{what} must be numeric, got {z!r}") from exc
    if shape is not None and arr.shape != shape:
        raise EstimationError(f"{what} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise EstimationError(f"{what} must be finite, got {z!r}")
    return arr


# --------------------------------------------------------------------------------------------
# Kalman filter, eq. 3.53-3.54


@dataclass(frozen=True)
class KalmanParams:
    """Tuning of :class:`PoseKalman`. The thesis tunes ``a`` by hand and prints no value.

    Defaults chosen here for a 30 Hz camera: on the thesis circle (0.7 m, 60 s) seen with 3 mm
    quantisation and 1.5 mm noise, a_xy = 0.02 gives about 4 mm position and 0.06 m/s peak
    velocity error (a_xy = 1 would give 0.25 m/s: less lag, much noisier velocity, the
    trade-off the thesis describes). Raise ``a`` for a more agile robot.

    a_xy : process noise intensity a of eq. 3.54 for x and y, m^2/s^3 (white acceleration).
    a_theta : the same for theta, rad^2/s^3.
    r_xy : measurement noise variance of x, y, m^2 (default: 2 mm standard deviation, a
        camera pixel of about 3 mm quantised gives 3^2/12 = 0.75 mm^2 plus jitter).
    r_theta : measurement noise variance of theta, rad^2 (0.01 rad standard deviation).
    p0_velocity : initial velocity variance, (m/s)^2 and (rad/s)^2.
    """

    a_xy: float = 0.02
    a_theta: float = 0.5
    r_xy: float = 4.0e-6
    r_theta: float = 1.0e-4
    p0_velocity: float = 1.0

    def __post_init__(self) -> None:
        _positive(self, "a_xy", "a_theta", "r_xy", "r_theta", "p0_velocity")


class PoseEstimate(NamedTuple):
    """Filtered position [x, y, theta] and velocity [x', y', theta'] (arrays of shape (3,))."""

    position: np.ndarray
    velocity: np.ndarray


def _F(dt: float) -> np.ndarray:
    return np.array([[1.0, dt], [0.0, 1.0]])  # psi_{k+1} = [[1, dt], [0, 1]] psi_k (3.53)


def _Q(dt: float, a: float) -> np.ndarray:
    # Q_k = a [[dt^3/3, dt^2/2], [dt^2/2, dt]]                               (3.54)
    return a * np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])


def kf_step(x, P, z, dt: float, a: float, r: float):
    """One predict + update of the eq. 3.53-3.54 filter for one signal (pure numpy).

    x : (2,) [position, velocity]; P : (2, 2); z : measured position or None (coast).
    Returns the posterior (x, P).
    """
    F = _F(dt)
    x = F @ x  # x- = F x
    P = F @ P @ F.T + _Q(dt, a)  # P- = F P F' + Q
    if z is None:
        return x, P
    S = P[0, 0] + r  # S = H P- H' + R, H = [1 0]
    K = P[:, 0] / S  # K = P- H' S^-1
    x = x + K * (z - x[0])  # x = x- + K (z - H x-)
    I_KH = np.eye(2) - np.outer(K, [1.0, 0.0])
    P = I_KH @ P @ I_KH.T + r * np.outer(K, K)  # Joseph form, as filterpy
    return x, P


def inv_diagonal(S: np.ndarray) -> np.ndarray:
    """S^-1 of a square matrix: the reciprocals of its diagonal when S is diagonal with a
    nonzero diagonal (the pose filter's innovation covariance), else ``numpy.linalg.inv``.
    On a diagonal matrix LAPACK's LU solve divides 1 by each pivot and moves nothing else, so
    the two agree bit for bit (``tests/core/test_estimation.py`` holds them to it)."""
    d = S.diagonal()
    n = d.size
    if np.count_nonzero(S) == n == np.count_nonzero(d):  # diagonal, no zero pivot
        out = np.zeros((n, n))
        out.flat[:: n + 1] = 1.0 / d
        return out
    return np.linalg.inv(S)


class PoseKalman:
    """Eq. 3.53-3.54 applied to x, y and theta: one 6-state filterpy ``KalmanFilter``.

    State [x, x', y, y', theta, theta'] with block-diagonal F, Q and R (the three signals are
    independent, as in the thesis: "the same KF is applied to each signal"). The first
    :meth:`update` initialises the position to the measurement and the velocity to 0 with
    variance ``p0_velocity``. :meth:`update` predicts over ``dt`` then corrects; :meth:`coast`
    only predicts (a lost or held frame). F and Q are rewritten in place for each ``dt`` (the
    frame intervals jitter). A step is the ``KalmanFilter``'s own ``predict`` and ``update``
    with its ``inv`` option set to :func:`inv_diagonal`: S = H P- H' + R is diagonal here (the
    three signals stay independent, so P is block-diagonal with exact zeros, and H picks one
    entry of each block), and its inverse by reciprocals is LAPACK's bit for bit for less;
    with the methods' own copies, a step costs about three quarters of the functional
    ``predict`` and ``update`` with ``numpy.linalg.inv`` (this project's choice, measured
    side by side by ``bench/bench_against.py``). The gain :attr:`K` is computed from the
    prior when asked.
    """

    def __init__(self, params: KalmanParams = KalmanParams()) -> None:
        self.params = params
        self._a = (float(params.a_xy), float(params.a_xy), float(params.a_theta))
        self._r = (float(params.r_xy), float(params.r_xy), float(params.r_theta))
        # imported here: filterpy imports scipy (about 1 s), which only the filter needs
        from filterpy.kalman import KalmanFilter

        self.kf = KalmanFilter(dim_x=6, dim_z=3)
        self.kf.inv = inv_diagonal  # S^-1 of the correction (filterpy's option)
        self.kf.H = np.kron(np.eye(3), [[1.0, 0.0]])  # z_k = [1 0] psi_k per signal    (3.53)
        self.kf.R = np.diag(self._r)
        self._dt = math.nan
        self._prior: np.ndarray | None = None  # P- of the last correction
        self.reset()

    @property
    def initialised(self) -> bool:
        return self._initialised

    @property
    def P(self) -> np.ndarray:
        """The 6x6 state covariance."""
        return self.kf.P

    @property
    def K(self) -> np.ndarray:
        """The 6x3 Kalman gain of the last correction: K = P- H' (H P- H' + R)^-1."""
        if self._prior is None:
            raise EstimationError("no correction yet")
        kf, prior = self.kf, self._prior
        return prior @ kf.H.T @ np.linalg.inv(kf.H @ prior @ kf.H.T + kf.R)

    def reset(self) -> None:
        self.kf.x = np.zeros((6, 1))
        self.kf.P = np.eye(6)
        self._initialised = False

    def model(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The (F, Q) of eq. 3.53-3.54 over ``dt`` seconds, state [x, x', y, y', theta, theta']."""
        dt = _dt(dt)
        if dt != self._dt:
            F, Q = self.kf.F, self.kf.Q
            for i, a in enumerate(self._a):
                j = 2 * i
                F[j, j + 1] = dt  # psi_{k+1} = [[1, dt], [0, 1]] psi_k               (3.53)
                # Q_k = a [[dt^3/3, dt^2/2], [dt^2/2, dt]]                          (3.54)
                Q[j, j] = a * dt**3 / 3.0
                Q[j, j + 1] = Q[j + 1, j] = a * dt**2 / 2.0
                Q[j + 1, j + 1] = a * dt
            self._dt = dt
        return self.kf.F, self.kf.Q

    def _predict_step(self, dt: float) -> None:
        self.model(dt)  # the filter's own F and Q, rewritten in place
        self.kf.predict()  # x- = F x, P- = F P F' + Q

    def coast(self, dt: float) -> PoseEstimate:
        """Predict only over ``dt`` seconds (no measurement)."""
        if not self._initialised:
            raise EstimationError("coast() before the first measurement")
        self._predict_step(dt)
        return self.estimate()

    def update(self, dt: float, z) -> PoseEstimate:
        """Predict over ``dt`` seconds, then correct with z = [x, y, theta] (theta unwrapped)."""
        dt = _dt(dt)
        z = _finite3(z, "measurement [x, y, theta]")
        kf = self.kf
        if not self._initialised:
            kf.x = np.array([[z[0]], [0.0], [z[1]], [0.0], [z[2]], [0.0]])
            p0v = float(self.params.p0_velocity)
            kf.P = np.diag([self._r[0], p0v, self._r[1], p0v, self._r[2], p0v])
            self._initialised = True
            return self.estimate()
        self._predict_step(dt)
        self._prior = kf.P
        # K = P- H' S^-1, x = x- + K (z - H x-), P = (I - K H) P- (I - K H)' + K R K'
        kf.update(np.array([[z[0]], [z[1]], [z[2]]]))
        return self.estimate()

    def estimate(self) -> PoseEstimate:
        x = self.kf.x[:, 0]
        return PoseEstimate(position=x[0::2].copy(), velocity=x[1::2].copy())


# --------------------------------------------------------------------------------------------
# Levant's second-order differentiator, eq. 3.51


@dataclass(frozen=True)
class LevantParams:
    """L : Lipschitz constant of the 2nd derivative of the signal, i.e. a bound on |f^(3)|
    (units of f per s^3); a scalar or one value per component of a vector signal."""

    L: float | tuple[float, ...] = 1.0

    def __post_init__(self) -> None:
        L = np.atleast_1d(np.asarray(self.L, dtype=float))
        if L.ndim != 1 or not np.all(np.isfinite(L)) or np.any(L <= 0):
            raise EstimationError(f"LevantParams.L must be finite > 0, got {self.L!r}")


def _spow(x: np.ndarray, p: float) -> np.ndarray:
    return np.abs(x) ** p * np.sign(x)  # [x]^p = |x|^p sign(x)


class LevantDifferentiator:
    """Levant's robust exact differentiator of order 2 (eq. 3.51), for vector signals.

        z0' = v0,  v0 = -2 L^(1/3) [z0 - f]^(2/3) + z1
        z1' = v1,  v1 = -1.5 L^(1/2) [z1 - v0]^(1/2) + z2
        z2' = -1.1 L sign(z2 - v1)

    z0, z1, z2 estimate f, f', f''. Discretisation: one step per sample, exact for the linear
    (chain of integrators) part, as in Livne & Levant, "Proper discretization of homogeneous
    differentiators", Automatica 50 (2014):

        z0[k+1] = z0 + tau v0 + tau^2/2 z2,   z1[k+1] = z1 + tau v1,   z2[k+1] = z2 + tau v2

    with v0, v1, v2 evaluated at the state and the sample f[k] of time t_k, tau = t_{k+1} - t_k
    (variable). So :meth:`update` at t_{k+1} advances the state with the *previous* sample and
    then stores the new one: the output at t_{k+1} is the one-step prediction, the form for
    which the sampled accuracy |z_i(t_k) - f^(i)(t_k)| <= mu_i L tau^(3-i) holds (checked in
    the tests: orders 3, 2, 1). Sub-stepped Euler with the sample held is worse (the held
    staircase violates the bound L and the errors fall only like tau); plain Euler without the
    tau^2/2 term loses one order in z1. The first sample initialises z0 = f, z1 = z2 = 0.
    """

    def __init__(self, params: LevantParams = LevantParams()) -> None:
        self.params = params
        self._L = np.atleast_1d(np.asarray(params.L, dtype=float))
        self.reset()

    def reset(self) -> None:
        self.z: np.ndarray | None = None  # (3, n): rows z0, z1, z2
        self._f: np.ndarray | None = None  # last sample

    def update(self, dt: float, f) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance by ``dt`` seconds to the time of the new sample ``f``; return (z0, z1, z2)."""
        dt = _dt(dt)
        f = np.atleast_1d(_finite(f, None, "differentiator input"))
        if f.ndim != 1 or self._L.size not in (1, f.size):
            raise EstimationError(f"input shape {f.shape} does not match L {self._L.shape}")
        if self.z is None or self.z.shape[1] != f.size:
            self.z = np.zeros((3, f.size))
            self.z[0] = f
        else:
            L, h = self._L, dt
            z0, z1, z2 = self.z
            v0 = -2.0 * L ** (1 / 3) * _spow(z0 - self._f, 2 / 3) + z1  # (3.51) line 1
            v1 = -1.5 * L**0.5 * _spow(z1 - v0, 0.5) + z2  # (3.51) line 2
            v2 = -1.1 * L * np.sign(z2 - v1)  # (3.51) line 3
            self.z = np.vstack([z0 + h * v0 + h * h / 2 * z2, z1 + h * v1, z2 + h * v2])
        self._f = f
        return self.z[0].copy(), self.z[1].copy(), self.z[2].copy()


# --------------------------------------------------------------------------------------------
# unwrap (fig. A.7) and outlier gate (fig. A.8)


class Unwrapper:
    """Streaming phase unwrap (fig. A.7): Simulink Unwrap / ``numpy.unwrap`` with tolerance pi.

    A jump d = theta_raw[k] - theta_raw[k-1] with |d| >= tolerance is replaced by d wrapped to
    [-pi, pi) (+pi kept for d > 0), exactly as ``numpy.unwrap(period=2 pi, discont=pi)``; the
    output is the running sum, so 0..2pi readings become a continuous angle in R.
    """

    def __init__(self, tolerance: float = math.pi) -> None:
        if not (math.isfinite(tolerance) and tolerance > 0):
            raise EstimationError(f"Unwrapper tolerance must be finite > 0: {tolerance!r}")
        self.tolerance = float(tolerance)
        self.reset()

    def reset(self) -> None:
        self._raw: float | None = None
        self._out = 0.0

    def update(self, theta_raw: float) -> float:
        if type(theta_raw) is float and math.isfinite(theta_raw):
            pass  # plain float: skip the numpy check
        else:
            theta_raw = float(_finite(theta_raw, (), "theta_raw"))
        if self._raw is None:
            self._raw, self._out = theta_raw, theta_raw
            return self._out
        d = theta_raw - self._raw
        if abs(d) >= self.tolerance:
            dd = (d + math.pi) % (2 * math.pi) - math.pi  # wrap to [-pi, pi)
            if dd == -math.pi and d > 0:
                dd = math.pi
            d = dd
        self._raw = theta_raw
        self._out += d
        return self._out


@dataclass(frozen=True)
class GateParams:
    """thresholds : largest accepted jump per signal between consecutive samples (e.g.
    (0.1 m, 0.1 m, 0.5 rad) for x, y, theta). max_hold : consecutive held samples of a
    signal after which its next reading is accepted whatever the jump (>= 1)."""

    thresholds: tuple[float, ...] = (0.1, 0.1, 0.5)
    max_hold: int = 10

    def __post_init__(self) -> None:
        t = np.asarray(self.thresholds, dtype=float)
        if t.ndim != 1 or t.size == 0 or not np.all(np.isfinite(t)) or np.any(t <= 0):
            raise EstimationError(f"GateParams.thresholds must be > 0: {self.thresholds!r}")
        if isinstance(self.max_hold, bool) or not isinstance(self.max_hold, Integral):
            raise EstimationError(f"GateParams.max_hold must be an int: {self.max_hold!r}")
        if self.max_hold < 1:
            raise EstimationError(f"GateParams.max_hold must be >= 1: {self.max_hold!r}")


class GateResult(NamedTuple):
    """value : the gated signal; held : per-signal mask of held components."""

    value: np.ndarray
    held: np.ndarray

    @property
    def any_held(self) -> bool:
        return bool(self.held.any())  # the method: np.any's dispatch costs more than the test


class OutlierGate:
    """Threshold error correction of fig. A.8, one threshold per signal.

    For each signal i: if |z_i - accepted_i| > threshold_i the previous accepted value is kept
    (``held[i] = True``), else z_i is accepted. The thesis notes the failure mode of this
    method: after a real jump (the robot is moved, or the fiducial comes back elsewhere) it
    would hold a constant signal forever. So after ``max_hold`` consecutive held samples of a
    signal its next reading is accepted unconditionally and becomes the new reference (with
    ``max_hold = 10`` at 30 Hz, a real jump is followed within 1/3 s, while isolated outliers
    are held). The first sample is accepted.
    """

    def __init__(self, params: GateParams = GateParams()) -> None:
        self.params = params
        self._thr = np.asarray(params.thresholds, dtype=float)
        self._thr_list = [float(v) for v in self._thr]
        self.reset()

    def reset(self) -> None:
        self._accepted: list[float] | None = None
        self._count = [0] * self._thr.size

    def update(self, z) -> GateResult:
        """The gated signal and which of its components were held."""
        acc, held = self.step(z)
        return GateResult(np.array(acc), np.array(held))

    def step(self, z) -> tuple[list[float], list[bool]]:
        """:meth:`update` in plain lists (the bridge's per-frame form): (gated, held)."""
        n = self._thr.size
        if (
            (type(z) is tuple or type(z) is list)
            and len(z) == n
            and all(type(v) is float and math.isfinite(v) for v in z)
        ):
            zs = list(z)  # plain floats: the same test without numpy (a few us per frame)
        else:
            zs = [float(v) for v in _finite(z, self._thr.shape, "gate input")]
        if self._accepted is None:
            self._accepted = zs
            return list(zs), [False] * n
        held = [False] * n
        thr, acc, count, max_hold = (
            self._thr_list,
            self._accepted,
            self._count,
            self.params.max_hold,
        )
        for i in range(n):
            jump = abs(zs[i] - acc[i]) > thr[i]  # threshold condition broken (A.8)
            if jump and count[i] < max_hold:
                held[i] = True
                count[i] += 1
            else:
                count[i] = 0
                acc[i] = zs[i]
        return list(acc), held
