"""Closed-form forward kinematics of the DH chain of Table 3.1 (numpy).

This is an independent re-implementation of what the MuJoCo model computes, used to solve the
initial grasp and, in the tests, to prove that the generated MJCF is the thesis's DH chain.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..errors import ModelError
from .hand_description import DH_JOINTS, FingerSpec


def rot_z(angle: float) -> NDArray[np.float64]:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


ROT_X_HALF_PI = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def finger_frames(finger: FingerSpec, q: NDArray[np.float64]
                  ) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]],
                             NDArray[np.float64], NDArray[np.float64]]:
    """Joint axes/origins and the fingertip pose of one finger in the palm frame.

    Args:
        finger: the finger.
        q: its 4 joint angles [rad].

    Returns:
        (axes, origins, tip_position, tip_rotation): the world z axis of each joint (list of 4
        (3,) arrays), each joint's origin, the fingertip position (3,) and rotation (3, 3).
    """
    rot = rot_z(finger.base_yaw)
    pos = np.asarray(finger.base_pos, dtype=float).copy()
    l1, l2, l3 = finger.link_lengths
    axes, origins = [], []
    # joint 1 about the base z axis
    axes.append(rot[:, 2].copy())
    origins.append(pos.copy())
    rot = rot @ rot_z(q[0]) @ ROT_X_HALF_PI
    for k, length in enumerate((l1, l2, l3)):
        axes.append(rot[:, 2].copy())
        origins.append(pos.copy())
        rot = rot @ rot_z(q[k + 1])
        pos = pos + rot[:, 0] * length
    return axes, origins, pos, rot


def finger_tip_and_jacobian(finger: FingerSpec, q: NDArray[np.float64]
                            ) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                       NDArray[np.float64]]:
    """Fingertip position (3,), positional Jacobian (3, 4) and rotational Jacobian (3, 4)."""
    axes, origins, tip, _ = finger_frames(finger, q)
    jp = np.column_stack([np.cross(a, tip - o) for a, o in zip(axes, origins, strict=True)])
    jr = np.column_stack(axes)
    return tip, jp, jr


def hand_tips_and_jacobian(fingers: tuple[FingerSpec, ...], q: NDArray[np.float64]
                           ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """All fingertip positions (N, 3) and the block-diagonal positional J_H (3N, 4N) of DH
    fingers (:data:`DH_JOINTS` joints each; other fingers have no closed form: use
    :class:`~ipc_core.model.hand_model.HandModel`)."""
    n, nj = len(fingers), DH_JOINTS
    if not all(isinstance(f, FingerSpec) for f in fingers):
        raise ModelError("closed-form kinematics apply to DH fingers only (FingerSpec); "
                         "use HandModel for a hand from a model file")
    tips = np.zeros((n, 3))
    jac = np.zeros((3 * n, nj * n))
    for i, f in enumerate(fingers):
        tip, jp, _ = finger_tip_and_jacobian(f, q[nj * i:nj * i + nj])
        tips[i] = tip
        jac[3 * i:3 * i + 3, nj * i:nj * i + nj] = jp
    return tips, jac
