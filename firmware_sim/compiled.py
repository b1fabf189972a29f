"""The arena's physics compiled by numba: :func:`firmware_sim.batch.step_rows`,
:func:`firmware_sim.batch.step_listed` and :func:`firmware_sim.batch.advance_rows`.

Importing this module needs numba (``ImportError`` otherwise; the arena then steps each world
with the plain :meth:`firmware_sim.body.World.step`). It compiles the *same* functions
with ``cache=True`` (machine code kept beside the source in
``__pycache__``, so only the first run on a machine compiles), and gives the functions they
call (``batch.due``, ``batch.step_row``, the MD25's ``batch.board_step`` and
``batch.regulate``, the stiction branch's
:func:`firmware_sim.emg30.accelerations` and its ``_sign``) their numba implementations: the
same Python functions, compiled. The world's step stays the readable reference; a test holds
this kernel to it bit for bit.
"""

from __future__ import annotations

import numba
import numpy as np
from numba.extending import overload

from components.core import kernel_cache
from firmware_sim import batch, emg30, md25

__all__ = ["advance_rows", "load", "step_listed", "step_rows"]


# the implementation's signature, annotations included, as numba's overload requires
@overload(emg30._sign)
def _sign(x: float):
    return emg30._sign


@overload(emg30.accelerations)
def _accelerations(
    m11: float,
    m12: float,
    m22: float,
    t1: float,
    t2: float,
    w1: float,
    w2: float,
    c1: float,
    c2: float,
):
    return emg30.accelerations


@overload(batch.due)
def _due(row, q):
    return batch.due


@overload(batch.board_step)
def _board_step(row, q):
    return batch.board_step


@overload(batch.regulate)
def _regulate(row, q):
    return batch.regulate


@overload(batch.step_row)
def _step_row(row, q):
    return batch.step_row


# the kernels' cache follows every file they compile in (components.core.kernel_cache): these
# overloads, the EMG30's accelerations and TWO_PI, the MD25's RAMP_STEP_S
kernel_cache.depend(batch.__file__, __file__, emg30.__file__, md25.__file__)
step_rows = numba.njit(cache=True)(batch.step_rows)
step_listed = numba.njit(cache=True)(batch.step_listed)
advance_rows = numba.njit(cache=True)(batch.advance_rows)


def load() -> None:
    """Load (or compile) the three kernels now, with the types of the arena's calls and no
    physics done, so that a process's first physics step is not the one that waits for them."""
    s, p = np.zeros((1, batch.HIST + 2)), np.zeros((1, batch.HIST_MAX + 1))
    left = np.zeros(1, np.int64)
    step_rows(s, p, np.ones(1, np.bool_), left)
    step_listed(s, p, left, 0)
    advance_rows(s, p, 0, 0.0, False, (1.0, 1.0))
