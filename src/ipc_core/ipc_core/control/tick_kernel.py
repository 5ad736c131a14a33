"""Compiled fast path of :meth:`ipc_core.control.controller.IpcController.compute` (numba).

The reference implementation of the control law is the staged Python code in
``controller.py`` (``_stage_frame`` ... ``_stage_output``); this module evaluates the same
arithmetic, from the MuJoCo-evaluated hand terms (fingertips, J_H, g, and M^-1 applied by
MuJoCo's own ``mj_solveM``), in two compiled kernels:

* :func:`tick_pre`: virtual frame, the rows J_xo, J_o,r, J_conn (and J_H), the potentials and
  the commanded wrench (with gravity compensation), the internal forces (connection springs
  or the IPC-IF projected normal forces with the soft-rank SVD weights, clamping and the
  residual-wrench correction);
* (Python, between the two: ``mj_solveM`` of the rows, exactly as the reference);
* :func:`tick_post`: the damping design, the null-space coupling with the dynamically
  consistent projection, and the torque assembly with saturation.

Elementwise float arithmetic follows the reference operation by operation (numba without
fastmath keeps IEEE semantics); matrix products, the 6 x N SVD (one-sided Jacobi here,
LAPACK there) and the linear solve (LU with partial pivoting) agree to rounding.

Whenever the reference would raise or take one of its numpy fallbacks (undefined virtual
frame, a zero-length connection, a non-finite SVD, a singular or non-finite solve, a
negative damping radicand, more than 6 fingers), a kernel returns a non-zero status and the
caller reruns the tick on the Python path, so errors and degenerate cases are exactly the
reference's.

Layouts (all float64, C-contiguous):

``ip`` (int64): n, nv, a, b, c, d, if_mode, kt_diag, kr_diag, gravity_compensation.

``fp``: kt (9), kr (9), k_conn (n), l_rest (n), f_internal (n), rank_tol, tip_force_limit,
torque_limit, weight (3), com (3), two_ratios (6 + n), mass_add (6 + n), null_k, null_c3,
null_d, alpha.

:func:`tick_full` (the end of this file) runs the hand model's MuJoCo calls, tick_pre,
``mj_solveM`` and tick_post in one compiled call, calling MuJoCo's C API directly.

``out`` (one fresh array per tick, sliced into the ControlOutput): pos (3), rot (9),
force (3), torque (3), quat (4), internal (n), tau (nv), tau_sat (nv), wrench (6),
then the scalars v_obj (V_o,t + V_o,r), v_conn, conditioning, V_N, saturated.
"""

from __future__ import annotations

import glob
import math
import os

import llvmlite.binding as llvm
import mujoco
import numba
import numpy as np
from numba import types

_JIT = {"cache": True, "nogil": True, "error_model": "numpy", "boundscheck": False}



def out_layout(n: int, nv: int) -> dict[str, int]:
    """Start offsets of the fields of ``out``; 'size' is its length."""
    o = {"pos": 0, "rot": 3, "force": 12, "torque": 15, "quat": 18, "internal": 22}
    o["tau"] = 22 + n
    o["tau_sat"] = o["tau"] + nv
    o["wrench"] = o["tau_sat"] + nv
    o["scalars"] = o["wrench"] + 6
    o["size"] = o["scalars"] + 5
    return o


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
def _diag_rkrt(r, k, ko, diagonal, out, oo):
    if diagonal:
        k0, k1, k2 = k[ko], k[ko + 4], k[ko + 8]
        for i in range(3):
            b = 3 * i
            out[oo + i] = r[b] * k0 * r[b] + r[b + 1] * k1 * r[b + 1] + r[b + 2] * k2 * r[b + 2]
        return
    for i in range(3):
        b = 3 * i
        x, y, z = r[b], r[b + 1], r[b + 2]
        out[oo + i] = ((x * k[ko] + y * k[ko + 3] + z * k[ko + 6]) * x
                       + (x * k[ko + 1] + y * k[ko + 4] + z * k[ko + 7]) * y
                       + (x * k[ko + 2] + y * k[ko + 5] + z * k[ko + 8]) * z)


@numba.njit(**_JIT)
def tick_pre(tips, jac, pos_des, rot_des, normals, points, use_if, ip, fp, rows, z, out):
    """Frame, rows, potentials, wrench and internal forces; returns 0, or 1 = use Python."""
    n, nv = ip[0], ip[1]
    a, b, c, d = ip[2], ip[3], ip[4], ip[5]
    gcomp = ip[9] != 0
    o_kc = 18
    o_lr = o_kc + n
    o_fi = o_lr + n
    o_sc = o_fi + n
    rank_tol, tip_limit = fp[o_sc], fp[o_sc + 1]
    o_w = o_sc + 3
    o_com = o_w + 3
    o_int = 22
    o_tau = 22 + n
    o_wr = o_tau + 2 * nv
    o_s = o_wr + 6
    # -- virtual frame (_frame_floats) ------------------------------------------------
    ux, uy, uz = tips[a, 0] - tips[b, 0], tips[a, 1] - tips[b, 1], tips[a, 2] - tips[b, 2]
    vx, vy, vz = tips[c, 0] - tips[d, 0], tips[c, 1] - tips[d, 1], tips[c, 2] - tips[d, 2]
    uu = ux * ux + uy * uy + uz * uz
    vv = vx * vx + vy * vy + vz * vz
    if uu == 0.0 or vv == 0.0:
        return 1
    nu, nvv = math.sqrt(uu), math.sqrt(vv)
    uhx, uhy, uhz = ux / nu, uy / nu, uz / nu
    vhx, vhy, vhz = vx / nvv, vy / nvv, vz / nvv
    ax, ay, az = uhx + vhx, uhy + vhy, uhz + vhz
    cx, cy, cz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    aa = ax * ax + ay * ay + az * az
    cc = cx * cx + cy * cy + cz * cz
    if aa < 1e-24 or cc < 1e-24 * uu * vv:
        return 1
    n1, n3 = math.sqrt(aa), math.sqrt(cc)
    r1x, r1y, r1z = ax / n1, ay / n1, az / n1
    r3x, r3y, r3z = cx / n3, cy / n3, cz / n3
    r2x, r2y, r2z = r3y * r1z - r3z * r1y, r3z * r1x - r3x * r1z, r3x * r1y - r3y * r1x
    i3 = 1.0 / n3
    s00, s01, s02 = r3x * r2x, r3x * r2y - r1z, r3x * r2z + r1y
    s10, s11, s12 = r3y * r2x + r1z, r3y * r2y, r3y * r2z - r1x
    s20, s21, s22 = r3z * r2x - r1y, r3z * r2y + r1x, r3z * r2z
    dd = np.empty((2, 9))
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
        dd[side, 0] = (s00 - mx * hx) * f1 + (wx * r3x - r1x * zx) * f3
        dd[side, 1] = (s01 - mx * hy) * f1 + (wx * r3y - r1x * zy) * f3
        dd[side, 2] = (s02 - mx * hz) * f1 + (wx * r3z - r1x * zz) * f3
        dd[side, 3] = (s10 - my * hx) * f1 + (wy * r3x - r1y * zx) * f3
        dd[side, 4] = (s11 - my * hy) * f1 + (wy * r3y - r1y * zy) * f3
        dd[side, 5] = (s12 - my * hz) * f1 + (wy * r3z - r1y * zz) * f3
        dd[side, 6] = (s20 - mz * hx) * f1 + (wz * r3x - r1z * zx) * f3
        dd[side, 7] = (s21 - mz * hy) * f1 + (wz * r3y - r1z * zy) * f3
        dd[side, 8] = (s22 - mz * hz) * f1 + (wz * r3z - r1z * zz) * f3
    px, py, pz = tips[0, 0], tips[0, 1], tips[0, 2]
    for i in range(1, n):
        px += tips[i, 0]
        py += tips[i, 1]
        pz += tips[i, 2]
    px, py, pz = px / n, py / n, pz / n
    sin_uv = n3 / (nu * nvv)
    half = 0.5 * n1
    cond = half if half < sin_uv else sin_uv
    rot = out[3:12]
    out[0], out[1], out[2] = px, py, pz
    rot[0], rot[1], rot[2] = r1x, r2x, r3x
    rot[3], rot[4], rot[5] = r1y, r2y, r3y
    rot[6], rot[7], rot[8] = r1z, r2z, r3z
    # -- connection springs (_connection_f) -------------------------------------------
    units = np.empty((n, 3))
    lengths = np.empty(n)
    weighted = np.empty((n, 3))
    v_c = 0.0
    for i in range(n):
        dx, dy, dz = tips[i, 0] - px, tips[i, 1] - py, tips[i, 2] - pz
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        if length == 0.0:
            return 1
        units[i, 0], units[i, 1], units[i, 2] = dx / length, dy / length, dz / length
        ext = length - fp[o_lr + i]
        stretch = fp[o_kc + i] * ext
        v_c += stretch * ext
        lengths[i] = length
        for j in range(3):
            weighted[i, j] = stretch * units[i, j]
    wmx, wmy, wmz = weighted[0, 0], weighted[0, 1], weighted[0, 2]
    for i in range(1, n):
        wmx += weighted[i, 0]
        wmy += weighted[i, 1]
        wmz += weighted[i, 2]
    wmx, wmy, wmz = wmx / n, wmy / n, wmz / n
    v_c = 0.5 * v_c
    # -- rows [J_xo; J_o,r; J_conn] = coef @ J_H, and J_H -------------------------------
    nn = 3 * n
    coef = np.zeros((6 + n, nn))
    inv_n = 1.0 / n
    for r in range(3):
        for kk in range(r, nn, 3):
            coef[r, kk] = 1.0 / n
    for r in range(3):
        for j in range(3):
            coef[3 + r, 3 * a + j] += dd[0, 3 * r + j]
            coef[3 + r, 3 * b + j] += -dd[0, 3 * r + j]
            coef[3 + r, 3 * c + j] += dd[1, 3 * r + j]
            coef[3 + r, 3 * d + j] += -dd[1, 3 * r + j]
    for i in range(n):
        for j in range(3):
            m_j = -units[i, j] * inv_n
            for blk in range(n):
                coef[6 + i, 3 * blk + j] = m_j
            coef[6 + i, 3 * i + j] = units[i, j] + m_j
    for r in range(6 + n):
        for col in range(nv):
            rows[r, col] = 0.0
        for kk in range(nn):
            w = coef[r, kk]
            if w != 0.0:
                for col in range(nv):
                    rows[r, col] += w * jac[kk, col]
    for kk in range(nn):
        for col in range(nv):
            rows[6 + n + kk, col] = jac[kk, col]
    # -- potentials (_translational_f, _rotational_f) ----------------------------------
    ex, ey, ez = px - pos_des[0], py - pos_des[1], pz - pos_des[2]
    bx = rot[0] * ex + rot[3] * ey + rot[6] * ez
    by = rot[1] * ex + rot[4] * ey + rot[7] * ez
    bz = rot[2] * ex + rot[5] * ey + rot[8] * ez
    kt = fp[0:9]
    kx = kt[0] * bx + kt[1] * by + kt[2] * bz
    ky = kt[3] * bx + kt[4] * by + kt[5] * bz
    kz = kt[6] * bx + kt[7] * by + kt[8] * bz
    gx = rot[0] * kx + rot[1] * ky + rot[2] * kz
    gy = rot[3] * kx + rot[4] * ky + rot[5] * kz
    gz = rot[6] * kx + rot[7] * ky + rot[8] * kz
    v_t = 0.5 * (bx * kx + by * ky + bz * kz)
    gtx, gty, gtz = gy * ez - gz * ey, gz * ex - gx * ez, gx * ey - gy * ex
    err = np.empty(9)
    for i in range(3):
        for j in range(3):
            err[3 * i + j] = (rot[i] * rot_des[0, j] + rot[3 + i] * rot_des[1, j]
                              + rot[6 + i] * rot_des[2, j])
    quat = out[18:22]
    _mat2quat(err, quat)
    eta, qx, qy, qz = quat[0], quat[1], quat[2], quat[3]
    kr = fp[9:18]
    kx = kr[0] * qx + kr[1] * qy + kr[2] * qz
    ky = kr[3] * qx + kr[4] * qy + kr[5] * qz
    kz = kr[6] * qx + kr[7] * qy + kr[8] * qz
    wx = eta * kx + (qy * kz - qz * ky)
    wy = eta * ky + (qz * kx - qx * kz)
    wz = eta * kz + (qx * ky - qy * kx)
    v_r = 2.0 * (qx * kx + qy * ky + qz * kz)
    grx = -2.0 * (rot[0] * wx + rot[1] * wy + rot[2] * wz)
    gry = -2.0 * (rot[3] * wx + rot[4] * wy + rot[5] * wz)
    grz = -2.0 * (rot[6] * wx + rot[7] * wy + rot[8] * wz)
    out[12], out[13], out[14] = -gx, -gy, -gz
    out[15], out[16], out[17] = -(gtx + grx), -(gty + gry), -(gtz + grz)
    wrench = out[o_wr:o_wr + 6]
    for k in range(6):
        wrench[k] = out[12 + k]
    if gcomp:
        wgx, wgy, wgz = fp[o_w], fp[o_w + 1], fp[o_w + 2]
        cmx, cmy, cmz = fp[o_com], fp[o_com + 1], fp[o_com + 2]
        lx = rot[0] * cmx + rot[1] * cmy + rot[2] * cmz
        ly = rot[3] * cmx + rot[4] * cmy + rot[5] * cmz
        lz = rot[6] * cmx + rot[7] * cmy + rot[8] * cmz
        wrench[0] = out[12] + wgx
        wrench[1] = out[13] + wgy
        wrench[2] = out[14] + wgz
        wrench[3] = out[15] + (ly * wgz - lz * wgy)
        wrench[4] = out[16] + (lz * wgx - lx * wgz)
        wrench[5] = out[17] + (lx * wgy - ly * wgx)
    out[o_s] = v_t + v_r
    out[o_s + 1] = v_c
    out[o_s + 2] = cond
    # -- internal forces into z[6 + n:] and out.internal --------------------------------
    o_z = 6 + n
    if not use_if:
        for i in range(n):
            for j in range(3):
                z[o_z + 3 * i + j] = -(weighted[i, j] - (wmx if j == 0 else
                                                         (wmy if j == 1 else wmz)))
            out[o_int + i] = fp[o_kc + i] * (lengths[i] - fp[o_lr + i])
        return 0
    if n > 6:
        return 1
    grasp = np.empty((6, n))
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
                return 1
    s = np.empty(n)
    vt = np.empty((n, n))
    if not _svd_rows(grasp, 6, n, s, vt):
        return 1
    f = np.empty(n)
    for i in range(n):
        f[i] = fp[o_fi + i]
    if s[0] > 0.0:
        log_tol = math.log10(rank_tol)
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
            cc_ = 0.0
            for j in range(n):
                cc_ += vt[r, j] * fp[o_fi + j]
            cc_ *= w
            for j in range(n):
                f[j] -= vt[r, j] * cc_
    for i in range(n):
        x = f[i]
        if 0.0 > x:
            x = 0.0
        if tip_limit < x:
            x = tip_limit
        f[i] = x
        out[o_int + i] = x
    for k in range(6):
        acc = 0.0
        for i in range(n):
            acc += grasp[k, i] * f[i]
        wrench[k] -= acc
    for i in range(n):
        for j in range(3):
            z[o_z + 3 * i + j] = -(normals[i, j] * f[i])
    return 0


@numba.njit(**_JIT)
def tick_post(rows, minv, jac, q, qd, gravity, use_if, ip, fp, z, tau0, out):
    """Damping, null space and torques (after minv = M^-1 rows); 0, or 1 = use Python."""
    n, nv = ip[0], ip[1]
    kt_diag, kr_diag = ip[7] != 0, ip[8] != 0
    o_kc = 18
    o_sc = o_kc + 3 * n
    torque_limit = fp[o_sc + 2]
    o_tr = o_sc + 9
    o_ma = o_tr + 6 + n
    o_nl = o_ma + 6 + n
    null_k, null_c3, null_d, alpha = fp[o_nl], fp[o_nl + 1], fp[o_nl + 2], fp[o_nl + 3]
    o_tau = 22 + n
    o_ts = o_tau + nv
    o_wr = o_ts + nv
    o_s = o_wr + 6
    rot = out[3:12]
    # -- damping ----------------------------------------------------------------------
    kx = np.empty(6 + n)
    _diag_rkrt(rot, fp, 0, kt_diag, kx, 0)
    _diag_rkrt(rot, fp, 9, kr_diag, kx, 3)
    for i in range(n):
        kx[6 + i] = fp[o_kc + i]
    for r in range(6 + n):
        im = 0.0
        vel = 0.0
        for col in range(nv):
            im += rows[r, col] * minv[r, col]
        for col in range(nv):
            vel += rows[r, col] * qd[col]
        if im == 0.0:
            return 1
        rad = (1.0 / im + fp[o_ma + r]) * kx[r]
        if rad < 0.0:
            return 1
        w = out[o_wr + r] if r < 6 else 0.0
        z[r] = w - (fp[o_tr + r] * math.sqrt(rad)) * vel
    # -- null space -------------------------------------------------------------------
    ssq = 0.0
    for i in range(n):
        o = 4 * i
        res = q[o + 2] - alpha * q[o + 3]
        ssq += res * res
        tau0[o] = -0.0 - null_d * qd[o]
        tau0[o + 1] = -0.0 - null_d * qd[o + 1]
        tau0[o + 2] = -(null_k * res) - null_d * qd[o + 2]
        tau0[o + 3] = -(null_c3 * res) - null_d * qd[o + 3]
    nn = 3 * n
    o_j = 6 + n
    amat = np.empty((nn, nn))
    rhs = np.empty(nn)
    for i in range(nn):
        acc_b = 0.0
        for col in range(nv):
            acc_b += minv[o_j + i, col] * tau0[col]
        rhs[i] = acc_b
        for j in range(nn):
            acc = 0.0
            for col in range(nv):
                acc += minv[o_j + i, col] * jac[j, col]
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
            return 1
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
        return 1
    for i in range(nn):
        z[o_j + i] -= rhs[i]
    v_n = 0.5 * null_k * ssq
    # -- torques ------------------------------------------------------------------------
    sat = 0.0
    m_rows = 6 + 4 * n
    for col in range(nv):
        acc = 0.0
        for r in range(m_rows):
            acc += rows[r, col] * z[r]
        t = acc + tau0[col]
        t = t + gravity[col]
        out[o_tau + col] = t
        x = t
        if x < -torque_limit:
            x = -torque_limit
        if x > torque_limit:
            x = torque_limit
        out[o_ts + col] = x
        if x != t:
            sat = 1.0
    pot = out[o_s] if use_if else out[o_s] + out[o_s + 1]
    out[o_s + 3] = pot + v_n
    out[o_s + 4] = sat
    return 0


# -- the whole tick in one call: MuJoCo's C API from compiled code -----------------------------
# IpcController.compute on the compiled path would otherwise be a chain of ~15 Python-level
# calls (the hand model's mj_kinematics ... mj_jac through the bindings, tick_pre, mj_solveM,
# tick_post), each ~0.5-2 us of call overhead around microseconds of arithmetic. tick_full
# makes the same calls in the same order on the same memory from one compiled function: the
# MuJoCo routines of the library the mujoco package itself loaded, declared with their C
# signatures from mujoco.h, so the results are bit-identical to the Python-level sequence
# (tests/unit/test_tick_fused.py). It lives in this file on purpose: numba's cache of a
# function is invalidated by changes of its own file only, and tick_full calls tick_pre
# and tick_post.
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


#: whether tick_full (MuJoCo's C API from compiled code) is available
HAVE_TICK_FULL = _load_mujoco_library()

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


def _tick_full(m, d, q, qd, neg_tip_radius, use_offsets, qpos, qvel, site_xpos, site_idx,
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


# compiled at import (explicit signature; from numba's cache after the first time), and only
# when the library's symbols can be resolved; None: the controller keeps the two kernels
tick_full = numba.njit(_TICK_FULL_SIG, **_JIT)(_tick_full) if HAVE_TICK_FULL else None
