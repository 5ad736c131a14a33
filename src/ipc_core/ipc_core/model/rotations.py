"""Rotation helpers on top of MuJoCo's own quaternion routines (w, x, y, z convention)."""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray


def mat_to_quat(rot: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit quaternion (w, x, y, z) of a rotation matrix, with w >= 0."""
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rot, dtype=float).reshape(9))
    return quat if quat[0] >= 0.0 else -quat


def quat_to_mat(quat: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation matrix of a (not necessarily normalized) quaternion (w, x, y, z)."""
    q = np.asarray(quat, dtype=float)
    q = q / np.linalg.norm(q)
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, q)
    return mat.reshape(3, 3)


def axis_angle_to_mat(axis: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    """Rotation by ``angle`` [rad] about ``axis``."""
    quat = np.empty(4)
    mujoco.mju_axisAngle2Quat(quat, np.asarray(axis, dtype=float), float(angle))
    return quat_to_mat(quat)


def rotation_angle(rot_a: NDArray[np.float64], rot_b: NDArray[np.float64]) -> float:
    """Angle [rad] of the relative rotation rot_a^T rot_b."""
    c = 0.5 * (np.trace(rot_a.T @ rot_b) - 1.0)
    return float(np.arccos(np.clip(c, -1.0, 1.0)))
