"""The offline closed loop compiled by numba: the loops of :mod:`components.core.closed_loop`.

Importing this module needs numba (``ImportError`` otherwise; the simulator then runs its plain
loop). It compiles the *same* loop functions, ``closed_loop.loop_rd1`` and ``loop_rd2``, with
``cache=True`` (machine code kept beside the source in ``__pycache__``, so only the first run
on a machine compiles), and gives :func:`components.core.closed_loop.law_step` a numba
implementation: :func:`law_kernel`, the six laws of :mod:`components.core.laws` on a flat
gain array and a state array. The law classes stay the readable reference; a test holds this
kernel to them through whole closed-loop runs.
"""

from __future__ import annotations

import numba
from numba.extending import overload

from components.core import closed_loop, kernel_cache

__all__ = ["law_kernel", "loop_rd1", "loop_rd2"]

_THIRD = 1.0 / 3.0


def law_kernel(code, gains, state, dt, ex, ey, vx, vy):
    """``(nu_x, nu_y)`` of law ``code`` (:data:`closed_loop.LAW_CODES`), updating ``state``.

    ``gains`` as the law's flat ``_k`` (k1x, k1y, k2x, k2y, ...); ``state``: eta x, y (STA,
    CTA, LIN), then LIN's previous e1 x, y and a flag set after its first sample. Same
    operations in the same order as the classes' ``_step``.
    """
    sx, sy = (ex > 0) * 1.0 - (ex < 0) * 1.0, (ey > 0) * 1.0 - (ey < 0) * 1.0  # [e1]^0
    if code == 0:  # STA, eq. 3.17
        eta_x, eta_y = state[0], state[1]
        nux = eta_x - gains[0] * abs(ex) ** 0.5 * sx
        nuy = eta_y - gains[1] * abs(ey) ** 0.5 * sy
        state[0] = eta_x - dt * gains[2] * sx
        state[1] = eta_y - dt * gains[3] * sy
        return nux, nuy
    if code == 1:  # SGN, eq. 3.49
        return gains[0] * ((ex < 0) * 1.0 - (ex > 0) * 1.0), gains[1] * (
            (ey < 0) * 1.0 - (ey > 0) * 1.0
        )
    if code == 2:  # LIN, eq. 3.48, e1' by backward difference
        if state[4] == 0.0:
            dx, dy = 0.0 * ex, 0.0 * ey
        else:
            dx, dy = (ex - state[2]) / dt, (ey - state[3]) / dt
        state[2], state[3], state[4] = ex, ey, 1.0
        nux = -gains[0] * ex - gains[2] * state[0] - gains[4] * dx
        nuy = -gains[1] * ey - gains[3] * state[1] - gains[5] * dy
        state[0] = state[0] + dt * ex
        state[1] = state[1] + dt * ey
        return nux, nuy
    svx, svy = (vx > 0) * 1.0 - (vx < 0) * 1.0, (vy > 0) * 1.0 - (vy < 0) * 1.0  # [e2]^0
    if code == 3:  # CTA, eq. 4.19
        eta_x, eta_y = state[0], state[1]
        nux = eta_x - gains[0] * abs(ex) ** _THIRD * sx - gains[2] * abs(vx) ** 0.5 * svx
        nuy = eta_y - gains[1] * abs(ey) ** _THIRD * sy - gains[3] * abs(vy) ** 0.5 * svy
        state[0] = eta_x - dt * (gains[4] * sx + gains[6] * svx)
        state[1] = eta_y - dt * (gains[5] * sy + gains[7] * svy)
        return nux, nuy
    if code == 4:  # TWA, eq. 4.33
        return -gains[0] * sx - gains[2] * svx, -gains[1] * sy - gains[3] * svy
    # BER, eq. 4.32
    nux = -gains[0] * abs(ex) ** _THIRD * sx - gains[2] * abs(vx) ** 0.5 * svx
    nuy = -gains[1] * abs(ey) ** _THIRD * sy - gains[3] * abs(vy) ** 0.5 * svy
    return nux, nuy


@overload(closed_loop.law_step)
def _law_step(code, gains, state, dt, ex, ey, vx, vy):
    return law_kernel


# the loops' cache follows the law kernel above (components.core.kernel_cache)
kernel_cache.depend(closed_loop.__file__, __file__)
loop_rd1 = numba.njit(cache=True)(closed_loop.loop_rd1)
loop_rd2 = numba.njit(cache=True)(closed_loop.loop_rd2)
