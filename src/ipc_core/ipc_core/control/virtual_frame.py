"""The virtual object frame H_o built from the fingertip positions (eqs. 3.42-3.46).

Position: the mean of the fingertips. Orientation from two finger pairs (a, b), (c, d) with
u = x_a - x_b and v = x_c - x_d::

    r1 = normalize(u/|u| + v/|v|),  r3 = normalize(u x v),  r2 = r3 x r1.

The angular velocity of any orthonormal frame with columns r_k is
omega = 1/2 sum_k r_k x r_k_dot, which gives the rotational Jacobian without differentiating a
rotation matrix; see :func:`virtual_frame`. Everything is in the palm (world) frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


def skew(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """[v x], the cross-product matrix (eq. 3.6)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _frame_floats(tips: list[list[float]], pairs: tuple[tuple[int, int], tuple[int, int]]
                  ) -> tuple[list[float], list[float], list[float], list[float], float]:
    """The virtual frame in plain float arithmetic (3-vectors are far cheaper as floats).

    Args:
        tips: fingertip positions as nested lists (N rows of 3).
        pairs: the frame pairs.

    Returns:
        (pos (3), rot row-major (9), d_omega_du row-major (9), d_omega_dv row-major (9),
        conditioning).

    The derivative matrices use the closed form of
    d omega = 1/2 sum_k [r_k x] dr_k with dr2 = -[r1 x] dr3 + [r3 x] dr1 for a right-handed
    orthonormal frame ([r2 x][r3 x] = r3 r2^T, [r2 x][r1 x] = r1 r2^T, r3 . v = r3 . u = 0):

        d omega/du = 1/2 [([r1 x] + r3 r2^T - m_u uh^T) / (|r1t| |u|)
                          - (v r3^T - r1 (r2 x v)^T) / |r3t|],
        d omega/dv = 1/2 [([r1 x] + r3 r2^T - m_v vh^T) / (|r1t| |v|)
                          + (u r3^T - r1 (r2 x u)^T) / |r3t|],

    with m_w = r1 x wh + (r2 . wh) r3. This is the same quantity as the projector-and-skew
    products of the derivation, to rounding.
    """
    (a, b), (c, d) = pairs
    ta, tb, tc, td = tips[a], tips[b], tips[c], tips[d]
    ux, uy, uz = ta[0] - tb[0], ta[1] - tb[1], ta[2] - tb[2]
    vx, vy, vz = tc[0] - td[0], tc[1] - td[1], tc[2] - td[2]
    uu = ux * ux + uy * uy + uz * uz
    vv = vx * vx + vy * vy + vz * vz
    if uu == 0.0 or vv == 0.0:
        raise FloatingPointError("virtual frame undefined: coincident fingertips")
    nu, nv = math.sqrt(uu), math.sqrt(vv)
    uhx, uhy, uhz = ux / nu, uy / nu, uz / nu
    vhx, vhy, vhz = vx / nv, vy / nv, vz / nv
    ax, ay, az = uhx + vhx, uhy + vhy, uhz + vhz            # r1 tilde
    cx, cy, cz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx  # r3 tilde = u x v
    aa = ax * ax + ay * ay + az * az
    cc = cx * cx + cy * cy + cz * cz
    if aa < 1e-24 or cc < 1e-24 * uu * vv:
        raise FloatingPointError("virtual frame undefined: fingertip pairs are parallel")
    n1, n3 = math.sqrt(aa), math.sqrt(cc)
    r1x, r1y, r1z = ax / n1, ay / n1, az / n1
    r3x, r3y, r3z = cx / n3, cy / n3, cz / n3
    r2x, r2y, r2z = r3y * r1z - r3z * r1y, r3z * r1x - r3x * r1z, r3x * r1y - r3y * r1x
    i3 = 1.0 / n3
    # shared part [r1 x] + r3 r2^T (row-major)
    s00, s01, s02 = r3x * r2x, r3x * r2y - r1z, r3x * r2z + r1y
    s10, s11, s12 = r3y * r2x + r1z, r3y * r2y, r3y * r2z - r1x
    s20, s21, s22 = r3z * r2x - r1y, r3z * r2y + r1x, r3z * r2z
    out = []
    for (hx, hy, hz), (wx, wy, wz), inv1, sgn in (
            ((uhx, uhy, uhz), (vx, vy, vz), 1.0 / (n1 * nu), -1.0),
            ((vhx, vhy, vhz), (ux, uy, uz), 1.0 / (n1 * nv), 1.0)):
        k = r2x * hx + r2y * hy + r2z * hz
        mx = r1y * hz - r1z * hy + k * r3x
        my = r1z * hx - r1x * hz + k * r3y
        mz = r1x * hy - r1y * hx + k * r3z
        zx, zy, zz = r2y * wz - r2z * wy, r2z * wx - r2x * wz, r2x * wy - r2y * wx
        f1, f3 = 0.5 * inv1, 0.5 * sgn * i3
        out.append([
            (s00 - mx * hx) * f1 + (wx * r3x - r1x * zx) * f3,
            (s01 - mx * hy) * f1 + (wx * r3y - r1x * zy) * f3,
            (s02 - mx * hz) * f1 + (wx * r3z - r1x * zz) * f3,
            (s10 - my * hx) * f1 + (wy * r3x - r1y * zx) * f3,
            (s11 - my * hy) * f1 + (wy * r3y - r1y * zy) * f3,
            (s12 - my * hz) * f1 + (wy * r3z - r1y * zz) * f3,
            (s20 - mz * hx) * f1 + (wz * r3x - r1z * zx) * f3,
            (s21 - mz * hy) * f1 + (wz * r3y - r1z * zy) * f3,
            (s22 - mz * hz) * f1 + (wz * r3z - r1z * zz) * f3])
    n = len(tips)
    px = py = pz = 0.0
    for i, t in enumerate(tips):  # same summation order as tips.mean(axis=0)
        if i == 0:
            px, py, pz = t[0], t[1], t[2]
        else:
            px += t[0]
            py += t[1]
            pz += t[2]
    sin_uv = n3 / (nu * nv)
    return ([px / n, py / n, pz / n], [r1x, r2x, r3x, r1y, r2y, r3y, r1z, r2z, r3z],
            out[0], out[1], float(min(sin_uv, 0.5 * n1)))


def _frame_arrays(tips: list[list[float]], pairs: tuple[tuple[int, int], tuple[int, int]]
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                             NDArray[np.float64], float, list[float], list[float]]:
    pos, rot, du, dv, cond = _frame_floats(tips, pairs)
    flat = np.array(pos + rot + du + dv)
    return (flat[0:3], flat[3:12].reshape(3, 3), flat[12:21].reshape(3, 3),
            flat[21:30].reshape(3, 3), cond, pos, rot)


@dataclass
class VirtualFrame:
    """H_o and its first derivatives.

    Attributes:
        pos: x_o, shape (3,).
        rot: R_o = [r1 r2 r3], shape (3, 3).
        d_omega_du: d omega / d u, shape (3, 3) (omega in the palm frame).
        d_omega_dv: d omega / d v, shape (3, 3).
        conditioning: in (0, 1]; 0 at the singularities (u = 0, v = 0, u parallel to v or
            u/|u| = -v/|v|). It is min(|sin angle(u, v)|, |u/|u| + v/|v||/2).
    """

    pos: NDArray[np.float64]
    rot: NDArray[np.float64]
    d_omega_du: NDArray[np.float64]
    d_omega_dv: NDArray[np.float64]
    conditioning: float


def virtual_frame(tips: NDArray[np.float64], pairs: tuple[tuple[int, int], tuple[int, int]]
                  ) -> VirtualFrame:
    """Virtual frame of fingertip positions ``tips`` (N, 3); see the module docstring.

    Raises:
        FloatingPointError: when the frame is undefined (coincident or parallel fingertips);
            check :attr:`VirtualFrame.conditioning` of the previous tick to avoid it.
    """
    pos, rot, d_du, d_dv, cond, _, _ = _frame_arrays(np.asarray(tips, dtype=float).tolist(),
                                                      pairs)
    return VirtualFrame(pos=pos, rot=rot, d_omega_du=d_du, d_omega_dv=d_dv, conditioning=cond)


def virtual_frame_jacobians(frame: VirtualFrame, jac: NDArray[np.float64], n_fingers: int,
                            pairs: tuple[tuple[int, int], tuple[int, int]]
                            ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """J_xo (3, 4N) and J_o,r (3, 4N): x_o_dot = J_xo theta_dot, omega_o = J_o,r theta_dot.

    Args:
        frame: the virtual frame.
        jac: positional hand Jacobian J_H, shape (3N, 4N).
        n_fingers: N.
        pairs: the frame pairs.
    """
    blocks = jac.reshape(n_fingers, 3, -1)
    (a, b), (c, d) = pairs
    j_pos = blocks.mean(axis=0)
    j_rot = frame.d_omega_du @ (blocks[a] - blocks[b]) + frame.d_omega_dv @ (blocks[c] - blocks[d])
    return j_pos, j_rot


def coordinate_map(frame: VirtualFrame, units: NDArray[np.float64],
                   pairs: tuple[tuple[int, int], tuple[int, int]]) -> NDArray[np.float64]:
    """C (6 + N, 3N) with [J_xo; J_o,r; J_conn] = C J_H.

    The rates of the frame position, the frame rotation and the connection lengths
    |x_i - x_o| are combinations of the fingertip velocities; C holds them. Its transpose
    distributes generalized forces z along those coordinates onto the fingertips:
    rows^T z = J_H^T (C^T z), so C^T z (3N) is the Cartesian fingertip force they command.

    Args:
        frame: the virtual frame.
        units: unit vectors from x_o to the fingertips (N, 3) (``potentials.connection``).
        pairs: the frame pairs.
    """
    units = np.asarray(units, dtype=float)
    n = units.shape[0]
    (a, b), (c, d) = pairs
    cmap = np.zeros((6 + n, 3 * n))
    for i in range(n):  # x_o is the mean of the fingertips
        cmap[0:3, 3 * i:3 * i + 3] = np.eye(3) / n
    for k, sign, dw in ((a, 1.0, frame.d_omega_du), (b, -1.0, frame.d_omega_du),
                        (c, 1.0, frame.d_omega_dv), (d, -1.0, frame.d_omega_dv)):
        cmap[3:6, 3 * k:3 * k + 3] += sign * dw
    # d|x_i - x_o| = u_i^T (dx_i - dx_o)
    cmap[6:] = -np.tile(units, (1, n)) / n
    for i in range(n):
        cmap[6 + i, 3 * i:3 * i + 3] += units[i]
    return cmap
