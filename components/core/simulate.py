"""Fixed-step closed-loop simulation of the thesis's two models (sections 3.4 and 4.3).

* Relative degree 1 (eq. 3.11): wheel speeds w = u + rho(t), u held over each sample
  (zero-order hold), rho a matched Lipschitz disturbance on the wheel velocities [rad/s].
* Relative degree 2 (eq. 4.5 / 4.10): wheel accelerations w' = D_m V + delta(t), V held over
  each sample, delta a matched Lipschitz disturbance on the wheel accelerations [rad/s^2]
  (delta = -Delta_m of eq. 4.5).

In both, a' = a1 (w_r + w_l) [cos theta, sin theta] and theta' = a2 (w_r - w_l) (eq. 2.3).
Over one sample the wheel speeds and theta are integrated in closed form (the disturbance
is a sum of sinusoids with closed-form integrals) and point a by Simpson's rule, so the
plant is accurate to O(tau^5) per step: the sampled controller, not the integrator, sets
the precision. The controller sees exact p, p', theta, theta' at each sample; its transforms
(eq. 3.15, 4.16-4.17) are inlined here and tested to agree with
``velocity_transform``/``voltage_transform``.

The closed loop is written once per relative degree (:mod:`components.core.closed_loop`),
on scalars, calling the law through ``law_step``. Run as plain Python, ``law_step`` is the
law object's own ``_step`` (the readable reference of :mod:`components.core.laws`). Where
numba is installed, the same loop source is compiled (:mod:`components.core.compiled`,
machine code cached on disk) and ``law_step`` becomes a compiled kernel of the six laws; a
test holds the two to the same trajectory. Where numba cannot be imported, the plain loop
runs, and a warning says so once per process.

The offline figure of a run is the *axis peak* (:func:`axis_peak`): the largest |e| over
both axes (x and y) in the second half of the run, from every sample. It is not the run
summary's tracking error (:mod:`components.core.metrics`, a Euclidean distance against an
interpolated reference): the thesis's tables 3.1 and 4.1 give per-axis maxima.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from components.core.closed_loop import LAW_CODES, loop_rd1, loop_rd2
from components.core.laws import Law
from components.core.robot import RobotParams
from components.core.tracking import MotorParams
from components.core.trajectories import Trajectory

__all__ = [
    "DEFAULT_ACCEL_DISTURBANCE",
    "DEFAULT_VELOCITY_DISTURBANCE",
    "Disturbance",
    "SimResult",
    "SimulationError",
    "axis_peak",
    "compiled_available",
    "simulate",
    "thesis_initial",
]


class SimulationError(ValueError):
    """Bad simulation argument."""


@dataclass(frozen=True)
class Disturbance:
    """rho_m(t) = offset_m + sum_i A_i sin(w_i t + phi_i) per wheel m in (right, left).

    Parameters
    ----------
    right, left : sequence of (A, w, phi)
        Amplitude [rad/s or rad/s^2], angular frequency [rad/s] (> 0), phase [rad].
    offset : (float, float)
        Constant part per wheel.
    """

    right: tuple = ()
    left: tuple = ()
    offset: tuple[float, float] = (0.0, 0.0)
    description: str = ""

    def __post_init__(self) -> None:
        for terms in (self.right, self.left):
            for term in terms:
                if len(term) != 3 or term[1] <= 0 or not all(math.isfinite(v) for v in term):
                    raise SimulationError(f"disturbance term must be (A, w > 0, phi), got {term!r}")

    def lipschitz(self) -> tuple[float, float]:
        """Bound of |rho_m'| per wheel: sum |A_i| w_i."""
        return tuple(sum(abs(a) * w for a, w, _ in terms) for terms in (self.right, self.left))

    def bound(self) -> tuple[float, float]:
        """Bound of |rho_m| per wheel."""
        return tuple(
            abs(off) + sum(abs(a) for a, _, _ in terms)
            for off, terms in zip(self.offset, (self.right, self.left), strict=True)
        )

    def _parts(self, wheel: int, t: np.ndarray, s: float):
        """Value at t + s, I1 = int_t^{t+s} rho, I2 = int_0^s int_t^{t+sig} rho (closed form)."""
        return self._spans(wheel, t, (s,))[0]

    def _spans(self, wheel: int, t: np.ndarray, spans: Sequence[float]):
        """:meth:`_parts` for each span s, with one sin and one cos of w t + phi per term.

        sin and cos at w (t + s) + phi come from the angle-addition formulas (equal to
        rounding): the trigonometry of the sample grid dominates the offline run's cost.
        """
        off = self.offset[wheel]
        out = [
            [np.full_like(t, off), np.full_like(t, off * s), np.full_like(t, off * s * s / 2.0)]
            for s in spans
        ]
        for a, w, phi in (self.right, self.left)[wheel]:
            x0 = w * t + phi
            s0, c0 = np.sin(x0), np.cos(x0)
            for (val, i1, i2), s in zip(out, spans, strict=True):
                cs, ss = math.cos(w * s), math.sin(w * s)
                s1, c1 = s0 * cs + c0 * ss, c0 * cs - s0 * ss  # sin, cos of w (t + s) + phi
                val += a * s1
                i1 += a / w * (c0 - c1)
                i2 += a / w * (s * c0 - (s1 - s0) / w)
        return [tuple(parts) for parts in out]

    def __call__(self, t) -> np.ndarray:
        """rho(t), shape (2, ...)."""
        t = np.asarray(t, dtype=float)
        return np.stack([self._parts(m, t, 0.0)[0] for m in (0, 1)])


DEFAULT_VELOCITY_DISTURBANCE = Disturbance(
    right=((0.4, 0.5, 0.0), (0.15, 1.3, 0.7)),
    left=((0.3, 0.7, 1.1), (0.15, 1.7, 0.0)),
    offset=(0.2, -0.1),
    description=(
        "matched wheel-velocity disturbance [rad/s] (eq. 3.11): "
        "rho_r = 0.2 + 0.4 sin(0.5 t) + 0.15 sin(1.3 t + 0.7), "
        "rho_l = -0.1 + 0.3 sin(0.7 t + 1.1) + 0.15 sin(1.7 t); "
        "Lipschitz |rho'| <= 0.40, 0.47 rad/s^2"
    ),
)

DEFAULT_ACCEL_DISTURBANCE = Disturbance(
    right=((1.0, 0.5, 0.0), (0.4, 1.3, 0.7)),
    left=((0.8, 0.7, 1.1), (0.4, 1.7, 0.0)),
    offset=(0.5, -0.3),
    description=(
        "matched wheel-acceleration disturbance [rad/s^2] (delta = -Delta_m of eq. 4.5): "
        "delta_r = 0.5 + 1.0 sin(0.5 t) + 0.4 sin(1.3 t + 0.7), "
        "delta_l = -0.3 + 0.8 sin(0.7 t + 1.1) + 0.4 sin(1.7 t); "
        "Lipschitz |delta'| <= 1.02, 1.24 rad/s^3"
    ),
)


def thesis_initial(trajectory_name: str) -> tuple[float, float, float]:
    """Initial (x, y, theta) of point p used by the thesis for each scenario (section 3.4)."""
    if trajectory_name == "regulation":
        return (-0.7, 0.7, 3 * math.pi / 4)
    if trajectory_name == "line":
        return (-0.7, -0.7, 5 * math.pi / 4)
    return (-0.7, 0.7, 0.0)


@dataclass
class SimResult:
    """Sampled trajectories of one run (arrays indexed by sample k, t_k = k tau).

    p, p_d, e1, e2 (None for relative degree 1), control (wheel speeds [rad/s] or volts),
    nu have shape (2, n); t, theta, theta_dot have shape (n,). ``a`` is point a.
    ``e1_peak`` [m] and ``e2_peak`` [m/s] (None for relative degree 1) are the run's
    :func:`axis_peak` of e1 and e2, from every sample (not only the recorded ones).
    ``info`` holds ``disturbance`` (its text), ``steps`` and ``compiled`` (whether the
    compiled loop ran).
    """

    law: str
    kind: str
    tau: float
    t: np.ndarray
    p: np.ndarray
    a: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    p_d: np.ndarray
    e1: np.ndarray
    e2: np.ndarray | None
    control: np.ndarray
    wheel_speed: np.ndarray
    nu: np.ndarray
    e1_peak: float
    e2_peak: float | None
    info: dict = field(default_factory=dict)


def axis_peak(e, start_fraction: float = 0.5) -> float:
    """The offline figure: max over both axes of |e|, from sample ``int(n * start_fraction)``.

    ``e`` has shape (2, n) (x and y channels at every sample). Tables 3.1 and 4.1 of the
    thesis report this per-axis maximum once the transient is over (here: the second half).
    """
    e = np.asarray(e, dtype=float)
    k0 = int(e.shape[1] * start_fraction)
    return float(np.max(np.abs(e[:, k0:])))


@functools.cache
def _compiled_loops():
    """``(loop_rd1, loop_rd2)`` compiled by numba, or None (said once) where it cannot be."""
    try:
        from components.core import compiled
    except ImportError as exc:
        warnings.warn(
            f"numba is not importable ({exc}); the offline simulator runs its plain Python "
            "loop (same results, about 20x slower)",
            RuntimeWarning,
            stacklevel=3,
        )
        return None
    return compiled.loop_rd1, compiled.loop_rd2


def compiled_available() -> bool:
    """Whether the compiled loop can run in this process (numba importable)."""
    return _compiled_loops() is not None


def simulate(
    law: Law,
    trajectory: Trajectory,
    tau: float,
    duration: float,
    *,
    robot: RobotParams | None = None,
    motor: MotorParams | None = None,
    initial: Sequence[float] = (-0.7, 0.7, 0.0),
    disturbance: Disturbance | None = None,
    record_every: int = 1,
    estimator: Callable[[float, float, float], tuple[float, float]] | None = None,
    compiled: bool | None = None,
) -> SimResult:
    """Run one closed loop for ``duration`` [s] with controller sample step ``tau`` [s].

    Parameters
    ----------
    law : Law
        Relative degree 1: velocity model (eq. 3.11); 2: voltage model (eq. 4.5/4.10).
        The law is reset first.
    trajectory : Trajectory
        Reference p_d(t), t from 0.
    tau : float
        Sample step [s]; the command is held (ZOH) between samples.
    duration : float
        Simulated time [s]; ``round(duration / tau)`` samples.
    robot, motor : RobotParams, MotorParams, optional
        Plant (and controller model) parameters; thesis values by default.
    initial : (x, y, theta)
        Initial point p [m] and heading [rad]; the wheels start at rest.
    disturbance : Disturbance, optional
        Defaults to :data:`DEFAULT_VELOCITY_DISTURBANCE` or :data:`DEFAULT_ACCEL_DISTURBANCE`.
    record_every : int
        Keep every n-th sample in the result. The axis peaks use every sample.
    estimator : callable, optional
        Relative degree 2 only: ``estimator(tau, p_x, p_y) -> (p_x', p_y')`` is called once per
        sample with the sampled position, and the controller uses its velocity (for e2 and
        for theta', v in eq. 4.16-4.17) instead of the exact one (fig. 4.6). The recorded e2
        and theta' stay the true ones. A fresh estimator per run (it keeps its state). A
        Python object: such runs take the plain loop.
    compiled : bool, optional
        True: the compiled loop (error where it cannot run: no numba, an estimator, a Law
        without a kernel, see :data:`LAW_CODES`); False: the plain loop with the law object;
        None (default): compiled when it can.
    """
    if not (tau > 0 and math.isfinite(tau)) or not (duration > 0 and math.isfinite(duration)):
        raise SimulationError(f"tau and duration must be > 0, got {tau!r}, {duration!r}")
    if not isinstance(record_every, int) or record_every < 1:
        raise SimulationError(f"record_every must be an int >= 1, got {record_every!r}")
    if not isinstance(law, Law):
        raise SimulationError(f"law must be a Law, got {law!r}")
    if compiled and estimator is not None:
        raise SimulationError("the compiled loop runs the exact p' only; pass compiled=None")
    robot = RobotParams() if robot is None else robot
    motor = MotorParams() if motor is None else motor
    rd = law.relative_degree
    if disturbance is None:
        disturbance = DEFAULT_VELOCITY_DISTURBANCE if rd == 1 else DEFAULT_ACCEL_DISTURBANCE
    loops, code = None, LAW_CODES.get(type(law), -1)
    if compiled and code < 0:
        raise SimulationError(f"the compiled loop has no kernel for {type(law).__name__}")
    if compiled is not False and estimator is None and code >= 0:
        loops = _compiled_loops()
        if loops is None and compiled:
            raise SimulationError("compiled=True, but numba is not importable here")
    n = max(1, round(duration / tau))
    m = len(range(0, n, record_every))
    t = np.arange(n) * tau
    ref = trajectory(t)
    # parts[wheel][start | mid | end] = (rho, I1, I2) over [t_k, t_k + s]
    (r0, rm, re), (l0, lm, le) = (disturbance._spans(w, t, (0.0, tau / 2.0, tau)) for w in (0, 1))
    if rd == 1:
        # w = u + rho: sums and differences of the two wheels' rho and I1 (eq. 3.11)
        series = (
            *ref.p, *ref.p_dot, r0[0] + l0[0], rm[0] + lm[0], re[0] + le[0],
            rm[1] - lm[1], re[1] - le[1],
        )  # fmt: skip
        model = (robot.a1, robot.a2, robot.h)
    else:
        # w' = d_m V + delta: I1 per wheel, the sum of I1 and the difference of I2 (eq. 4.5)
        a2 = robot.a2
        series = (
            *ref.p, *ref.p_dot, *ref.p_ddot, re[1], le[1], 4.0 * (rm[1] + lm[1]),
            a2 * (rm[2] - lm[2]), a2 * (re[2] - le[2]),
        )  # fmt: skip
        model = (robot.a1, a2, robot.h, motor.d_right, motor.d_left)
    channels = 9 if rd == 1 else 12
    law.reset()
    if loops is None:
        inputs = [s.tolist() for s in series]
        errors = [[0.0] * n for _ in range(2 * rd)]
        rec = [[0.0] * m for _ in range(channels)]
        gains, state = law._k, law
    else:
        inputs = [np.ascontiguousarray(s, dtype=float) for s in series]
        errors = np.zeros((2 * rd, n))
        rec = np.zeros((channels, m))
        gains = np.array(law._k, dtype=float)
        state = np.zeros(5)
    x0, y0, th0 = (float(v) for v in initial)
    args = (code, gains, state, *inputs, x0, y0, th0, float(tau), *model, record_every)
    if rd == 1:
        (loop_rd1 if loops is None else loops[0])(*args, errors, rec)
    else:
        (loop_rd2 if loops is None else loops[1])(*args, estimator, errors, rec)
    errors, rec = np.asarray(errors, dtype=float), np.asarray(rec, dtype=float)
    e1, e2 = errors[:2], (errors[2:] if rd == 2 else None)
    ks = slice(0, n, record_every)
    if rd == 1:
        # w = u + rho and theta' = a2 (w_r - w_l) at the recorded samples
        control = rec[5:7]
        wheel = control + np.stack([r0[0][ks], l0[0][ks]])
        out = {"theta_dot": robot.a2 * (wheel[0] - wheel[1]), "nu": rec[7:9]}
    else:
        control, wheel = rec[6:8], rec[8:10]
        out = {"theta_dot": rec[5], "nu": rec[10:12]}
    return SimResult(
        law=law.name,
        kind="velocity" if rd == 1 else "voltage",
        tau=tau,
        t=t[ks],
        p=rec[0:2],
        a=rec[2:4],
        theta=rec[4],
        p_d=ref.p[:, ks],
        e1=e1[:, ks],
        e2=None if e2 is None else e2[:, ks],
        control=control,
        wheel_speed=wheel,
        e1_peak=axis_peak(e1),
        e2_peak=None if e2 is None else axis_peak(e2),
        info={"disturbance": disturbance.description, "steps": n, "compiled": loops is not None},
        **out,
    )
