"""Compiled checks and per-finger sums of a contacts cloud, for the surface_normals node.

The node validates every ``/hand_sim/contacts`` cloud (``input_checks.check_contacts``) and
sums its forces per finger (``safety.friction_margin``) at 1.5 kHz. Both are a dozen numpy
calls on a few rows, and each numpy call costs a few microseconds when the process wakes
up cold between ticks; here each is one call. The numpy functions stay the reference and
the error path: :func:`cloud_fast_ok` only answers "valid, take the fast path"; when it says
no, the node runs ``check_contacts`` for the field and the reason. Loaded through
``ipc_core.jit.load_kernel`` (None without numba or with ``IPC_CORE_NO_JIT``).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}


@numba.njit(**_JIT)
def cloud_fast_ok(rows: NDArray[np.float64], n_fingers: int, coordinate: float,
                  unit_tol: float, force: float) -> bool:
    """A contacts cloud (K, 10) of ``cloud_layout.CONTACT_FIELDS`` rows is finite and passes
    ``check_contacts``' fast path: |coordinates| <= coordinate, ||n|^2 - 1| <= unit_tol,
    0 <= f_n, |f_n|, |f_t| <= force, finger an integer in [-1, n_fingers)."""
    for k in range(rows.shape[0]):
        for j in range(10):
            if not math.isfinite(rows[k, j]):
                return False
        for j in range(3):
            if not abs(rows[k, j]) <= coordinate:
                return False
        nn = rows[k, 3] * rows[k, 3] + rows[k, 4] * rows[k, 4] + rows[k, 5] * rows[k, 5]
        if not abs(nn - 1.0) <= unit_tol:
            return False
        fn = rows[k, 6]
        if not (fn >= 0.0 and fn <= force and abs(rows[k, 7]) <= force
                and abs(rows[k, 8]) <= force):
            return False
        fg = rows[k, 9]
        if not (fg >= -1.0 and fg < n_fingers and fg == math.floor(fg)):
            return False
    return True


@numba.njit(**_JIT)
def finger_force_sums(rows: NDArray[np.float64], n_fingers: int
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per finger: sum of |f_n| and of hypot(f_t1, f_t2) over its contacts (finger -1 and
    out-of-range indices are skipped), as ``safety.friction_margin`` sums them."""
    sum_n = np.zeros(n_fingers)
    sum_t = np.zeros(n_fingers)
    for k in range(rows.shape[0]):
        f = int(rows[k, 9])
        if 0 <= f < n_fingers:
            sum_n[f] += abs(rows[k, 6])
            sum_t[f] += math.hypot(rows[k, 7], rows[k, 8])
    return sum_n, sum_t


def warm_up() -> None:
    """Load (or compile) both kernels, for writable rows and for the read-only view of a
    message's bytes that the surface_normals node passes (numba compiles each typing
    separately: a miss compiles for ~1 s inside the node's first lockstep cycle)."""
    rows = np.zeros((1, 10))
    rows[0, 5] = 1.0
    for arr in (rows, np.frombuffer(rows.tobytes(), dtype="<f8").reshape(-1, 10)):
        cloud_fast_ok(arr, 4, 1.0, 1e-6, 1.0)
        finger_force_sums(arr, 4)
