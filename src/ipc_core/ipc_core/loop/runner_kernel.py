"""Compiled recording row of :meth:`ipc_core.loop.runner.InProcessRunner.run` (numba).

The run records ~80 numbers per step from a dozen arrays; in Python that is a dozen
``tolist`` calls, list concatenations and MuJoCo's ``mju_mat2Quat`` through the bindings
(~15 us a step). :func:`record_row` copies the same values into the row, and computes the
frame quaternion with the same ``mju_mat2Quat`` of the loaded MuJoCo library (made
resolvable for compiled code by :mod:`ipc_core.control.tick_kernel`), with
:func:`ipc_core.model.rotations.mat_to_quat`'s sign rule: the row is bit-identical to the Python
one (tested), which the runner keeps as its fallback.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import types

from ..control.tick_kernel import HAVE_TICK_FULL

if not HAVE_TICK_FULL:  # the runner then records on its Python path
    raise ImportError("MuJoCo's shared library is not resolvable for compiled code")

# void mju_mat2Quat(mjtNum quat[4], const mjtNum mat[9])
_mju_mat2Quat = types.ExternalFunction("mju_mat2Quat",
                                       types.void(types.voidptr, types.voidptr))

_JIT = {"cache": True, "nogil": True, "error_model": "numpy", "boundscheck": False}


@numba.njit(**_JIT)
def record_row(row, t, qpos, obj, nj, frame_pos, frame_rot, pos_des, desired_quat, force,
               torque, quat_error, potential, kinetic, wrench, gravity, compensation,
               saturated, internal, tau):
    """One recorded step into ``row`` (the layout of runner.RECORDED, then internal, tau,
    q): t, object pose qpos[obj:obj + 7], frame position and quaternion (w >= 0, from
    ``frame_rot`` (3, 3)), desired position and quaternion, force, torque, quaternion
    error, potential, kinetic energy, wrench (6), object gravity, compensation, saturated,
    internal (n), tau (nj), q = qpos[:nj]. Returns the number of values written, or -1
    (nothing written) when a shape does not fit (the row must take them all exactly)."""
    if not (frame_pos.shape[0] == 3 and frame_rot.shape[0] == 3 and frame_rot.shape[1] == 3
            and pos_des.shape[0] == 3 and desired_quat.shape[0] == 4
            and force.shape[0] == 3 and torque.shape[0] == 3 and quat_error.shape[0] == 3
            and wrench.shape[0] == 6 and tau.shape[0] == nj and qpos.shape[0] >= obj + 7
            and qpos.shape[0] >= nj and obj >= 0
            and row.shape[0] == 42 + internal.shape[0] + 2 * nj):
        return -1
    k = 0
    row[k] = t
    k += 1
    for i in range(7):
        row[k + i] = qpos[obj + i]
    k += 7
    for i in range(3):
        row[k + i] = frame_pos[i]
    k += 3
    mat = np.empty(9)
    for i in range(3):
        for j in range(3):
            mat[3 * i + j] = frame_rot[i, j]
    quat = np.empty(4)
    _mju_mat2Quat(quat.ctypes, mat.ctypes)
    negate = not quat[0] >= 0.0  # mat_to_quat: quat if quat[0] >= 0.0 else -quat
    for i in range(4):
        row[k + i] = -quat[i] if negate else quat[i]
    k += 4
    for i in range(3):
        row[k + i] = pos_des[i]
    k += 3
    for i in range(4):
        row[k + i] = desired_quat[i]
    k += 4
    for i in range(3):
        row[k + i] = force[i]
        row[k + 3 + i] = torque[i]
        row[k + 6 + i] = quat_error[i]
    k += 9
    row[k] = potential
    row[k + 1] = kinetic
    k += 2
    for i in range(6):
        row[k + i] = wrench[i]
    k += 6
    row[k] = gravity
    row[k + 1] = compensation
    row[k + 2] = saturated
    k += 3
    for i in range(internal.shape[0]):
        row[k + i] = internal[i]
    k += internal.shape[0]
    for i in range(nj):
        row[k + i] = tau[i]
    k += nj
    for i in range(nj):
        row[k + i] = qpos[i]
    return k + nj
