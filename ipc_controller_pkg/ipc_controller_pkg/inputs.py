"""Decoding and checking of the controller's inputs: ``/surface_normals`` clouds and
``/joint_states`` (the decode half of the node's decode -> ``loop.step`` -> encode).

The expected layouts take the pre-compiled paths (``ipc_ros_common.cdr`` and one compiled
unpack-and-check call); anything else goes through rclpy and the reference checks, which
name the field and the reason of a rejection.
"""

from __future__ import annotations

import array
from typing import Any

import numpy as np
from sensor_msgs.msg import JointState, PointCloud2

from ipc_core.io.cloud_layout import NORMAL_FIELDS, CloudLayoutError, check_fields, unpack_normals
from ipc_core.io.input_checks import CheckResult, InputBounds, check_normals
from ipc_core.jit import load_kernel
from ipc_core.loop.controller_loop import Normals
from ipc_ros_common.cdr import CloudCodec, JointStateCodec
from ipc_ros_common.node_runtime import deserialize_or_reason

#: a decoded input: (stamp ns, payload), or the reason it was rejected
Decoded = tuple[int, Any] | CheckResult


def _ns(stamp: Any) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _array(values: Any) -> np.ndarray:
    return np.frombuffer(values, dtype=np.float64) if isinstance(values, array.array) \
        else np.asarray(values, dtype=float)


class NormalsDecoder:
    """Raw ``/surface_normals`` bytes -> (ns, (points, normals, valid)), checked."""

    def __init__(self, n_fingers: int, bounds: InputBounds) -> None:
        self.n = n_fingers
        self.bounds = bounds
        self.codec = CloudCodec(NORMAL_FIELDS)
        self.cloud_bytes = self.codec.point_step * n_fingers
        self.kern = load_kernel("sim.contact_kernels")  # None: the reference functions
        if self.kern is not None:
            self.kern.warm_up()

    def decode(self, raw: bytes) -> Decoded:
        fast = self.codec.decode(raw)
        if fast is not None:
            ns, data = fast  # the layout is NORMAL_FIELDS, whole points
            return self._cloud(ns, len(data) // self.codec.point_step, data)
        msg, res = deserialize_or_reason(raw, PointCloud2)
        if msg is None:
            return res
        try:
            check_fields([f.name for f in msg.fields], [f.offset for f in msg.fields],
                         [f.datatype for f in msg.fields], NORMAL_FIELDS, "/surface_normals")
        except CloudLayoutError as exc:
            return CheckResult.bad("cloud", "layout/data", str(exc))
        return self._cloud(_ns(msg.header.stamp), msg.width * msg.height, msg.data)

    def _cloud(self, ns: int, width: int, data: Any) -> Decoded:
        n, b = self.n, self.bounds
        if self.kern is not None and width == n and len(data) == self.cloud_bytes:
            # unpack + the checks in one compiled call (contact_kernels.normals_cloud)
            fast = self.kern.normals_cloud(np.frombuffer(data, dtype="<f8").reshape(
                n, len(NORMAL_FIELDS)), b.coordinate, b.unit_tol)
            if fast[0]:
                normals: Normals = (fast[1], fast[2], fast[3])
                return ns, normals
        try:  # the reference functions: the field and the reason of a bad cloud
            if width != n:
                raise CloudLayoutError(f"/surface_normals.width = {width}: must be {n}")
            pts, nrm, valid = unpack_normals(data, n)
        except CloudLayoutError as exc:
            return CheckResult.bad("cloud", "layout/data", str(exc))
        res = check_normals(pts, nrm, valid, b)
        return res if not res.ok else (ns, (pts, nrm, valid))


class JointStateDecoder:
    """Raw ``/joint_states`` bytes -> (ns, (names, position, velocity)), unchecked.

    The node maps and checks them by name (``input_checks.check_joint_state``: any order,
    extra joints ignored, a missing joint refused). The hand's own layout (``hand_sim``)
    and the layout of the last other-named message (a real driver sends the same names,
    in its order, with its extra joints, in every message) both take the compiled CDR
    path; the names returned for the latter are one tuple, whose mapping the check caches.
    Anything else goes through rclpy.
    """

    def __init__(self, joint_names: tuple[str, ...]) -> None:
        self.names = joint_names
        self.codec = JointStateCodec(joint_names)
        self.driver: tuple[tuple[str, ...], JointStateCodec] | None = None

    def decode(self, raw: bytes) -> Decoded:
        fast = self.codec.decode(raw)
        if fast is not None:
            ns, q, qd = fast
            return ns, (self.names, q, qd)
        if self.driver is not None:
            names, codec = self.driver
            fast = codec.decode(raw)
            if fast is not None:
                ns, q, qd = fast
                return ns, (names, q, qd)
        # other names or order (a real driver), or malformed
        msg, res = deserialize_or_reason(raw, JointState)
        if msg is None:
            return res
        names = tuple(msg.name)
        if names and (self.driver is None or self.driver[0] != names):
            self.driver = (names, JointStateCodec(names))
        return _ns(msg.header.stamp), (names, _array(msg.position), _array(msg.velocity))
