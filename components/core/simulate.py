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
the precision. The controller sees exact p, p', theta, theta' at each sample and runs the
same law object as :class:`TrackingController`; its transforms (eq. 3.15, 4.16-4.17) are
inlined here for speed and tested to agree with ``velocity_transform``/``voltage_transform``.

:func:`simulate` runs one scenario on plain Python floats. :func:`simulate_batch` runs N
scenarios of one law (per-scenario gains, initial pose, disturbance; shared trajectory, tau,
duration) in one numpy loop over arrays (N,) per channel, with the same law object (its
``_step`` broadcasts) and the same plant operations; it is tested to agree with
:func:`simulate` scenario by scenario. (``components.experiment.runs.run_cases`` spreads
single runs over worker processes.)
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from components.core.laws import Law
from components.core.robot import RobotParams
from components.core.tracking import MotorParams
from components.core.trajectories import Trajectory

__all__ = [
    "DEFAULT_ACCEL_DISTURBANCE",
    "DEFAULT_VELOCITY_DISTURBANCE",
    "BatchResult",
    "Disturbance",
    "SimResult",
    "SimulationError",
    "simulate",
    "simulate_batch",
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
        off = self.offset[wheel]
        val = np.full_like(t, off)
        i1 = np.full_like(t, off * s)
        i2 = np.full_like(t, off * s * s / 2.0)
        for a, w, phi in (self.right, self.left)[wheel]:
            x0, x1 = w * t + phi, w * (t + s) + phi
            val += a * np.sin(x1)
            i1 += a / w * (np.cos(x0) - np.cos(x1))
            i2 += a / w * (s * np.cos(x0) - (np.sin(x1) - np.sin(x0)) / w)
        return val, i1, i2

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
    info: dict = field(default_factory=dict)

    def max_error(self, start_fraction: float = 0.5) -> tuple[float, float | None]:
        """Largest |e1| and |e2| over both channels from ``start_fraction`` of the run on."""
        k0 = int(len(self.t) * start_fraction)
        e1 = float(np.max(np.abs(self.e1[:, k0:])))
        e2 = None if self.e2 is None else float(np.max(np.abs(self.e2[:, k0:])))
        return e1, e2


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
        Keep every n-th sample in the result. Errors are checked at every sample:
        ``info["e1_max_half"]`` / ``info["e2_max_half"]`` are the largest |e| over both
        channels in the second half of the run.
    estimator : callable, optional
        Relative degree 2 only: ``estimator(tau, p_x, p_y) -> (p_x', p_y')`` is called once per
        sample with the sampled position, and the controller uses its velocity (for e2 and
        for theta', v in eq. 4.16-4.17) instead of the exact one (fig. 4.6). The recorded e2
        and theta' stay the true ones. A fresh estimator per run (it keeps its state).
    """
    if not (tau > 0 and math.isfinite(tau)) or not (duration > 0 and math.isfinite(duration)):
        raise SimulationError(f"tau and duration must be > 0, got {tau!r}, {duration!r}")
    if not isinstance(record_every, int) or record_every < 1:
        raise SimulationError(f"record_every must be an int >= 1, got {record_every!r}")
    if not isinstance(law, Law):
        raise SimulationError(f"law must be a Law, got {law!r}")
    robot = RobotParams() if robot is None else robot
    motor = MotorParams() if motor is None else motor
    rd = law.relative_degree
    if disturbance is None:
        disturbance = DEFAULT_VELOCITY_DISTURBANCE if rd == 1 else DEFAULT_ACCEL_DISTURBANCE
    n = max(1, round(duration / tau))
    t = np.arange(n) * tau
    ref = trajectory(t)
    # parts[wheel][start | mid | end] = (rho, I1, I2) over [t_k, t_k + s]
    parts = [[disturbance._parts(m, t, s) for s in (0.0, tau / 2.0, tau)] for m in (0, 1)]
    law.reset()
    if rd == 1:
        out = _loop_rd1(law, ref, parts, tau, n, robot, motor, initial, record_every)
    else:
        out = _loop_rd2(law, ref, parts, tau, n, robot, motor, initial, record_every, estimator)
    e1_full, e2_full = out.pop("e1_full"), out.pop("e2_full")
    k0 = n // 2
    info = {
        "disturbance": disturbance.description,
        "steps": n,
        "e1_max_half": float(np.max(np.abs(e1_full[:, k0:]))),
        "e2_max_half": None if e2_full is None else float(np.max(np.abs(e2_full[:, k0:]))),
    }
    ks = slice(0, n, record_every)
    return SimResult(
        law=law.name,
        kind="velocity" if rd == 1 else "voltage",
        tau=tau,
        t=t[ks],
        p_d=ref.p[:, ks],
        e1=e1_full[:, ks],
        e2=None if e2_full is None else e2_full[:, ks],
        info=info,
        **out,
    )


def _loop_rd1(law, ref, parts, tau, n, robot, motor, initial, every):
    """Plain-float loop of the velocity model (eq. 3.11) with ZOH wheel-speed commands."""
    a1, a2, h = robot.a1, robot.a2, robot.h
    step, cos, sin = law._step, math.cos, math.sin
    ia1, iha2 = 1.0 / a1, 1.0 / (h * a2)
    pdx, pdy = ref.p.tolist()
    vdx, vdy = ref.p_dot.tolist()
    (r0, rm, re), (l0, lm, le) = parts
    sum0, summ, sume = (r0[0] + l0[0]).tolist(), (rm[0] + lm[0]).tolist(), (re[0] + le[0]).tolist()
    dim, die = (rm[1] - lm[1]).tolist(), (re[1] - le[1]).tolist()
    x0, y0, th = (float(v) for v in initial)
    c, s = cos(th), sin(th)
    xa, ya = x0 - h * c, y0 - h * s
    half, k6 = 0.5 * tau, a1 * tau / 6.0
    e1x, e1y = [0.0] * n, [0.0] * n
    # recorded samples as flat float lists (packing lists of tuples costs more than the loop)
    lpx, lpy, lxa, lya, lth, lur, lul, lnx, lny = ([] for _ in range(9))
    rpx, rpy, rxa, rya, rth = lpx.append, lpy.append, lxa.append, lya.append, lth.append
    rur, rul, rnx, rny = lur.append, lul.append, lnx.append, lny.append
    nxt = 0
    for k in range(n):
        # eq. 3.1 and 3.13: e1 = p - p_d
        px, py = xa + h * c, ya + h * s
        ex, ey = px - pdx[k], py - pdy[k]
        e1x[k], e1y[k] = ex, ey
        nux, nuy = step(tau, ex, ey, None, None)
        # eq. 3.15: u = D^-1 (nu + p_d'), held over [t_k, t_k + tau] (= velocity_transform)
        qx, qy = nux + vdx[k], nuy + vdy[k]
        va, oa = (c * qx + s * qy) * ia1, (c * qy - s * qx) * iha2
        ur, ul = 0.5 * (va + oa), 0.5 * (va - oa)
        if k == nxt:
            nxt += every
            rpx(px), rpy(py), rxa(xa), rya(ya), rth(th)
            rur(ur), rul(ul), rnx(nux), rny(nuy)
        # eq. 3.11 over one step: theta in closed form, point a by Simpson's rule
        us, ud = ur + ul, ur - ul
        thm, the = th + a2 * (ud * half + dim[k]), th + a2 * (ud * tau + die[k])
        cm, sm, ce, se = cos(thm), sin(thm), cos(the), sin(the)
        v0, vm, ve = us + sum0[k], 4.0 * (us + summ[k]), us + sume[k]
        xa += k6 * (v0 * c + vm * cm + ve * ce)
        ya += k6 * (v0 * s + vm * sm + ve * se)
        th, c, s = the, ce, se
    # w = u + rho and theta' = a2 (w_r - w_l) at the recorded samples (same float operations)
    ks = slice(0, n, every)
    ur_, ul_ = np.array(lur), np.array(lul)
    wr_, wl_ = ur_ + r0[0][ks], ul_ + l0[0][ks]
    rec = {
        "p": (lpx, lpy),
        "a": (lxa, lya),
        "theta": lth,
        "theta_dot": a2 * (wr_ - wl_),
        "control": (ur_, ul_),
        "wheel_speed": (wr_, wl_),
        "nu": (lnx, lny),
    }
    return _pack(rec, (e1x, e1y), None, every)


def _loop_rd2(law, ref, parts, tau, n, robot, motor, initial, every, est=None):
    """Plain-float loop of the voltage model (eq. 4.5/4.10) with ZOH voltage commands."""
    a1, a2, h = robot.a1, robot.a2, robot.h
    dr, dl = motor.d_right, motor.d_left
    step, cos, sin = law._step, math.cos, math.sin
    ia1, iha2, idr, idl = 1.0 / a1, 1.0 / (h * a2), 1.0 / dr, 1.0 / dl
    pdx, pdy = ref.p.tolist()
    vdx, vdy = ref.p_dot.tolist()
    adx, ady = ref.p_ddot.tolist()
    (_, rm, re), (_, lm, le) = parts
    half, k6 = 0.5 * tau, a1 * tau / 6.0
    # per-step disturbance integrals, pre-multiplied (see the loop's comments)
    ire, ile = re[1].tolist(), le[1].tolist()
    sim4 = (4.0 * (rm[1] + lm[1])).tolist()
    djm, dje = (a2 * (rm[2] - lm[2])).tolist(), (a2 * (re[2] - le[2])).tolist()
    cm1, cm2, ce1, ce2 = a2 * half, a2 * tau * tau / 8.0, a2 * tau, a2 * tau * tau / 2.0
    x0, y0, th = (float(v) for v in initial)
    c, s = cos(th), sin(th)
    xa, ya = x0 - h * c, y0 - h * s
    wr = wl = 0.0
    e1x, e1y, e2x, e2y = [0.0] * n, [0.0] * n, [0.0] * n, [0.0] * n
    # recorded samples as flat float lists (packing lists of tuples costs more than the loop)
    lists = tuple([] for _ in range(12))
    lpx, lpy, lxa, lya, lth, lom, lvr, lvl, lwr, lwl, lnx, lny = lists
    rpx, rpy, rxa, rya, rth, rom = (x.append for x in lists[:6])
    rvr, rvl, rwr, rwl, rnx, rny = (x.append for x in lists[6:])
    nxt = 0
    for k in range(n):
        # eq. 3.1, 3.11: p and p' from the state (a, theta, w_r, w_l)
        v, om = a1 * (wr + wl), a2 * (wr - wl)
        px, py = xa + h * c, ya + h * s
        hom = h * om
        pxd, pyd = v * c - hom * s, v * s + hom * c
        # eq. 4.14: e1 = p - p_d, e2 = p' - p_d'
        ex = e1x[k] = px - pdx[k]
        ey = e1y[k] = py - pdy[k]
        vx = e2x[k] = pxd - vdx[k]
        vy = e2y[k] = pyd - vdy[k]
        omt = om
        if est is not None:  # the controller sees an estimated p' (fig. 4.6)
            pxd, pyd = est(tau, px, py)
            vx, vy = pxd - vdx[k], pyd - vdy[k]
            v, hom = c * pxd + s * pyd, c * pyd - s * pxd  # p' = v [c, s] + h om [-s, c]
            om = hom / h
        nux, nuy = step(tau, ex, ey, vx, vy)
        # eq. 4.16-4.17: V = D_m^-1 D^-1 (-f + nu + p_d''), held over the step; f = D' D^-1 p'
        # = om [-s v - h c om, c v - h s om] with v, om of the state or of the estimated p'
        # (= voltage_transform)
        qx = nux + adx[k] + om * (s * v + hom * c)
        qy = nuy + ady[k] - om * (c * v - hom * s)
        va, oa = (c * qx + s * qy) * ia1, (c * qy - s * qx) * iha2
        vr, vl = 0.5 * (va + oa) * idr, 0.5 * (va - oa) * idl
        if k == nxt:
            nxt += every
            rpx(px), rpy(py), rxa(xa), rya(ya), rth(th), rom(omt)
            rvr(vr), rvl(vl), rwr(wr), rwl(wl), rnx(nux), rny(nuy)
        # eq. 4.5: w' = d_m V + delta(t), so over s in [0, tau]
        #   w(s) = w + d_m V s + I1(s),  theta(s) = theta + a2 (w_r - w_l) s
        #   + a2 (d_r V_r - d_l V_l) s^2 / 2 + a2 (I2_r(s) - I2_l(s)); point a by Simpson
        alr, all_ = dr * vr, dl * vl
        wd, ad = wr - wl, alr - all_
        thm = th + wd * cm1 + ad * cm2 + djm[k]
        the = th + wd * ce1 + ad * ce2 + dje[k]
        cm, sm, ce, se = cos(thm), sin(thm), cos(the), sin(the)
        v0 = wr + wl
        wr, wl = wr + alr * tau + ire[k], wl + all_ * tau + ile[k]
        vm = 4.0 * v0 + (alr + all_) * (2.0 * tau) + sim4[k]
        ve = wr + wl
        xa += k6 * (v0 * c + vm * cm + ve * ce)
        ya += k6 * (v0 * s + vm * sm + ve * se)
        th, c, s = the, ce, se
    rec = {
        "p": (lpx, lpy),
        "a": (lxa, lya),
        "theta": lth,
        "theta_dot": lom,
        "control": (lvr, lvl),
        "wheel_speed": (lwr, lwl),
        "nu": (lnx, lny),
    }
    return _pack(rec, (e1x, e1y), (e2x, e2y), every)


def _pack(rec, e1, e2, every):
    """Arrays (2, m) from pairs of per-channel sequences, (m,) from single ones."""
    out = {}
    for key, val in rec.items():
        if isinstance(val, tuple):
            out[key] = np.stack([np.asarray(v, dtype=float) for v in val])
        else:
            out[key] = np.asarray(val, dtype=float)
    out["e1_full"] = np.array(e1)
    out["e2_full"] = None if e2 is None else np.array(e2)
    return out


# ---------------------------------------------------------------- batch of scenarios


@dataclass
class BatchResult:
    """Sampled trajectories of N scenarios run together (one law class, one tau).

    ``t`` (m,) and ``p_d`` (2, m) are shared; p, a, e1, e2 (None for relative degree 1),
    control, wheel_speed, nu have shape (2, N, m); theta, theta_dot (N, m). ``e1_max_half``
    and ``e2_max_half`` (N,) are the largest |e| over both channels in the second half of the
    run, from every sample (as ``SimResult.info``). :meth:`scenario` gives scenario i as a
    :class:`SimResult`.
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
    e1_max_half: np.ndarray
    e2_max_half: np.ndarray | None
    info: dict = field(default_factory=dict)

    @property
    def size(self) -> int:
        """Number of scenarios N."""
        return self.theta.shape[0]

    def scenario(self, i: int) -> SimResult:
        """Scenario i alone, in the form :func:`simulate` returns."""
        info = dict(self.info)
        info["e1_max_half"] = float(self.e1_max_half[i])
        info["e2_max_half"] = None if self.e2_max_half is None else float(self.e2_max_half[i])
        info["disturbance"] = self.info["disturbance"][i]
        return SimResult(
            law=self.law,
            kind=self.kind,
            tau=self.tau,
            t=self.t,
            p=self.p[:, i],
            a=self.a[:, i],
            theta=self.theta[i],
            theta_dot=self.theta_dot[i],
            p_d=self.p_d,
            e1=self.e1[:, i],
            e2=None if self.e2 is None else self.e2[:, i],
            control=self.control[:, i],
            wheel_speed=self.wheel_speed[:, i],
            nu=self.nu[:, i],
            info=info,
        )


def _batched_law(law) -> Law:
    """One law object for N scenarios: a Law (shared gains) or N laws of one class.

    N laws give a copy of the first whose per-sample gains are arrays (N,); the law code
    itself (``_step``) is unchanged, it broadcasts over the scenarios.
    """
    if isinstance(law, Law):
        return law
    laws = list(law)
    if not laws or not all(isinstance(x, Law) for x in laws):
        raise SimulationError(f"law must be a Law or a non-empty sequence of Laws, got {law!r}")
    if len({type(x) for x in laws}) != 1:
        raise SimulationError("a batch runs one law class; got " + ", ".join(x.name for x in laws))
    out = copy.copy(laws[0])
    out._k = tuple(np.array(ks) for ks in zip(*(x._k for x in laws), strict=True))
    return out


def _batch_disturbance(disturbance, n: int, default: Disturbance):
    """(list of N Disturbance, padded term arrays) for a shared or per-scenario disturbance."""
    if disturbance is None or isinstance(disturbance, Disturbance):
        dists = [default if disturbance is None else disturbance]
    else:
        dists = list(disturbance)
        if len(dists) != n or not all(isinstance(d, Disturbance) for d in dists):
            raise SimulationError(f"disturbance must be a Disturbance or {n} of them")
    wheels = []
    for m in (0, 1):
        terms = [(d.right, d.left)[m] for d in dists]
        nt = max((len(tt) for tt in terms), default=0)
        # pad with zero-amplitude terms (w = 1) after each scenario's own terms
        arr = np.zeros((3, nt, len(dists)))
        arr[1] = 1.0
        for j, tt in enumerate(terms):
            for i, term in enumerate(tt):
                arr[:, i, j] = term
        off = np.array([d.offset[m] for d in dists], dtype=float)
        wheels.append((off, arr))
    return dists, wheels


def _chunk_parts(wheel, t: np.ndarray, s: float):
    """``Disturbance._parts`` for all scenarios at once: arrays (len(t), N or 1).

    Same operations in the same order as the scalar path (bit-for-bit the same values).
    """
    off, (amp, om, ph) = wheel
    tt = t[:, None]
    val = np.broadcast_to(off, (len(t), len(off))).copy()
    i1 = val * s
    i2 = val * s * s / 2.0
    for a, w, phi in zip(amp, om, ph, strict=True):
        x0, x1 = w * tt + phi, w * (tt + s) + phi
        sx0, sx1 = np.sin(x0), np.sin(x1)
        cx0, cx1 = np.cos(x0), np.cos(x1)
        val += a * sx1
        aw = a / w
        i1 += aw * (cx0 - cx1)
        i2 += aw * (s * cx0 - (sx1 - sx0) / w)
    return val, i1, i2


def simulate_batch(
    law,
    trajectory: Trajectory,
    tau: float,
    duration: float,
    *,
    robot: RobotParams | None = None,
    motor: MotorParams | None = None,
    initial=(-0.7, 0.7, 0.0),
    disturbance=None,
    size: int | None = None,
    record_every: int = 1,
    chunk: int = 1024,
) -> BatchResult:
    """Run N closed loops of one law together, vectorised over the scenarios.

    Same model, same law code and same plant integration (closed form + Simpson) as
    :func:`simulate`; scenario i of the result equals ``simulate`` of scenario i up to
    rounding (numpy's sin/cos/pow against ``math``'s). Shared: trajectory, tau, duration,
    robot, motor. Per scenario:

    law : Law or sequence of N Laws of one class
        N laws give per-scenario gains (the law object is copied, the given ones untouched).
    initial : (3,) or (3, N)
        Initial (x, y, theta) of point p.
    disturbance : Disturbance or sequence of N Disturbances, optional
        Defaults as in :func:`simulate`.
    size : int, optional
        N when nothing above says it (all shared).
    chunk : int
        Samples per block of precomputed disturbance integrals (memory ~ 20 chunk N floats).
    """
    if not (tau > 0 and math.isfinite(tau)) or not (duration > 0 and math.isfinite(duration)):
        raise SimulationError(f"tau and duration must be > 0, got {tau!r}, {duration!r}")
    if not isinstance(record_every, int) or record_every < 1:
        raise SimulationError(f"record_every must be an int >= 1, got {record_every!r}")
    if not isinstance(chunk, int) or chunk < 1:
        raise SimulationError(f"chunk must be an int >= 1, got {chunk!r}")
    blaw = _batched_law(law)
    init = np.asarray(initial, dtype=float)
    if init.shape[:1] != (3,) or init.ndim > 2 or not np.all(np.isfinite(init)):
        raise SimulationError(f"initial must have shape (3,) or (3, N), got {init.shape}")
    sizes = {len(blaw._k[0])} if isinstance(blaw._k[0], np.ndarray) else set()
    if init.ndim == 2:
        sizes.add(init.shape[1])
    if disturbance is not None and not isinstance(disturbance, Disturbance):
        sizes.add(len(disturbance))
    if size is not None:
        sizes.add(size)
    if len(sizes) > 1:
        raise SimulationError(f"scenario counts disagree: {sorted(sizes)}")
    nsc = sizes.pop() if sizes else 1
    if nsc < 1:
        raise SimulationError("a batch needs at least one scenario")
    init = np.broadcast_to(init.reshape(3, -1), (3, nsc))
    robot = RobotParams() if robot is None else robot
    motor = MotorParams() if motor is None else motor
    rd = blaw.relative_degree
    default = DEFAULT_VELOCITY_DISTURBANCE if rd == 1 else DEFAULT_ACCEL_DISTURBANCE
    dists, wheels = _batch_disturbance(disturbance, nsc, default)
    n = max(1, round(duration / tau))
    t = np.arange(n) * tau
    ref = trajectory(t)
    blaw.reset()
    runner = _batch_rd1 if rd == 1 else _batch_rd2
    out = runner(blaw, ref, wheels, t, tau, n, nsc, robot, motor, init, record_every, chunk)
    if len(dists) == 1:
        dists = dists * nsc
    ks = slice(0, n, record_every)
    return BatchResult(
        law=blaw.name,
        kind="velocity" if rd == 1 else "voltage",
        tau=tau,
        t=t[ks],
        p_d=ref.p[:, ks],
        info={"disturbance": [d.description for d in dists], "steps": n, "scenarios": nsc},
        **out,
    )


def _batch_state(init, h):
    x0, y0, th = (np.array(v) for v in init)
    c, s = np.cos(th), np.sin(th)
    return x0 - h * c, y0 - h * s, th, c, s


class _Recorder:
    """Decimated samples and the second-half error maxima of a batch run."""

    def __init__(self, names, n, nsc, every, chunk, rd2):
        self.lists = {key: [] for key in names}
        self.k0, self.every, self.rd2 = n // 2, every, rd2
        self.buf = np.empty((4 if rd2 else 2, chunk, nsc))
        self.emax = np.zeros((2, nsc))

    def flush(self, start, stop):
        """Fold the error buffer of samples [start, stop) into the maxima."""
        j0 = max(0, self.k0 - start)
        if j0 < stop - start:
            seg = np.abs(self.buf[:, j0 : stop - start])
            m1 = seg[:2].max(axis=(0, 1))
            np.maximum(self.emax[0], m1, out=self.emax[0])
            if self.rd2:
                np.maximum(self.emax[1], seg[2:].max(axis=(0, 1)), out=self.emax[1])

    def pack(self):
        out = {}
        for key, val in self.lists.items():
            arr = np.array(val, dtype=float)  # (m, 2, N) or (m, N)
            out[key] = np.moveaxis(arr, 0, -1).copy()
        out["e1_max_half"] = self.emax[0].copy()
        out["e2_max_half"] = self.emax[1].copy() if self.rd2 else None
        if not self.rd2:
            out["e2"] = None
        return out


_REC = ("p", "a", "theta", "theta_dot", "control", "wheel_speed", "nu", "e1")


def _batch_rd1(law, ref, wheels, t, tau, n, nsc, robot, motor, init, every, chunk):
    """Vectorised twin of :func:`_loop_rd1` (same operations, arrays (N,) per channel)."""
    a1, a2, h = robot.a1, robot.a2, robot.h
    step, cos, sin = law._step, np.cos, np.sin
    ia1, iha2 = 1.0 / a1, 1.0 / (h * a2)
    pdx, pdy = ref.p.tolist()
    vdx, vdy = ref.p_dot.tolist()
    xa, ya, th, c, s = _batch_state(init, h)
    half, k6 = 0.5 * tau, a1 * tau / 6.0
    rec = _Recorder(_REC, n, nsc, every, chunk, False)
    L, bx, by = rec.lists, rec.buf[0], rec.buf[1]
    nxt = 0
    for start in range(0, n, chunk):
        stop = min(n, start + chunk)
        tc = t[start:stop]
        (r0, rm, re), (l0, lm, le) = (
            [_chunk_parts(w, tc, q) for q in (0.0, tau / 2.0, tau)] for w in wheels
        )
        rho_r, rho_l = r0[0], l0[0]
        sum0, summ, sume = r0[0] + l0[0], rm[0] + lm[0], re[0] + le[0]
        dim, die = rm[1] - lm[1], re[1] - le[1]
        for j, k in enumerate(range(start, stop)):
            px, py = xa + h * c, ya + h * s
            ex, ey = px - pdx[k], py - pdy[k]
            bx[j], by[j] = ex, ey
            nux, nuy = step(tau, ex, ey, None, None)
            qx, qy = nux + vdx[k], nuy + vdy[k]
            va, oa = (c * qx + s * qy) * ia1, (c * qy - s * qx) * iha2
            ur, ul = 0.5 * (va + oa), 0.5 * (va - oa)
            if k == nxt:
                nxt += every
                wr, wl = ur + rho_r[j], ul + rho_l[j]
                vals = ((px, py), (xa, ya), th, a2 * (wr - wl), (ur, ul), (wr, wl), (nux, nuy))
                for key, val in zip(_REC, (*vals, (ex, ey)), strict=True):
                    L[key].append(np.broadcast_arrays(*val) if isinstance(val, tuple) else val)
            us, ud = ur + ul, ur - ul
            thm, the = th + a2 * (ud * half + dim[j]), th + a2 * (ud * tau + die[j])
            cm, sm, ce, se = cos(thm), sin(thm), cos(the), sin(the)
            v0, vm, ve = us + sum0[j], 4.0 * (us + summ[j]), us + sume[j]
            xa = xa + k6 * (v0 * c + vm * cm + ve * ce)
            ya = ya + k6 * (v0 * s + vm * sm + ve * se)
            th, c, s = the, ce, se
        rec.flush(start, stop)
    return rec.pack()


def _batch_rd2(law, ref, wheels, t, tau, n, nsc, robot, motor, init, every, chunk):
    """Vectorised twin of :func:`_loop_rd2` (same operations, arrays (N,) per channel)."""
    a1, a2, h = robot.a1, robot.a2, robot.h
    dr, dl = motor.d_right, motor.d_left
    step, cos, sin = law._step, np.cos, np.sin
    ia1, iha2, idr, idl = 1.0 / a1, 1.0 / (h * a2), 1.0 / dr, 1.0 / dl
    pdx, pdy = ref.p.tolist()
    vdx, vdy = ref.p_dot.tolist()
    adx, ady = ref.p_ddot.tolist()
    half, k6 = 0.5 * tau, a1 * tau / 6.0
    cm1, cm2, ce1, ce2 = a2 * half, a2 * tau * tau / 8.0, a2 * tau, a2 * tau * tau / 2.0
    xa, ya, th, c, s = _batch_state(init, h)
    wr = wl = np.zeros(nsc)
    rec = _Recorder((*_REC, "e2"), n, nsc, every, chunk, True)
    L, bx, by, bvx, bvy = rec.lists, rec.buf[0], rec.buf[1], rec.buf[2], rec.buf[3]
    nxt = 0
    for start in range(0, n, chunk):
        stop = min(n, start + chunk)
        tc = t[start:stop]
        (rm, re), (lm, le) = ([_chunk_parts(w, tc, q) for q in (tau / 2.0, tau)] for w in wheels)
        ire, ile = re[1], le[1]
        sim4 = 4.0 * (rm[1] + lm[1])
        djm, dje = a2 * (rm[2] - lm[2]), a2 * (re[2] - le[2])
        for j, k in enumerate(range(start, stop)):
            v, om = a1 * (wr + wl), a2 * (wr - wl)
            px, py = xa + h * c, ya + h * s
            hom = h * om
            pxd, pyd = v * c - hom * s, v * s + hom * c
            ex, ey = px - pdx[k], py - pdy[k]
            vx, vy = pxd - vdx[k], pyd - vdy[k]
            bx[j], by[j], bvx[j], bvy[j] = ex, ey, vx, vy
            nux, nuy = step(tau, ex, ey, vx, vy)
            qx = nux + adx[k] + om * (s * v + hom * c)
            qy = nuy + ady[k] - om * (c * v - hom * s)
            va, oa = (c * qx + s * qy) * ia1, (c * qy - s * qx) * iha2
            vr, vl = 0.5 * (va + oa) * idr, 0.5 * (va - oa) * idl
            if k == nxt:
                nxt += every
                for key, val in zip(
                    _REC,
                    ((px, py), (xa, ya), th, om, (vr, vl), (wr, wl), (nux, nuy), (ex, ey)),
                    strict=True,
                ):
                    L[key].append(np.broadcast_arrays(*val) if isinstance(val, tuple) else val)
                L["e2"].append((vx, vy))
            alr, all_ = dr * vr, dl * vl
            wd, ad = wr - wl, alr - all_
            thm = th + wd * cm1 + ad * cm2 + djm[j]
            the = th + wd * ce1 + ad * ce2 + dje[j]
            cm, sm, ce, se = cos(thm), sin(thm), cos(the), sin(the)
            v0 = wr + wl
            wr, wl = wr + alr * tau + ire[j], wl + all_ * tau + ile[j]
            vm = 4.0 * v0 + (alr + all_) * (2.0 * tau) + sim4[j]
            ve = wr + wl
            xa = xa + k6 * (v0 * c + vm * cm + ve * ce)
            ya = ya + k6 * (v0 * s + vm * sm + ve * se)
            th, c, s = the, ce, se
        rec.flush(start, stop)
    return rec.pack()
