"""The virtual object frame H_o built from the fingertip positions (eqs. 3.42-3.46).

Position: the mean of the fingertips. Orientation from two finger pairs (a, b), (c, d) with
u = x_a - x_b and v = x_c - x_d::

    r1 = normalize(u/|u| + v/|v|),  r3 = normalize(u x v),  r2 = r3 x r1.

The angular velocity of any orthonormal frame with columns r_k is
omega = 1/2 sum_k r_k x r_k_dot, which gives the rotational Jacobian without differentiating a
rotation matrix; see :func:`virtual_frame`. Everything is in the palm (world) frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


def skew(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """[v x], the cross-product matrix (eq. 3.6)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _unit_and_projector(a: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                         NDArray[np.float64], float]:
    norm = float(np.sqrt(a @ a))
    unit = a / norm
    return unit, (np.eye(3) - np.outer(unit, unit)) / norm, norm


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
    (a, b), (c, d) = pairs
    u = tips[a] - tips[b]
    v = tips[c] - tips[d]
    if u @ u == 0.0 or v @ v == 0.0:
        raise FloatingPointError("virtual frame undefined: coincident fingertips")
    uh, pu, _ = _unit_and_projector(u)
    vh, pv, _ = _unit_and_projector(v)
    r1t = uh + vh
    r3t = np.cross(u, v)
    if r1t @ r1t < 1e-24 or r3t @ r3t < 1e-24 * (u @ u) * (v @ v):
        raise FloatingPointError("virtual frame undefined: fingertip pairs are parallel")
    r1, p1, n1 = _unit_and_projector(r1t)
    r3, p3, n3 = _unit_and_projector(r3t)
    r2 = np.cross(r3, r1)
    # derivatives of r1, r3 with respect to u and v
    dr1_du, dr1_dv = p1 @ pu, p1 @ pv
    dr3_du, dr3_dv = -p3 @ skew(v), p3 @ skew(u)
    s1, s2, s3 = skew(r1), skew(r2), skew(r3)
    # r2 = r3 x r1 -> dr2 = -[r1 x] dr3 + [r3 x] dr1
    dr2_du = -s1 @ dr3_du + s3 @ dr1_du
    dr2_dv = -s1 @ dr3_dv + s3 @ dr1_dv
    d_omega_du = 0.5 * (s1 @ dr1_du + s2 @ dr2_du + s3 @ dr3_du)
    d_omega_dv = 0.5 * (s1 @ dr1_dv + s2 @ dr2_dv + s3 @ dr3_dv)
    sin_uv = n3 / (np.sqrt(u @ u) * np.sqrt(v @ v))
    return VirtualFrame(pos=tips.mean(axis=0), rot=np.column_stack([r1, r2, r3]),
                        d_omega_du=d_omega_du, d_omega_dv=d_omega_dv,
                        conditioning=float(min(sin_uv, 0.5 * n1)))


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
