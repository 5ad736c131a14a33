"""Decoding and checking of the simulator's inputs: ``/effort_controller/commands`` and
``/hand_sim/external_wrench`` (the decode half of the node's decode -> loop -> encode).

A command in the expected layout takes the pre-compiled path (``ipc_ros_common.cdr``);
anything else goes through rclpy. Every check names the field and the reason of a
rejection (:mod:`ipc_core.io.input_checks`).
"""

from __future__ import annotations

import array

import numpy as np
from geometry_msgs.msg import WrenchStamped
from std_msgs.msg import Float64MultiArray

from ipc_core.io.input_checks import (
    CheckResult,
    InputBounds,
    StampTracker,
    check_command,
    check_stamp_age,
    check_wrench,
)
from ipc_core.model.rotations import quat_to_mat
from ipc_ros_common.cdr import decode_float64_array
from ipc_ros_common.node_runtime import deserialize_or_reason

#: the first dimension label of a command that answers the state stamped <ns>
TAG_PREFIX = "joints@"
WRENCH_FRAMES = ("", "world", "palm", "object")


class CommandDecoder:
    """Raw command bytes -> (torques (4N,), the stamp of the state it answers or None for an
    untagged command), checked.

    Args:
        n_joints: the hand's joints.
        bounds: the absurd-magnitude bounds (``torque``).
    """

    def __init__(self, n_joints: int, bounds: InputBounds) -> None:
        self.nj = n_joints
        self.bounds = bounds

    def decode(self, raw: bytes) -> tuple[np.ndarray, int | None] | CheckResult:
        decoded = decode_float64_array(raw)
        if decoded is not None:
            labels, _, data = decoded
            return self.check(data, labels[0] if labels else "")
        msg, res = deserialize_or_reason(raw, Float64MultiArray)
        if msg is None:
            return res
        data = np.frombuffer(msg.data, dtype=np.float64) if isinstance(msg.data, array.array) \
            else np.asarray(msg.data, dtype=np.float64)
        return self.check(data, msg.layout.dim[0].label if msg.layout.dim else "")

    def check(self, data: np.ndarray, tag: str) -> tuple[np.ndarray, int | None] | CheckResult:
        """A command's data and its first dimension label (the lockstep tag)."""
        res = check_command(data, self.nj, self.bounds)
        if not res.ok:
            return res
        if not tag.startswith(TAG_PREFIX):
            return data, None
        try:
            return data, int(tag[len(TAG_PREFIX):])
        except ValueError:
            return CheckResult.bad("layout.dim[0].label", tag, "must be joints@<stamp ns>")


class WrenchDecoder:
    """``WrenchStamped`` -> (wrench in the palm frame (6,), stamp ns), checked: bounded,
    stamps monotonic and at most ``max_age`` older than the current state, a known frame.

    Args:
        bounds: the absurd-magnitude bounds (``force``, ``moment``).
        max_age: the oldest wrench [s] still applied.
    """

    def __init__(self, bounds: InputBounds, max_age: float) -> None:
        self.bounds = bounds
        self.max_age = max_age
        self.stamps = StampTracker()

    def decode(self, msg: WrenchStamped, state_ns: int, object_quat: np.ndarray
               ) -> tuple[np.ndarray, int] | CheckResult:
        f, m = msg.wrench.force, msg.wrench.torque
        w = np.array([f.x, f.y, f.z, m.x, m.y, m.z])
        res = check_wrench(w, self.bounds)
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if res.ok:
            res = self.stamps.check_monotonic("header.stamp", stamp_ns)
        if res.ok:
            res = check_stamp_age("header.stamp", stamp_ns, state_ns, self.max_age)
        frame = msg.header.frame_id
        if res.ok and frame not in WRENCH_FRAMES:
            res = CheckResult.bad("header.frame_id", frame,
                                  "must be world, palm, object or empty")
        if not res.ok:
            return res
        if frame == "object":
            rot = quat_to_mat(object_quat)
            w = np.concatenate([rot @ w[:3], rot @ w[3:]])
        self.stamps.accept(stamp_ns)
        return w, stamp_ns
