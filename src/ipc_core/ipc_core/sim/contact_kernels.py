"""The compiled contact processing (numba): one kernel per idea, beside its numpy reference.

Each idea, its reference (the specification) -> its kernel:

* contact extraction and packing: ``HandSimulation.contacts_reference`` then
  ``cloud_layout.contact_rows`` -> :func:`contact_rows`;
* contacts -> per-finger normals: ``NormalExtractor.from_contacts_reference`` ->
  :func:`finger_normals`;
* per-finger force sums: ``normals.finger_sums`` -> :func:`finger_sums`;
* contacts-cloud check: ``input_checks.check_contacts`` -> :func:`cloud_fast_ok`;
* normals cloud, check and unpack: ``input_checks.check_normals`` and
  ``cloud_layout.unpack_normals`` -> :func:`normals_cloud`.

Compositions of those kernels save the Python calls between them on the hot paths:
:func:`normals_from_rows` (the surface_normals node: check, normals, packed normals cloud,
friction sums), :func:`normals_and_sums` (``NormalExtractor.from_rows``: normals and sums
of one contacts cloud) and :func:`normals_from_contacts` (``NormalExtractor.
from_simulation``, the in-process runner: extraction, normals and sums).

Tolerance: every value is **bit-identical** to the reference's (``tests/unit/
test_loop_kernel.py`` and ``test_contact_kernels.py`` compare bytes, on real and randomized
MuJoCo contact states and on random clouds), and a cloud check gives the reference's
verdict (its "no" only hands the cloud to the reference, for the field and the reason).
The values are equal because every value is copied, multiplied by exactly +-1.0 where the
reference does, or made by the same IEEE operations in the same order (numba without
fastmath neither reassociates nor contracts to FMA; ``np.bincount`` sums in input order).
``mj_contactForce`` with an elliptic cone is a copy of ``efc_force[efc_address:
efc_address + dim]`` into a zeroed 6-vector (MuJoCo's engine_support.c), zeros when the
contact has no constraint rows (``efc_address < 0``); the pyramidal cone needs MuJoCo's
pyramid decoding, so its callers take the reference path.

A cloud's columns are ``cloud_layout``'s named constants (compile-time constants here).
Where a reference raises (a finger whose normals sum to the zero vector) or reports a field
and a reason (a bad cloud), the kernel returns a status and changes nothing, and the caller
runs the reference. Loaded through ``ipc_core.jit.load_kernel`` (None without numba or with
``IPC_CORE_NO_JIT``): without it the references run, with the same results.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from ..io.cloud_layout import (
    CONTACT_FINGER,
    CONTACT_FORCE_NORMAL,
    CONTACT_FORCE_T1,
    CONTACT_FORCE_T2,
    CONTACT_NORMAL,
    CONTACT_POINT,
    CONTACT_WIDTH,
    NORMAL_NORMAL,
    NORMAL_POINT,
    NORMAL_VALID,
    NORMAL_WIDTH,
)
from .normals import SUM_ABS_NORMAL, SUM_COUNT, SUM_NORMAL, SUM_ROWS, SUM_TANGENTIAL

_JIT = {"cache": True, "nogil": True, "error_model": "numpy", "boundscheck": False}

# normals_from_rows status codes
FUSED_OK, FUSED_BAD_CLOUD, FUSED_DEGENERATE = 0, 1, 2


# -- contact extraction ---------------------------------------------------------------------
@numba.njit(**_JIT)
def contact_rows(geom, pos, frame, efc_address, dim, efc_force, obj, hand, finger_of):
    """Object-hand contacts of MuJoCo's contact arrays as (K, CONTACT_WIDTH) cloud rows.

    Args:
        geom (ncon, 2) int, pos (ncon, 3), frame (ncon, 9), efc_address (ncon,) int,
        dim (ncon,) int: the fields of ``MjData.contact``.
        efc_force: ``MjData.efc_force``.
        obj: the object's geom id.
        hand (ngeom,) bool: geoms of the hand.
        finger_of (ngeom,) int64: finger index of a geom, -1 if not a fingertip.

    Returns:
        the rows ``cloud_layout.contact_rows(HandSimulation.contacts_reference())`` makes,
        in contact order; normals out of the object.
    """
    ncon = geom.shape[0]
    k = 0
    flipped = False
    for i in range(ncon):
        g1 = geom[i, 0]
        g2 = geom[i, 1]
        if g1 == obj and hand[g2]:
            k += 1
        elif g2 == obj and hand[g1]:
            k += 1
            flipped = True
    rows = np.empty((k, CONTACT_WIDTH))
    row = 0
    for i in range(ncon):
        g1 = geom[i, 0]
        g2 = geom[i, 1]
        # MuJoCo's normal points geom1 -> geom2: out of the object when it is geom1
        if g1 == obj and hand[g2]:
            s = 1.0
            tip = g2
        elif g2 == obj and hand[g1]:
            s = -1.0
            tip = g1
        else:
            continue
        for j in range(3):
            rows[row, CONTACT_POINT + j] = pos[i, j]
        # as the reference: the signs multiply only when one of them is -1
        for j in range(3):
            rows[row, CONTACT_NORMAL + j] = frame[i, j] * s if flipped else frame[i, j]
        # mj_contactForce, elliptic cone: efc_force[adr:adr + dim] into zeros(6)
        adr = efc_address[i]
        d = dim[i]
        c0 = 0.0
        c1 = 0.0
        c2 = 0.0
        if adr >= 0:
            if d > 0:
                c0 = efc_force[adr]
            if d > 1:
                c1 = efc_force[adr + 1]
            if d > 2:
                c2 = efc_force[adr + 2]
        rows[row, CONTACT_FORCE_NORMAL] = c0
        rows[row, CONTACT_FORCE_T1] = c1 * s if flipped else c1
        rows[row, CONTACT_FORCE_T2] = c2 * s if flipped else c2
        rows[row, CONTACT_FINGER] = float(finger_of[tip])
        row += 1
    return rows


# -- contacts -> per-finger normals ---------------------------------------------------------
@numba.njit(**_JIT)
def finger_normals(finger, force_normal, normals, points, stamp, hold_time, nrm_state,
                   pts_state, seen):
    """``NormalExtractor.from_contacts_reference`` without noise, on the extractor's state.

    Force-weighted mean normal (normalized) and point per finger in [0, n), the sums in
    contact order with weight max(f, 1e-9) (nan stays nan); a finger whose weight sum is
    > 0 gets its row of ``nrm_state``/``pts_state`` replaced and ``seen`` set to ``stamp``.
    ``finger`` is int64 (a Contacts record) or float64 (a cloud's finger column, integer
    values: ``int`` truncates as the reference's ``astype(np.int64)`` does).

    Returns:
        ok, then copies of points and normals (n, 3), and valid (n,) = stamp - seen <=
        hold_time; ok is False (nothing changed, the arrays are meaningless) when a
        finger's normal sum is the zero vector, where the reference raises.
    """
    n = seen.shape[0]
    acc = np.zeros((n, 7))
    for c in range(finger.shape[0]):
        f = int(finger[c])
        if 0 <= f < n:
            fn = force_normal[c]
            w = 1e-9 if 1e-9 > fn else fn  # np.maximum(fn, 1e-9), nan-propagating
            acc[f, 0] += w
            for j in range(3):
                acc[f, 1 + j] += w * normals[c, j]
                acc[f, 4 + j] += w * points[c, j]
    norms = np.empty(n)
    for f in range(n):
        if acc[f, 0] > 0:
            nx, ny, nz = acc[f, 1], acc[f, 2], acc[f, 3]
            norms[f] = np.sqrt(nx * nx + ny * ny + nz * nz)
            if norms[f] == 0.0:
                return False, pts_state, nrm_state, seen > 0.0
    for f in range(n):
        ws = acc[f, 0]
        if ws > 0:
            for j in range(3):
                nrm_state[f, j] = acc[f, 1 + j] / norms[f]
                pts_state[f, j] = acc[f, 4 + j] / ws
            seen[f] = stamp
    valid = np.empty(n, dtype=np.bool_)
    for f in range(n):
        valid[f] = (stamp - seen[f]) <= hold_time
    return True, pts_state.copy(), nrm_state.copy(), valid


# -- per-finger force sums ------------------------------------------------------------------
@numba.njit(**_JIT)
def finger_sums(rows, out):
    """``normals.finger_sums`` of a contacts cloud into ``out`` (SUM_ROWS, n): per finger in
    [0, n), in contact order from 0.0, the sum of f_n, the contact count, the sum of |f_n|
    and the sum of hypot(f_t1, f_t2); other finger indices are skipped."""
    n = out.shape[1]
    for r in range(SUM_ROWS):
        for f in range(n):
            out[r, f] = 0.0
    for c in range(rows.shape[0]):
        f = int(rows[c, CONTACT_FINGER])
        if 0 <= f < n:
            fn = rows[c, CONTACT_FORCE_NORMAL]
            out[SUM_NORMAL, f] += fn
            out[SUM_COUNT, f] += 1.0
            out[SUM_ABS_NORMAL, f] += abs(fn)
            out[SUM_TANGENTIAL, f] += math.hypot(rows[c, CONTACT_FORCE_T1],
                                                 rows[c, CONTACT_FORCE_T2])


@numba.njit(**_JIT)
def finger_force_sums(rows: NDArray[np.float64], n_fingers: int
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(sum of |f_n|, sum of |f_t|) per finger: the sums ``safety.friction_margin`` makes,
    rows SUM_ABS_NORMAL and SUM_TANGENTIAL of :func:`finger_sums`."""
    sums = np.empty((SUM_ROWS, n_fingers))
    finger_sums(rows, sums)
    return sums[SUM_ABS_NORMAL].copy(), sums[SUM_TANGENTIAL].copy()


# -- cloud checks ---------------------------------------------------------------------------
@numba.njit(**_JIT)
def cloud_fast_ok(rows: NDArray[np.float64], n_fingers: int, coordinate: float,
                  unit_tol: float, force: float) -> bool:
    """A contacts cloud (K, CONTACT_WIDTH) is finite and passes ``check_contacts``' fast
    path: |coordinates| <= coordinate, ||n|^2 - 1| <= unit_tol, 0 <= f_n, |f_n|, |f_t| <=
    force, finger an integer in [-1, n_fingers). False only says "take the reference"."""
    for k in range(rows.shape[0]):
        for j in range(CONTACT_WIDTH):
            if not math.isfinite(rows[k, j]):
                return False
        for j in range(3):
            if not abs(rows[k, CONTACT_POINT + j]) <= coordinate:
                return False
        nn = 0.0
        for j in range(3):
            nn += rows[k, CONTACT_NORMAL + j] * rows[k, CONTACT_NORMAL + j]
        if not abs(nn - 1.0) <= unit_tol:
            return False
        fn = rows[k, CONTACT_FORCE_NORMAL]
        if not (fn >= 0.0 and fn <= force and abs(rows[k, CONTACT_FORCE_T1]) <= force
                and abs(rows[k, CONTACT_FORCE_T2]) <= force):
            return False
        fg = rows[k, CONTACT_FINGER]
        if not (fg >= -1.0 and fg < n_fingers and fg == math.floor(fg)):
            return False
    return True


@numba.njit(**_JIT)
def normals_cloud(rows: NDArray[np.float64], coordinate: float, unit_tol: float
                  ) -> tuple[bool, NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """A ``/surface_normals`` cloud (N, NORMAL_WIDTH) as the controller takes it:
    ``cloud_layout.unpack_normals`` (copies of the points and normals, valid = the flag
    > 0.5) when the cloud passes ``input_checks.check_normals``' fast path (finite,
    |coordinates| <= coordinate, ||n|^2 - 1| <= unit_tol for the valid fingers).

    Returns (ok, points, normals, valid); when ok is False the caller runs the reference
    functions, for the field and the reason."""
    n = rows.shape[0]
    pts = np.empty((n, 3))
    nrm = np.empty((n, 3))
    valid = np.empty(n, dtype=np.bool_)
    for i in range(n):
        for j in range(NORMAL_WIDTH):
            if not math.isfinite(rows[i, j]):
                return False, pts, nrm, valid
        for j in range(3):
            if not abs(rows[i, NORMAL_POINT + j]) <= coordinate:
                return False, pts, nrm, valid
            pts[i, j] = rows[i, NORMAL_POINT + j]
            nrm[i, j] = rows[i, NORMAL_NORMAL + j]
        valid[i] = rows[i, NORMAL_VALID] > 0.5
        if valid[i]:
            nn = 0.0
            for j in range(3):
                nn += nrm[i, j] * nrm[i, j]
            if not abs(nn - 1.0) <= unit_tol:
                return False, pts, nrm, valid
    return True, pts, nrm, valid


# -- compositions ---------------------------------------------------------------------------
@numba.njit(**_JIT)
def _cloud_normals(rows, stamp, hold_time, nrm_state, pts_state, seen):
    """:func:`finger_normals` on a cloud's columns (views, no copy)."""
    return finger_normals(rows[:, CONTACT_FINGER], rows[:, CONTACT_FORCE_NORMAL],
                          rows[:, CONTACT_NORMAL:CONTACT_NORMAL + 3],
                          rows[:, CONTACT_POINT:CONTACT_POINT + 3], stamp, hold_time,
                          nrm_state, pts_state, seen)


@numba.njit(**_JIT)
def normals_and_sums(rows, stamp, hold_time, nrm_state, pts_state, seen, sums):
    """:func:`finger_normals` and :func:`finger_sums` (into ``sums``) of one contacts cloud
    (``NormalExtractor.from_rows``). Returns finger_normals' result; ``sums`` is written
    only when it is ok. Not ok, nothing changed, when ``sums`` is not (SUM_ROWS, n)."""
    if sums.shape[0] != SUM_ROWS or sums.shape[1] != seen.shape[0]:
        return False, pts_state, nrm_state, seen > 0.0
    res = _cloud_normals(rows, stamp, hold_time, nrm_state, pts_state, seen)
    if res[0]:
        finger_sums(rows, sums)
    return res


@numba.njit(**_JIT)
def normals_from_contacts(geom, pos, frame, efc_address, dim, efc_force, obj, hand, finger_of,
                          stamp, hold_time, nrm_state, pts_state, seen, sums):
    """:func:`contact_rows` then :func:`normals_and_sums` (``NormalExtractor.
    from_simulation``: MuJoCo's contact arrays to the normals and sums in one call)."""
    rows = contact_rows(geom, pos, frame, efc_address, dim, efc_force, obj, hand, finger_of)
    return normals_and_sums(rows, stamp, hold_time, nrm_state, pts_state, seen, sums)


@numba.njit(**_JIT)
def normals_from_rows(rows: NDArray[np.float64], n_fingers: int, coordinate: float,
                      unit_tol: float, force: float, stamp: float, hold_time: float,
                      nrm_state: NDArray[np.float64], pts_state: NDArray[np.float64],
                      seen: NDArray[np.float64], out: NDArray[np.float64],
                      sum_n: NDArray[np.float64], sum_t: NDArray[np.float64],
                      mu: float) -> tuple[int, float]:
    """One contacts cloud, start to end, as the surface_normals node handles it:
    :func:`cloud_fast_ok`, :func:`finger_normals` on its columns, the normals cloud packed
    into ``out`` (N, NORMAL_WIDTH) as ``cloud_layout.pack_normals`` packs it, and the
    friction sums of :func:`finger_force_sums` into ``sum_n``/``sum_t``.

    Returns (status, the largest |f_t| / (mu f_n) of a finger in contact, 0 if none: the
    ``ratio`` of ``safety.margin_from_sums``). status is FUSED_OK; FUSED_BAD_CLOUD when the
    cloud fails the check, FUSED_DEGENERATE when a finger's normals sum to zero (where the
    reference raises): then nothing was changed and the caller takes the reference path,
    for the field and the reason.
    """
    if not cloud_fast_ok(rows, n_fingers, coordinate, unit_tol, force):
        return FUSED_BAD_CLOUD, 0.0
    ok, pts, nrm, valid = _cloud_normals(rows, stamp, hold_time, nrm_state, pts_state, seen)
    if not ok:
        return FUSED_DEGENERATE, 0.0
    for f in range(n_fingers):
        for j in range(3):
            out[f, NORMAL_POINT + j] = pts[f, j]
            out[f, NORMAL_NORMAL + j] = nrm[f, j]
        out[f, NORMAL_VALID] = 1.0 if valid[f] else 0.0
    sums = np.empty((SUM_ROWS, n_fingers))
    finger_sums(rows, sums)
    rmax = 0.0
    for f in range(n_fingers):
        sn = sums[SUM_ABS_NORMAL, f]
        st = sums[SUM_TANGENTIAL, f]
        sum_n[f] = sn
        sum_t[f] = st
        if sn > 0.0:
            r = st / (mu * sn)
            if r > rmax:
                rmax = r
    return FUSED_OK, rmax


def _writable_and_read_only(a: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    return a, np.frombuffer(a.tobytes(), dtype="<f8").reshape(a.shape)


def warm_up() -> None:
    """Load (or compile) the node-side kernels, for writable arrays and for the read-only
    views of a message's bytes that the nodes pass (numba compiles each typing separately:
    a miss compiles for ~1 s inside the node's first lockstep cycle)."""
    rows = np.zeros((1, CONTACT_WIDTH))
    rows[0, CONTACT_NORMAL + 2] = 1.0
    for arr in _writable_and_read_only(rows):
        cloud_fast_ok(arr, 4, 1.0, 1e-6, 1.0)
        finger_force_sums(arr, 4)
        normals_from_rows(arr, 4, 1.0, 1e-6, 1.0, 0.0, 0.05, np.zeros((4, 3)),
                          np.zeros((4, 3)), np.full(4, -np.inf), np.empty((4, NORMAL_WIDTH)),
                          np.empty(4), np.empty(4), 1.0)
    cloud = np.zeros((4, NORMAL_WIDTH))
    cloud[:, NORMAL_NORMAL + 2] = 1.0
    for c in _writable_and_read_only(cloud):
        normals_cloud(c, 1.0, 1e-6)
