"""Compiled per-step contact processing (numba): contact extraction and finger normals.

The reference implementations are the Python paths of
:meth:`ipc_core.sim.simulation.HandSimulation.contacts` (one ``mj_contactForce`` per contact) and
:meth:`ipc_core.sim.normals.NormalExtractor.from_contacts` (per-finger float sums). Both are
chains of ~1 us Python-level calls per contact; the kernels below do the same arithmetic on
the MuJoCo arrays in one call and return **bit-identical** values (the unit tests compare
them with ``==``, on real contact states):

* every value is either copied, multiplied by exactly +-1.0 (as the reference does), or
  produced by the same IEEE operations in the same order (numba without fastmath neither
  reassociates nor contracts to FMA);
* ``mj_contactForce`` with an elliptic cone is a copy of ``efc_force[efc_address:
  efc_address + dim]`` into a zeroed 6-vector (MuJoCo's engine_support.c), zeros when the
  contact has no constraint rows (``efc_address < 0``). The pyramidal cone needs MuJoCo's
  pyramid decoding; callers keep the reference path for it.

Import this module only where numba is wanted: it imports numba at module level, and the
callers fall back to their reference paths when that import fails (or when
``IPC_CORE_NO_JIT=1``).
"""

from __future__ import annotations

import numba
import numpy as np

_JIT = {"cache": True, "nogil": True, "error_model": "numpy", "boundscheck": False}


@numba.njit(**_JIT)
def contacts_elliptic(geom, pos, frame, efc_address, dim, efc_force, obj, hand, finger_of):
    """Object-hand contacts of MuJoCo's contact arrays (the first ncon rows given).

    Args:
        geom (ncon, 2) int, pos (ncon, 3), frame (ncon, 9), efc_address (ncon,) int,
        dim (ncon,) int: the fields of ``MjData.contact``.
        efc_force: ``MjData.efc_force``.
        obj: the object's geom id.
        hand (ngeom,) bool: geoms of the hand.
        finger_of (ngeom,) int64: finger index of a geom, -1 if not a fingertip.

    Returns:
        points (K, 3), normals (K, 3) out of the object, force_normal (K,), force_t1 (K,),
        force_t2 (K,), finger (K,) int64; in contact order, as HandSimulation.contacts.
    """
    ncon = geom.shape[0]
    sel = np.empty(ncon, dtype=np.int64)
    sign = np.empty(ncon)
    k = 0
    flipped = False
    for i in range(ncon):
        g1 = geom[i, 0]
        g2 = geom[i, 1]
        # MuJoCo's normal points geom1 -> geom2: out of the object when it is geom1
        if g1 == obj and hand[g2]:
            sel[k] = i
            sign[k] = 1.0
            k += 1
        elif g2 == obj and hand[g1]:
            sel[k] = i
            sign[k] = -1.0
            k += 1
            flipped = True
    points = np.empty((k, 3))
    normals = np.empty((k, 3))
    f_n = np.empty(k)
    f_t1 = np.empty(k)
    f_t2 = np.empty(k)
    finger = np.empty(k, dtype=np.int64)
    for row in range(k):
        i = sel[row]
        s = sign[row]
        for j in range(3):
            points[row, j] = pos[i, j]
        # the reference multiplies by the signs only when one of them is -1 (x * 1.0 == x)
        if flipped:
            for j in range(3):
                normals[row, j] = frame[i, j] * s
        else:
            for j in range(3):
                normals[row, j] = frame[i, j]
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
        f_n[row] = c0
        if flipped:
            f_t1[row] = c1 * s
            f_t2[row] = c2 * s
        else:
            f_t1[row] = c1
            f_t2[row] = c2
        g = geom[i, 1] if s == 1.0 else geom[i, 0]
        finger[row] = finger_of[g]
    return points, normals, f_n, f_t1, f_t2, finger


@numba.njit(**_JIT)
def contact_rows_elliptic(geom, pos, frame, efc_address, dim, efc_force, obj, hand,
                          finger_of):
    """:func:`contacts_elliptic` packed as ``cloud_layout.pack_contacts`` packs it: (K, 10)
    rows of points, normals, force_normal, force_t1, force_t2, finger (as float64)."""
    points, normals, f_n, f_t1, f_t2, finger = contacts_elliptic(
        geom, pos, frame, efc_address, dim, efc_force, obj, hand, finger_of)
    k = f_n.shape[0]
    rows = np.empty((k, 10))
    for i in range(k):
        for j in range(3):
            rows[i, j] = points[i, j]
            rows[i, 3 + j] = normals[i, j]
        rows[i, 6] = f_n[i]
        rows[i, 7] = f_t1[i]
        rows[i, 8] = f_t2[i]
        rows[i, 9] = float(finger[i])
    return rows


@numba.njit(**_JIT)
def finger_normals(finger, force_normal, normals, points, stamp, hold_time, nrm_state,
                   pts_state, seen):
    """NormalExtractor.from_contacts without noise: updates the extractor's state arrays.

    Force-weighted mean normal (normalized) and point per finger in [0, n), the sums in
    contact order with weight max(f, 1e-9) (Python's max: nan stays nan); a finger whose
    weight sum is > 0 gets its row of ``nrm_state``/``pts_state`` replaced and ``seen`` set
    to ``stamp``.

    Returns:
        ok, then copies of points and normals (n, 3), and valid (n,) = stamp - seen <=
        hold_time; ok is False (and nothing is changed, the arrays are meaningless) when a
        finger's normal sum is the zero vector, where the reference raises.
    """
    n = seen.shape[0]
    acc = np.zeros((n, 7))
    for c in range(finger.shape[0]):
        f = finger[c]
        if 0 <= f < n:
            fn = force_normal[c]
            w = 1e-9 if 1e-9 > fn else fn  # max(fn, 1e-9): keeps fn unless 1e-9 > fn
            acc[f, 0] += w
            acc[f, 1] += w * normals[c, 0]
            acc[f, 2] += w * normals[c, 1]
            acc[f, 3] += w * normals[c, 2]
            acc[f, 4] += w * points[c, 0]
            acc[f, 5] += w * points[c, 1]
            acc[f, 6] += w * points[c, 2]
    norms = np.empty(n)
    for f in range(n):
        if acc[f, 0] > 0:
            nx, ny, nz = acc[f, 1], acc[f, 2], acc[f, 3]
            norms[f] = np.sqrt(nx * nx + ny * ny + nz * nz)
            if norms[f] == 0.0:
                # the reference raises ZeroDivisionError: let it, with the state untouched
                return False, pts_state, nrm_state, seen > 0.0
    for f in range(n):
        ws = acc[f, 0]
        if ws > 0:
            nx, ny, nz = acc[f, 1], acc[f, 2], acc[f, 3]
            norm = norms[f]
            nrm_state[f, 0] = nx / norm
            nrm_state[f, 1] = ny / norm
            nrm_state[f, 2] = nz / norm
            pts_state[f, 0] = acc[f, 4] / ws
            pts_state[f, 1] = acc[f, 5] / ws
            pts_state[f, 2] = acc[f, 6] / ws
            seen[f] = stamp
    valid = np.empty(n, dtype=np.bool_)
    for f in range(n):
        valid[f] = (stamp - seen[f]) <= hold_time
    return True, pts_state.copy(), nrm_state.copy(), valid


@numba.njit(**_JIT)
def finger_totals(finger, force_normal, out):
    """Per finger f in [0, n): the sum of its contacts' normal forces (in contact order,
    from 0.0) into out[f] and its contact count into out[n + f]; n = out.shape[0] // 2."""
    n = out.shape[0] // 2
    for f in range(2 * n):
        out[f] = 0.0
    for c in range(finger.shape[0]):
        f = finger[c]
        if 0 <= f < n:
            out[f] += force_normal[c]
            out[n + f] += 1.0


@numba.njit(**_JIT)
def contacts_to_normals(geom, pos, frame, efc_address, dim, efc_force, obj, hand, finger_of,
                        stamp, hold_time, nrm_state, pts_state, seen, totals):
    """What the in-process runner does with each step's contacts, in one call:
    contacts_elliptic, then finger_totals into ``totals`` and finger_normals (the same
    functions, so the same values as HandSimulation.contacts + NormalExtractor.from_contacts
    + the runner's per-finger sums). Returns finger_normals' result."""
    points, normals, f_n, _, _, finger = contacts_elliptic(
        geom, pos, frame, efc_address, dim, efc_force, obj, hand, finger_of)
    finger_totals(finger, f_n, totals)
    return finger_normals(finger, f_n, normals, points, stamp, hold_time, nrm_state,
                          pts_state, seen)
