"""ROS 2 node ``surface_normals``: one contact normal per finger (thin adapter over ipc_core).

``source: contacts`` converts each ``/hand_sim/contacts`` cloud (stamp t_k) into one
``/surface_normals`` cloud with the same stamp (force-weighted mean per finger, last normal
held for ``hold_time`` while a contact flickers, optional seeded angular noise).
``source: geometry`` is the vision stand-in: it uses ``/hand_sim/object_pose``, the
fingertips computed from ``/joint_states`` (DH kinematics) and the known object shape. With
``sensor_pairing: exact`` (lockstep) the pose and the joint state of the same stamp; with
``latest`` (the default) each joint state with the latest pose not newer than it within
``sensor_max_age`` (an object tracker at its own rate), the cloud stamped as the state.
A re-published input stamp is answered with the cached output (no noise drawn twice), and a
stamp going backwards (simulator reset) resets the extractor. A scenario's
normals dropouts (``scenario`` or ``normals_dropouts``) mark a finger's normal invalid while
they last, with the in-process runner's ``apply_dropout``: a sensor failure both backends
play identically.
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

from ipc_core.control.safety import friction_margin, margin_from_sums
from ipc_core.errors import IpcError
from ipc_core.io.cloud_layout import (
    CONTACT_FIELDS,
    NORMAL_FIELDS,
    CloudLayoutError,
    check_fields,
    pack_normals,
    unpack_contacts,
)
from ipc_core.io.health import Health
from ipc_core.io.input_checks import (
    CheckResult,
    InputBounds,
    check_contacts,
    check_joint_state,
    check_pose,
)
from ipc_core.jit import load_kernel
from ipc_core.loop.scenario import Scenario, apply_dropout, parse_dropouts, scenario_by_name
from ipc_core.loop.sensor_buffer import PAIRINGS, SensorBuffer
from ipc_core.model.dh_kinematics import hand_tips_and_jacobian
from ipc_core.model.hand_description import hand_by_name
from ipc_core.model.objects import ObjectSpec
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
        p = self.declare_parameter
        p("hand", "thesis", descriptor("hand model", read_only=True))
        p("source", "contacts", descriptor("contacts or geometry", read_only=True))
        p("object_shape", "sphere", descriptor("object shape (geometry source)", read_only=True))
        p("object_size", [0.27], descriptor("object size (geometry source)", read_only=True))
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
        self.declare_parameter("rt_priority", 0, rt_priority_descriptor())
        g = self.get_parameter
        self.rt_priority = int(g("rt_priority").value)
        self.pairing = str(g("sensor_pairing").value)
        if self.pairing not in PAIRINGS:
            raise IpcError(f"surface_normals.sensor_pairing = {self.pairing!r}: must be one "
                           f"of {PAIRINGS}")
        self.pose_max_age_ns = int(round(float(g("sensor_max_age").value) * 1e9))
        exact = self.pairing == "exact"
        self._poses: SensorBuffer[tuple[np.ndarray, np.ndarray]] = SensorBuffer(8)
        self.hand = hand_by_name(g("hand").value)
        obj = ObjectSpec(g("object_shape").value, tuple(g("object_size").value))
        name = g("scenario").value
        dropouts = scenario_by_name(name, self.hand.length_unit).normals_dropouts \
            if name else ()
        flat = list(g("normals_dropouts").value)
        if flat and not all(math.isnan(v) for v in flat):
            dropouts = parse_dropouts(flat)
        self.dropouts = Scenario("normals", 1.0, normals_dropouts=dropouts)
        self.config = NormalsConfig(n_fingers=self.hand.n_fingers, source=g("source").value,
                                    hold_time=float(g("hold_time").value),
                                    noise_std=float(g("noise_std").value),
                                    seed=int(g("seed").value))
        self.extractor = NormalExtractor(self.config, obj, self.hand.tip_radius)
        self.pub = self.create_publisher(PointCloud2, "surface_normals", control_publisher(),
                                         qos_overriding_options=OVERRIDES)
        # compiled cloud check and force sums (None: the numpy reference functions)
        self.kern = load_kernel("sim.contact_kernels")
        if self.kern is not None:
            self.kern.warm_up()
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
        self._pose: tuple[int, np.ndarray, np.ndarray] | None = None
        self._joints: tuple[int, np.ndarray] | None = None
        self.last_ns = -1
        # published pre-serialized (ipc_ros_common.cdr); self.out is the last cloud, bytes
        self.enc_out = CloudCodec(NORMAL_FIELDS, "world")
        self.out = b""
        n = self.hand.n_fingers
        self._out_rows = np.empty((n, len(NORMAL_FIELDS)))  # the fused path's buffers
        self._sum_n = np.empty(n)
        self._sum_t = np.empty(n)
        self._checked_layout: tuple[Any, ...] | None = None
        self.health = Health("surface_normals")
        self.bounds = InputBounds()
        self.mu = float(g("friction").value)
        self.slip_warn_ratio = float(g("slip_warn_ratio").value)
        self.min_ratio_margin = float("inf")
        self.max_ratio = 0.0
        self.pub_margin, self.margin_watch = watched_publisher(
            self, Float64MultiArray, "~/friction_margin", QOS)  # published while subscribed
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(float(g("diagnostics_period").value), self._publish_health,
                          clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"surface_normals ready: source={self.config.source} "
                               f"hold_time={self.config.hold_time} noise={self.config.noise_std}")

    def _warn(self, text: str) -> None:
        self.get_logger().warning(text, throttle_duration_sec=2.0)

    def _reject(self, source: str, result: CheckResult) -> None:
        """Count a rejected message; throttled warning naming the field and the value."""
        text = self.health.reject(source, result)
        if text is not None:
            self.get_logger().warning(text + "; keeping the last good normals")

    def _publish_health(self) -> None:
        extra = {"last_stamp": self.last_ns, "max_slip_ratio": f"{self.max_ratio:.4g}"}
        self.max_ratio = 0.0
        publish_health(self, self.pub_diag, self.health, self.hand.name, extra)

    def _friction(self, contacts: Any, rows: np.ndarray) -> None:
        """Publish the friction-cone margin per finger; warn before a finger slips."""
        n = self.hand.n_fingers
        if self.kern is not None:
            fm = margin_from_sums(*self.kern.finger_force_sums(rows, n), self.mu)
        else:
            fm = friction_margin(contacts.force_normal, contacts.force_t1, contacts.force_t2,
                                 contacts.finger, n, self.mu)
        self._friction_margin(fm)

    def _friction_margin(self, fm: Any) -> None:
        if self.margin_watch.count:
            self.pub_margin.publish(encode_float64_array(np.concatenate([fm.margin, fm.ratio])))
        self.max_ratio = max(self.max_ratio, float(fm.ratio.max()))
        near = fm.near_slip(self.slip_warn_ratio)
        self.health.set_fallback("near_slip", bool(near), f"fingers {list(near)}")
        if near:
            self.health.event("near_slip")
            text = self.health.warn_due("slip", f"fingers {list(near)} near slip: |f_t|/(mu f_n) "
                                        f"= {[round(float(fm.ratio[i]), 3) for i in near]} > "
                                        f"{self.slip_warn_ratio} (margin "
                                        f"{[round(float(fm.margin[i]), 3) for i in near]} N)")
            if text:
                self.get_logger().warning(text)

    def _stamp_ok(self, ns: int) -> bool:
        """False when ns was already answered (re-publish the cache)."""
        if ns == self.last_ns:
            self.pub.publish(self.out)
            return False
        if ns < self.last_ns:
            self.extractor.reset()
        return True

    def _publish(self, ns: int, packed: bytes) -> None:
        """The normals cloud of state ``ns`` (``cloud_layout.pack_normals`` bytes)."""
        if self.dropouts.normals_dropouts:
            fingers = self.dropouts.dropped_fingers(ns * 1e-9)
            if fingers:
                rows = np.frombuffer(packed, dtype="<f8").reshape(-1, len(NORMAL_FIELDS)).copy()
                rows[:, 6] = apply_dropout(rows[:, 6] > 0.5, fingers)
                packed = rows.tobytes()
        self.last_ns = ns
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
        if ns > self.last_ns and self._fused(ns, data):
            return
        try:
            contacts = unpack_contacts(data, len(data) // self.dec_contacts.point_step)
        except CloudLayoutError as exc:
            self._reject("/hand_sim/contacts", CheckResult.bad("cloud", "layout/data", str(exc)))
            return
        self._contacts_in(ns, contacts, data)

    def _fused(self, ns: int, data: bytes) -> bool:
        """The cloud of a new state in one compiled call (``contact_kernels.
        normals_from_rows``: the checks, the normals, the friction sums; the same bits as
        the path below). False, with nothing changed, when it does not apply or the cloud
        needs the reference path (a bad cloud's field and reason)."""
        state = self.extractor.compiled_state()
        if self.kern is None or state is None or len(data) % self.dec_contacts.point_step:
            return False
        rows = np.frombuffer(data, dtype="<f8").reshape(-1, len(CONTACT_FIELDS))
        b = self.bounds
        status, rmax = self.kern.normals_from_rows(
            rows, self.hand.n_fingers, b.coordinate, b.unit_tol, b.force, ns * 1e-9,
            float(self.config.hold_time), *state, self._out_rows, self._sum_n, self._sum_t,
            self.mu)
        if status != self.kern.FUSED_OK:
            return False
        self._publish(ns, self._out_rows.tobytes())
        # the friction margin: in full when it is watched or a finger is near slip
        if self.margin_watch.count or rmax > self.slip_warn_ratio or self.health.any_active:
            self._friction_margin(margin_from_sums(self._sum_n, self._sum_t, self.mu))
        else:
            self.max_ratio = max(self.max_ratio, rmax)
        return True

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

    def _contacts_in(self, ns: int, contacts: Any, data: bytes) -> None:
        rows = np.frombuffer(data, dtype="<f8").reshape(-1, len(CONTACT_FIELDS))
        b = self.bounds
        if self.kern is None or not self.kern.cloud_fast_ok(
                rows, self.hand.n_fingers, b.coordinate, b.unit_tol, b.force):
            # the reference checks (and the field and reason when the cloud is bad)
            chk = check_contacts(contacts.points, contacts.normals, contacts.force_normal,
                                 np.concatenate([contacts.force_t1, contacts.force_t2]),
                                 rows[:, -1], self.hand.n_fingers, b)  # finger before int()
            if not chk.ok:
                self._reject("/hand_sim/contacts", chk)
                return
        if not self._stamp_ok(ns):  # only a valid message may re-publish or reset
            return
        res = self.extractor.from_contacts(contacts, ns * 1e-9)
        self._publish(ns, pack_normals(res.points, res.normals, res.valid))
        self._friction(contacts, rows)  # after the normals: off the controller's critical path

    def _on_pose(self, msg: PoseStamped) -> None:
        p, o = msg.pose.position, msg.pose.orientation
        pos = np.array([p.x, p.y, p.z])
        quat = np.array([o.w, o.x, o.y, o.z])
        chk = check_pose(pos, quat, self.bounds)
        if not chk.ok:
            self._reject("/hand_sim/object_pose", chk)
            return
        self._pose = (_ns(msg.header.stamp), pos, quat)
        if self.pairing == "exact":
            self._try_geometry()
        else:
            newest = self._poses.newest
            if newest is not None and self._pose[0] < newest - self.pose_max_age_ns:
                self._poses.clear()  # the stamp went back (a simulator reset), not a reorder
            self._poses.offer(self._pose[0], (pos, quat))

    def _on_joints(self, msg: JointState) -> None:
        chk, q, _ = check_joint_state(msg.name, np.asarray(msg.position, dtype=float),
                                      np.zeros(len(msg.position)), self.hand.joint_names,
                                      self.bounds)
        if not chk.ok:
            self._reject("/joint_states", chk)
            return
        self._joints = (_ns(msg.header.stamp), q)
        self._try_geometry()

    def _try_geometry(self) -> None:
        if self._joints is None:
            return
        ns = self._joints[0]
        if self.pairing == "exact":
            if self._pose is None or self._pose[0] != ns:
                return
            pos, quat = self._pose[1], self._pose[2]
        else:  # the latest pose not newer than the state, within sensor_max_age
            got = self._poses.paired(ns, self.pose_max_age_ns)
            if got is None:
                if self._poses:
                    self.health.event("object_pose_stale")
                return
            pos, quat = got[1]
            self._poses.forget_before(got[0])
        if not self._stamp_ok(ns):
            return
        tips, _ = hand_tips_and_jacobian(self.hand.fingers, self._joints[1])
        res = self.extractor.from_geometry(pos, quat, tips, ns * 1e-9)
        self._publish(ns, pack_normals(res.points, res.normals, res.valid))


def main(args: list[str] | None = None) -> int:
    return run_node("surface_normals", SurfaceNormalsNode, args)


if __name__ == "__main__":
    sys.exit(main())
