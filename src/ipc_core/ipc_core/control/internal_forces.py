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


# -- internal forces inside the friction cones ('friction_cone' mode of IPC-IF) -------------
#: relative slack of :func:`cone_held`: the scale is a root of the cone's boundary, where the
#: two sides agree to rounding only
CONE_TOLERANCE = 1e-9


def _cone_parts(force: NDArray[np.float64], normal_in: NDArray[np.float64]
                ) -> tuple[float, NDArray[np.float64]]:
    """(normal component, tangential part) of ``force`` about the unit of ``normal_in``."""
    unit = normal_in / math.sqrt(float(normal_in @ normal_in))
    c = float(unit @ force)
    return c, force - c * unit


def cone_entry(base: NDArray[np.float64], direction: NDArray[np.float64],
               normal_in: NDArray[np.float64], mu: float) -> float:
    """The smallest s >= 0 with base + s direction inside the friction cone |f_t| <= mu f_n
    about ``normal_in`` (inward, any length); inf when no s >= 0 gives one.

    phi(s) = mu f_n(s) - |f_t(s)| is concave in s (affine minus a norm of an affine map), so
    the cone holds on one interval of s. Where it fails at s = 0, that interval begins at the
    smallest root s >= 0 of the quadratic Q(s) = mu^2 f_n(s)^2 - |f_t(s)|^2 on the branch
    f_n(s) >= 0 (Q's other roots lie on the mirrored cone f_n < 0).
    """
    c0, t0 = _cone_parts(base, normal_in)
    c1, t1 = _cone_parts(direction, normal_in)
    if mu * c0 >= math.sqrt(float(t0 @ t0)):
        return 0.0
    mu2 = mu * mu
    qa = mu2 * c1 * c1 - float(t1 @ t1)
    qb = 2.0 * (mu2 * c0 * c1 - float(t0 @ t1))
    qc = mu2 * c0 * c0 - float(t0 @ t0)
    disc = qb * qb - 4.0 * qa * qc
    if disc < 0.0:
        return math.inf
    q = -0.5 * (qb + math.copysign(math.sqrt(disc), qb))  # the roots q / qa and qc / q
    roots = ([q / qa] if qa != 0.0 else []) + ([qc / q] if q != 0.0 else [])
    entry = math.inf
    for r in roots:
        if 0.0 <= r < entry and c0 + r * c1 >= 0.0:
            entry = r
    return entry


def friction_cone_scale(base: NDArray[np.float64], direction: NDArray[np.float64],
                        normals_in: NDArray[np.float64], mu: float, s_max: float) -> float:
    """The smallest s in [0, s_max] with every contact force base_i + s direction_i (N, 3)
    inside its friction cone of coefficient ``mu`` about ``normals_in`` (N, 3, inward).

    The max over the contacts of :func:`cone_entry`, capped at ``s_max``. A contact no s
    helps (its direction outside its cone) asks for s_max: the cap is then the answer, as it
    is the limit of that contact's entry as its direction leaves the cone, so s stays
    continuous in the forces. Whether the cones hold at the result: :func:`cone_held`.
    """
    s = 0.0
    for i in range(base.shape[0]):
        s = max(s, cone_entry(base[i], direction[i], normals_in[i], mu))
    return min(s, s_max)


def cone_held(forces: NDArray[np.float64], normals_in: NDArray[np.float64], mu: float) -> bool:
    """Every force (N, 3) satisfies |f_t| <= mu f_n about its inward normal (N, 3), within
    CONE_TOLERANCE of its magnitude."""
    for i in range(forces.shape[0]):
        c, t = _cone_parts(forces[i], normals_in[i])
        tn = math.sqrt(float(t @ t))
        if mu * c - tn < -CONE_TOLERANCE * (mu * abs(c) + tn):
            return False
    return True
