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
tracked frame, so at rest the *object* moves by K^-1 W.

Each pose is compared with the frame of its own instant: the frames of the answered ticks
are kept by stamp, and a pose stamped ``s`` meets the newest frame stamped ``<= s`` (at most
``max_frame_age`` older; ``exact`` pairing: stamped ``s``). A 30 Hz tracker beside 1 kHz
states so measures the rolling, not the motion since its stamp. The offset is low-pass
filtered once per new pose (first order, time constant ``tau``, the weight from the poses'
stamps: the tracker's noise and the contact dynamics stay out of the loop) and clamped, so a
tracker glitch moves the set-point by at most the clamp.

This is an outer loop on measured data, not part of the passive law: the storage function
of the law no longer bounds the closed loop. The correction is small (the rolling, about
2 % of the translational and 10 % of the rotational compliance of the thesis's grasp), so
its loop gain is small; the closed loop is shown stable by the runs that use it.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from numpy.typing import NDArray

from ..model.rotations import axis_angle_to_mat

Arr = NDArray[np.float64]

__all__ = ["ObjectPoseFeedback", "UPDATE_RESULTS", "rotation_vector", "rotation_from_vector"]


def rotation_vector(rot: Arr) -> Arr:
    """The rotation vector (axis * angle) of a rotation matrix (log map), accurate over the
    whole range: the angle from atan2 of the skew part's norm and the trace; beyond pi/2 the
    axis from the symmetric part, whose (1 - cos) a a^T term is then well conditioned, with
    its sign from the skew part."""
    w = np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
    s = 0.5 * float(np.linalg.norm(w))
    c = 0.5 * (float(np.trace(rot)) - 1.0)
    angle = math.atan2(s, c)
    if c >= 0.0:
        # R = c I + s [a]x + (1 - c) a a^T: the skew part is 2 s a, exact near 0
        return 0.5 * w if s < 1e-300 else w * (angle / (2.0 * s))
    outer = 0.5 * (rot + rot.T) - c * np.eye(3)  # (1 - c) a a^T, 1 - c in (1, 2]
    j = int(np.argmax(np.diag(outer)))
    axis = outer[:, j] / math.sqrt(outer[j, j] * (1.0 - c))
    if float(axis @ w) < 0.0:
        axis = -axis
    return np.asarray(axis * angle, dtype=float)


def rotation_from_vector(vec: Arr) -> Arr:
    """The rotation matrix of a rotation vector (exp map)."""
    angle = float(np.linalg.norm(vec))
    if angle < 1e-15:
        return np.eye(3)
    return axis_angle_to_mat(vec / angle, angle)


#: what :meth:`ObjectPoseFeedback.update` did with a pose
UPDATE_RESULTS = ("captured", "updated", "clamped", "held", "no_frame", "non_finite")


class ObjectPoseFeedback:
    """The filtered rolling offset between the virtual frame and the tracked frame.

    Args:
        max_translation: the largest correction of the position [length unit], > 0.
        max_rotation: the largest correction of the orientation [rad], > 0.
        time_constant: the filter's time constant [s of the stamps' clock], > 0.
        frame_history: frames kept for the pairing (a tracker's latency in ticks), >= 1.
    """

    def __init__(self, max_translation: float, max_rotation: float,
                 time_constant: float, frame_history: int = 256) -> None:
        if not (max_translation > 0.0 and max_rotation > 0.0 and time_constant > 0.0):
            raise ValueError("ObjectPoseFeedback: the correction limits and the time "
                             "constant must be > 0")
        if not (isinstance(frame_history, int) and frame_history >= 1):
            raise ValueError(f"ObjectPoseFeedback.frame_history = {frame_history!r}: must "
                             "be an int >= 1")
        self.max_translation = max_translation
        self.max_rotation = max_rotation
        self.time_constant = time_constant
        self._frames: deque[tuple[int, Arr, Arr]] = deque(maxlen=frame_history)
        self.reset()

    def reset(self) -> None:
        """Forget the grasp and the frames (a new run, a re-grasp)."""
        self.body_pos: Arr | None = None  # the frame's origin in the object's body frame
        self.body_rot: Arr | None = None  # the frame's rotation in the object's body frame
        self.correction_pos = np.zeros(3)
        self.correction_rotvec = np.zeros(3)
        self.correction_rot = np.eye(3)
        self.last_pose_ns = -1
        self.updates = 0
        self._frames.clear()

    @property
    def captured(self) -> bool:
        return self.body_pos is not None

    def offer_frame(self, ns: int, pos: Arr, rot: Arr) -> None:
        """The virtual frame of the tick stamped ``ns`` (copied; a stamp not newer than the
        last one replaces the frames from it on)."""
        frames = self._frames
        while frames and frames[-1][0] >= ns:
            frames.pop()
        frames.append((ns, np.array(pos, dtype=float), np.array(rot, dtype=float)))

    def frame_at(self, ns: int, max_age_ns: int) -> tuple[Arr, Arr] | None:
        """The newest frame stamped ``<= ns`` and ``>= ns - max_age_ns``, or None."""
        for stamp, pos, rot in reversed(self._frames):
            if stamp <= ns:
                return (pos, rot) if ns - stamp <= max_age_ns else None
        return None

    def tracked(self, obj_pos: Arr, obj_rot: Arr) -> tuple[Arr, Arr]:
        """The tracked frame H_t = T_obj T_b (position, rotation)."""
        assert self.body_pos is not None and self.body_rot is not None
        return obj_pos + obj_rot @ self.body_pos, obj_rot @ self.body_rot

    def update(self, pose_ns: int, obj_pos: Arr, obj_rot: Arr, max_frame_age_ns: int = 0
               ) -> str:
        """The tracked object pose stamped ``pose_ns``, against the frame of its instant
        (:meth:`frame_at` with ``max_frame_age_ns``; 0: the frame stamped ``pose_ns``).

        The first pose with a frame fixes the frame to the object; each later new pose is
        one filter step (weight ``1 - exp(-dt / tau)``, dt from the poses' stamps). Returns
        one of :data:`UPDATE_RESULTS`: ``held`` for a pose already used, ``no_frame`` when
        no frame is of its instant, ``non_finite`` for a non-finite pose or frame (the
        correction is kept in these three)."""
        if pose_ns == self.last_pose_ns:
            return "held"
        frame = self.frame_at(pose_ns, max_frame_age_ns)
        if frame is None:
            return "no_frame"
        frame_pos, frame_rot = frame
        if not (np.isfinite(obj_pos).all() and np.isfinite(obj_rot).all()
                and np.isfinite(frame_pos).all() and np.isfinite(frame_rot).all()):
            return "non_finite"
        if not self.captured or pose_ns < self.last_pose_ns:
            self.body_pos = obj_rot.T @ (frame_pos - obj_pos)
            self.body_rot = obj_rot.T @ frame_rot
            self.last_pose_ns = pose_ns
            return "captured"
        dt = (pose_ns - self.last_pose_ns) * 1e-9
        self.last_pose_ns = pose_ns
        a = -math.expm1(-dt / self.time_constant)
        p_t, r_t = self.tracked(obj_pos, obj_rot)
        self.correction_pos = self.correction_pos + a * (frame_pos - p_t - self.correction_pos)
        self.correction_rotvec = self.correction_rotvec + a * (
            rotation_vector(frame_rot @ r_t.T) - self.correction_rotvec)
        result = "updated"
        norm = float(np.linalg.norm(self.correction_pos))
        if not norm <= self.max_translation:
            self.correction_pos *= self.max_translation / norm
            result = "clamped"
        angle = float(np.linalg.norm(self.correction_rotvec))
        if not angle <= self.max_rotation:
            self.correction_rotvec *= self.max_rotation / angle
            result = "clamped"
        self.correction_rot = rotation_from_vector(self.correction_rotvec)
        self.updates += 1
        return result

    def apply(self, pos_des: Arr, rot_des: Arr) -> tuple[Arr, Arr]:
        """The corrected desired pose (p_d + c_p, R_c R_d)."""
        return pos_des + self.correction_pos, self.correction_rot @ rot_des
