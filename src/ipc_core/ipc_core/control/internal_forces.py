"""IPC-IF: normal internal forces projected into the null space of the grasp matrix (3.4.1).

With inward contact normals n_i and lever arms r_i = p_i - x_o (the thesis's 3.101 prints the
unit vector; the lever arm is the vector itself), the grasp matrix of the normal directions is

    G = [ n_1 ... n_N ; r_1 x n_1 ... r_N x n_N ]   (6 x N)

and the desired normal magnitudes f_s are projected as f = (I - G^+ G) f_s, so that G f = 0:
the internal forces squeeze the object without a resultant wrench. The joint torques are
tau = J_H^T n f (3.105 with the normals restored).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

try:  # the gufunc behind np.linalg.svd; private, so fall back to the public call without it
    from numpy.linalg import _umath_linalg as _ul
    _SVD_F = _ul.svd_f
except (ImportError, AttributeError):  # pragma: no cover - depends on the numpy build
    _SVD_F = None


def grasp_matrix(normals_in: NDArray[np.float64], points: NDArray[np.float64],
                 origin: NDArray[np.float64]) -> NDArray[np.float64]:
    """G (6, N) of unit inward normals (N, 3) applied at ``points`` (N, 3) about ``origin``."""
    normals_in = np.asarray(normals_in, dtype=float)
    lever = np.asarray(points, dtype=float) - origin
    grasp = np.empty((6, normals_in.shape[0]))
    grasp[:3] = normals_in.T
    lx, ly, lz = lever.T
    nx, ny, nz = normals_in.T
    np.subtract(ly * nz, lz * ny, out=grasp[3])
    np.subtract(lz * nx, lx * nz, out=grasp[4])
    np.subtract(lx * ny, ly * nx, out=grasp[5])
    return grasp


_EYE: dict[int, NDArray[np.float64]] = {}


def _eye(n: int) -> NDArray[np.float64]:
    """A cached identity; never handed out (always used in an expression making a copy)."""
    eye = _EYE.get(n)
    if eye is None:
        eye = _EYE[n] = np.eye(n)
        eye.flags.writeable = False
    return eye


def _svd_full(grasp: NDArray[np.float64]
              ) -> tuple[NDArray[np.float64], NDArray[np.float64], bool]:
    """(s, vt, finite) of np.linalg.svd(grasp, full_matrices=True), minus its Python overhead.

    Calls the same LAPACK gufunc as numpy (identical bits); any non-finite result (a
    non-converged SVD, inf/nan input) is recomputed by np.linalg.svd itself, so errors and
    results are exactly numpy's. ``finite`` is True when s and vt are known to be finite.
    """
    if _SVD_F is not None and grasp.dtype == np.float64 and grasp.ndim == 2:
        with np.errstate(all="ignore"):
            _, s, vt = _SVD_F(grasp, signature="d->ddd")
        if math.isfinite(float(s @ s)) and math.isfinite(float(vt.ravel() @ vt.ravel())):
            return s, vt, True
    _, s, vt = np.linalg.svd(grasp, full_matrices=True)
    return s, vt, False


def _removal_weights(s_l: list[float], rank_tol: float) -> list[float]:
    """The soft rank decision of :func:`null_projector` on float singular values."""
    s0 = s_l[0]
    log_tol = math.log10(rank_tol)
    weights = []
    for value in s_l:
        x = math.log10(max(value / s0, 1e-300)) - log_tol
        x = 0.0 if x < 0.0 else (1.0 if x > 1.0 else x)
        weights.append(x * x * (3.0 - 2.0 * x))
    return weights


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
    grasp = np.asarray(grasp)
    s, vt, finite = _svd_full(grasp)
    n = grasp.shape[1]
    if s.size == 0 or s[0] <= 0.0:
        return np.eye(n)
    if finite:  # the same smoothstep on floats (a handful of values: cheaper than numpy)
        removal = np.array(_removal_weights(s.tolist(), rank_tol))
    else:
        ratio = np.maximum(s / s[0], 1e-300)
        x = np.clip((np.log10(ratio) - np.log10(rank_tol)), 0.0, 1.0)
        removal = x * x * (3.0 - 2.0 * x)
    rows = vt[: s.size]
    return _eye(n) - (rows.T * removal) @ rows


def internal_forces(normals_in: NDArray[np.float64], points: NDArray[np.float64],
                    origin: NDArray[np.float64], desired: NDArray[np.float64],
                    rank_tol: float = 0.01) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Projected normal force magnitudes f (N,) and the fingertip forces n f, shape (N, 3)."""
    grasp = grasp_matrix(normals_in, points, origin)
    magnitudes = null_projector(grasp, rank_tol) @ desired
    return magnitudes, normals_in * magnitudes[:, None]
