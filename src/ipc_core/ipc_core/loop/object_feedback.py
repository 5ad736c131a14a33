"""Object-pose feedback: the desired pose corrected by how far the object has rolled away
from the virtual frame (an option of :class:`~ipc_core.loop.controller_loop.ControllerLoop`).

The virtual frame H_o is built from the contact points. At rest the commanded wrench at
H_o equals the applied one, so the *frame* is exactly as stiff as commanded; the *object*
is softer because the fingertips roll over its surface and the contact points move on it
(``docs/reproduction/report.md``, section 2b). A pose tracker (here the simulator's
``/hand_sim/object_pose`` standing in for one) sees the object itself.

At the first tick with a frame and a tracked pose, the frame is fixed to the object: its
pose in the object's body frame, ``T_b = T_obj^-1 H_o``. The *tracked frame* is then
``H_t = T_obj T_b``, the frame the object would carry if nothing rolled. The rolling
offset is the frame's pose relative to it, in the palm frame:

    c_p = p_o - p_t,   R_c = R_o R_t^T.

The desired pose (p_d, R_d) is replaced by (p_d + c_p, R_c R_d). Then the spring's error
``p_d + c_p - p_o = p_d - p_t`` and ``R_o^T R_c R_d = R_t^T R_d``: the impedance acts on the
tracked frame, so at rest the *object* moves by K^-1 W. The offset is low-pass filtered
(first order, time constant ``tau``: the tracker's noise and the contact dynamics stay out
of the loop) and clamped (a tracker glitch cannot throw the set-point).

This is an outer loop on measured data, not part of the passive law: the storage function
of the law no longer bounds the closed loop. The correction is small (the rolling, about
2 % of the translational and 10 % of the rotational compliance of the thesis's grasp), so
its loop gain is small; the closed loop is shown stable by the runs that use it.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..model.rotations import axis_angle_to_mat

Arr = NDArray[np.float64]

__all__ = ["ObjectPoseFeedback", "rotation_vector", "rotation_from_vector"]


def rotation_vector(rot: Arr) -> Arr:
    """The rotation vector (axis * angle) of a rotation matrix (log map), well conditioned
    at small angles (atan2 of the skew part's norm and the trace)."""
    w = np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
    s = 0.5 * float(np.linalg.norm(w))
    c = 0.5 * (float(np.trace(rot)) - 1.0)
    angle = math.atan2(s, c)
    if s < 1e-12:
        if c > 0.0:
            return 0.5 * w
        # near pi (not reached by a rolling offset): the axis from the symmetric part
        vals, vecs = np.linalg.eigh(0.5 * (rot + rot.T))
        return np.asarray(vecs[:, -1] * angle, dtype=float)
    return w * (angle / (2.0 * s))


def rotation_from_vector(vec: Arr) -> Arr:
    """The rotation matrix of a rotation vector (exp map)."""
    angle = float(np.linalg.norm(vec))
    if angle < 1e-15:
        return np.eye(3)
    return axis_angle_to_mat(vec / angle, angle)


class ObjectPoseFeedback:
    """The filtered rolling offset between the virtual frame and the tracked frame.

    Args:
        max_translation: the largest correction of the position [length unit], > 0.
        max_rotation: the largest correction of the orientation [rad], > 0.
    """

    def __init__(self, max_translation: float, max_rotation: float) -> None:
        if not (max_translation > 0.0 and max_rotation > 0.0):
            raise ValueError("ObjectPoseFeedback: the correction limits must be > 0")
        self.max_translation = max_translation
        self.max_rotation = max_rotation
        self.reset()

    def reset(self) -> None:
        """Forget the grasp (a new run, a re-grasp)."""
        self.body_pos: Arr | None = None  # the frame's origin in the object's body frame
        self.body_rot: Arr | None = None  # the frame's rotation in the object's body frame
        self.correction_pos = np.zeros(3)
        self.correction_rotvec = np.zeros(3)
        self.correction_rot = np.eye(3)
        self.clamped = False
        self.updates = 0

    @property
    def captured(self) -> bool:
        return self.body_pos is not None

    def capture(self, frame_pos: Arr, frame_rot: Arr, obj_pos: Arr, obj_rot: Arr) -> None:
        """Fix the frame to the object where both are now (no correction yet)."""
        self.body_pos = obj_rot.T @ (np.asarray(frame_pos, dtype=float) - obj_pos)
        self.body_rot = obj_rot.T @ frame_rot

    def tracked(self, obj_pos: Arr, obj_rot: Arr) -> tuple[Arr, Arr]:
        """The tracked frame H_t = T_obj T_b (position, rotation)."""
        assert self.body_pos is not None and self.body_rot is not None
        return obj_pos + obj_rot @ self.body_pos, obj_rot @ self.body_rot

    def update(self, frame_pos: Arr, frame_rot: Arr, obj_pos: Arr, obj_rot: Arr,
               alpha: float) -> None:
        """One filter step with the frame and the tracked object of the same state, the new
        measurement weighted ``alpha`` in [0, 1] (``1 - exp(-dt / tau)``); captures the grasp
        at the first call."""
        if not self.captured:
            self.capture(frame_pos, frame_rot, obj_pos, obj_rot)
            return
        p_t, r_t = self.tracked(obj_pos, obj_rot)
        a = min(max(alpha, 0.0), 1.0)
        self.correction_pos = self.correction_pos + a * (frame_pos - p_t - self.correction_pos)
        self.correction_rotvec = self.correction_rotvec + a * (
            rotation_vector(frame_rot @ r_t.T) - self.correction_rotvec)
        self.clamped = False
        norm = float(np.linalg.norm(self.correction_pos))
        if norm > self.max_translation:
            self.correction_pos *= self.max_translation / norm
            self.clamped = True
        angle = float(np.linalg.norm(self.correction_rotvec))
        if angle > self.max_rotation:
            self.correction_rotvec *= self.max_rotation / angle
            self.clamped = True
        self.correction_rot = rotation_from_vector(self.correction_rotvec)
        self.updates += 1

    def apply(self, pos_des: Arr, rot_des: Arr) -> tuple[Arr, Arr]:
        """The corrected desired pose (p_d + c_p, R_c R_d)."""
        return pos_des + self.correction_pos, self.correction_rot @ rot_des
