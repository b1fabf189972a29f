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

The loop runs on plain Python floats (one scenario); :func:`run_many` spreads scenarios
over worker processes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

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
    runner = _loop_rd1 if rd == 1 else _loop_rd2
    out = runner(law, ref, parts, tau, n, robot, motor, initial, record_every)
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
    rho_r, rho_l = r0[0].tolist(), l0[0].tolist()
    sum0, summ, sume = (r0[0] + l0[0]).tolist(), (rm[0] + lm[0]).tolist(), (re[0] + le[0]).tolist()
    dim, die = (rm[1] - lm[1]).tolist(), (re[1] - le[1]).tolist()
    x0, y0, th = (float(v) for v in initial)
    c, s = cos(th), sin(th)
    xa, ya = x0 - h * c, y0 - h * s
    half, k6 = 0.5 * tau, a1 * tau / 6.0
    e1x, e1y = [0.0] * n, [0.0] * n
    rec = {key: [] for key in ("p", "a", "theta", "theta_dot", "control", "wheel_speed", "nu")}
    rp, ra = rec["p"].append, rec["a"].append
    rth, rthd = rec["theta"].append, rec["theta_dot"].append
    ru, rw, rnu = rec["control"].append, rec["wheel_speed"].append, rec["nu"].append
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
            wr, wl = ur + rho_r[k], ul + rho_l[k]
            rp((px, py)), ra((xa, ya)), rth(th), rthd(a2 * (wr - wl))
            ru((ur, ul)), rw((wr, wl)), rnu((nux, nuy))
        # eq. 3.11 over one step: theta in closed form, point a by Simpson's rule
        us, ud = ur + ul, ur - ul
        thm, the = th + a2 * (ud * half + dim[k]), th + a2 * (ud * tau + die[k])
        cm, sm, ce, se = cos(thm), sin(thm), cos(the), sin(the)
        v0, vm, ve = us + sum0[k], 4.0 * (us + summ[k]), us + sume[k]
        xa += k6 * (v0 * c + vm * cm + ve * ce)
        ya += k6 * (v0 * s + vm * sm + ve * se)
        th, c, s = the, ce, se
    return _pack(rec, (e1x, e1y), None, every)


def _loop_rd2(law, ref, parts, tau, n, robot, motor, initial, every):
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
    rec = {key: [] for key in ("p", "a", "theta", "theta_dot", "control", "wheel_speed", "nu")}
    rp, ra = rec["p"].append, rec["a"].append
    rth, rthd = rec["theta"].append, rec["theta_dot"].append
    ru, rw, rnu = rec["control"].append, rec["wheel_speed"].append, rec["nu"].append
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
        nux, nuy = step(tau, ex, ey, vx, vy)
        # eq. 4.16-4.17: V = D_m^-1 D^-1 (-f + nu + p_d''), held over the step; f = D' D^-1 p'
        # = om [-s v - h c om, c v - h s om] with v, om of the state (= voltage_transform)
        qx = nux + adx[k] + om * (s * v + hom * c)
        qy = nuy + ady[k] - om * (c * v - hom * s)
        va, oa = (c * qx + s * qy) * ia1, (c * qy - s * qx) * iha2
        vr, vl = 0.5 * (va + oa) * idr, 0.5 * (va - oa) * idl
        if k == nxt:
            nxt += every
            rp((px, py)), ra((xa, ya)), rth(th), rthd(om)
            ru((vr, vl)), rw((wr, wl)), rnu((nux, nuy))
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
    return _pack(rec, (e1x, e1y), (e2x, e2y), every)


def _pack(rec, e1, e2, every):
    out = {key: np.asarray(val, dtype=float) for key, val in rec.items()}
    for key in ("p", "a", "control", "wheel_speed", "nu"):
        out[key] = out[key].T.copy()
    out["e1_full"] = np.array(e1)
    out["e2_full"] = None if e2 is None else np.array(e2)
    return out
