"""IPC-IF: normal internal forces projected into the null space of the grasp matrix (3.4.1).

With inward contact normals n_i and lever arms r_i = p_i - x_o (the thesis's 3.101 prints the
unit vector; the lever arm is the vector itself), the grasp matrix of the normal directions is

    G = [ n_1 ... n_N ; r_1 x n_1 ... r_N x n_N ]   (6 x N)

and the desired normal magnitudes f_s are projected as f = (I - G^+ G) f_s, so that G f = 0:
the internal forces squeeze the object without a resultant wrench. The joint torques are
tau = J_H^T n f (3.105 with the normals restored).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def grasp_matrix(normals_in: NDArray[np.float64], points: NDArray[np.float64],
                 origin: NDArray[np.float64]) -> NDArray[np.float64]:
    """G (6, N) of unit inward normals (N, 3) applied at ``points`` (N, 3) about ``origin``."""
    lever = points - origin
    return np.vstack([normals_in.T, np.cross(lever, normals_in).T])


def null_projector(grasp: NDArray[np.float64], rank_tol: float) -> NDArray[np.float64]:
    """I - G^+ G with a soft rank decision.

    Pure normal forces balance exactly only for special geometry (concurrent normals on a
    sphere, opposed faces of a box); a measured normal that is a little off that geometry
    (stale, noisy, a contact rolling along the finger) adds a tiny singular value to G and,
    with a hard pseudo-inverse, would suddenly remove a whole internal-force mode. Here a
    singular direction with s >= 10 rank_tol s_max is removed completely, one with
    s <= rank_tol s_max is kept, and in between the removal blends smoothly (in log s), so the
    internal forces stay continuous in the geometry. Exactly degenerate directions (s = 0)
    are always kept, so G f = 0 holds exactly for the ideal geometry.
    """
    _, s, vt = np.linalg.svd(grasp, full_matrices=True)
    n = grasp.shape[1]
    if s.size == 0 or s[0] <= 0.0:
        return np.eye(n)
    ratio = np.maximum(s / s[0], 1e-300)
    x = np.clip((np.log10(ratio) - np.log10(rank_tol)), 0.0, 1.0)
    removal = x * x * (3.0 - 2.0 * x)
    rows = vt[: s.size]
    return np.eye(n) - (rows.T * removal) @ rows


def internal_forces(normals_in: NDArray[np.float64], points: NDArray[np.float64],
                    origin: NDArray[np.float64], desired: NDArray[np.float64],
                    rank_tol: float = 0.01) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Projected normal force magnitudes f (N,) and the fingertip forces n f, shape (N, 3)."""
    grasp = grasp_matrix(normals_in, points, origin)
    magnitudes = null_projector(grasp, rank_tol) @ desired
    return magnitudes, normals_in * magnitudes[:, None]
