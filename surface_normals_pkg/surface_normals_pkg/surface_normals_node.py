"""ROS 2 node ``surface_normals``: one contact normal per finger.

ROS plumbing of :class:`ipc_core.loop.normals_loop.NormalsLoop`, the policy the in-process
runner's normals stage runs. ``source: contacts`` converts each ``/hand_sim/contacts`` cloud
(stamp t_k) into one ``/surface_normals`` cloud with the same stamp (force-weighted mean per
finger, last normal held for ``hold_time`` while a contact flickers, optional seeded angular
noise). ``source: geometry`` is the vision stand-in: it uses ``/hand_sim/object_pose``, the
fingertips computed from ``/joint_states`` (DH kinematics) and the known object shape. With
``sensor_pairing: exact`` (lockstep) the pose and the joint state of the same stamp; with
``latest`` (the default) each joint state with the latest pose not newer than it within
``sensor_max_age`` (an object tracker at its own rate), the cloud stamped as the state.
A re-published input stamp is answered with the cached output (no noise drawn twice), and a
stamp going backwards (simulator reset) resets the extractor. A scenario's normals dropouts
(``scenario`` or ``normals_dropouts``) mark a finger's normal invalid while they last, as in
the in-process runner: a sensor failure both backends play identically. ``~/friction_margin``
(while subscribed) and the ``near_slip`` warning report each finger's friction cone.
"""

from __future__ import annotations

import math
import sys
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState, PointCloud2
from std_msgs.msg import Float64MultiArray

from ipc_core.control.safety import FrictionMargin
from ipc_core.io.cloud_layout import (
    CONTACT_FIELDS,
    NORMAL_FIELDS,
    CloudLayoutError,
    check_fields,
    pack_normals,
    unpack_contacts,
)
from ipc_core.io.contacts import Contacts
from ipc_core.io.health import Health
from ipc_core.io.input_checks import CheckResult, InputBounds, check_joint_state, check_pose
from ipc_core.loop.normals_loop import NormalsLoop, NormalsLoopConfig
from ipc_core.loop.scenario import parse_dropouts, scenario_by_name
from ipc_core.model.hand_description import hand_by_name
from ipc_core.model.scales import object_from_parameters
from ipc_core.sim.normals import NormalExtractor, NormalsConfig
from ipc_ros_common.cdr import CloudCodec, encode_float64_array
from ipc_ros_common.node_runtime import (
    descriptor,
    deserialize_or_reason,
    publish_health,
    rt_priority_descriptor,
    run_node,
    watched_publisher,
)
from ipc_ros_common.qos import OVERRIDES, control_publisher, newest_input, sensor_input

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                 reliability=ReliabilityPolicy.RELIABLE)


def _ns(stamp: Any) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class SurfaceNormalsNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("surface_normals", **kwargs)
        self._declare()
        g = self.get_parameter
        self.rt_priority = int(g("rt_priority").value)
        self.hand = hand_by_name(g("hand").value)
        obj = object_from_parameters(self.hand, g("object_shape").value,
                                     list(g("object_size").value), owner="surface_normals")
        name = g("scenario").value
        dropouts = scenario_by_name(name, self.hand.length_unit).normals_dropouts \
            if name else ()
        flat = list(g("normals_dropouts").value)
        if flat and not all(math.isnan(v) for v in flat):
            dropouts = parse_dropouts(flat)
        self.config = NormalsConfig(n_fingers=self.hand.n_fingers, source=g("source").value,
                                    hold_time=float(g("hold_time").value),
                                    noise_std=float(g("noise_std").value),
                                    seed=int(g("seed").value))
        self.health = Health("surface_normals")
        self.bounds = InputBounds()
        self.loop = NormalsLoop(
            NormalExtractor(self.config, obj, self.hand.tip_radius), self.hand.fingers,
            NormalsLoopConfig(dropouts=tuple(dropouts), friction=float(g("friction").value),
                              slip_warn_ratio=float(g("slip_warn_ratio").value),
                              sensor_pairing=str(g("sensor_pairing").value),
                              sensor_max_age=float(g("sensor_max_age").value)),
            self.bounds, self.health, self._notify)
        self.loop.warm_up()  # the compiled cloud check, normals and force sums
        exact = self.loop.pairs_on_pose
        self.pub = self.create_publisher(PointCloud2, "surface_normals", control_publisher(),
                                         qos_overriding_options=OVERRIDES)
        if self.config.source == "contacts":
            # raw: decoded by ipc_ros_common.cdr; other layouts go through rclpy
            self.dec_contacts = CloudCodec(CONTACT_FIELDS)
            self.create_subscription(PointCloud2, "hand_sim/contacts", self._on_contacts_raw,
                                     sensor_input(exact), raw=True,
                                     qos_overriding_options=OVERRIDES)
        else:
            self.create_subscription(PoseStamped, "hand_sim/object_pose", self._on_pose,
                                     sensor_input(exact), qos_overriding_options=OVERRIDES)
            self.create_subscription(JointState, "joint_states", self._on_joints,
                                     newest_input(exact), qos_overriding_options=OVERRIDES)
        # published pre-serialized (ipc_ros_common.cdr); self.out is the last cloud, bytes
        self.enc_out = CloudCodec(NORMAL_FIELDS, "world")
        self.out = b""
        self._checked_layout: tuple[Any, ...] | None = None
        self.pub_margin, self.margin_watch = watched_publisher(
            self, Float64MultiArray, "~/friction_margin", QOS)  # published while subscribed
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(float(g("diagnostics_period").value), self._publish_health,
                          clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"surface_normals ready: source={self.config.source} "
                               f"hold_time={self.config.hold_time} noise={self.config.noise_std}")

    def _declare(self) -> None:
        p = self.declare_parameter
        p("hand", "thesis", descriptor("hand model", read_only=True))
        p("source", "contacts", descriptor("contacts or geometry", read_only=True))
        # a parameter not given (its default) is the hand's default object's
        # (ipc_core.model.scales.object_from_parameters), as hand_sim's
        p("object_shape", "", descriptor("object shape (geometry source): sphere, cylinder or "
                                         "box; empty = the hand's default object (its size "
                                         "too, unless given)", read_only=True))
        p("object_size", [0.0], descriptor("object half sizes (geometry source), as "
                                           "hand_sim's; [0.0] = the hand's default object's "
                                           "(its shape only)", read_only=True))
        p("hold_time", 0.05, descriptor("hold a vanished finger's normal for [s]", read_only=True,
                                   lo=0.0, hi=10.0))
        p("noise_std", 0.0, descriptor("angular noise std [rad]", read_only=True, lo=0.0, hi=1.0))
        p("seed", 0, ParameterDescriptor(description="noise seed", read_only=True))
        p("friction", 1.0, descriptor("friction coefficient mu of the friction-cone margin",
                                 read_only=True, lo=1e-6, hi=1e3))
        p("slip_warn_ratio", 0.8, descriptor("warn when |f_t| / (mu f_n) of a finger exceeds this",
                                        read_only=True, lo=1e-6, hi=1.0))
        p("diagnostics_period", 1.0, descriptor("/diagnostics period [wall s]", read_only=True,
                                           lo=0.01, hi=3600.0))
        p("scenario", "", descriptor("built-in scenario whose normals dropouts to play",
                                     read_only=True))
        p("normals_dropouts", [math.nan], ParameterDescriptor(
            description="[finger, start, duration] * k: report the finger's normal invalid "
                        "from start for duration [sim s] (nan = unused; overrides the "
                        "scenario's)", read_only=True))
        p("sensor_pairing", "latest", descriptor(
            "geometry source: pair the object pose with a joint state by exact stamp "
            "(lockstep) or the latest not newer than the state within sensor_max_age",
            read_only=True))
        p("sensor_max_age", 0.1, descriptor("latest pairing: the oldest object pose [s] "
                                            "still paired with a joint state",
                                            read_only=True, lo=1e-6, hi=1e3))
        p("rt_priority", 0, rt_priority_descriptor())

    @property
    def last_ns(self) -> int:
        return self.loop.last_ns

    def _notify(self, _level: str, key: str, text: str) -> None:
        msg = self.health.warn_due(key, text)  # the loop's warnings, throttled per key
        if msg:
            self.get_logger().warning(msg)

    def _reject(self, source: str, result: CheckResult) -> None:
        """Count a rejected message; throttled warning naming the field and the value."""
        text = self.health.reject(source, result)
        if text is not None:
            self.get_logger().warning(text + "; keeping the last good normals")

    def _publish_health(self) -> None:
        extra = {"last_stamp": self.loop.last_ns,
                 "max_slip_ratio": f"{self.loop.take_max_ratio():.4g}"}
        publish_health(self, self.pub_diag, self.health, self.hand.name, extra)

    def _margin(self, fm: FrictionMargin | None) -> None:
        if fm is not None and self.margin_watch.any:
            self.pub_margin.publish(encode_float64_array(np.concatenate([fm.margin, fm.ratio])))

    def _new(self, ns: int) -> bool:
        """False when ns was already answered (the cached cloud is re-published)."""
        if self.loop.new_stamp(ns):
            return True
        self.pub.publish(self.out)
        return False

    def _publish(self, ns: int, packed: bytes) -> None:
        """The normals cloud of state ``ns`` (``cloud_layout.pack_normals`` bytes)."""
        self.out = self.enc_out.encode(ns, packed)
        self.pub.publish(self.out)

    def _on_contacts_raw(self, raw: bytes) -> None:
        fast = self.dec_contacts.decode(raw)
        if fast is None:  # another layout (or malformed): rclpy and the general checks
            msg, res = deserialize_or_reason(raw, PointCloud2)
            if msg is None:
                self._reject("/hand_sim/contacts", res)
            else:
                self._on_contacts(msg)
            return
        ns, data = fast
        if not len(data) % self.dec_contacts.point_step:
            # a new state's cloud in one compiled call (the same bits as the path below)
            packed = self.loop.fused(ns, self._rows(data))
            if packed is not None:
                self._publish(ns, packed)
                self._margin(self.loop.fused_friction(bool(self.margin_watch.any)))
                return
        try:
            contacts = unpack_contacts(data, len(data) // self.dec_contacts.point_step)
        except CloudLayoutError as exc:
            self._reject("/hand_sim/contacts", CheckResult.bad("cloud", "layout/data", str(exc)))
            return
        self._contacts_in(ns, contacts, data)

    @staticmethod
    def _rows(data: Any) -> np.ndarray:
        return np.frombuffer(data, dtype="<f8").reshape(-1, len(CONTACT_FIELDS))

    def _on_contacts(self, msg: PointCloud2) -> None:
        ns = _ns(msg.header.stamp)
        layout = tuple((f.name, f.offset, f.datatype) for f in msg.fields)
        try:
            if layout != self._checked_layout:
                check_fields([f.name for f in msg.fields], [f.offset for f in msg.fields],
                             [f.datatype for f in msg.fields], CONTACT_FIELDS,
                             "/hand_sim/contacts")
                if msg.is_bigendian:
                    raise CloudLayoutError("/hand_sim/contacts.is_bigendian: must be false")
                self._checked_layout = layout
            contacts = unpack_contacts(msg.data, msg.width * msg.height)
        except CloudLayoutError as exc:
            self._reject("/hand_sim/contacts", CheckResult.bad("cloud", "layout/data", str(exc)))
            return
        self._contacts_in(ns, contacts, bytes(msg.data))

    def _contacts_in(self, ns: int, contacts: Contacts, data: bytes) -> None:
        rows = self._rows(data)
        chk = self.loop.check_contacts(contacts, rows)
        if not chk.ok:
            self._reject("/hand_sim/contacts", chk)
            return
        if not self._new(ns):  # only a valid message may re-publish or reset
            return
        self._publish(ns, pack_normals(*self.loop.from_contacts(ns, contacts, ns * 1e-9)))
        # after the normals: off the controller's critical path
        self._margin(self.loop.friction(contacts, rows))

    def _on_pose(self, msg: PoseStamped) -> None:
        p, o = msg.pose.position, msg.pose.orientation
        pos = np.array([p.x, p.y, p.z])
        quat = np.array([o.w, o.x, o.y, o.z])
        chk = check_pose(pos, quat, self.bounds)
        if not chk.ok:
            self._reject("/hand_sim/object_pose", chk)
            return
        self.loop.offer_pose(_ns(msg.header.stamp), pos, quat)
        if self.loop.pairs_on_pose:
            self._try_geometry()

    def _on_joints(self, msg: JointState) -> None:
        chk, q, _ = check_joint_state(msg.name, np.asarray(msg.position, dtype=float),
                                      np.zeros(len(msg.position)), self.hand.joint_names,
                                      self.bounds)
        if not chk.ok:
            self._reject("/joint_states", chk)
            return
        self.loop.offer_joints(_ns(msg.header.stamp), q)
        self._try_geometry()

    def _try_geometry(self) -> None:
        got = self.loop.geometry_pair()
        if got is None or not self._new(got[0]):
            return
        self._publish(got[0], pack_normals(*self.loop.from_joints(*got)))


def main(args: list[str] | None = None) -> int:
    return run_node("surface_normals", SurfaceNormalsNode, args)


if __name__ == "__main__":
    sys.exit(main())
