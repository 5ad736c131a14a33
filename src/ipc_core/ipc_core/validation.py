"""Small validators shared by the frozen config dataclasses.

They raise :class:`~ipc_core.errors.ConfigError` with a message of the form
``"<owner>.<field> = <value>: must be <rule>"`` so a user sees what to fix.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from .errors import ConfigError


def fail(owner: str, field: str, value: object, rule: str) -> ConfigError:
    """Build the project's standard config error message."""
    return ConfigError(f"{owner}.{field} = {value!r}: must be {rule}")


def finite_vector(owner: str, field: str, value: Sequence[float] | NDArray[np.float64],
                  size: int | None = None) -> NDArray[np.float64]:
    """Return ``value`` as a finite float vector, optionally of a given size."""
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise fail(owner, field, value, "a vector of numbers") from exc
    if size is not None and arr.size != size:
        raise fail(owner, field, value, f"a vector of {size} numbers")
    if not np.all(np.isfinite(arr)):
        raise fail(owner, field, value, "finite")
    return arr


def positive(owner: str, field: str, value: float, *, allow_zero: bool = False) -> float:
    """Check a finite scalar is > 0 (or >= 0 with ``allow_zero``)."""
    v = float(value)
    ok = np.isfinite(v) and (v >= 0.0 if allow_zero else v > 0.0)
    if not ok:
        raise fail(owner, field, value, ">= 0" if allow_zero else "> 0")
    return v


def in_range(owner: str, field: str, value: float, lo: float, hi: float) -> float:
    """Check a finite scalar lies in the closed interval [lo, hi]."""
    v = float(value)
    if not (np.isfinite(v) and lo <= v <= hi):
        raise fail(owner, field, value, f"in [{lo}, {hi}]")
    return v


def spd_matrix(owner: str, field: str, value: Sequence[float] | NDArray[np.float64],
               n: int) -> NDArray[np.float64]:
    """Accept a diagonal (n values) or a full n x n matrix; require symmetric positive definite.

    Returns the full n x n matrix.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise fail(owner, field, value, f"{n} diagonal values or an {n}x{n} matrix") from exc
    if arr.shape == (n,):
        mat = np.diag(arr)
    elif arr.shape == (n, n):
        mat = arr.copy()
    elif arr.size == n * n:
        mat = arr.reshape(n, n)
    else:
        raise fail(owner, field, value, f"{n} diagonal values or an {n}x{n} matrix")
    if not np.all(np.isfinite(mat)):
        raise fail(owner, field, value, "finite")
    if not np.allclose(mat, mat.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(mat).max())):
        raise fail(owner, field, value, "symmetric")
    if np.linalg.eigvalsh(mat).min() <= 0.0:
        raise fail(owner, field, value, "positive definite (all eigenvalues > 0)")
    return mat
