"""The compiled control tick (numba): :mod:`ipc_core.control.tick_spec` at speed.

The specification of the tick is :func:`ipc_core.control.tick_spec.control_tick`, a numpy
composition of the public building blocks. :func:`tick_full` evaluates the same law in one
compiled call: the hand model (MuJoCo's C API called from numba: the same routines as
:meth:`HandModel.update <ipc_core.model.hand_model.HandModel.update>` on the same memory),
the virtual frame and its Jacobians, the potentials and the commanded wrench, the
connection springs or the IPC-IF projected normal forces (a one-sided Jacobi SVD of the
6 x N grasp matrix here, LAPACK there), ``mj_solveM`` for M^-1, the damping design, the
null-space projection (LU with partial pivoting) and the torques with saturation; also the
commanded fingertip forces and, in the 'friction_cone' internal-force mode, the squeeze
factor of ``internal_forces.friction_cone_scale``.
``tests/unit/test_tick_spec.py`` holds it to the specification within 1e-9 relative on the
torques, on random configurations and gains.

Data are named, not counted:

* :data:`PARAMS`: one record of the tick constants that do not depend on the number of
  fingers (gains, limits, switches, the MuJoCo model and data addresses);
* :data:`FINGER`: one record per finger (spring, rest length, desired normal force, tip
  radius, MuJoCo site and body);
* :data:`JOINT`: one record per joint (its torque limit);
* :data:`COUPLING`: one record per joint coupling of the hand (the joint, the joint it
  follows, the ratio), the null-space subtask's terms: no joint layout is counted here;
* :data:`OUTPUT_FIELDS`: the named fields of the tick's float64 output buffer (frame,
  wrench, scalars, then the internal forces and torques; :func:`output_slices`), of which
  the ControlOutput's arrays are views.

:class:`CompiledTick` packs a :class:`~ipc_core.control.tick_spec.TickParams` into those
records, calls the kernel and wraps the results into a ControlOutput (views, no copies).

Whenever the specification would raise or take a path the kernel does not implement
(undefined frame, a zero connection length, a non-finite grasp matrix, more than 6 fingers,
a frame coordinate without inertia, a negative damping radicand, a singular projection,
inputs of unexpected shapes), the kernel returns a :class:`TickStatus` other than ``OK``
and the controller runs the specification, which then raises or handles the case.

To change the control law: change the specification first (and its building blocks'
tests), then this kernel, until ``test_tick_spec.py`` passes again.
"""

from __future__ import annotations

import enum
import glob
import math
import os

import llvmlite.binding as llvm
import mujoco
import numba
import numpy as np
from numba import types
from numba.np.numpy_support import from_dtype
from numpy.typing import NDArray

from ..model.hand_model import HandModel
from .tick_spec import ControlOutput, TickParams

#: internal_forces.CONE_TOLERANCE, written out here: numba's cache of the kernel is
#: invalidated by changes of this file only (test_tick_spec checks the two agree)
_CONE_TOLERANCE = 1e-9

_JIT = {"cache": True, "nogil": True, "error_model": "numpy", "boundscheck": False}


class TickStatus(enum.IntEnum):
    """What :func:`tick_full` returns: OK, or why the specification has to run instead."""

    OK = 0
    SHAPE_MISMATCH = 1  # an input of unexpected shape: nothing was done
    FRAME_UNDEFINED = 2  # coincident fingertips or parallel pairs
    ZERO_CONNECTION_LENGTH = 3  # a fingertip at the frame origin
    TOO_MANY_FINGERS = 4  # the Jacobi SVD takes N <= 6 columns
    GRASP_NOT_FINITE = 5  # a non-finite grasp matrix or SVD
    ZERO_INERTIA = 6  # a frame coordinate with j M^-1 j^T = 0
    NEGATIVE_RADICAND = 7  # m k < 0 in the damping design
    SINGULAR_PROJECTION = 8  # J_H M^-1 J_H^T singular or the solution not finite
    NOT_RUN = 9  # set by the caller: arrays the kernel cannot take


# the statuses as plain ints for the compiled code
_OK = int(TickStatus.OK)
_SHAPE_MISMATCH = int(TickStatus.SHAPE_MISMATCH)
_FRAME_UNDEFINED = int(TickStatus.FRAME_UNDEFINED)
_ZERO_CONNECTION_LENGTH = int(TickStatus.ZERO_CONNECTION_LENGTH)
_TOO_MANY_FINGERS = int(TickStatus.TOO_MANY_FINGERS)
_GRASP_NOT_FINITE = int(TickStatus.GRASP_NOT_FINITE)
_ZERO_INERTIA = int(TickStatus.ZERO_INERTIA)
_NEGATIVE_RADICAND = int(TickStatus.NEGATIVE_RADICAND)
_SINGULAR_PROJECTION = int(TickStatus.SINGULAR_PROJECTION)

#: the tick constants independent of N (one record)
PARAMS = np.dtype([
    ("mj_model", "i8"), ("mj_data", "i8"),  # MjModel / MjData addresses
    ("pairs", "i8", (4,)),  # a, b, c, d
    ("contact_points", "?"), ("gravity_compensation", "?"),  # (the mode: tick_full's use_normals)
    ("k_trans", "f8", (3, 3)), ("k_rot", "f8", (3, 3)),
    ("k_trans_diagonal", "?"), ("k_rot_diagonal", "?"),
    ("rank_tol", "f8"), ("tip_force_limit", "f8"), ("torque_limit", "f8"),
    ("friction_cone", "?"), ("cone_mu", "f8"), ("max_scale", "f8"),
    ("weight", "f8", (3,)), ("com", "f8", (3,)),
    ("damping_ratio", "f8", (3,)), ("object_mass", "f8"), ("object_inertia", "f8"),
    ("null_stiffness", "f8"), ("null_damping", "f8"), ("coupling", "f8"),
], align=True)

#: the tick constants of one finger (an array of N records)
FINGER = np.dtype([
    ("k_conn", "f8"), ("l_rest", "f8"), ("f_internal", "f8"), ("neg_tip_radius", "f8"),
    ("site", "i4"), ("body", "i4"),
], align=True)

#: the tick constants of one joint (an array of n_joints records)
JOINT = np.dtype([("torque_limit", "f8")], align=True)

#: one coupling ``joint`` = ratio * ``follows`` (joint indices; hand_description.Coupling)
COUPLING = np.dtype([("joint", "i8"), ("follows", "i8"), ("ratio", "f8")], align=True)

#: the tick's output buffer (float64): these fields, then internal (N), tau (4N), tau_sat
#: (4N) and tip_force (3N); ControlOutput's arrays are views of it (and its scalars one read
#: of the consecutive conditioning, potential, saturated, internal_scale, cone_held)
OUTPUT_FIELDS = (("pos", 3), ("rot", 9), ("force", 3), ("torque", 3), ("quat", 4),
                 ("wrench", 6), ("v_obj", 1), ("v_conn", 1), ("conditioning", 1),
                 ("potential", 1), ("saturated", 1), ("internal_scale", 1),
                 ("cone_held", 1))
_OUTPUT_AT = {name: sum(size for _, size in OUTPUT_FIELDS[:k])
              for k, (name, _) in enumerate(OUTPUT_FIELDS)}
# the start of each field (compile-time constants of the kernel)
_O_POS, _O_ROT, _O_FORCE = _OUTPUT_AT["pos"], _OUTPUT_AT["rot"], _OUTPUT_AT["force"]
_O_TORQUE, _O_QUAT, _O_WRENCH = _OUTPUT_AT["torque"], _OUTPUT_AT["quat"], _OUTPUT_AT["wrench"]
_O_V_OBJ, _O_V_CONN = _OUTPUT_AT["v_obj"], _OUTPUT_AT["v_conn"]
_O_CONDITIONING, _O_POTENTIAL = _OUTPUT_AT["conditioning"], _OUTPUT_AT["potential"]
_O_SATURATED = _OUTPUT_AT["saturated"]
_O_SCALE, _O_CONE_HELD = _OUTPUT_AT["internal_scale"], _OUTPUT_AT["cone_held"]
_O_END = sum(size for _, size in OUTPUT_FIELDS)  # internal, tau, tau_sat, tip_force follow


def output_slices(n: int, nv: int) -> dict[str, slice]:
    """Each field of the output buffer of an N-finger, nv-joint hand; 'all' is its length."""
    at = {name: slice(_OUTPUT_AT[name], _OUTPUT_AT[name] + size)
          for name, size in OUTPUT_FIELDS}
    at["internal"] = slice(_O_END, _O_END + n)
    at["tau"] = slice(_O_END + n, _O_END + n + nv)
    at["tau_sat"] = slice(_O_END + n + nv, _O_END + n + 2 * nv)
    at["tip_force"] = slice(_O_END + n + 2 * nv, _O_END + 4 * n + 2 * nv)
    at["all"] = slice(0, _O_END + 4 * n + 2 * nv)
    return at


@numba.njit(**_JIT)
def _mat2quat(m, quat):
    """mju_mat2Quat (MuJoCo's branches, then normalization), w >= 0 like mat_to_quat."""
    if m[0] + m[4] + m[8] > 0.0:
        quat[0] = 0.5 * math.sqrt(1.0 + m[0] + m[4] + m[8])
        quat[1] = 0.25 * (m[7] - m[5]) / quat[0]
        quat[2] = 0.25 * (m[2] - m[6]) / quat[0]
        quat[3] = 0.25 * (m[3] - m[1]) / quat[0]
    elif m[0] > m[4] and m[0] > m[8]:
        quat[1] = 0.5 * math.sqrt(1.0 + m[0] - m[4] - m[8])
        quat[0] = 0.25 * (m[7] - m[5]) / quat[1]
        quat[2] = 0.25 * (m[1] + m[3]) / quat[1]
        quat[3] = 0.25 * (m[2] + m[6]) / quat[1]
    elif m[4] > m[8]:
        quat[2] = 0.5 * math.sqrt(1.0 - m[0] + m[4] - m[8])
        quat[0] = 0.25 * (m[2] - m[6]) / quat[2]
        quat[1] = 0.25 * (m[1] + m[3]) / quat[2]
        quat[3] = 0.25 * (m[5] + m[7]) / quat[2]
    else:
        quat[3] = 0.5 * math.sqrt(1.0 - m[0] - m[4] + m[8])
        quat[0] = 0.25 * (m[3] - m[1]) / quat[3]
        quat[1] = 0.25 * (m[2] + m[6]) / quat[3]
        quat[2] = 0.25 * (m[5] + m[7]) / quat[3]
    norm = math.sqrt(quat[0] * quat[0] + quat[1] * quat[1] + quat[2] * quat[2]
                     + quat[3] * quat[3])
    if norm < 1e-15:  # mjMINVAL
        quat[0] = 1.0
        quat[1] = 0.0
        quat[2] = 0.0
        quat[3] = 0.0
    else:
        for k in range(4):
            quat[k] = quat[k] / norm
    if not quat[0] >= 0.0:
        for k in range(4):
            quat[k] = -quat[k]


@numba.njit(**_JIT)
def _svd_rows(g, m, n, s_out, vt_out):
    """Singular values (descending) and the right singular vectors (rows of vt_out, n x n)
    of g (m x n, m >= n) by one-sided Jacobi; returns False when not finite/converged."""
    a = g.copy()
    v = np.zeros((n, n))
    for i in range(n):
        v[i, i] = 1.0
    converged = False
    for _sweep in range(60):
        off = 0.0
        for p in range(n - 1):
            for q in range(p + 1, n):
                alpha = 0.0
                beta = 0.0
                gamma = 0.0
                for k in range(m):
                    alpha += a[k, p] * a[k, p]
                    beta += a[k, q] * a[k, q]
                    gamma += a[k, p] * a[k, q]
                if gamma == 0.0:
                    continue
                rel = abs(gamma) / math.sqrt(alpha * beta)
                if rel > off:
                    off = rel
                if rel < 1e-17:
                    continue
                zeta = (beta - alpha) / (2.0 * gamma)
                t = math.copysign(1.0, zeta) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                c = 1.0 / math.sqrt(1.0 + t * t)
                sn = c * t
                for k in range(m):
                    x = a[k, p]
                    y = a[k, q]
                    a[k, p] = c * x - sn * y
                    a[k, q] = sn * x + c * y
                for k in range(n):
                    x = v[k, p]
                    y = v[k, q]
                    v[k, p] = c * x - sn * y
                    v[k, q] = sn * x + c * y
        if off < 1e-15:
            converged = True
            break
    if not converged:
        return False
    s = np.empty(n)
    for j in range(n):
        acc = 0.0
        for k in range(m):
            acc += a[k, j] * a[k, j]
        s[j] = math.sqrt(acc)
    order = np.empty(n, dtype=np.int64)  # stable descending order (insertion sort)
    for r in range(n):
        j = r
        while j > 0 and s[order[j - 1]] < s[r]:
            order[j] = order[j - 1]
            j -= 1
        order[j] = r
    for r in range(n):
        j = order[r]
        s_out[r] = s[j]
        for k in range(n):
            vt_out[r, k] = v[k, j]
    for r in range(n):
        if not math.isfinite(s_out[r]):
            return False
        for k in range(n):
            if not math.isfinite(vt_out[r, k]):
                return False
    return True


@numba.njit(**_JIT)
def _diag_rkrt(r, k, diagonal, out, oo):
    """diag(R K R^T) into out[oo:oo + 3]; r (3, 3), k (3, 3)."""
    if diagonal:
        k0, k1, k2 = k[0, 0], k[1, 1], k[2, 2]
        for i in range(3):
            out[oo + i] = r[i, 0] * k0 * r[i, 0] + r[i, 1] * k1 * r[i, 1] + r[i, 2] * k2 * r[i, 2]
        return
    for i in range(3):
        x, y, z = r[i, 0], r[i, 1], r[i, 2]
        out[oo + i] = ((x * k[0, 0] + y * k[1, 0] + z * k[2, 0]) * x
                       + (x * k[0, 1] + y * k[1, 1] + z * k[2, 1]) * y
                       + (x * k[0, 2] + y * k[1, 2] + z * k[2, 2]) * z)


@numba.njit(**_JIT)
def _set_squeeze(values, scale, tip_limit, grasp, normals, internal, wrench, tip_forces):
    """The squeeze ``internal`` := clip(scale * values, 0, tip_limit); the change of its
    resultant, grasp (new - old), is taken back from the frame ``wrench``, and the
    fingertip forces are -n_i f_i (the projection, and the friction-cone rescaling)."""
    n = internal.shape[0]
    delta = np.empty(n)
    for i in range(n):
        x = scale * values[i]
        if 0.0 > x:
            x = 0.0
        if tip_limit < x:
            x = tip_limit
        delta[i] = x - internal[i]
        internal[i] = x
    for k in range(6):
        acc = 0.0
        for i in range(n):
            acc += grasp[k, i] * delta[i]
        wrench[k] -= acc
    for i in range(n):
        for j in range(3):
            tip_forces[3 * i + j] = -(normals[i, j] * internal[i])


@numba.njit(**_JIT)
def _tip_force(coef, z, tip_forces, n_top, tipf):
    """tick_spec's tip_force: coordinate_map^T z + the internal forces, (3N,)."""
    for kk in range(tipf.shape[0]):
        acc = 0.0
        for r in range(n_top):
            acc += coef[r, kk] * z[r]
        tipf[kk] = acc + tip_forces[kk]


@numba.njit(**_JIT)
def _cone_parts(v, k, normals, i):
    """internal_forces._cone_parts of v[3k:3k+3] about the inward normal -normals[i]:
    (normal component, tangential x, y, z)."""
    ux, uy, uz = -normals[i, 0], -normals[i, 1], -normals[i, 2]
    un = math.sqrt(ux * ux + uy * uy + uz * uz)
    ux, uy, uz = ux / un, uy / un, uz / un
    fx, fy, fz = v[3 * k], v[3 * k + 1], v[3 * k + 2]
    c = ux * fx + uy * fy + uz * fz
    return c, fx - c * ux, fy - c * uy, fz - c * uz


@numba.njit(**_JIT)
def _cone_entry(base, direction, normals, i, mu):
    """internal_forces.cone_entry of contact i."""
    c0, t0x, t0y, t0z = _cone_parts(base, i, normals, i)
    c1, t1x, t1y, t1z = _cone_parts(direction, i, normals, i)
    t00 = t0x * t0x + t0y * t0y + t0z * t0z
    if mu * c0 >= math.sqrt(t00):
        return 0.0
    mu2 = mu * mu
    qa = mu2 * c1 * c1 - (t1x * t1x + t1y * t1y + t1z * t1z)
    qb = 2.0 * (mu2 * c0 * c1 - (t0x * t1x + t0y * t1y + t0z * t1z))
    qc = mu2 * c0 * c0 - t00
    disc = qb * qb - 4.0 * qa * qc
    if disc < 0.0:
        return math.inf
    q = -0.5 * (qb + math.copysign(math.sqrt(disc), qb))
    entry = math.inf
    if qa != 0.0:
        r = q / qa
        if 0.0 <= r < entry and c0 + r * c1 >= 0.0:
            entry = r
    if q != 0.0:
        r = qc / q
        if 0.0 <= r < entry and c0 + r * c1 >= 0.0:
            entry = r
    return entry


@numba.njit(**_JIT)
def _cone_held(tipf, normals, mu):
    """internal_forces.cone_held."""
    for i in range(normals.shape[0]):
        c, tx, ty, tz = _cone_parts(tipf, i, normals, i)
        tn = math.sqrt(tx * tx + ty * ty + tz * tz)
        if mu * c - tn < -_CONE_TOLERANCE * (mu * abs(c) + tn):
            return False
    return True


@numba.njit(**_JIT)
def _cone_scale(p, coef, grasp, normals, projected, tipf):
    """tick_spec._cone_scale (friction_cone_scale on the affine fingertip forces)."""
    n = normals.shape[0]
    positive = np.empty(n)
    top = 0.0
    for i in range(n):
        x = projected[i]
        positive[i] = x if x > 0.0 else 0.0
        if positive[i] > top:
            top = positive[i]
    if not top > 0.0:
        return 1.0
    lam_max = p.tip_force_limit / top
    if p.max_scale < lam_max:
        lam_max = p.max_scale
    if not lam_max > 1.0:
        return 1.0
    res = np.zeros(6)  # G p+
    for k in range(6):
        acc = 0.0
        for i in range(n):
            acc += grasp[k, i] * positive[i]
        res[k] = acc
    direction = np.empty(3 * n)
    for i in range(n):
        for j in range(3):
            acc = 0.0
            for k in range(6):
                acc += coef[k, 3 * i + j] * res[k]
            direction[3 * i + j] = -normals[i, j] * positive[i] - acc
    s = 0.0
    for i in range(n):
        e = _cone_entry(tipf, direction, normals, i, p.cone_mu)
        if e > s:
            s = e
    s_max = lam_max - 1.0
    if s_max < s:
        s = s_max
    return 1.0 + s


@numba.njit(**_JIT)
def _control_law(p, fingers, joints, couplings, tips, jac, gravity, q, qd, pos_des, rot_des,
                 normals, points,
                 use_normals, m, d, out):
    """The control law of tick_spec.control_tick from the updated hand model; a status."""
    n, nv = tips.shape[0], jac.shape[1]
    pos, rot = out[_O_POS:_O_POS + 3], out[_O_ROT:_O_ROT + 9].reshape((3, 3))
    force, torque = out[_O_FORCE:_O_FORCE + 3], out[_O_TORQUE:_O_TORQUE + 3]
    quat, wrench = out[_O_QUAT:_O_QUAT + 4], out[_O_WRENCH:_O_WRENCH + 6]
    internal = out[_O_END:_O_END + n]
    tau, tau_sat = out[_O_END + n:_O_END + n + nv], out[_O_END + n + nv:_O_END + n + 2 * nv]
    tipf = out[_O_END + n + 2 * nv:_O_END + 4 * n + 2 * nv]
    a, b, c, dd_ = p.pairs[0], p.pairs[1], p.pairs[2], p.pairs[3]
    # -- virtual frame (virtual_frame.virtual_frame) ---------------------------------------
    ux, uy, uz = tips[a, 0] - tips[b, 0], tips[a, 1] - tips[b, 1], tips[a, 2] - tips[b, 2]
    vx, vy, vz = (tips[c, 0] - tips[dd_, 0], tips[c, 1] - tips[dd_, 1],
                  tips[c, 2] - tips[dd_, 2])
    uu = ux * ux + uy * uy + uz * uz
    vv = vx * vx + vy * vy + vz * vz
    if uu == 0.0 or vv == 0.0:
        return _FRAME_UNDEFINED
    nu, nvv = math.sqrt(uu), math.sqrt(vv)
    uhx, uhy, uhz = ux / nu, uy / nu, uz / nu
    vhx, vhy, vhz = vx / nvv, vy / nvv, vz / nvv
    ax, ay, az = uhx + vhx, uhy + vhy, uhz + vhz
    cx, cy, cz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    aa = ax * ax + ay * ay + az * az
    cc = cx * cx + cy * cy + cz * cz
    if aa < 1e-24 or cc < 1e-24 * uu * vv:
        return _FRAME_UNDEFINED
    n1, n3 = math.sqrt(aa), math.sqrt(cc)
    r1x, r1y, r1z = ax / n1, ay / n1, az / n1
    r3x, r3y, r3z = cx / n3, cy / n3, cz / n3
    r2x, r2y, r2z = r3y * r1z - r3z * r1y, r3z * r1x - r3x * r1z, r3x * r1y - r3y * r1x
    i3 = 1.0 / n3
    s00, s01, s02 = r3x * r2x, r3x * r2y - r1z, r3x * r2z + r1y
    s10, s11, s12 = r3y * r2x + r1z, r3y * r2y, r3y * r2z - r1x
    s20, s21, s22 = r3z * r2x - r1y, r3z * r2y + r1x, r3z * r2z
    # d omega / du (side 0) and d omega / dv (side 1), (3, 3) each
    d_omega = np.empty((2, 3, 3))
    for side in range(2):
        if side == 0:
            hx, hy, hz = uhx, uhy, uhz
            wx, wy, wz = vx, vy, vz
            inv1 = 1.0 / (n1 * nu)
            sgn = -1.0
        else:
            hx, hy, hz = vhx, vhy, vhz
            wx, wy, wz = ux, uy, uz
            inv1 = 1.0 / (n1 * nvv)
            sgn = 1.0
        k = r2x * hx + r2y * hy + r2z * hz
        mx = r1y * hz - r1z * hy + k * r3x
        my = r1z * hx - r1x * hz + k * r3y
        mz = r1x * hy - r1y * hx + k * r3z
        zx, zy, zz = r2y * wz - r2z * wy, r2z * wx - r2x * wz, r2x * wy - r2y * wx
        f1, f3 = 0.5 * inv1, 0.5 * sgn * i3
        dw = d_omega[side]
        dw[0, 0] = (s00 - mx * hx) * f1 + (wx * r3x - r1x * zx) * f3
        dw[0, 1] = (s01 - mx * hy) * f1 + (wx * r3y - r1x * zy) * f3
        dw[0, 2] = (s02 - mx * hz) * f1 + (wx * r3z - r1x * zz) * f3
        dw[1, 0] = (s10 - my * hx) * f1 + (wy * r3x - r1y * zx) * f3
        dw[1, 1] = (s11 - my * hy) * f1 + (wy * r3y - r1y * zy) * f3
        dw[1, 2] = (s12 - my * hz) * f1 + (wy * r3z - r1y * zz) * f3
        dw[2, 0] = (s20 - mz * hx) * f1 + (wz * r3x - r1z * zx) * f3
        dw[2, 1] = (s21 - mz * hy) * f1 + (wz * r3y - r1z * zy) * f3
        dw[2, 2] = (s22 - mz * hz) * f1 + (wz * r3z - r1z * zz) * f3
    px, py, pz = tips[0, 0], tips[0, 1], tips[0, 2]
    for i in range(1, n):
        px += tips[i, 0]
        py += tips[i, 1]
        pz += tips[i, 2]
    px, py, pz = px / n, py / n, pz / n
    sin_uv = n3 / (nu * nvv)
    half = 0.5 * n1
    out[_O_CONDITIONING] = half if half < sin_uv else sin_uv
    pos[0], pos[1], pos[2] = px, py, pz
    rot[0, 0], rot[0, 1], rot[0, 2] = r1x, r2x, r3x
    rot[1, 0], rot[1, 1], rot[1, 2] = r1y, r2y, r3y
    rot[2, 0], rot[2, 1], rot[2, 2] = r1z, r2z, r3z
    # -- connection springs (potentials.connection) -----------------------------------------
    units = np.empty((n, 3))
    lengths = np.empty(n)
    weighted = np.empty((n, 3))
    v_c = 0.0
    for i in range(n):
        dx, dy, dz = tips[i, 0] - px, tips[i, 1] - py, tips[i, 2] - pz
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        if length == 0.0:
            return _ZERO_CONNECTION_LENGTH
        units[i, 0], units[i, 1], units[i, 2] = dx / length, dy / length, dz / length
        ext = length - fingers[i].l_rest
        stretch = fingers[i].k_conn * ext
        v_c += stretch * ext
        lengths[i] = length
        for j in range(3):
            weighted[i, j] = stretch * units[i, j]
    w_mean = np.empty(3)
    for j in range(3):
        acc = weighted[0, j]
        for i in range(1, n):
            acc += weighted[i, j]
        w_mean[j] = acc / n
    out[_O_V_CONN] = 0.5 * v_c
    # -- rows [J_xo; J_o,r; J_conn] = coef @ J_H (virtual_frame_jacobians, J_conn) ----------
    nn = 3 * n
    n_top = 6 + n
    coef = np.zeros((n_top, nn))
    inv_n = 1.0 / n
    for r in range(3):
        for kk in range(r, nn, 3):
            coef[r, kk] = 1.0 / n
    for r in range(3):
        for j in range(3):
            coef[3 + r, 3 * a + j] += d_omega[0, r, j]
            coef[3 + r, 3 * b + j] += -d_omega[0, r, j]
            coef[3 + r, 3 * c + j] += d_omega[1, r, j]
            coef[3 + r, 3 * dd_ + j] += -d_omega[1, r, j]
    for i in range(n):
        for j in range(3):
            m_j = -units[i, j] * inv_n
            for blk in range(n):
                coef[6 + i, 3 * blk + j] = m_j
            coef[6 + i, 3 * i + j] = units[i, j] + m_j
    rows = np.zeros((n_top + nn, nv))  # the frame rows, then J_H (for M^-1 J_H^T)
    for r in range(n_top):
        for kk in range(nn):
            w = coef[r, kk]
            if w != 0.0:
                for col in range(nv):
                    rows[r, col] += w * jac[kk, col]
    for kk in range(nn):
        for col in range(nv):
            rows[n_top + kk, col] = jac[kk, col]
    # -- potentials (potentials.translational, potentials.rotational) ----------------------
    ex, ey, ez = px - pos_des[0], py - pos_des[1], pz - pos_des[2]
    bx = rot[0, 0] * ex + rot[1, 0] * ey + rot[2, 0] * ez
    by = rot[0, 1] * ex + rot[1, 1] * ey + rot[2, 1] * ez
    bz = rot[0, 2] * ex + rot[1, 2] * ey + rot[2, 2] * ez
    kt = p.k_trans
    kx = kt[0, 0] * bx + kt[0, 1] * by + kt[0, 2] * bz
    ky = kt[1, 0] * bx + kt[1, 1] * by + kt[1, 2] * bz
    kz = kt[2, 0] * bx + kt[2, 1] * by + kt[2, 2] * bz
    gx = rot[0, 0] * kx + rot[0, 1] * ky + rot[0, 2] * kz
    gy = rot[1, 0] * kx + rot[1, 1] * ky + rot[1, 2] * kz
    gz = rot[2, 0] * kx + rot[2, 1] * ky + rot[2, 2] * kz
    v_t = 0.5 * (bx * kx + by * ky + bz * kz)
    gtx, gty, gtz = gy * ez - gz * ey, gz * ex - gx * ez, gx * ey - gy * ex
    err = np.empty(9)  # R_o^T R_des, row-major
    for i in range(3):
        for j in range(3):
            err[3 * i + j] = (rot[0, i] * rot_des[0, j] + rot[1, i] * rot_des[1, j]
                              + rot[2, i] * rot_des[2, j])
    _mat2quat(err, quat)
    eta, qx, qy, qz = quat[0], quat[1], quat[2], quat[3]
    kr = p.k_rot
    kx = kr[0, 0] * qx + kr[0, 1] * qy + kr[0, 2] * qz
    ky = kr[1, 0] * qx + kr[1, 1] * qy + kr[1, 2] * qz
    kz = kr[2, 0] * qx + kr[2, 1] * qy + kr[2, 2] * qz
    wx = eta * kx + (qy * kz - qz * ky)
    wy = eta * ky + (qz * kx - qx * kz)
    wz = eta * kz + (qx * ky - qy * kx)
    v_r = 2.0 * (qx * kx + qy * ky + qz * kz)
    grx = -2.0 * (rot[0, 0] * wx + rot[0, 1] * wy + rot[0, 2] * wz)
    gry = -2.0 * (rot[1, 0] * wx + rot[1, 1] * wy + rot[1, 2] * wz)
    grz = -2.0 * (rot[2, 0] * wx + rot[2, 1] * wy + rot[2, 2] * wz)
    force[0], force[1], force[2] = -gx, -gy, -gz
    torque[0], torque[1], torque[2] = -(gtx + grx), -(gty + gry), -(gtz + grz)
    for k in range(3):
        wrench[k] = force[k]
        wrench[3 + k] = torque[k]
    if p.gravity_compensation:
        wgx, wgy, wgz = p.weight[0], p.weight[1], p.weight[2]
        cmx, cmy, cmz = p.com[0], p.com[1], p.com[2]
        lx = rot[0, 0] * cmx + rot[0, 1] * cmy + rot[0, 2] * cmz
        ly = rot[1, 0] * cmx + rot[1, 1] * cmy + rot[1, 2] * cmz
        lz = rot[2, 0] * cmx + rot[2, 1] * cmy + rot[2, 2] * cmz
        wrench[0] = force[0] + wgx
        wrench[1] = force[1] + wgy
        wrench[2] = force[2] + wgz
        wrench[3] = torque[0] + (ly * wgz - lz * wgy)
        wrench[4] = torque[1] + (lz * wgx - lx * wgz)
        wrench[5] = torque[2] + (lx * wgy - ly * wgx)
    out[_O_V_OBJ] = v_t + v_r
    # -- internal forces: the fingertip forces (tau = J_H^T f_tip) -------------------------
    tip_forces = np.empty(nn)
    projected = np.empty(n)  # IPC-IF: P f_s before the clamp
    grasp = np.empty((6, n))
    if not use_normals:  # IPC: the connection springs
        for i in range(n):
            for j in range(3):
                tip_forces[3 * i + j] = -(weighted[i, j] - w_mean[j])
            internal[i] = fingers[i].k_conn * (lengths[i] - fingers[i].l_rest)
    else:  # IPC-IF (internal_forces.grasp_matrix, null_projector)
        if n > 6:
            return _TOO_MANY_FINGERS
        for i in range(n):
            nx, ny, nz = -normals[i, 0], -normals[i, 1], -normals[i, 2]
            lx, ly, lz = points[i, 0] - px, points[i, 1] - py, points[i, 2] - pz
            grasp[0, i] = nx
            grasp[1, i] = ny
            grasp[2, i] = nz
            grasp[3, i] = ly * nz - lz * ny
            grasp[4, i] = lz * nx - lx * nz
            grasp[5, i] = lx * ny - ly * nx
        for r in range(6):
            for i in range(n):
                if not math.isfinite(grasp[r, i]):
                    return _GRASP_NOT_FINITE
        s = np.empty(n)
        vt = np.empty((n, n))
        if not _svd_rows(grasp, 6, n, s, vt):
            return _GRASP_NOT_FINITE
        f = np.empty(n)
        for i in range(n):
            f[i] = fingers[i].f_internal
        if s[0] > 0.0:  # f = f_s - V^T (w * (V f_s)), w the soft rank weights
            log_tol = math.log10(p.rank_tol)
            s0 = s[0]
            for r in range(n):
                ratio = s[r] / s0
                if ratio < 1e-300:
                    ratio = 1e-300
                x = math.log10(ratio) - log_tol
                x = 0.0 if x < 0.0 else (1.0 if x > 1.0 else x)
                w = x * x * (3.0 - 2.0 * x)
                if w == 0.0:
                    continue
                proj = 0.0
                for j in range(n):
                    proj += vt[r, j] * fingers[j].f_internal
                proj *= w
                for j in range(n):
                    f[j] -= vt[r, j] * proj
        for i in range(n):
            projected[i] = f[i]
            internal[i] = 0.0
        # the resultant taken back through the frame wrench
        _set_squeeze(projected, 1.0, p.tip_force_limit, grasp, normals, internal, wrench,
                     tip_forces)
    # -- M^-1 rows^T (MuJoCo's factorization from the hand-model update) -------------------
    minv = np.empty((n_top + nn, nv))
    _mj_solveM(m, d, minv.ctypes, rows.ctypes, n_top + nn)
    # -- damping from the diagonal generalized inertia -------------------------------------
    stiffness = np.empty(n_top)
    _diag_rkrt(rot, p.k_trans, p.k_trans_diagonal, stiffness, 0)
    _diag_rkrt(rot, p.k_rot, p.k_rot_diagonal, stiffness, 3)
    for i in range(n):
        stiffness[6 + i] = fingers[i].k_conn
    z = np.empty(n_top + nn)  # generalized forces along rows: tau = rows^T z + ...
    for r in range(n_top):
        im = 0.0
        vel = 0.0
        for col in range(nv):
            im += rows[r, col] * minv[r, col]
        for col in range(nv):
            vel += rows[r, col] * qd[col]
        if im == 0.0:
            return _ZERO_INERTIA
        if r < 3:
            added, two_zeta = p.object_mass, 2.0 * p.damping_ratio[0]
        elif r < 6:
            added, two_zeta = p.object_inertia, 2.0 * p.damping_ratio[1]
        else:
            added, two_zeta = 0.0, 2.0 * p.damping_ratio[2]
        rad = (1.0 / im + added) * stiffness[r]
        if rad < 0.0:
            return _NEGATIVE_RADICAND
        w = wrench[r] if r < 6 else 0.0
        z[r] = w - (two_zeta * math.sqrt(rad)) * vel
    # -- the commanded fingertip forces, and the squeeze that keeps them in the cones -------
    _tip_force(coef, z, tip_forces, n_top, tipf)
    scale = 1.0
    held = 1.0
    if use_normals:
        if p.friction_cone:
            scale = _cone_scale(p, coef, grasp, normals, projected, tipf)
        if scale != 1.0:
            _set_squeeze(projected, scale, p.tip_force_limit, grasp, normals, internal, z,
                         tip_forces)
            _tip_force(coef, z, tip_forces, n_top, tipf)
        if not _cone_held(tipf, normals, p.cone_mu):
            held = 0.0
    out[_O_SCALE] = scale
    out[_O_CONE_HELD] = held
    # -- null-space coupling, dynamically consistent projection ----------------------------
    null_k, null_d, alpha = p.null_stiffness, p.null_damping, p.coupling
    grad_null = np.zeros(nv)  # potentials.coupling_potential
    ssq = 0.0
    for c in range(couplings.shape[0]):
        a, b = couplings[c].joint, couplings[c].follows
        ratio = alpha * couplings[c].ratio
        res = q[a] - ratio * q[b]
        ssq += res * res
        grad_null[a] += null_k * res
        grad_null[b] += (-ratio * null_k) * res
    tau0 = np.empty(nv)
    for col in range(nv):
        tau0[col] = -grad_null[col] - null_d * qd[col]
    amat = np.empty((nn, nn))  # J_H M^-1 J_H^T
    rhs = np.empty(nn)  # J_H M^-1 tau0
    for i in range(nn):
        acc_b = 0.0
        for col in range(nv):
            acc_b += minv[n_top + i, col] * tau0[col]
        rhs[i] = acc_b
        for j in range(nn):
            acc = 0.0
            for col in range(nv):
                acc += minv[n_top + i, col] * jac[j, col]
            amat[i, j] = acc
    # LU with partial pivoting (dgesv's decision rule), then the triangular solves
    for col in range(nn):
        piv = col
        best = abs(amat[col, col])
        for r in range(col + 1, nn):
            v = abs(amat[r, col])
            if v > best:
                best = v
                piv = r
        if best == 0.0 or not math.isfinite(best):
            return _SINGULAR_PROJECTION
        if piv != col:
            for j in range(nn):
                t = amat[col, j]
                amat[col, j] = amat[piv, j]
                amat[piv, j] = t
            t = rhs[col]
            rhs[col] = rhs[piv]
            rhs[piv] = t
        inv_p = 1.0 / amat[col, col]
        for r in range(col + 1, nn):
            fac = amat[r, col] * inv_p
            if fac != 0.0:
                for j in range(col + 1, nn):
                    amat[r, j] -= fac * amat[col, j]
                rhs[r] -= fac * rhs[col]
    for i in range(nn - 1, -1, -1):
        acc = rhs[i]
        for j in range(i + 1, nn):
            acc -= amat[i, j] * rhs[j]
        rhs[i] = acc / amat[i, i]
    fin = 0.0
    for i in range(nn):
        fin += rhs[i] * rhs[i]
    if not math.isfinite(fin):
        return _SINGULAR_PROJECTION
    for i in range(nn):
        z[n_top + i] = tip_forces[i] - rhs[i]
    # -- torques and saturation --------------------------------------------------------------
    sat = 0.0
    for col in range(nv):
        limit = joints[col].torque_limit
        acc = 0.0
        for r in range(n_top + nn):
            acc += rows[r, col] * z[r]
        t = acc + tau0[col]
        t = t + gravity[col]
        tau[col] = t
        x = t
        if x < -limit:
            x = -limit
        if x > limit:
            x = limit
        tau_sat[col] = x
        if x != t:
            sat = 1.0
    pot = out[_O_V_OBJ] if use_normals else out[_O_V_OBJ] + out[_O_V_CONN]
    out[_O_POTENTIAL] = pot + 0.5 * null_k * ssq
    out[_O_SATURATED] = sat
    return _OK


# -- the whole tick in one call: MuJoCo's C API from compiled code -----------------------------
# Through the bindings, the hand-model update is a chain of Python-level calls whose call
# overhead outweighs their arithmetic. tick_full makes the same calls in the same order on
# the same memory from compiled code: the MuJoCo routines of the library the mujoco package
# itself loaded, declared with their C signatures from mujoco.h.
def _library_path() -> str:
    """The MuJoCo shared library inside the installed ``mujoco`` package."""
    here = os.path.dirname(mujoco.__file__)
    names = sorted(glob.glob(os.path.join(here, "libmujoco.so*"))
                   + glob.glob(os.path.join(here, "libmujoco*.dylib"))
                   + glob.glob(os.path.join(here, "mujoco.dll")))
    if not names:
        raise ImportError(f"no MuJoCo shared library in {here}")
    return names[0]


def _load_mujoco_library() -> bool:
    """Make the already loaded MuJoCo library's symbols resolvable by name for numba-compiled
    code (also for code loaded from numba's cache); dlopen of the same file returns the
    handle the bindings use. False when it cannot be found."""
    try:
        llvm.load_library_permanently(_library_path())
    except (ImportError, OSError, RuntimeError):
        return False
    return True


#: MuJoCo's C API is callable from compiled code: True whenever this module imports (the
#: kernel needs it; other compiled modules calling MuJoCo, e.g. loop.runner_kernel, check it)
HAVE_TICK_FULL = _load_mujoco_library()
if not HAVE_TICK_FULL:  # load_kernel then returns None: the controller runs the specification
    raise ImportError("MuJoCo's shared library is not resolvable for compiled code")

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


@numba.njit(**_JIT)
def _hand_update(m, d, fingers, q, offsets, use_offsets, qpos, qvel, site_xpos, tips, jac,
                 jac_rot, gravity):
    """HandModel.update(q, offsets=offsets if use_offsets else None): with offsets mj_jac
    at the offset points (both row blocks), without mj_jacSite (no rotational rows)."""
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
        s = fingers[i].site
        for j in range(3):
            tips[i, j] = site_xpos[s, j]
    if use_offsets:
        for i in range(n):
            for j in range(3):
                tips[i, j] += offsets[i, j]
        for i in range(n):
            _mj_jac(m, d, jac[3 * i:3 * i + 3].ctypes, jac_rot[3 * i:3 * i + 3].ctypes,
                    tips[i].ctypes, fingers[i].body)
    else:
        for i in range(n):
            _mj_jacSite(m, d, jac[3 * i:3 * i + 3].ctypes, 0, fingers[i].site)


def _tick_full(params, fingers, joints, couplings, qpos, qvel, site_xpos, tips, jac, jac_rot,
               gravity, q, qd, pos_des, rot_des, normals, points, use_normals, use_points, out):
    """tick_spec.control_tick in one call: the hand model at q, then the control law.

    ``normals`` / ``points`` are read when ``use_normals`` / ``use_points`` (IPC-IF with
    normals; contact points given), else the fingertips are used. Returns a TickStatus
    value; on OK, ``out`` holds the results (the layout of :func:`output_slices`).
    """
    p = params[0]
    n, nv = tips.shape[0], jac.shape[1]
    if not (fingers.shape[0] == n and tips.shape[1] == 3 and jac.shape[0] == 3 * n
            and jac_rot.shape[0] == 3 * n and jac_rot.shape[1] == nv
            and gravity.shape[0] == nv and q.shape[0] == nv and qd.shape[0] == nv
            and qpos.shape[0] >= nv and qvel.shape[0] >= nv and site_xpos.shape[1] == 3
            and pos_des.shape[0] == 3 and rot_des.shape[0] == 3 and rot_des.shape[1] == 3
            and out.shape[0] == _O_END + 4 * n + 2 * nv and n >= 1 and joints.shape[0] == nv):
        return _SHAPE_MISMATCH
    for c in range(couplings.shape[0]):
        if not (0 <= couplings[c].joint < nv and 0 <= couplings[c].follows < nv):
            return _SHAPE_MISMATCH
    if use_normals and not (normals.shape[0] == n and normals.shape[1] == 3):
        return _SHAPE_MISMATCH
    if use_points and not (points.shape[0] == n and points.shape[1] == 3):
        return _SHAPE_MISMATCH
    for i in range(n):
        if not 0 <= fingers[i].site < site_xpos.shape[0]:
            return _SHAPE_MISMATCH
    m, d = p.mj_model, p.mj_data
    use_offsets = use_normals and p.contact_points
    offsets = np.empty((n, 3))  # n_i (-r_i): site to contact point
    if use_offsets:
        for i in range(n):
            for j in range(3):
                offsets[i, j] = normals[i, j] * fingers[i].neg_tip_radius
    _hand_update(m, d, fingers, q, offsets, use_offsets, qpos, qvel, site_xpos, tips, jac,
                 jac_rot, gravity)
    nrm = normals if use_normals else tips
    pts = points if use_points else tips
    return _control_law(p, fingers, joints, couplings, tips, jac, gravity, q, qd, pos_des,
                        rot_des, nrm, pts,
                        use_normals, m, d, out)


# Everything tick_full calls lives in this file: numba's cache of a function is invalidated
# by changes of its own file only.
# One explicit signature (compiled at import, or loaded from numba's cache): the caller
# hands over exactly these types (CompiledTick.run), so no call compiles a new
# specialization. Inputs may be read-only (writeable arrays convert), outputs are written.
def _arr(dtype: object, ndim: int, readonly: bool = False) -> types.Array:
    return types.Array(dtype, ndim, "C", readonly=readonly)


_F8 = types.float64
_TICK_FULL_SIG = types.int64(
    _arr(from_dtype(PARAMS), 1, True), _arr(from_dtype(FINGER), 1, True),
    _arr(from_dtype(JOINT), 1, True), _arr(from_dtype(COUPLING), 1, True),
    _arr(_F8, 1), _arr(_F8, 1), _arr(_F8, 2, True),  # qpos, qvel, site_xpos (MjData)
    _arr(_F8, 2), _arr(_F8, 2), _arr(_F8, 2), _arr(_F8, 1),  # tips, jac, jac_rot, gravity
    _arr(_F8, 1, True), _arr(_F8, 1, True), _arr(_F8, 1, True), _arr(_F8, 2, True),
    _arr(_F8, 2, True), _arr(_F8, 2, True), types.boolean, types.boolean,
    _arr(_F8, 1))
tick_full = numba.njit(_TICK_FULL_SIG, **_JIT)(_tick_full)


_FLOAT64 = np.dtype(np.float64)


def _c_float64(x: object, ndim: int) -> NDArray[np.float64] | None:
    """x as the C-contiguous float64 array the kernel takes (no copy when it is one), or
    None for anything the specification should see as it is (not a real ndarray of ndim)."""
    if type(x) is not np.ndarray or x.ndim != ndim:
        return None
    if x.dtype is _FLOAT64 and x.flags.c_contiguous:
        return x
    return np.ascontiguousarray(x, dtype=np.float64) if x.dtype.kind in "fiu" else None


def _is_c_float64(*pairs: tuple[object, int]) -> bool:
    """Every (x, ndim) is already a C-contiguous float64 ndarray of ndim: the typing the
    kernel's one signature takes (so a TypeError at its call is a bug, not an input)."""
    return all(type(x) is np.ndarray and x.ndim == nd and x.dtype == np.float64
               and x.flags.c_contiguous for x, nd in pairs)


def _writeable_c_float64(x: object, shape: tuple[int, ...]) -> bool:
    """x is a writeable C-contiguous float64 ndarray of this shape (the kernel's outputs)."""
    return (type(x) is np.ndarray and x.shape == shape and x.dtype == np.float64
            and x.flags.c_contiguous and x.flags.writeable)


class CompiledTick:
    """:func:`tick_full` for one hand model and its prepared constants.

    Args:
        model: the controller's hand model (its arrays are the kernel's hand terms).
        params: the tick constants.
    """

    def __init__(self, model: HandModel, params: TickParams) -> None:
        self.model = model
        self.n, self.nv = model.n, model.nv
        self.params = np.zeros(1, PARAMS)
        self.fingers = np.zeros(model.n, FINGER)
        self.joints = np.zeros(model.nv, JOINT)
        joint, follows, ratio = model.couplings
        self.couplings = np.zeros(joint.size, COUPLING)
        self.couplings["joint"], self.couplings["follows"] = joint, follows
        self.couplings["ratio"] = ratio
        self._hand: tuple[object, ...] = ()
        self._hand_of: tuple[object, ...] = ()
        self._desired_of: tuple[object, object] = (None, None)
        at = output_slices(self.n, self.nv)
        self._size = at["all"].stop
        # the ControlOutput fields: quat_error is the vector part, the scalars in one read
        at["quat_vector"] = slice(at["quat"].start + 1, at["quat"].stop)
        at["scalars"] = slice(at["conditioning"].start, at["cone_held"].stop)
        self._views = tuple(at[name] for name in (
            "tau_sat", "tau", "pos", "rot", "force", "torque", "internal", "quat_vector",
            "scalars", "tip_force"))
        self.set_params(params)

    def set_params(self, params: TickParams) -> None:
        """Pack new tick constants into the records."""
        p, f = self.params[0], self.fingers
        p["pairs"] = [*params.pairs[0], *params.pairs[1]]
        p["contact_points"] = params.contact_points
        p["gravity_compensation"] = params.gravity_compensation
        p["k_trans"], p["k_rot"] = params.k_trans, params.k_rot
        p["k_trans_diagonal"] = _is_diagonal(params.k_trans)
        p["k_rot_diagonal"] = _is_diagonal(params.k_rot)
        for name in ("rank_tol", "friction_cone", "cone_mu", "max_scale",
                     "tip_force_limit", "torque_limit", "weight", "com",
                     "damping_ratio", "object_mass", "object_inertia", "null_stiffness",
                     "null_damping", "coupling"):
            p[name] = getattr(params, name)
        for name in ("k_conn", "l_rest", "f_internal", "neg_tip_radius"):
            f[name] = getattr(params, name)
        self.joints["torque_limit"] = params.joint_torque_limits(self.model.effort_limits)
        self._if_mode = params.if_mode
        self._hand_of = ()  # re-read the model's addresses and arrays on the next tick

    def _hand_arrays(self) -> tuple[object, ...]:
        """The hand model's arrays for the kernel, () when they are not what it can write;
        also (re)reads the MuJoCo addresses, sites and bodies into the records."""
        hm = self.model
        self._hand_of = (hm.model, hm.data, hm.tips, hm.jac, hm.jac_rot, hm.gravity)
        n, nv = self.n, self.nv
        p, f = self.params[0], self.fingers
        # (the bindings' private _address is the only way to the C structs' addresses)
        p["mj_model"], p["mj_data"] = hm.model._address, hm.data._address
        # the fingertip sites and their bodies, as HandModel finds them
        sites = [mujoco.mj_name2id(hm.model, mujoco.mjtObj.mjOBJ_SITE, name)
                 for name in hm.hand.tip_sites]
        f["site"] = sites
        f["body"] = [int(hm.model.site_bodyid[s]) for s in sites]
        qpos, qvel, site_xpos = hm.data.qpos, hm.data.qvel, hm.data.site_xpos
        ok = (_writeable_c_float64(hm.tips, (n, 3))
              and _writeable_c_float64(hm.jac, (3 * n, nv))
              and _writeable_c_float64(hm.jac_rot, (3 * n, nv))
              and _writeable_c_float64(hm.gravity, (nv,))
              and _writeable_c_float64(qpos, qpos.shape)
              and _writeable_c_float64(qvel, qvel.shape)
              and _writeable_c_float64(site_xpos, site_xpos.shape))
        self._hand = ((qpos, qvel, site_xpos, hm.tips, hm.jac, hm.jac_rot, hm.gravity)
                      if ok else ())
        return self._hand

    def run(self, q: object, qd: object, pos_des: object, rot_des: object,
            normals: object, points: object) -> tuple[TickStatus, ControlOutput | None]:
        """One tick (see :func:`tick_spec.control_tick`): (OK, output), or (status, None)
        when the specification has to run instead (then the hand model may be updated)."""
        hm, of = self.model, self._hand_of  # the arrays of the last tick, while unchanged
        hand = (self._hand if of and hm.tips is of[2] and hm.jac is of[3]
                and hm.jac_rot is of[4] and hm.gravity is of[5] and hm.data is of[1]
                and hm.model is of[0] else self._hand_arrays())
        use_normals = normals is not None and self._if_mode
        use_points = use_normals and points is not None
        desired = self._desired_of
        if hand and pos_des is desired[0] and rot_des is desired[1]:
            # the usual tick: the inputs as they come; any other typing than the kernel's
            # one signature raises TypeError at the call (nothing run), and the checked
            # conversions below decide
            out = np.empty(self._size)
            nrm = normals if use_normals else hand[3]
            try:
                status = tick_full(self.params, self.fingers, self.joints, self.couplings,
                                   *hand, q, qd, pos_des, rot_des, nrm,
                                   points if use_points else nrm, use_normals, use_points,
                                   out)
            except TypeError:
                # inputs of another typing go to the checked conversions; with the kernel's
                # own typing the call itself is wrong (its argument list), and that must
                # not hide behind the slower path
                if _is_c_float64((q, 1), (qd, 1), (pos_des, 1), (rot_des, 2), (nrm, 2),
                                 (points if use_points else nrm, 2)):
                    raise
                status = -1
            if status >= 0:
                return self._output(status, out, use_normals)
        return self._run_converted(hand, q, qd, pos_des, rot_des, normals, points,
                                   use_normals, use_points)

    def _run_converted(self, hand: tuple[object, ...], q: object, qd: object,
                       pos_des: object, rot_des: object, normals: object, points: object,
                       use_normals: bool, use_points: bool
                       ) -> tuple[TickStatus, ControlOutput | None]:
        """:meth:`run` on the inputs as C-contiguous float64 arrays (copies where needed),
        NOT_RUN when one cannot be (the specification then runs)."""
        if pos_des is self._desired_of[0] and rot_des is self._desired_of[1]:
            pd_c, rd_c = pos_des, rot_des  # (the set-point mostly stays the same arrays)
        else:
            pd_c, rd_c = _c_float64(pos_des, 1), _c_float64(rot_des, 2)
            # remembered only when no copy was made (the kernel then reads their values)
            self._desired_of = ((pos_des, rot_des) if pd_c is pos_des and rd_c is rot_des
                                else (None, None))
        q_c, qd_c = _c_float64(q, 1), _c_float64(qd, 1)
        nrm = _c_float64(normals, 2) if use_normals else hand[3] if hand else None
        pts = _c_float64(points, 2) if use_points else nrm
        if (not hand or q_c is None or qd_c is None or pd_c is None or rd_c is None
                or nrm is None or pts is None):
            return TickStatus.NOT_RUN, None
        out = np.empty(self._size)
        status = tick_full(self.params, self.fingers, self.joints, self.couplings, *hand, q_c,
                           qd_c, pd_c, rd_c, nrm, pts, use_normals, use_points, out)
        return self._output(status, out, use_normals)

    def _output(self, status: int, out: NDArray[np.float64], use_normals: bool
                ) -> tuple[TickStatus, ControlOutput | None]:
        """The ControlOutput of a tick's ``out`` (views of it), or (status, None)."""
        if status != _OK:
            return TickStatus(status), None
        (tau_sat, tau, pos, rot, force, torque, internal, quat_vector, scalars,
         tip_force) = self._views
        conditioning, potential, saturated, scale, held = out[scalars].tolist()
        return TickStatus.OK, ControlOutput(
            out[tau_sat], out[tau], saturated != 0.0, out[pos], out[rot].reshape(3, 3),
            out[force], out[torque], out[internal], out[quat_vector], potential,
            "ipc" if self._if_mode and not use_normals else "", conditioning,
            out[tip_force].reshape(-1, 3), scale, held != 0.0)


def _is_diagonal(k: NDArray[np.float64]) -> bool:
    return bool(np.all(k[~np.eye(3, dtype=bool)] == 0.0))
