"""Compiled checks and per-finger sums of a contacts cloud, for the surface_normals node.

The node validates every ``/hand_sim/contacts`` cloud (``input_checks.check_contacts``),
extracts the finger normals and sums its forces per finger (``safety.friction_margin``) at
1.5 kHz; :func:`normals_from_rows` does all three in one call. Both are a dozen numpy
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

from .loop_kernel import finger_normals

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}

# normals_from_rows status codes
FUSED_OK, FUSED_BAD_CLOUD, FUSED_DEGENERATE = 0, 1, 2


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


@numba.njit(**_JIT)
def normals_from_rows(rows: NDArray[np.float64], n_fingers: int, coordinate: float,
                      unit_tol: float, force: float, stamp: float, hold_time: float,
                      nrm_state: NDArray[np.float64], pts_state: NDArray[np.float64],
                      seen: NDArray[np.float64], out: NDArray[np.float64],
                      sum_n: NDArray[np.float64], sum_t: NDArray[np.float64],
                      mu: float) -> tuple[int, float]:
    """One contacts cloud, start to end, as the surface_normals node handles it in Python:
    :func:`cloud_fast_ok`, then ``NormalExtractor.from_contacts`` on the unpacked cloud
    (``loop_kernel.finger_normals`` on the same columns: the same bits), the normals cloud
    packed into ``out`` (N, 7) as ``cloud_layout.pack_normals`` does, and
    :func:`finger_force_sums` into ``sum_n``/``sum_t``.

    Returns (status, the largest |f_t| / (mu f_n) of a finger in contact, 0 if none: the
    ``ratio`` of ``safety.margin_from_sums``). status is FUSED_OK; FUSED_BAD_CLOUD when the
    cloud fails the check, FUSED_DEGENERATE when a finger's normals sum to zero (where the
    reference raises): then nothing was changed and the caller takes the reference path,
    for the field and the reason.
    """
    if not cloud_fast_ok(rows, n_fingers, coordinate, unit_tol, force):
        return FUSED_BAD_CLOUD, 0.0
    finger = rows[:, 9].astype(np.int64)  # unpack_contacts' astype: exact for the integers
    ok, pts, nrm, valid = finger_normals(finger, rows[:, 6], rows[:, 3:6], rows[:, 0:3], stamp,
                                         hold_time, nrm_state, pts_state, seen)
    if not ok:
        return FUSED_DEGENERATE, 0.0
    for f in range(n_fingers):
        for j in range(3):
            out[f, j] = pts[f, j]
            out[f, 3 + j] = nrm[f, j]
        out[f, 6] = 1.0 if valid[f] else 0.0
    sn, st = finger_force_sums(rows, n_fingers)
    rmax = 0.0
    for f in range(n_fingers):
        sum_n[f] = sn[f]
        sum_t[f] = st[f]
        if sn[f] > 0.0:
            r = st[f] / (mu * sn[f])
            if r > rmax:
                rmax = r
    return FUSED_OK, rmax


@numba.njit(**_JIT)
def normals_cloud(rows: NDArray[np.float64], coordinate: float, unit_tol: float
                  ) -> tuple[bool, NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """A ``/surface_normals`` cloud (N, 7) of ``cloud_layout.NORMAL_FIELDS`` rows as the
    controller takes it: ``cloud_layout.unpack_normals`` (copies of the points and normals,
    valid = the flag > 0.5) when the cloud passes ``input_checks.check_normals``' fast path
    (finite, |coordinates| <= coordinate, ||n|^2 - 1| <= unit_tol for the valid fingers).

    Returns (ok, points, normals, valid); when ok is False the caller runs the reference
    functions, for the field and the reason."""
    n = rows.shape[0]
    pts = np.empty((n, 3))
    nrm = np.empty((n, 3))
    valid = np.empty(n, dtype=np.bool_)
    for i in range(n):
        for j in range(7):
            if not math.isfinite(rows[i, j]):
                return False, pts, nrm, valid
        for j in range(3):
            if not abs(rows[i, j]) <= coordinate:
                return False, pts, nrm, valid
            pts[i, j] = rows[i, j]
            nrm[i, j] = rows[i, 3 + j]
        valid[i] = rows[i, 6] > 0.5
        if valid[i]:
            nn = rows[i, 3] * rows[i, 3] + rows[i, 4] * rows[i, 4] + rows[i, 5] * rows[i, 5]
            if not abs(nn - 1.0) <= unit_tol:
                return False, pts, nrm, valid
    return True, pts, nrm, valid


def _writable_and_read_only(a: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    return a, np.frombuffer(a.tobytes(), dtype="<f8").reshape(a.shape)


def warm_up() -> None:
    """Load (or compile) the kernels, for writable arrays and for the read-only views of a
    message's bytes that the nodes pass (numba compiles each typing separately: a miss
    compiles for ~1 s inside the node's first lockstep cycle)."""
    rows = np.zeros((1, 10))
    rows[0, 5] = 1.0
    for arr in _writable_and_read_only(rows):
        cloud_fast_ok(arr, 4, 1.0, 1e-6, 1.0)
        finger_force_sums(arr, 4)
        normals_from_rows(arr, 4, 1.0, 1e-6, 1.0, 0.0, 0.05, np.zeros((4, 3)),
                          np.zeros((4, 3)), np.full(4, -np.inf), np.empty((4, 7)),
                          np.empty(4), np.empty(4), 1.0)
    cloud = np.zeros((4, 7))
    cloud[:, 5] = 1.0
    for c in _writable_and_read_only(cloud):
        normals_cloud(c, 1.0, 1e-6)
