"""Compiled recording row of :meth:`ipc_core.loop.runner.InProcessRunner.run` (numba).

The reference is the run's Python row (the ``tolist`` concatenation in ``runner.run``, in
the order of ``runner.RECORDED``, then internal, tau, q); :func:`record_row` is its kernel.
It copies the same values and computes the frame quaternion with the same
``mju_mat2Quat`` of the loaded MuJoCo library (made resolvable for compiled code by
:mod:`ipc_core.control.tick_kernel`) and :func:`ipc_core.model.rotations.mat_to_quat`'s sign
rule: the row is **bit-identical** to the reference
(``tests/unit/test_runner_fast_path.py``). The widths it checks are ``runner.RECORDED``'s.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import types

from ..control.tick_kernel import HAVE_TICK_FULL
from .runner import RECORDED

if not HAVE_TICK_FULL:  # the runner then records on its Python path
    raise ImportError("MuJoCo's shared library is not resolvable for compiled code")

# void mju_mat2Quat(mjtNum quat[4], const mjtNum mat[9])
_mju_mat2Quat = types.ExternalFunction("mju_mat2Quat",
                                       types.void(types.voidptr, types.voidptr))

_JIT = {"cache": True, "nogil": True, "error_model": "numpy", "boundscheck": False}

# RECORDED's widths, compile-time constants of the kernel
_POSE = RECORDED["object_pos"] + RECORDED["object_quat"]  # qpos[obj:obj + _POSE]
_FRAME_POS = RECORDED["frame_pos"]
_FRAME_QUAT = RECORDED["frame_quat"]
_DESIRED_POS = RECORDED["desired_pos"]
_DESIRED_QUAT = RECORDED["desired_quat"]
_FORCE = RECORDED["force"]
_TORQUE = RECORDED["torque"]
_QUAT_ERROR = RECORDED["quat_error"]
_WRENCH = RECORDED["external_wrench"]
_WIDTH = sum(RECORDED.values())  # then internal (n), tau (nj), q (nj)
if _FRAME_QUAT != 4 or any(RECORDED[k] != 1 for k in (
        "t", "potential", "kinetic", "object_gravity", "compensation", "saturated")):
    raise ImportError("runner.RECORDED is not the layout record_row writes")


@numba.njit(**_JIT)
def _put(row, k, values):
    """values into row[k:k + len(values)]; returns the next column."""
    for i in range(values.shape[0]):
        row[k + i] = values[i]
    return k + values.shape[0]


@numba.njit(**_JIT)
def record_row(row, t, qpos, obj, nj, frame_pos, frame_rot, pos_des, desired_quat, force,
               torque, quat_error, potential, kinetic, wrench, gravity, compensation,
               saturated, internal, tau):
    """One recorded step into ``row``, in the reference row's order: t, object pose
    qpos[obj:obj + 7], frame position and quaternion (w >= 0, from ``frame_rot`` (3, 3)),
    desired position and quaternion, force, torque, quaternion error, potential, kinetic
    energy, wrench, object gravity, compensation, saturated, internal (n), tau (nj),
    q = qpos[:nj]. Returns the number of values written, or -1 (nothing written) when a
    shape does not fit RECORDED's widths or the row does not take them all exactly."""
    if not (frame_pos.shape[0] == _FRAME_POS and frame_rot.shape[0] == 3
            and frame_rot.shape[1] == 3 and pos_des.shape[0] == _DESIRED_POS
            and desired_quat.shape[0] == _DESIRED_QUAT and force.shape[0] == _FORCE
            and torque.shape[0] == _TORQUE and quat_error.shape[0] == _QUAT_ERROR
            and wrench.shape[0] == _WRENCH and tau.shape[0] == nj and obj >= 0
            and qpos.shape[0] >= obj + _POSE and qpos.shape[0] >= nj
            and row.shape[0] == _WIDTH + internal.shape[0] + 2 * nj):
        return -1
    row[0] = t
    k = _put(row, 1, qpos[obj:obj + _POSE])
    k = _put(row, k, frame_pos)
    mat = np.empty(9)
    for i in range(3):
        for j in range(3):
            mat[3 * i + j] = frame_rot[i, j]
    quat = np.empty(4)
    _mju_mat2Quat(quat.ctypes, mat.ctypes)
    if not quat[0] >= 0.0:  # mat_to_quat: quat if quat[0] >= 0.0 else -quat
        for i in range(4):
            quat[i] = -quat[i]
    k = _put(row, k, quat)
    k = _put(row, k, pos_des)
    k = _put(row, k, desired_quat)
    k = _put(row, k, force)
    k = _put(row, k, torque)
    k = _put(row, k, quat_error)
    row[k] = potential
    row[k + 1] = kinetic
    k = _put(row, k + 2, wrench)
    row[k] = gravity
    row[k + 1] = compensation
    row[k + 2] = saturated
    k = _put(row, k + 3, internal)
    k = _put(row, k, tau)
    return _put(row, k, qpos[:nj])
