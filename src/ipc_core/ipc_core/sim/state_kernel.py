"""The simulation loop's per-step state check in one compiled call (numba).

The reference is :meth:`ipc_core.sim.simulation.HandSimulation.bad_state_reference`: -1 when
a component of qpos or qvel is not finite, else the number of MuJoCo's bad-state warnings
so far (``simulation.BAD_STATE_WARNINGS``: MuJoCo resets the data itself on those).
:func:`bad_state` returns exactly the same integer (``tests/unit/test_state_kernel.py``).
Loaded through ``ipc_core.jit.load_kernel``.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from .simulation import BAD_STATE_WARNINGS

_BAD0, _BAD1, _BAD2 = BAD_STATE_WARNINGS  # compile-time constants of the kernel


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def bad_state(qpos: NDArray[np.float64], qvel: NDArray[np.float64],
              warning_number: NDArray[np.int32]) -> int:
    """-1 if qpos or qvel has a non-finite component, else the bad-state warning count
    (``warning_number``: ``MjData.warning.number``, one count per mjtWarning)."""
    for i in range(qpos.shape[0]):
        if not math.isfinite(qpos[i]):
            return -1
    for i in range(qvel.shape[0]):
        if not math.isfinite(qvel[i]):
            return -1
    if warning_number.shape[0] <= max(_BAD0, _BAD1, _BAD2):
        return -2  # not MuJoCo's warning table: the caller takes the reference
    return (int(warning_number[_BAD0]) + int(warning_number[_BAD1])
            + int(warning_number[_BAD2]))
