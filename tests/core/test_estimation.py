"""Kalman filter (eq. 3.53-3.54), Levant differentiator (3.51), unwrap (A.7), gate (A.8)."""

import math

import numpy as np
import pytest

from components.core.estimation import (
    EstimationError,
    GateParams,
    KalmanParams,
    LevantDifferentiator,
    LevantParams,
    OutlierGate,
    PoseKalman,
    Unwrapper,
    inv_diagonal,
    kf_step,
)

DT = 1 / 30  # camera frame period


# ---------------------------------------------------------------- Kalman filter


def _steady_gains(kf: PoseKalman) -> tuple[float, float]:
    """alpha, beta of the equivalent alpha-beta filter from the x channel's gain."""
    return kf.K[0, 0], kf.K[1, 0] * DT


def test_q_matrix_is_eq_3_54():
    kf = PoseKalman(KalmanParams(a_xy=2.0, a_theta=5.0))
    F, q = kf.model(0.1)
    assert q[0:2, 0:2] == pytest.approx(2.0 * np.array([[1e-3 / 3, 1e-2 / 2], [1e-2 / 2, 0.1]]))
    assert q[4:6, 4:6] == pytest.approx(5.0 * np.array([[1e-3 / 3, 1e-2 / 2], [1e-2 / 2, 0.1]]))
    assert F[0:2, 0:2].tolist() == [[1.0, 0.1], [0.0, 1.0]]
    assert F[0:2, 2:6].tolist() == [[0.0] * 4] * 2 and q[0:2, 2:6].tolist() == [[0.0] * 4] * 2


def test_pose_kalman_agrees_with_pure_kf_step():
    # The filterpy-backed class and the pure one-signal form (kf_step) on every signal, with
    # variable dt, coasting runs (lost frames) in between, and array and list inputs.
    rng = np.random.default_rng(1)
    p = KalmanParams(a_xy=0.3, a_theta=2.0)
    kf = PoseKalman(p)
    zs = np.cumsum(rng.normal(0, 0.01, size=(300, 3)), axis=0)
    kf.update(0.0, zs[0])
    a, r = (p.a_xy, p.a_xy, p.a_theta), (p.r_xy, p.r_xy, p.r_theta)
    xs = [np.array([zs[0, i], 0.0]) for i in range(3)]
    Ps = [np.diag([r[i], p.p0_velocity]) for i in range(3)]
    for k in range(1, 300):
        dt = float(rng.uniform(0.001, 0.05))
        coast = k % 37 < 3
        z = None if coast else (zs[k] if k % 2 else [float(v) for v in zs[k]])
        est = kf.coast(dt) if coast else kf.update(dt, z)
        for i in range(3):
            xs[i], Ps[i] = kf_step(xs[i], Ps[i], None if coast else z[i], dt, a[i], r[i])
            assert est.position[i] == pytest.approx(xs[i][0], rel=1e-9, abs=1e-12)
            assert est.velocity[i] == pytest.approx(xs[i][1], rel=1e-9, abs=1e-10)
            assert kf.P[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] == pytest.approx(Ps[i], rel=1e-9)


def test_pose_kalman_is_filterpys_kalman_filter_bit_for_bit():
    # The filter (S^-1 by inv_diagonal) against a plain filterpy KalmanFilter (S^-1 by
    # numpy.linalg.inv) on the same matrices: the same numbers exactly, and the gain of the
    # last correction too.
    from filterpy.kalman import KalmanFilter

    rng = np.random.default_rng(7)
    kf = PoseKalman(KalmanParams(a_xy=0.3, a_theta=2.0))
    ref = KalmanFilter(dim_x=6, dim_z=3)
    ref.H, ref.R = kf.kf.H, kf.kf.R
    z0 = rng.normal(0, 0.1, 3)
    kf.update(0.0, z0)
    ref.x, ref.P = kf.kf.x.copy(), kf.kf.P.copy()
    for k in range(200):
        dt = float(rng.uniform(0.001, 0.05))
        ref.F, ref.Q = (m.copy() for m in kf.model(dt))
        ref.predict()
        if k % 17 == 3:
            est = kf.coast(dt)
        else:
            z = z0 + rng.normal(0, 0.01, 3) + 0.01 * k
            est = kf.update(dt, z)
            ref.update(z.reshape(3, 1))
            assert np.array_equal(kf.K, ref.K)
        assert np.array_equal(est.position, ref.x[0::2, 0])
        assert np.array_equal(est.velocity, ref.x[1::2, 0])
        assert np.array_equal(kf.P, ref.P)


def test_inv_diagonal_is_numpys_inverse_bit_for_bit():
    rng = np.random.default_rng(3)
    for _ in range(2000):  # diagonal: reciprocals, the same bits as LAPACK's
        S = np.diag(rng.uniform(0.1, 10.0, 3) * 10.0 ** rng.integers(-9, 4, 3))
        assert np.array_equal(inv_diagonal(S).view(np.int64), np.linalg.inv(S).view(np.int64))
    full = np.array([[2.0, 0.5, 0.0], [0.5, 3.0, 0.1], [0.0, 0.1, 4.0]])
    assert np.array_equal(inv_diagonal(full), np.linalg.inv(full))  # not diagonal: numpy's
    assert inv_diagonal(full) @ full == pytest.approx(np.eye(3), abs=1e-15)
    with pytest.raises(np.linalg.LinAlgError):  # a zero pivot: singular, as numpy says
        inv_diagonal(np.diag([1.0, 0.0, 2.0]))


def test_ramp_is_tracked_without_error():
    # A constant-velocity model follows a ramp with zero steady-state error (type-2 loop).
    kf = PoseKalman()
    for k in range(600):
        est = kf.update(DT, [0.3 * k * DT, -0.1 * k * DT, 0.5 * k * DT])
    assert est.velocity == pytest.approx([0.3, -0.1, 0.5], abs=1e-9)
    assert est.position == pytest.approx(np.array([0.3, -0.1, 0.5]) * 599 * DT, abs=1e-9)


def test_constant_acceleration_bias_matches_alpha_beta_closed_form():
    # Steady state of an alpha-beta filter on x = c t^2 / 2 (hand derivation: the innovation
    # settles at r = c dt^2 / beta; position error (1 - alpha) r; velocity error
    # (alpha - beta / 2) r / dt).
    c = 0.5
    kf = PoseKalman()
    for k in range(2000):
        t = k * DT
        est = kf.update(DT, [0.5 * c * t * t, 0.0, 0.0])
    alpha, beta = _steady_gains(kf)
    r = c * DT**2 / beta
    assert 0.5 * c * t * t - est.position[0] == pytest.approx((1 - alpha) * r, rel=1e-6)
    assert c * t - est.velocity[0] == pytest.approx((alpha - beta / 2) * r / DT, rel=1e-6)


def test_noisy_quantised_sinusoid_within_hand_bound():
    # x = A cos(w t) (the thesis circle, R = 0.7 m, T = 60 s) seen with 1.5 mm noise and 3 mm
    # quantisation: variance 1.5^2 + 3^2/12 = 3.0 mm^2 <= r_xy = 4 mm^2. Bound: the
    # quasi-static acceleration bias (alpha-beta closed form with |x''| <= A w^2) plus 5
    # standard deviations of the filter's own steady-state covariance, which bounds the
    # noise-driven error because the true noise is smaller than R and the signal has no
    # random acceleration (Q >= 0).
    rng = np.random.default_rng(7)
    A, w, q = 0.7, 2 * math.pi / 60, 3e-3
    kf = PoseKalman()
    err_p, err_v = [], []
    for k in range(3600):  # two minutes at 30 Hz
        t = k * DT
        x = A * math.cos(w * t)
        z = q * round((x + rng.normal(0, 1.5e-3)) / q)
        est = kf.update(DT, [z, 0.0, 0.0])
        if t > 10:
            err_p.append(abs(est.position[0] - x))
            err_v.append(abs(est.velocity[0] + A * w * math.sin(w * t)))
    alpha, beta = _steady_gains(kf)
    acc = A * w**2
    bound_p = (1 - alpha) * acc * DT**2 / beta + 5 * math.sqrt(kf.P[0, 0])
    bound_v = (alpha - beta / 2) * acc * DT / beta + 5 * math.sqrt(kf.P[1, 1])
    assert max(err_p) < bound_p
    assert max(err_v) < bound_v
    assert bound_p < 0.01 and bound_v < 0.25  # the bound itself is small (1 cm, 0.25 m/s)


def test_coast_predicts_with_the_velocity_and_grows_covariance():
    kf = PoseKalman()
    for k in range(300):
        kf.update(DT, [0.2 * k * DT, 0.0, 0.0])
    p_before = kf.P[0, 0]
    x_last = 0.2 * 299 * DT
    for _ in range(10):
        est = kf.coast(DT)
    assert est.position[0] == pytest.approx(x_last + 0.2 * 10 * DT, abs=1e-9)
    assert kf.P[0, 0] > p_before


def test_reset_forgets_state():
    kf = PoseKalman()
    kf.update(0.0, [1.0, 2.0, 3.0])
    kf.update(DT, [1.1, 2.0, 3.0])
    kf.reset()
    assert not kf.initialised
    est = kf.update(0.0, [5.0, 6.0, 7.0])
    assert est.position.tolist() == [5.0, 6.0, 7.0]
    assert est.velocity.tolist() == [0.0, 0.0, 0.0]


@pytest.mark.parametrize("z", [[math.nan, 0, 0], [0, math.inf, 0], [0, 0], "abc"])
def test_kalman_rejects_bad_measurement(z):
    kf = PoseKalman()
    with pytest.raises(EstimationError):
        kf.update(DT, z)


@pytest.mark.parametrize("dt", [-0.1, math.nan, math.inf, "0.1", True])
def test_kalman_rejects_bad_dt(dt):
    kf = PoseKalman()
    kf.update(0.0, [0.0, 0.0, 0.0])
    with pytest.raises(EstimationError):
        kf.update(dt, [0.0, 0.0, 0.0])


def test_coast_before_first_measurement_is_an_error():
    with pytest.raises(EstimationError):
        PoseKalman().coast(DT)


@pytest.mark.parametrize("kwargs", [{"a_xy": 0.0}, {"r_theta": -1.0}, {"r_xy": math.nan}])
def test_bad_kalman_params(kwargs):
    with pytest.raises(EstimationError):
        KalmanParams(**kwargs)


# ---------------------------------------------------------------- Levant differentiator


def _levant_errors(tau: float, L: float = 2.0, q: float = 0.0, T: float = 20.0):
    """Max |z_i - f^(i)| over t in (10, T] for f = sin t (|f'''| <= 1 < L)."""
    d = LevantDifferentiator(LevantParams(L=L))
    errs = np.zeros(3)
    for k in range(round(T / tau) + 1):
        t = k * tau
        f = math.sin(t)
        z0, z1, z2 = d.update(tau, [q * round(f / q) if q else f])
        if t > 10:
            e = np.abs([z0[0] - f, z1[0] - math.cos(t), z2[0] + math.sin(t)])
            errs = np.maximum(errs, e)
    return errs


def test_levant_accuracy_orders_in_tau():
    # Levant (2003): sampled accuracy |z_i - f^(i)| <= mu_i L tau^(3-i): orders 3, 2, 1.
    e1, e2 = _levant_errors(1e-2), _levant_errors(1e-3)
    orders = np.log10(e1 / e2)
    assert orders == pytest.approx([3.0, 2.0, 1.0], abs=0.3)
    L = 2.0
    for tau, e in ((1e-2, e1), (1e-3, e2)):
        assert np.all(e <= 10 * L * np.array([tau**3, tau**2, tau]))


def test_levant_accuracy_with_quantisation_noise():
    # Noise of size eps (quantisation q: eps = q/2): |z_i - f^(i)| <= mu_i L^(i/3) eps^((3-i)/3)
    # (Levant 2003), with mu_i ~ 2 found for these gains; checked with mu = 4, and the z1
    # error must scale like eps^(2/3) between q = 1e-3 and 1e-4 (ratio 10^(2/3) = 4.64).
    L = 2.0
    errs = {}
    for q in (1e-3, 1e-4):
        eps = q / 2
        e = _levant_errors(1e-3, L=L, q=q)
        assert np.all(
            e <= 4 * np.array([eps, L ** (1 / 3) * eps ** (2 / 3), L ** (2 / 3) * eps ** (1 / 3)])
        )
        errs[q] = e
    assert errs[1e-3][1] / errs[1e-4][1] == pytest.approx(10 ** (2 / 3), rel=0.3)


def test_levant_vector_signal_equals_scalar_runs():
    vec = LevantDifferentiator(LevantParams(L=(2.0, 20.0)))
    a = LevantDifferentiator(LevantParams(L=2.0))
    b = LevantDifferentiator(LevantParams(L=20.0))
    for k in range(500):
        t = k * 1e-2
        f = [math.sin(t), 3 * math.cos(2 * t)]
        zv = vec.update(1e-2, f)
        za, zb = a.update(1e-2, [f[0]]), b.update(1e-2, [f[1]])
        for i in range(3):
            assert zv[i][0] == za[i][0] and zv[i][1] == zb[i][0]


def test_levant_reset_and_bad_input():
    d = LevantDifferentiator()
    d.update(0.0, [1.0])
    d.update(0.01, [1.1])
    d.reset()
    z0, z1, z2 = d.update(0.0, [5.0])
    assert (z0[0], z1[0], z2[0]) == (5.0, 0.0, 0.0)
    with pytest.raises(EstimationError):
        d.update(0.01, [math.nan])
    with pytest.raises(EstimationError):
        d.update(-0.01, [1.0])
    with pytest.raises(EstimationError):
        LevantDifferentiator(LevantParams(L=(1.0, 2.0))).update(0.0, [1.0, 2.0, 3.0])
    with pytest.raises(EstimationError):
        LevantParams(L=0.0)


# ---------------------------------------------------------------- unwrap (fig. A.7)


def test_unwrap_fig_a7_sequence():
    # fig. A.7: +2pi ccw, +pi more, then -pi, -2pi, -2pi; raw readings in [0, 2pi).
    legs = [2 * math.pi, math.pi, -math.pi, -2 * math.pi, -2 * math.pi]
    true = [0.0]
    for leg in legs:
        n = 40
        true += [true[-1] + leg * (i + 1) / n for i in range(n)]
    u = Unwrapper()
    out = [u.update(th % (2 * math.pi)) for th in true]
    assert out == pytest.approx(true, abs=1e-9)
    assert out[-1] == pytest.approx(-2 * math.pi)  # 2pi + pi - pi - 2pi - 2pi
    assert max(out) == pytest.approx(3 * math.pi)


def test_unwrap_agrees_with_numpy_unwrap():
    rng = np.random.default_rng(3)
    raw = np.mod(np.cumsum(rng.uniform(-3.0, 3.0, 500)), 2 * np.pi)
    u = Unwrapper()
    assert [u.update(r) for r in raw] == pytest.approx(np.unwrap(raw).tolist(), abs=1e-9)


def test_unwrap_reset_and_nan():
    u = Unwrapper()
    u.update(6.0)
    u.update(0.1)
    u.reset()
    assert u.update(0.1) == 0.1
    with pytest.raises(EstimationError):
        u.update(math.nan)


# ---------------------------------------------------------------- outlier gate (fig. A.8)


def test_gate_holds_an_outlier():
    gate = OutlierGate(GateParams(thresholds=(0.1, 0.1, 0.5), max_hold=10))
    assert not gate.update([1.0, 2.0, 0.0]).any_held
    r = gate.update([1.02, 2.01, 0.1])
    assert r.value.tolist() == [1.02, 2.01, 0.1] and not r.any_held
    r = gate.update([5.0, 2.02, 0.1])  # x jumps by ~4 m: held, y and theta pass
    assert r.value.tolist() == [1.02, 2.02, 0.1]
    assert r.held.tolist() == [True, False, False]
    r = gate.update([1.03, 2.03, 0.1])  # back to normal
    assert r.value.tolist() == [1.03, 2.03, 0.1] and not r.any_held


def test_gate_reaccepts_a_real_jump_after_max_hold():
    gate = OutlierGate(GateParams(thresholds=(0.1,), max_hold=3))
    gate.update([0.0])
    held = [gate.update([1.0]).held[0] for _ in range(5)]
    assert held == [True, True, True, False, False]  # 3 held, then the jump is accepted
    assert gate.update([1.05]).value[0] == 1.05


def test_gate_reset_and_bad_input():
    gate = OutlierGate(GateParams(thresholds=(0.1, 0.1), max_hold=2))
    gate.update([0.0, 0.0])
    gate.reset()
    assert gate.update([9.0, 9.0]).value.tolist() == [9.0, 9.0]
    with pytest.raises(EstimationError):
        gate.update([math.nan, 0.0])
    with pytest.raises(EstimationError):
        gate.update([0.0])
    for kwargs in ({"thresholds": (0.0,)}, {"max_hold": 0}, {"max_hold": 1.5}, {"thresholds": ()}):
        with pytest.raises(EstimationError):
            GateParams(**kwargs)


def test_gate_plain_floats_and_arrays_agree():
    # Tuples of floats take a pure-Python path, arrays the numpy check: same decisions.
    rng = np.random.default_rng(5)
    zs = np.cumsum(rng.normal(0, 0.05, size=(500, 3)), axis=0)
    zs[rng.random(500) < 0.1] += 1.0  # outliers
    a, b = OutlierGate(GateParams(max_hold=3)), OutlierGate(GateParams(max_hold=3))
    for z in zs:
        ra, rb = a.update(tuple(float(v) for v in z)), b.update(z)
        assert ra.value.tolist() == rb.value.tolist()
        assert ra.held.tolist() == rb.held.tolist()
