"""The whole compiled control tick in one call: MuJoCo's C API called from numba.

:meth:`ipc_core.controller.IpcController.compute` on the compiled path is a chain of ~15
Python-level calls (the hand model's ``mj_kinematics`` ... ``mj_jac`` through the Python
bindings, the two kernels of :mod:`ipc_core.tick_kernel`, ``mj_solveM``), each ~0.5-2 us of
call overhead around microseconds of arithmetic. :func:`tick_full` makes the same calls, in
the same order, on the same memory, from one compiled function: the MuJoCo routines are the
ones of the library the ``mujoco`` package itself loaded (its ``libmujoco``, made visible to
numba's linker by :func:`llvmlite.binding.load_library_permanently`), declared with their C
signatures from ``mujoco.h``. The results are therefore bit-identical to the Python-level
sequence (``HandModel.update`` then the two kernels), which the unit tests check with ``==``.

Importing this module raises ImportError when numba or the MuJoCo library cannot be found;
the controller then keeps the two-kernel path.
"""

from __future__ import annotations

import glob
import os

import llvmlite.binding as llvm
import mujoco
import numba
from numba import types

from .tick_kernel import tick_post, tick_pre


def _library_path() -> str:
    """The MuJoCo shared library inside the installed ``mujoco`` package."""
    here = os.path.dirname(mujoco.__file__)
    names = sorted(glob.glob(os.path.join(here, "libmujoco.so*"))
                   + glob.glob(os.path.join(here, "libmujoco*.dylib"))
                   + glob.glob(os.path.join(here, "mujoco.dll")))
    if not names:
        raise ImportError(f"no MuJoCo shared library in {here}")
    return names[0]


# The already loaded library (dlopen of the same file returns the same handle): its symbols
# become resolvable by name for numba-compiled code, also for code loaded from numba's cache.
llvm.load_library_permanently(_library_path())

_vp, _i = types.voidptr, types.intc
_mj_kinematics = types.ExternalFunction("mj_kinematics", types.void(_vp, _vp))
_mj_comPos = types.ExternalFunction("mj_comPos", types.void(_vp, _vp))
_mj_crb = types.ExternalFunction("mj_crb", types.void(_vp, _vp))
_mj_factorM = types.ExternalFunction("mj_factorM", types.void(_vp, _vp))
# void mj_rne(const mjModel*, mjData*, int flg_acc, mjtNum* result)
_mj_rne = types.ExternalFunction("mj_rne", types.void(_vp, _vp, _i, _vp))
# void mj_jac(const mjModel*, const mjData*, mjtNum* jacp, mjtNum* jacr,
#             const mjtNum point[3], int body)
_mj_jac = types.ExternalFunction("mj_jac", types.void(_vp, _vp, _vp, _vp, _vp, _i))
# void mj_jacSite(const mjModel*, const mjData*, mjtNum* jacp, mjtNum* jacr, int site)
_mj_jacSite = types.ExternalFunction("mj_jacSite", types.void(_vp, _vp, _vp, _vp, _i))
# void mj_solveM(const mjModel*, mjData*, mjtNum* x, const mjtNum* y, int n)
_mj_solveM = types.ExternalFunction("mj_solveM", types.void(_vp, _vp, _vp, _vp, _i))

_JIT = {"cache": True, "nogil": True, "error_model": "numpy", "boundscheck": False}


@numba.njit(**_JIT)
def hand_update(m, d, q, offsets, use_offsets, qpos, qvel, site_xpos, site_idx, site_body,
                tips, jac, jac_rot, gravity):
    """HandModel.update(q, offsets=offsets if use_offsets else None) (rotational=False).

    With offsets: HandModel._update_at_points (mj_jac at the offset points, both row
    blocks); without: HandModel._update (mj_jacSite, no rotational rows).
    """
    n = tips.shape[0]
    for i in range(q.shape[0]):
        qpos[i] = q[i]
    for i in range(qvel.shape[0]):
        qvel[i] = 0.0
    _mj_kinematics(m, d)
    _mj_comPos(m, d)
    _mj_crb(m, d)
    _mj_factorM(m, d)
    _mj_rne(m, d, 0, gravity.ctypes)  # with qvel = 0 the bias is gravity alone
    for i in range(n):
        s = site_idx[i]
        for j in range(3):
            tips[i, j] = site_xpos[s, j]
    nv = jac.shape[1]
    if use_offsets:
        for i in range(n):
            for j in range(3):
                tips[i, j] += offsets[i, j]
        for i in range(n):
            _mj_jac(m, d, jac[3 * i:3 * i + 3].ctypes, jac_rot[3 * i:3 * i + 3].ctypes,
                    tips[i].ctypes, site_body[i])
    else:
        for i in range(n):
            _mj_jacSite(m, d, jac[3 * i:3 * i + 3].ctypes, 0, site_idx[i])
    return nv


# One explicit signature: arguments of any other type (another dtype or layout, read-only,
# not an ndarray) raise TypeError at the call instead of compiling a new specialization;
# the controller then runs the Python-level sequence, which checks them (_plain) itself.
_C1, _C2 = "float64[::1]", "float64[:, ::1]"
_TICK_FULL_SIG = (
    f"int64(int64, int64, {_C1}, {_C1}, {_C1}, boolean, {_C1}, {_C1}, {_C2}, int64[::1], "
    f"int32[::1], {_C2}, {_C2}, {_C2}, {_C1}, {_C1}, {_C2}, {_C2}, {_C2}, boolean, boolean, "
    f"int64[::1], {_C1}, {_C2}, {_C2}, {_C1}, {_C1}, {_C1}, {_C2})")


@numba.njit(_TICK_FULL_SIG, **_JIT)
def tick_full(m, d, q, qd, neg_tip_radius, use_offsets, qpos, qvel, site_xpos, site_idx,
              site_body, tips, jac, jac_rot, gravity, pos_des, rot_des, normals, points,
              use_normals, use_points, ip, fp, rows, minv, z, tau0, out, offsets):
    """IpcController.compute's compiled tick in one call.

    The hand model update (with ``use_offsets``: at the contact points, offsets = normals
    * neg_tip_radius per finger, as compute() forms them), tick_pre, mj_solveM, tick_post.
    ``normals`` / ``points`` are the controller's held normals and contact points, used
    when ``use_normals`` / ``use_points`` (else the fingertips, as _compute_compiled passes
    them).

    Returns 0 (``out`` filled); 1 = tick_pre, 2 = tick_post asked for the Python path (the
    hand model is updated, as after HandModel.update); 3 = an array has an unexpected
    shape (nothing was done).
    """
    n, nv = ip[0], ip[1]
    if not (q.shape[0] == nv and qd.shape[0] == nv and tips.shape[0] == n
            and tips.shape[1] == 3 and jac.shape[0] == 3 * n and jac.shape[1] == nv
            and jac_rot.shape[0] == 3 * n and jac_rot.shape[1] == nv
            and gravity.shape[0] == nv and tau0.shape[0] == nv and pos_des.shape[0] == 3
            and rot_des.shape[0] == 3 and rot_des.shape[1] == 3
            and qpos.shape[0] == nv and qvel.shape[0] == nv and offsets.shape[0] == n
            and neg_tip_radius.shape[0] == n and site_idx.shape[0] == n
            and site_body.shape[0] == n and rows.shape[1] == nv and minv.shape[0] ==
            rows.shape[0] and minv.shape[1] == nv):
        return 3
    if use_normals and not (normals.shape[0] == n and normals.shape[1] == 3):
        return 3
    if use_points and not (points.shape[0] == n and points.shape[1] == 3):
        return 3
    if use_offsets:
        for i in range(n):
            for j in range(3):
                offsets[i, j] = normals[i, j] * neg_tip_radius[i]
    hand_update(m, d, q, offsets, use_offsets, qpos, qvel, site_xpos, site_idx, site_body,
                tips, jac, jac_rot, gravity)
    nrm = normals if use_normals else tips
    pts = points if use_points else tips
    if tick_pre(tips, jac, pos_des, rot_des, nrm, pts, use_normals, ip, fp, rows, z, out):
        return 1
    _mj_solveM(m, d, minv.ctypes, rows.ctypes, rows.shape[0])
    if tick_post(rows, minv, jac, q, qd, gravity, use_normals, ip, fp, z, tau0, out):
        return 2
    return 0
