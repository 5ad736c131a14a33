"""The designed potentials of IPC (eqs. 3.49-3.51) and their gradients.

Each function returns the potential and its gradient with respect to the virtual frame's
velocity coordinates (x_o_dot, omega_o), both in the palm frame, so that

    dV/dtheta = J_xo^T grad_pos + J_o,r^T grad_omega

(the connection potential returns its gradient with respect to the fingertips instead). The
thesis's 3.63/3.66 mix transposes; the forms below are derived from V directly and proved
against central finite differences in ``tests/unit/test_gradients.py``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .rotations import mat_to_quat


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
    err = pos - pos_des
    err_b = rot.T @ err
    k_err = stiffness @ err_b
    grad_pos = rot @ k_err
    return 0.5 * float(err_b @ k_err), grad_pos, np.cross(grad_pos, err)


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
    quat = mat_to_quat(rot.T @ rot_des)
    eta, eps = quat[0], quat[1:]
    k_eps = stiffness @ eps
    grad_omega = -2.0 * (rot @ (eta * k_eps + np.cross(eps, k_eps)))
    return 2.0 * float(eps @ k_eps), grad_omega, eps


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
    delta = tips - tips.mean(axis=0)
    lengths = np.sqrt(np.einsum("ij,ij->i", delta, delta))
    units = delta / lengths[:, None]
    stretch = stiffness * (lengths - rest_length)
    weighted = stretch[:, None] * units
    grad = weighted - weighted.mean(axis=0)
    return 0.5 * float(stretch @ (lengths - rest_length)), grad, lengths, units


def nullspace_coupling(q: NDArray[np.float64], stiffness: float, alpha: float,
                       n_fingers: int) -> tuple[float, NDArray[np.float64]]:
    """V_N = 1/2 K_N sum_i (theta_i3 - alpha theta_i4)^2 (the subtask of eq. 3.83).

    Returns:
        (V, dV/dtheta (4N,)).
    """
    qf = q.reshape(n_fingers, 4)
    residual = qf[:, 2] - alpha * qf[:, 3]
    grad = np.zeros((n_fingers, 4))
    grad[:, 2] = stiffness * residual
    grad[:, 3] = -alpha * stiffness * residual
    return 0.5 * stiffness * float(residual @ residual), grad.reshape(-1)


