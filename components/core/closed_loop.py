"""The offline closed loop, one loop per relative degree, shared by the plain and the compiled run.

:func:`components.core.simulate.simulate` runs these loops as they are, with the law object as
``state`` (``law_step`` calls its ``_step``), and :mod:`components.core.compiled` compiles the
same source with numba, with its kernel of the six laws in place of ``law_step``.
"""

from __future__ import annotations

import math

from components.core.laws import BER, CTA, LIN, SGN, STA, TWA

#: Law codes of the compiled kernel (:mod:`components.core.compiled`), by law class: another
#: Law (a subclass included) runs in the plain loop.
LAW_CODES = {STA: 0, SGN: 1, LIN: 2, CTA: 3, TWA: 4, BER: 5}


def law_step(code, gains, state, dt, ex, ey, vx, vy):
    """One sample of the law: ``(nu_x, nu_y)``. Plain Python: ``state`` is the Law object.

    The compiled loop replaces this function by a kernel (``code`` from :data:`LAW_CODES`,
    ``gains`` the law's flat gains, ``state`` an array of its integrator states); here both
    are unused and the law object runs its own ``_step`` (relative degree 1: no e2).
    """
    if state.relative_degree == 1:
        return state._step(dt, ex, ey, None, None)
    return state._step(dt, ex, ey, vx, vy)


# The two loops below run as they are (plain Python on lists, with the law object) and
# compiled by numba (on arrays, with the law kernel): only scalar operations, indexing and
# calls of ``law_step`` and ``math``.


def loop_rd1(
    code, gains, state, pdx, pdy, vdx, vdy, sum0, summ, sume, dim, die,
    x0, y0, th, tau, a1, a2, h, every, err, rec,
):  # fmt: skip
    """Velocity model (eq. 3.11) with ZOH wheel-speed commands; fills ``err`` and ``rec``.

    ``err`` rows: e1 x, y at every sample. ``rec`` rows at every ``every``-th sample: p x, y;
    a x, y; theta; u_r, u_l; nu x, y.
    """
    ia1, iha2 = 1.0 / a1, 1.0 / (h * a2)
    c, s = math.cos(th), math.sin(th)
    xa, ya = x0 - h * c, y0 - h * s
    half, k6 = 0.5 * tau, a1 * tau / 6.0
    j = 0
    for k in range(len(pdx)):
        # eq. 3.1 and 3.13: e1 = p - p_d
        px, py = xa + h * c, ya + h * s
        ex, ey = px - pdx[k], py - pdy[k]
        err[0][k], err[1][k] = ex, ey
        nux, nuy = law_step(code, gains, state, tau, ex, ey, 0.0, 0.0)
        # eq. 3.15: u = D^-1 (nu + p_d'), held over [t_k, t_k + tau] (= velocity_transform)
        qx, qy = nux + vdx[k], nuy + vdy[k]
        va, oa = (c * qx + s * qy) * ia1, (c * qy - s * qx) * iha2
        ur, ul = 0.5 * (va + oa), 0.5 * (va - oa)
        if k % every == 0:
            rec[0][j], rec[1][j], rec[2][j], rec[3][j], rec[4][j] = px, py, xa, ya, th
            rec[5][j], rec[6][j], rec[7][j], rec[8][j] = ur, ul, nux, nuy
            j += 1
        # eq. 3.11 over one step: theta in closed form, point a by Simpson's rule
        us, ud = ur + ul, ur - ul
        thm, the = th + a2 * (ud * half + dim[k]), th + a2 * (ud * tau + die[k])
        cm, sm, ce, se = math.cos(thm), math.sin(thm), math.cos(the), math.sin(the)
        v0, vm, ve = us + sum0[k], 4.0 * (us + summ[k]), us + sume[k]
        xa += k6 * (v0 * c + vm * cm + ve * ce)
        ya += k6 * (v0 * s + vm * sm + ve * se)
        th, c, s = the, ce, se


def loop_rd2(
    code, gains, state, pdx, pdy, vdx, vdy, adx, ady, ire, ile, sim4, djm, dje,
    x0, y0, th, tau, a1, a2, h, dr, dl, every, est, err, rec,
):  # fmt: skip
    """Voltage model (eq. 4.5/4.10) with ZOH voltage commands; fills ``err`` and ``rec``.

    ``err`` rows: e1 x, y and e2 x, y at every sample. ``rec`` rows at every ``every``-th
    sample: p x, y; a x, y; theta; theta'; V_r, V_l; w_r, w_l; nu x, y. ``est``: None or the
    estimator of p' (:func:`components.core.simulate.simulate`).
    """
    ia1, iha2, idr, idl = 1.0 / a1, 1.0 / (h * a2), 1.0 / dr, 1.0 / dl
    half, k6 = 0.5 * tau, a1 * tau / 6.0
    cm1, cm2, ce1, ce2 = a2 * half, a2 * tau * tau / 8.0, a2 * tau, a2 * tau * tau / 2.0
    c, s = math.cos(th), math.sin(th)
    xa, ya = x0 - h * c, y0 - h * s
    wr = wl = 0.0
    j = 0
    for k in range(len(pdx)):
        # eq. 3.1, 3.11: p and p' from the state (a, theta, w_r, w_l)
        v, om = a1 * (wr + wl), a2 * (wr - wl)
        px, py = xa + h * c, ya + h * s
        hom = h * om
        pxd, pyd = v * c - hom * s, v * s + hom * c
        # eq. 4.14: e1 = p - p_d, e2 = p' - p_d'
        ex, ey = px - pdx[k], py - pdy[k]
        vx, vy = pxd - vdx[k], pyd - vdy[k]
        err[0][k], err[1][k], err[2][k], err[3][k] = ex, ey, vx, vy
        omt = om
        if est is not None:  # the controller sees an estimated p' (fig. 4.6)
            pxd, pyd = est(tau, px, py)
            vx, vy = pxd - vdx[k], pyd - vdy[k]
            v, hom = c * pxd + s * pyd, c * pyd - s * pxd  # p' = v [c, s] + h om [-s, c]
            om = hom / h
        nux, nuy = law_step(code, gains, state, tau, ex, ey, vx, vy)
        # eq. 4.16-4.17: V = D_m^-1 D^-1 (-f + nu + p_d''), held over the step; f = D' D^-1 p'
        # = om [-s v - h c om, c v - h s om] with v, om of the state or of the estimated p'
        # (= voltage_transform)
        qx = nux + adx[k] + om * (s * v + hom * c)
        qy = nuy + ady[k] - om * (c * v - hom * s)
        va, oa = (c * qx + s * qy) * ia1, (c * qy - s * qx) * iha2
        vr, vl = 0.5 * (va + oa) * idr, 0.5 * (va - oa) * idl
        if k % every == 0:
            rec[0][j], rec[1][j], rec[2][j], rec[3][j], rec[4][j], rec[5][j] = (
                px, py, xa, ya, th, omt,
            )  # fmt: skip
            rec[6][j], rec[7][j], rec[8][j], rec[9][j], rec[10][j], rec[11][j] = (
                vr, vl, wr, wl, nux, nuy,
            )  # fmt: skip
            j += 1
        # eq. 4.5: w' = d_m V + delta(t), so over s in [0, tau]
        #   w(s) = w + d_m V s + I1(s),  theta(s) = theta + a2 (w_r - w_l) s
        #   + a2 (d_r V_r - d_l V_l) s^2 / 2 + a2 (I2_r(s) - I2_l(s)); point a by Simpson
        alr, all_ = dr * vr, dl * vl
        wd, ad = wr - wl, alr - all_
        thm = th + wd * cm1 + ad * cm2 + djm[k]
        the = th + wd * ce1 + ad * ce2 + dje[k]
        cm, sm, ce, se = math.cos(thm), math.sin(thm), math.cos(the), math.sin(the)
        v0 = wr + wl
        wr, wl = wr + alr * tau + ire[k], wl + all_ * tau + ile[k]
        vm = 4.0 * v0 + (alr + all_) * (2.0 * tau) + sim4[k]
        ve = wr + wl
        xa += k6 * (v0 * c + vm * cm + ve * ce)
        ya += k6 * (v0 * s + vm * sm + ve * se)
        th, c, s = the, ce, se
