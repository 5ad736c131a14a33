"""The designed potentials of IPC (eqs. 3.49-3.51) and their gradients.

Each function returns the potential and its gradient with respect to the virtual frame's
velocity coordinates (x_o_dot, omega_o), both in the palm frame, so that

    dV/dtheta = J_xo^T grad_pos + J_o,r^T grad_omega

(the connection potential returns its gradient with respect to the fingertips instead). The
thesis's 3.63/3.66 mix transposes; the forms below are derived from V directly and proved
against central finite differences in ``tests/unit/test_gradients.py``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..model.hand_description import HandDescription, thesis_hand
from ..model.rotations import mat_to_quat


def _translational_f(pos: list[float], rot: list[float], pos_des: list[float],
                     stiffness: list[float]) -> tuple[float, list[float], list[float]]:
    """:func:`translational` on floats: rot and stiffness row-major (9)."""
    ex, ey, ez = pos[0] - pos_des[0], pos[1] - pos_des[1], pos[2] - pos_des[2]
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = rot
    bx = r0 * ex + r3 * ey + r6 * ez  # R^T e
    by = r1 * ex + r4 * ey + r7 * ez
    bz = r2 * ex + r5 * ey + r8 * ez
    k = stiffness
    kx = k[0] * bx + k[1] * by + k[2] * bz
    ky = k[3] * bx + k[4] * by + k[5] * bz
    kz = k[6] * bx + k[7] * by + k[8] * bz
    gx = r0 * kx + r1 * ky + r2 * kz
    gy = r3 * kx + r4 * ky + r5 * kz
    gz = r6 * kx + r7 * ky + r8 * kz
    return (0.5 * (bx * kx + by * ky + bz * kz), [gx, gy, gz],
            [gy * ez - gz * ey, gz * ex - gx * ez, gx * ey - gy * ex])


def translational(pos: NDArray[np.float64], rot: NDArray[np.float64],
                  pos_des: NDArray[np.float64], stiffness: NDArray[np.float64]
                  ) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
    """V_o,t = 1/2 e^T R K R^T e with e = x_o - x_o,des (eq. 3.49).

    K is expressed in the virtual frame. With e_b = R^T e one has
    d/dt e_b = R^T (x_o_dot + [e x] omega), hence

        grad_pos = R K e_b,   grad_omega = grad_pos x e.

    Returns:
        (V, grad_pos (3,), grad_omega (3,)).
    """
    value, grad_pos, grad_omega = _translational_f(
        np.asarray(pos, dtype=float).tolist(), np.asarray(rot, dtype=float).ravel().tolist(),
        np.asarray(pos_des, dtype=float).tolist(),
        np.asarray(stiffness, dtype=float).ravel().tolist())
    return value, np.array(grad_pos), np.array(grad_omega)


def _rotational_f(quat: list[float], rot: list[float], stiffness: list[float]
                  ) -> tuple[float, list[float]]:
    """:func:`rotational` on floats from quat(R_o^T R_des); returns (V, grad_omega)."""
    eta, ex, ey, ez = quat
    k = stiffness
    kx = k[0] * ex + k[1] * ey + k[2] * ez
    ky = k[3] * ex + k[4] * ey + k[5] * ez
    kz = k[6] * ex + k[7] * ey + k[8] * ez
    wx = eta * kx + (ey * kz - ez * ky)
    wy = eta * ky + (ez * kx - ex * kz)
    wz = eta * kz + (ex * ky - ey * kx)
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = rot
    return (2.0 * (ex * kx + ey * ky + ez * kz),
            [-2.0 * (r0 * wx + r1 * wy + r2 * wz), -2.0 * (r3 * wx + r4 * wy + r5 * wz),
             -2.0 * (r6 * wx + r7 * wy + r8 * wz)])


def rotational(rot: NDArray[np.float64], rot_des: NDArray[np.float64],
               stiffness: NDArray[np.float64]
               ) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
    """V_o,r = 2 eps^T K eps, eps the vector part of quat(R_o^T R_des) (eq. 3.50).

    R_e = R_o^T R_des evolves as R_e_dot = -[omega_b x] R_e with omega_b = R_o^T omega, so
    eps_dot = -1/2 (eta I - [eps x]) omega_b and

        grad_omega = -2 R_o (eta I + [eps x]) K eps.

    For small errors this is a torque K * angle, i.e. K is in [N m / rad]. V and the gradient
    are invariant to the quaternion's sign.

    Returns:
        (V, grad_omega (3,), eps (3,)).
    """
    rot = np.asarray(rot, dtype=float)
    quat = mat_to_quat(rot.T @ rot_des)
    value, grad_omega = _rotational_f(quat.tolist(), rot.ravel().tolist(),
                                      np.asarray(stiffness, dtype=float).ravel().tolist())
    return value, np.array(grad_omega), quat[1:]


def connection(tips: NDArray[np.float64], stiffness: NDArray[np.float64],
               rest_length: NDArray[np.float64]
               ) -> tuple[float, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """V_conn = 1/2 sum_i k_i (|x_i - x_o| - l_i)^2 (eq. 3.51).

    Args:
        tips: fingertip positions (N, 3).
        stiffness: k_i (N,).
        rest_length: l_i (N,).

    Returns:
        (V, grad_tips (N, 3) = dV/dx_i, lengths |dx_i| (N,), unit directions (N, 3)).
        The spring force on fingertip i is -k_i (|dx_i| - l_i) u_i; grad_tips sums to zero,
        so the springs never exert a resultant force on the grasp.
    """
    value, grad, lengths, units = _connection_f(
        np.asarray(tips, dtype=float).tolist(), np.asarray(stiffness, dtype=float).tolist(),
        np.asarray(rest_length, dtype=float).tolist())
    return value, np.array(grad), np.array(lengths), np.array(units)


def _connection_f(tips: list[list[float]], stiffness: list[float], rest_length: list[float]
                  ) -> tuple[float, list[list[float]], list[float], list[list[float]]]:
    """:func:`connection` on nested float lists (same summation order as numpy's)."""
    n = len(tips)
    mx, my, mz = tips[0]
    for t in tips[1:]:
        mx += t[0]
        my += t[1]
        mz += t[2]
    mx, my, mz = mx / n, my / n, mz / n
    lengths, units, weighted = [], [], []
    value = 0.0
    for i, t in enumerate(tips):
        dx, dy, dz = t[0] - mx, t[1] - my, t[2] - mz
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        ux, uy, uz = dx / length, dy / length, dz / length
        ext = length - rest_length[i]
        stretch = stiffness[i] * ext
        value += stretch * ext
        lengths.append(length)
        units.append([ux, uy, uz])
        weighted.append((stretch * ux, stretch * uy, stretch * uz))
    wx, wy, wz = weighted[0]
    for w in weighted[1:]:
        wx += w[0]
        wy += w[1]
        wz += w[2]
    wx, wy, wz = wx / n, wy / n, wz / n
    grad = [[w[0] - wx, w[1] - wy, w[2] - wz] for w in weighted]
    return 0.5 * value, grad, lengths, units


def coupling_potential(q: NDArray[np.float64], stiffness: float, joint: NDArray[np.int64],
                       follows: NDArray[np.int64], ratio: NDArray[np.float64]
                       ) -> tuple[float, NDArray[np.float64]]:
    """V_N = 1/2 K_N sum_c (theta_joint[c] - ratio[c] theta_follows[c])^2, the null-space
    subtask of eq. 3.83 on the hand's couplings (``HandDescription.coupling_indices``).

    Args:
        q: joint angles (n_joints,).
        stiffness: K_N.
        joint, follows: joint indices of each coupling (C,).
        ratio: each coupling's ratio (C,).

    Returns:
        (V, dV/dtheta (n_joints,)).
    """
    q = np.asarray(q, dtype=float)
    ratio = np.asarray(ratio, dtype=float)
    residual = q[joint] - ratio * q[follows]
    grad = np.zeros(q.shape[0])
    np.add.at(grad, joint, stiffness * residual)
    np.add.at(grad, follows, (-ratio * stiffness) * residual)
    return 0.5 * stiffness * float(residual @ residual), grad


def nullspace_coupling(q: NDArray[np.float64], stiffness: float, alpha: float,
                       hand: HandDescription | int) -> tuple[float, NDArray[np.float64]]:
    """:func:`coupling_potential` on a hand's couplings, their ratios times ``alpha``.

    Args:
        q: joint angles (n_joints,).
        stiffness: K_N.
        alpha: the factor on the ratios (theta_3 = alpha theta_4 on the thesis hand).
        hand: the hand, or a number of fingers N for the thesis hand with N fingers.

    Returns:
        (V, dV/dtheta (n_joints,)).
    """
    if isinstance(hand, int):
        hand = thesis_hand(hand)
    joint, follows, ratio = hand.coupling_indices
    return coupling_potential(q, stiffness, joint, follows, alpha * ratio)
