"""The per-tick diagnostics of ``ipc_controller`` (the encode half beside the command):
``~/virtual_frame``, ``~/object_wrench``, ``~/internal_forces`` every ``diagnostics_every``
ticks and ``~/markers`` every ``markers_every`` ticks, each built and published only while
somebody subscribes (pre-serialized by ``ipc_ros_common.cdr``, but the MarkerArray)."""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from ipc_controller_pkg.markers import markers
from ipc_core.loop.controller_loop import ControllerLoop, TickResult
from ipc_core.model.rotations import mat_to_quat
from ipc_ros_common.cdr import StampedDoublesCodec, encode_float64_array
from ipc_ros_common.node_runtime import watched_publisher

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                 reliability=ReliabilityPolicy.RELIABLE)


class TickDiagnostics:
    """The diagnostics publishers of ``node`` for the ticks of ``loop``.

    Args:
        node: the node.
        loop: the controller loop (its model's fingertips, mode and tick count).
        diag_every: frame, wrench and internal forces every this many ticks, >= 1.
        markers_every: the markers every this many ticks (0 = never).
    """

    def __init__(self, node: Node, loop: ControllerLoop, diag_every: int,
                 markers_every: int) -> None:
        self.loop = loop
        self.diag_every = diag_every
        self.markers_every = markers_every
        self.pub_vf, self.vf_watch = watched_publisher(node, PoseStamped, "~/virtual_frame",
                                                       QOS)
        self.pub_wrench, self.wrench_watch = watched_publisher(node, WrenchStamped,
                                                               "~/object_wrench", QOS)
        self.pub_internal, self.internal_watch = watched_publisher(
            node, Float64MultiArray, "~/internal_forces", QOS)
        self.pub_markers, self.markers_watch = watched_publisher(node, MarkerArray,
                                                                 "~/markers", QOS)
        self.enc_vf = StampedDoublesCodec(7, "world")
        self.enc_w = StampedDoublesCodec(6, "world")
        self._buf = np.empty(7)

    def publish(self, ns: int, res: TickResult) -> None:
        """The diagnostics of the tick that answered the state stamped ``ns`` (after the
        command went out; none when the control law raised)."""
        out = res.output
        loop = self.loop
        if out is None or loop.ticks % self.diag_every:
            return
        b = self._buf
        if self.vf_watch.any:
            b[:3] = out.frame_pos
            qv = mat_to_quat(out.frame_rot)
            b[3:6] = qv[1:]  # geometry_msgs order x, y, z, w
            b[6] = qv[0]
            self.pub_vf.publish(self.enc_vf.encode(ns, b))
        if self.wrench_watch.any:
            b[:3] = out.force
            b[3:6] = out.torque
            self.pub_wrench.publish(self.enc_w.encode(ns, b[:6]))
        if self.internal_watch.any:
            self.pub_internal.publish(encode_float64_array(np.asarray(out.internal,
                                                                      dtype=float)))
        # a MarkerArray costs milliseconds of Python: every markers_every ticks, for RViz
        # or a recorder only
        if self.markers_every > 0 and loop.ticks % self.markers_every == 0 \
                and self.markers_watch.any:
            self.pub_markers.publish(markers(
                ns, out, res.normals, loop.controller.model.tips, loop.hand.length_unit,
                loop.config.mode == "ipc"))
