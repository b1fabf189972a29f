"""Control laws (eq. 3.17, 3.48, 3.49, 4.19, 4.32, 4.33) against hand-computed values."""

import copy

import numpy as np
import pytest

from components.core.laws import LAW_NAMES, LawError, make_law, sig


def test_sig_by_hand():
    assert sig(-0.09, 0.5) == pytest.approx(-0.3)
    assert sig(0.008, 1 / 3) == pytest.approx(0.2)
    assert sig(0.0, 0) == 0 and sig(-2.0, 0) == -1 and sig(3.0, 1) == 3.0
    assert sig(np.array([-4.0, 0.0, 9.0]), 0.5) == pytest.approx([-2.0, 0.0, 3.0])


def test_sta_two_samples_by_hand():
    law = make_law("sta", k1=(1.0, 2.0), k2=(0.5, 1.0))
    # nu = -K1 [e1]^(1/2) + eta, eta = 0 at first
    assert law.update(0.01, [0.04, -0.09]) == pytest.approx([-0.2, 0.6])
    # eta = -dt K2 sign(e1) = (-0.005, +0.01)
    assert law.state["eta"] == pytest.approx((-0.005, 0.01))
    assert law.update(0.01, [0.01, 0.0]) == pytest.approx([-0.105, 0.01])
    assert law.state["eta"] == pytest.approx((-0.01, 0.01))
    law.reset()
    assert law.state["eta"] == (0.0, 0.0)


def test_sgn_by_hand():
    law = make_law("sgn", k1=0.3)
    assert law.update(1e-3, [0.1, 0.0]) == pytest.approx([-0.3, 0.0])
    assert law.update(1e-3, [-1e-9, 5.0]) == pytest.approx([0.3, -0.3])


def test_lin_by_hand_with_backward_difference():
    law = make_law("lin", k1=2.0, k2=1.0, k3=0.1)
    assert law.update(0.1, [0.1, 0.2]) == pytest.approx([-0.2, -0.4])  # e1' = 0 at first
    # eta = dt e1 = (0.01, 0.02); e1' = (-0.5, 0)
    assert law.update(0.1, [0.05, 0.2]) == pytest.approx([-0.06, -0.42])


def test_cta_by_hand():
    law = make_law("cta", k1=3.0, k2=2.5, k3=0.23, k4=0.11)
    nu = law.update(0.1, [0.008, -0.027], [0.04, 0.09])
    assert nu == pytest.approx([-1.1, 0.15])
    # eta' = -K3 sign(e1) - K4 sign(e2)
    assert law.state["eta"] == pytest.approx((-0.034, 0.012))


def test_twa_and_ber_by_hand():
    twa = make_law("twa", k1=0.6, k2=0.3)
    assert twa.update(1e-3, [0.1, -0.1], [-0.2, -0.3]) == pytest.approx([-0.3, 0.9])
    ber = make_law("ber", k1=1.5, k2=1.5)
    assert ber.update(1e-3, [0.008, 0.0], [0.0, 0.25]) == pytest.approx([-0.3, -0.75])


def test_homogeneous_scaling_by_L():
    law = make_law("cta", L=8.0, k1=3.0, k2=2.5, k3=0.23, k4=0.11)
    g = law.gains
    assert g.k1 == pytest.approx((12.0, 12.0))  # 3 * 8^(2/3)
    assert g.k2 == pytest.approx((2.5 * 8**0.5,) * 2)
    assert g.k3 == pytest.approx((1.84, 1.84))
    assert make_law("sta", L=(4.0, 9.0), k1=1.0, k2=1.0).gains.k1 == pytest.approx((2.0, 3.0))


@pytest.mark.parametrize("name", LAW_NAMES)
def test_batch_update_equals_per_column_updates(name):
    rng = np.random.default_rng(1)
    law = make_law(name)
    e1, e2 = rng.normal(size=(3, 2, 4)) * 0.01, rng.normal(size=(3, 2, 4)) * 0.01
    singles = [copy.deepcopy(law) for _ in range(4)]
    for k in range(3):
        v = e2[k] if law.relative_degree == 2 else None
        batch = law.update(1e-3, e1[k], v)
        for j, single in enumerate(singles):
            vj = None if v is None else v[:, j]
            assert batch[:, j] == pytest.approx(single.update(1e-3, e1[k][:, j], vj))


@pytest.mark.parametrize("name", LAW_NAMES)
def test_output_after_reset_is_within_the_bound(name):
    rng = np.random.default_rng(2)
    law = make_law(name)
    for _ in range(50):  # build up integrator state, then reset
        law.update(1e-2, rng.normal(size=2), rng.normal(size=2))
    law.reset()
    e1, e2 = rng.normal(size=2) * 0.3, rng.normal(size=2)
    bound = law.bound(e1, e2)
    nu = law.update(1e-2, e1, e2 if law.relative_degree == 2 else None)
    assert np.all(np.abs(nu) <= bound + 1e-12)


def test_relative_degree_2_needs_e2_and_bad_input_is_rejected():
    with pytest.raises(LawError, match="e2"):
        make_law("cta").update(1e-3, [0.0, 0.0])
    with pytest.raises(LawError, match="unknown law"):
        make_law("pid")
    with pytest.raises(LawError, match="unknown gain"):
        make_law("sta", k9=1.0)
    with pytest.raises(LawError):
        make_law("sta", k1=-1.0)
    with pytest.raises(LawError, match="dt"):
        make_law("sta").update(0.0, [0.0, 0.0])
    with pytest.raises(LawError, match="shape"):
        make_law("sta").update(1e-3, [0.0, 0.0, 0.0])


def test_sta_eta_max_holds_the_integral_and_changes_nothing_below_it():
    free = make_law("sta", k1=0.2, k2=0.024)
    held = make_law("sta", k1=0.2, k2=0.024, eta_max=0.1)
    # 20 s of a constant error of +1 m at 30 Hz: eta' = -K2, so eta = -0.024 x 20 = -0.48
    # m/s without the bound; with it, -0.1 (reached after 0.1 / 0.024 = 4.2 s)
    for _ in range(600):
        free.update(1 / 30, [1.0, -1.0])
        held.update(1 / 30, [1.0, -1.0])
    assert free.state["eta"] == pytest.approx((-0.48, 0.48))
    assert held.state["eta"] == pytest.approx((-0.1, 0.1))
    # nu = -K1 [e1]^(1/2) + eta: at e1 = -1 m the bounded law pushes back at once
    assert held.update(1 / 30, [-1.0, 1.0]) == pytest.approx([0.2 - 0.1, -0.2 + 0.1])
    # below the bound the two laws are the same law, sample for sample
    a, b = make_law("sta", k1=0.2, k2=0.024), make_law("sta", k1=0.2, k2=0.024, eta_max=0.1)
    for e in ([0.01, -0.02], [-0.03, 0.0], [0.02, 0.01]):
        assert a.update(0.02, e) == pytest.approx(b.update(0.02, e), abs=0)


def test_cta_eta_max_holds_its_integral():
    held = make_law("cta", k1=0.0, k2=0.0, k3=0.23, k4=0.11, eta_max=0.5)
    # 10 s of e1 = +1 m, e2 = +0.1 m/s at 30 Hz: eta' = -(K3 + K4) = -0.34 m/s^3 would reach
    # -3.4 m/s^2; the bound holds it at -0.5, and nu (K1 = K2 = 0) is the eta of the sample
    for _ in range(300):
        held.update(1 / 30, [1.0, -1.0], [0.1, -0.1])
    assert held.state["eta"] == pytest.approx((-0.5, 0.5))
    assert held.update(1 / 30, [1.0, -1.0], [0.1, -0.1]) == pytest.approx([-0.5, 0.5])


def test_eta_max_is_the_sta_s_and_cta_s_alone_and_must_be_positive():
    with pytest.raises(
        LawError, match="eta_max bounds the STA's and the CTA's integral; 'lin' takes none"
    ):
        make_law("lin", eta_max=0.1)
    with pytest.raises(LawError, match="eta_max must be > 0"):
        make_law("sta", eta_max=0.0)
