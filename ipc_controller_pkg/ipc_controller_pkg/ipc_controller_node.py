"""ROS 2 node ``ipc_controller``: IPC / IPC-IF / gravity compensation (thin adapter over ipc_core).

Inputs: ``/joint_states`` (q, qd in hand order; reordered by name if needed),
``/surface_normals`` (one point per finger), ``/ipc_controller/desired_pose``.
Outputs: ``/effort_controller/commands`` (Float64MultiArray in the order of the ``joints``
parameter; ``layout.dim[0].label = "joints@<stamp ns>"`` tags the state it answers) and the
diagnostics ``~/virtual_frame``, ``~/object_wrench``, ``~/internal_forces``, ``~/markers``.

Tick k (the in-process runner's order): on joint state k (stamp t_k) the controller uses the
``/surface_normals`` cloud stamped t_{k-1}, the previous state's (computed from the contacts
hand_sim published with state k-1; at the first state, the normals of that state), so the
normals extractor runs one step behind, in parallel with the controller, off the critical
path. It waits up to ``normals_timeout`` wall seconds only if that cloud has not arrived yet,
evaluates the scenario events at t_k, computes tau and publishes it, then the diagnostics.
Without a ``/surface_normals`` publisher it does not wait (e.g. against a plain hand driver).

Desired pose: the initial virtual frame pose (captured at the first joint state) is held until
a ``desired_pose`` message arrives or a scenario pose step (parameter ``scenario`` or
``pose_steps``) fires; a desired_pose message overrides the scenario from then on.
"""

from __future__ import annotations

import array
import math
import sys
import time
from typing import Any

import mujoco
import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point, PoseStamped, WrenchStamped
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState, PointCloud2
from std_msgs.msg import ColorRGBA, Float64MultiArray
from visualization_msgs.msg import Marker, MarkerArray

from ipc_core.control.controller import IpcController
from ipc_core.control.controller_config import ControllerConfig
from ipc_core.control.safety import (
    SafetyConfig,
    hold_torque,
    inertia_condition,
    limit_tip_forces,
    saturate_torques,
    tip_force_peak,
)
from ipc_core.control.safety import warm_up as safety_warm_up
from ipc_core.errors import IpcError
from ipc_core.io.cloud_layout import NORMAL_FIELDS, CloudLayoutError, check_fields, unpack_normals
from ipc_core.io.health import Health
from ipc_core.io.input_checks import (
    CheckResult,
    InputBounds,
    check_joint_state,
    check_normals,
    check_pose,
    check_stamp_age,
)
from ipc_core.jit import load_kernel
from ipc_core.loop.runner import controller_config_for
from ipc_core.loop.scenario import PoseStep, Scenario, desired_pose, scenario_by_name
from ipc_core.model.grasp import solve_initial_grasp
from ipc_core.model.hand_description import hand_by_name
from ipc_core.model.objects import ObjectSpec
from ipc_core.model.rotations import mat_to_quat
from ipc_ros_common.cdr import (
    CloudCodec,
    JointStateCodec,
    StampedDoublesCodec,
    encode_float64_array,
)
from ipc_ros_common.cycle_trace import COMMAND_OUT, STATE_IN, CycleTrace
from ipc_ros_common.node_runtime import (
    deserialize_or_reason,
    publish_health,
    rt_priority_descriptor,
    run_node,
    watched_publisher,
)

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                 reliability=ReliabilityPolicy.RELIABLE)
TAG_PREFIX = "joints@"

# ROS parameter -> ControllerConfig field; (kind, description)
GAINS: dict[str, tuple[str, str]] = {
    "mode": ("str", "ipc (connection springs) or ipc_if (normal internal forces)"),
    "stiffness_translational": ("vec", "K_o,t diagonal in the virtual frame [N/m], 3 values > 0"),
    "stiffness_rotational": ("vec", "K_o,r diagonal [N m/rad], 3 values > 0"),
    "damping_ratio": ("vec", "xi for translational, rotational, internal coordinates in [0,1]"),
    "connection_stiffness": ("fingers", "K_conn,i [N/m], 1 or N values > 0"),
    "rest_length": ("fingers", "l_i,des, 1 or N values >= 0"),
    "internal_force": ("fingers", "IPC-IF desired normal force f_s,i [N], 1 or N values >= 0"),
    "null_stiffness": ("float", "K_N of the coupling subtask [N m/rad] >= 0"),
    "null_damping": ("float", "D_N [N m s/rad] >= 0"),
    "coupling": ("float", "alpha of theta_3 = alpha theta_4, in [0, 1]"),
    "gravity_compensation": ("bool", "add the object's weight to f_o, m_o"),
    "object_mass": ("float", "object mass the compensation and damping assume > 0"),
    "object_inertia": ("float", "scalar object inertia for the damping design >= 0"),
    "torque_limit": ("float", "per-joint torque saturation [N m] > 0"),
    "tip_force_limit": ("float", "fingertip force saturation of the internal forces [N] > 0"),
    "grasp_rank_tol": ("float", "IPC-IF grasp-matrix rank tolerance, in (0, 0.1]"),
}
RANGES = {"null_stiffness": (0.0, 1e9), "null_damping": (0.0, 1e9), "coupling": (0.0, 1.0),
          "object_inertia": (0.0, 1e9)}


def _ns(stamp: Any) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _to_param(kind: str, value: Any) -> Any:
    if kind in ("vec", "fingers"):
        arr = np.atleast_1d(np.asarray(value, dtype=float))
        if kind == "vec" and arr.ndim == 2:
            arr = np.diag(arr)
        return [float(v) for v in arr.reshape(-1)]
    if kind == "float":
        return float(value)
    return value


def _to_config(kind: str, value: Any) -> Any:
    if kind == "fingers":
        vals = list(value)
        return float(vals[0]) if len(vals) == 1 else tuple(float(v) for v in vals)
    if kind == "vec":
        return tuple(float(v) for v in value)
    return value


def parse_pose_steps(flat: list[float]) -> tuple[PoseStep, ...]:
    """[t, tx, ty, tz, rx, ry, rz] * k -> PoseSteps (raises IpcError on a bad layout)."""
    if len(flat) % 7:
        raise IpcError(f"ipc_controller.pose_steps has {len(flat)} values: must be a "
                       "multiple of 7 (t, tx, ty, tz, rx, ry, rz)")
    return tuple(PoseStep(flat[i], tuple(flat[i + 1:i + 4]), tuple(flat[i + 4:i + 7]))
                 for i in range(0, len(flat), 7))


class IpcControllerNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("ipc_controller", **kwargs)
        ro = {"read_only": True}
        p = self.declare_parameter
        p("hand", "thesis", ParameterDescriptor(description="hand model", **ro))
        p("object_shape", "sphere", ParameterDescriptor(description="object shape", **ro))
        p("object_size", [0.27], ParameterDescriptor(description="object size", **ro))
        p("object_model_mass", 0.8, ParameterDescriptor(
            description="mass of the object model (defaults object_mass)", **ro))
        hand = hand_by_name(self.get_parameter("hand").value)
        self.hand = hand
        obj = ObjectSpec(self.get_parameter("object_shape").value,
                         tuple(self.get_parameter("object_size").value),
                         float(self.get_parameter("object_model_mass").value))
        initial = solve_initial_grasp(hand, obj)
        base = controller_config_for(hand, obj, initial)
        p("joints", list(hand.joint_names), ParameterDescriptor(
            description="joint order of the command and of q", **ro))
        for name, (kind, text) in GAINS.items():
            desc = ParameterDescriptor(description=text)
            if name in RANGES:
                lo, hi = RANGES[name]
                desc.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi,
                                                                step=0.0)]
            p(name, _to_param(kind, getattr(base, name)), desc)
        p("scenario", "", ParameterDescriptor(
            description="built-in scenario whose pose steps / compensation event to play", **ro))
        p("pose_steps", [float("nan")], ParameterDescriptor(
            description="[t, tx, ty, tz, rx, ry, rz] * k offsets from the initial frame "
                        "(nan = unused; overrides the scenario's)", **ro))
        p("compensation_on_at", -1.0, ParameterDescriptor(
            description="sim time gravity compensation switches on [s], <0 = never/scenario",
            **ro))
        p("normals_timeout", 0.05, ParameterDescriptor(
            description="wall time to wait for the normals of the current state [s]",
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=10.0, step=0.0)]))
        p("first_normals_timeout", 5.0, ParameterDescriptor(
            description="at the first state of a run, wait this long [wall s] for its normals "
                        "(the normals node's subscriptions may still be matching; hand_sim "
                        "re-publishes state 0 meanwhile)",
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=60.0, step=0.0)]))
        p("diagnostics_every", 1, ParameterDescriptor(
            description="publish virtual_frame/object_wrench/internal_forces every N ticks"))
        p("markers_every", 50, ParameterDescriptor(
            description="publish RViz markers every N ticks while subscribed (0 = never)"))
        ro_float = {"read_only": True}
        p("fingertip_force_limit", 30.0 if hand.name == "dlr_hand2" else 1000.0,
          ParameterDescriptor(description="limit of the commanded Cartesian fingertip force "
                              "|(J_i^T)^+ (tau_i - g_i)| [N]; finger torques are scaled down "
                              "(DLR Hand II: 30 N; thesis units: 1000)",
                              floating_point_range=[FloatingPointRange(
                                  from_value=1e-6, to_value=1e12, step=0.0)]))
        p("max_position_abs", 100.0, ParameterDescriptor(
            description="reject joint states with |q| above [rad]", **ro_float))
        p("max_velocity_abs", 1.0e4, ParameterDescriptor(
            description="reject joint states with |qd| above [rad/s]", **ro_float))
        p("max_state_age", 0.5, ParameterDescriptor(
            description="with use_sim_time: reject states/poses older than this [s]",
            **ro_float))
        p("max_desired_offset", 1.0 * hand.length_unit, ParameterDescriptor(
            description="reject desired poses farther than this from the initial frame",
            **ro_float))
        p("normals_max_age", 0.5, ParameterDescriptor(
            description="IPC-IF: hold the last normals at most this long [sim s], then "
                        "fall back to the IPC springs", **ro_float))
        p("min_frame_conditioning", 0.02, ParameterDescriptor(
            description="hold the joints when the virtual frame is worse conditioned",
            **ro_float))
        p("max_inertia_condition", 1.0e6, ParameterDescriptor(
            description="hold the joints when cond(M) exceeds this", **ro_float))
        p("hold_kp", 50.0, ParameterDescriptor(description="fallback hold stiffness",
                                               **ro_float))
        p("hold_kd", 2.0, ParameterDescriptor(description="fallback hold damping", **ro_float))
        p("rt_priority", 0, rt_priority_descriptor())
        self.rt_priority = int(self.get_parameter("rt_priority").value)
        p("diagnostics_period", 1.0, ParameterDescriptor(
            description="/diagnostics period [wall s]", **ro_float))
        self.joints = list(self.get_parameter("joints").value)
        if sorted(self.joints) != sorted(hand.joint_names):
            raise IpcError(f"ipc_controller.joints = {self.joints}: must be a permutation of "
                           f"{list(hand.joint_names)}")
        # command order -> hand order permutation
        self.cmd_perm = np.array([hand.joint_names.index(j) for j in self.joints])
        changes = {n: _to_config(k, self.get_parameter(n).value) for n, (k, _) in GAINS.items()}
        # the COM lever arm belongs to the frame the chosen mode controls (runner's rule)
        base = controller_config_for(hand, obj, initial, mode=changes.get("mode", base.mode))
        self.config: ControllerConfig = base.with_changes(**changes)
        self.ctl = IpcController(hand, self.config)
        # load (or compile, the first time on a machine) the compiled tick before any state
        t_warm = time.perf_counter()
        safety_warm_up()
        self.cloud_kern = load_kernel("sim.contact_kernels")  # None: the reference functions
        if self.cloud_kern is not None:
            self.cloud_kern.warm_up()
        self.get_logger().info(f"controller tick path {self.ctl.tick_path}, warm-up "
                               f"{self.ctl.warm_up() + time.perf_counter() - t_warm:.2f} s")
        self.base_config = self.config
        scen_name = self.get_parameter("scenario").value
        length = hand.length_unit
        scen = scenario_by_name(scen_name, length) if scen_name else Scenario("topic", 1.0)
        flat = list(self.get_parameter("pose_steps").value)
        if flat and not all(math.isnan(v) for v in flat):
            scen = Scenario(scen.name, scen.duration, parse_pose_steps(flat),
                            compensation_on_at=scen.compensation_on_at)
        comp = float(self.get_parameter("compensation_on_at").value)
        if comp >= 0:
            scen = Scenario(scen.name, scen.duration, scen.pose_steps, compensation_on_at=comp)
        self.scenario = scen
        self.normals_timeout = float(self.get_parameter("normals_timeout").value)
        self.first_normals_timeout = float(self.get_parameter("first_normals_timeout").value)
        self._first_wait_t: float | None = None  # wall time the first state began waiting
        self.diag_every = max(1, int(self.get_parameter("diagnostics_every").value))
        self.markers_every = int(self.get_parameter("markers_every").value)
        self.add_on_set_parameters_callback(self._on_set)
        gp = self.get_parameter
        self.bounds = InputBounds(position=float(gp("max_position_abs").value),
                                  velocity=float(gp("max_velocity_abs").value))
        self.safety = SafetyConfig(
            torque_limit=self.config.torque_limit,
            tip_force_limit=float(gp("fingertip_force_limit").value),
            min_conditioning=float(gp("min_frame_conditioning").value),
            max_inertia_condition=float(gp("max_inertia_condition").value))
        self.max_state_age = float(gp("max_state_age").value)
        self.max_desired_offset = float(gp("max_desired_offset").value)
        self.normals_max_age_ns = int(float(gp("normals_max_age").value) * 1e9)
        self.hold_kp = float(gp("hold_kp").value)
        self.hold_kd = float(gp("hold_kd").value)
        self.health = Health("ipc_controller")
        self._use_sim_time = bool(gp("use_sim_time").value)
        self.q_hold: np.ndarray | None = None
        self.normals_ok_ns = -1
        self.mass = np.zeros((hand.n_joints, hand.n_joints))
        self.last_peak = 0.0
        self.last_tip_force = 0.0
        self.last_conditioning = float("nan")
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(float(gp("diagnostics_period").value), self._publish_health,
                          clock=RosClock(clock_type=ClockType.STEADY_TIME))

        self.pub_cmd = self.create_publisher(Float64MultiArray, "/effort_controller/commands",
                                             QOS)
        # diagnostics: built and published only while somebody subscribes (SubscriberWatch)
        self.pub_vf, self.vf_watch = watched_publisher(self, PoseStamped, "~/virtual_frame",
                                                       QOS)
        self.pub_wrench, self.wrench_watch = watched_publisher(self, WrenchStamped,
                                                               "~/object_wrench", QOS)
        self.pub_internal, self.internal_watch = watched_publisher(
            self, Float64MultiArray, "~/internal_forces", QOS)
        self.pub_markers, self.markers_watch = watched_publisher(self, MarkerArray,
                                                                 "~/markers", QOS)
        # raw: state and normals are decoded by ipc_ros_common.cdr (the lockstep critical
        # path); anything but the expected layout goes through rclpy and the general path
        self.joint_names = tuple(hand.joint_names)
        self.dec_js = JointStateCodec(self.joint_names)
        self.dec_normals = CloudCodec(NORMAL_FIELDS)
        self._cloud_bytes = self.dec_normals.point_step * hand.n_fingers
        self.create_subscription(JointState, "/joint_states", self._on_joints_raw, QOS,
                                 raw=True)
        self.create_subscription(PointCloud2, "/surface_normals", self._on_normals_raw, QOS,
                                 raw=True)
        self.create_subscription(PoseStamped, "~/desired_pose", self._on_desired, QOS)
        # wall-clock timer: in lockstep the sim clock does not advance while we wait
        self.wait_timer = self.create_timer(self.normals_timeout or 1e-3, self._on_wait_timeout,
                                            clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.wait_timer.cancel()
        self._waiting = False  # wait_timer armed (cancel() costs a lock and a C call)

        # the command and the per-tick diagnostics go out pre-serialized (ipc_ros_common.cdr)
        self.cmd = encode_float64_array(np.zeros(hand.n_joints), "joints")
        self.enc_vf = StampedDoublesCodec(7, "world")
        self.enc_w = StampedDoublesCodec(6, "world")
        self._diag_buf = np.empty(7)
        self.trace = CycleTrace("ipc_controller")  # IPC_TRACE_DIR: bench.py cycle budget
        self.pending: tuple[int, np.ndarray, np.ndarray] | None = None
        self.normals: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.last_answered = -1
        self.prev_state_ns = -1  # stamp of the previous joint state (its normals are used)
        self.need_ns = -1  # stamp of the normals the pending state waits for
        self.ticks = 0
        self._reset_run()
        self._pub_check_t = -math.inf
        self._now_read_at = -math.inf
        self._peaks_of: tuple[Any, float] = (None, math.nan)
        self._now_ns = 0
        self._pose_times = sorted(s.time for s in self.scenario.pose_steps)
        self._has_normals_pub = False
        self.tick_time = 0.0
        self.get_logger().info(f"ipc_controller ready: mode={self.config.mode} "
                               f"scenario={self.scenario.name} "
                               f"steps={len(self.scenario.pose_steps)}")

    # -- state -----------------------------------------------------------------------------
    def _reset_run(self) -> None:
        self.ctl.reset()
        self._first_wait_t = None
        self.frame0: tuple[np.ndarray, np.ndarray] | None = None
        self.last_offset: tuple[float, ...] | None = None
        self._pose_t, self._next_pose_t = math.inf, -math.inf  # pose offset valid on [a, b)
        self.topic_desired = False
        self.compensation = False
        self.normals.clear()
        self.q_hold = None
        self.normals_ok_ns = -1
        if self.config.gravity_compensation != self.base_config.gravity_compensation:
            self.config = self.config.with_changes(
                gravity_compensation=self.base_config.gravity_compensation)
            self.ctl.set_config(self.config)

    def _warn(self, text: str) -> None:
        self.get_logger().warning(text, throttle_duration_sec=2.0)

    def _reject(self, source: str, result: CheckResult) -> None:
        """Count a rejected message; throttled warning naming the field and the value."""
        text = self.health.reject(source, result)
        if text is not None:
            self.get_logger().warning(text + "; keeping the last good state")

    def _warn_key(self, key: str, text: str) -> None:
        msg = self.health.warn_due(key, text)
        if msg is not None:
            self.get_logger().warning(msg)

    def _fallback(self, name: str, active: bool, reason: str = "") -> None:
        if self.health.set_fallback(name, active, reason):  # log transitions, throttled
            n = self.health.fallbacks[name].activations
            if active:
                self._warn_key(f"fb:{name}", f"fallback {name} active: {reason} "
                               f"(activation {n})")
            else:
                msg = self.health.warn_due(f"fb_end:{name}", f"fallback {name} ended")
                if msg is not None:
                    self.get_logger().info(msg)

    def _sim_now_ns(self) -> int:
        """Sim time now with use_sim_time, else 0 (no stale-stamp checks on wall time).

        Read from the node's clock at most every 50 ms of wall time (``Clock.now()`` is
        a stack of Python calls, paid cold at 1.5 kHz): the stale-state
        bound it serves is ``max_state_age`` (0.5 s), and a reading up to 50 ms old only
        makes that check that much more lenient."""
        if not self._use_sim_time:
            return 0
        wall = time.monotonic()
        if wall - self._now_read_at > 0.05:
            self._now_read_at = wall
            self._now_ns = self.get_clock().now().nanoseconds
        return self._now_ns

    def _publish_health(self) -> None:
        extra = {
            "ticks": self.ticks, "mode": self.config.mode,
            "torque_peak": f"{self.last_peak:.6g}", "torque_limit": self.config.torque_limit,
            "tip_force_max": f"{self.last_tip_force:.6g}",
            "tip_force_limit": self.safety.tip_force_limit,
            "frame_conditioning": f"{self.last_conditioning:.6g}"}
        publish_health(self, self.pub_diag, self.health, "ipc_controller", extra)

    # -- parameters ---------------------------------------------------------------------------
    def _on_set(self, params: list[Any]) -> SetParametersResult:
        changes = {}
        for prm in params:
            if prm.name in GAINS:
                kind = GAINS[prm.name][0]
                try:
                    changes[prm.name] = _to_config(kind, prm.value)
                except (TypeError, ValueError, IndexError) as exc:
                    return SetParametersResult(successful=False,
                                               reason=f"{prm.name} = {prm.value!r}: {exc}")
            elif prm.name == "fingertip_force_limit":
                v = float(prm.value)
                if not (math.isfinite(v) and v > 0):
                    return SetParametersResult(
                        successful=False, reason=f"fingertip_force_limit = {v}: must be > 0")
            elif prm.name == "normals_timeout":
                self.normals_timeout = float(prm.value)
            elif prm.name == "diagnostics_every":
                if int(prm.value) < 1:
                    return SetParametersResult(successful=False,
                                               reason="diagnostics_every must be >= 1")
                self.diag_every = int(prm.value)
            elif prm.name == "markers_every":
                self.markers_every = int(prm.value)
        if changes:
            try:
                new = self.config.with_changes(**changes)
                self.ctl.set_config(new)
            except IpcError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            self.config = new
            self.safety = SafetyConfig(
                torque_limit=new.torque_limit, tip_force_limit=self.safety.tip_force_limit,
                min_conditioning=self.safety.min_conditioning,
                max_inertia_condition=self.safety.max_inertia_condition)
            self.get_logger().info(f"gains changed: {sorted(changes)}")
        return SetParametersResult(successful=True)

    # -- inputs ------------------------------------------------------------------------------
    def _on_desired(self, msg: PoseStamped) -> None:
        p, o = msg.pose.position, msg.pose.orientation
        pos = np.array([p.x, p.y, p.z])
        quat = np.array([o.w, o.x, o.y, o.z])
        src = "desired_pose"
        res = check_pose(pos, quat, self.bounds)
        if res.ok and msg.header.frame_id not in ("", "world", "palm"):
            res = CheckResult.bad("header.frame_id", msg.header.frame_id,
                                  "must be world, palm or empty")
        if res.ok:
            res = check_stamp_age("header.stamp", _ns(msg.header.stamp), self._sim_now_ns(),
                                  self.max_state_age)
        if res.ok and self.frame0 is not None:
            off = float(np.linalg.norm(pos - self.frame0[0]))
            if off > self.max_desired_offset:
                res = CheckResult.bad("pose.position", pos, f"is {off:.4g} from the initial "
                                      f"frame: must be <= max_desired_offset "
                                      f"{self.max_desired_offset:g}")
        if not res.ok:
            self._reject(src, res)
            return
        self.ctl.set_desired(pos, quat)
        self.topic_desired = True

    def _on_normals_raw(self, raw: bytes) -> None:
        fast = self.dec_normals.decode(raw)
        if fast is None:
            msg = self._deserialize(raw, PointCloud2, "/surface_normals")
            if msg is not None:
                self._on_normals(msg)
            return
        ns, data = fast  # the layout is NORMAL_FIELDS, whole points
        self._normals_cloud(ns, len(data) // self.dec_normals.point_step, data)

    def _deserialize(self, raw: bytes, msg_type: Any, topic: str) -> Any:
        msg, res = deserialize_or_reason(raw, msg_type)
        if msg is None:
            self._reject(topic, res)
        return msg

    def _on_normals(self, msg: PointCloud2) -> None:
        try:
            check_fields([f.name for f in msg.fields], [f.offset for f in msg.fields],
                         [f.datatype for f in msg.fields], NORMAL_FIELDS, "/surface_normals")
        except CloudLayoutError as exc:
            self._reject("/surface_normals", CheckResult.bad("cloud", "layout/data", str(exc)))
            return
        self._normals_cloud(_ns(msg.header.stamp), msg.width * msg.height, msg.data)

    def _normals_cloud(self, ns: int, width: int, data: Any) -> None:
        """A /surface_normals cloud of NORMAL_FIELDS points: one per finger, checked."""
        n = self.hand.n_fingers
        b = self.bounds
        fast = None
        if self.cloud_kern is not None and width == n and len(data) == self._cloud_bytes:
            # unpack + the checks in one compiled call (contact_kernels.normals_cloud)
            fast = self.cloud_kern.normals_cloud(np.frombuffer(data, dtype="<f8").reshape(
                n, len(NORMAL_FIELDS)), b.coordinate, b.unit_tol)
        if fast is not None and fast[0]:
            _, pts, nrm, valid = fast
        else:  # the reference functions: the field and the reason of a bad cloud
            try:
                if width != n:
                    raise CloudLayoutError(f"/surface_normals.width = {width}: must be {n}")
                pts, nrm, valid = unpack_normals(data, n)
            except CloudLayoutError as exc:
                self._reject("/surface_normals", CheckResult.bad("cloud", "layout/data",
                                                                 str(exc)))
                return
            res = check_normals(pts, nrm, valid, b)
            if not res.ok:
                self._reject("/surface_normals", res)
                return
        self.normals[ns] = (pts, nrm, valid)
        if len(self.normals) > 8:
            del self.normals[min(self.normals)]
        if self.pending is not None and self.need_ns == ns:
            self._compute()

    def _on_joints_raw(self, raw: bytes) -> None:
        self.trace.mark(STATE_IN)
        fast = self.dec_js.decode(raw)
        if fast is None:  # other names or order (a real driver), or malformed
            msg = self._deserialize(raw, JointState, "/joint_states")
            if msg is not None:
                self._on_joints(msg)
            return
        ns, q, qd = fast
        self._joints_in(ns, self.joint_names, q, qd)

    def _on_joints(self, msg: JointState) -> None:
        pos, vel = msg.position, msg.velocity
        q = np.frombuffer(pos, dtype=np.float64) if isinstance(pos, array.array) \
            else np.asarray(pos, dtype=float)
        qd = np.frombuffer(vel, dtype=np.float64) if isinstance(vel, array.array) \
            else np.asarray(vel, dtype=float)
        self._joints_in(_ns(msg.header.stamp), msg.name, q, qd)

    def _joints_in(self, ns: int, names: Any, q: np.ndarray, qd: np.ndarray) -> None:
        nj = self.hand.n_joints
        res, q, qd = check_joint_state(names, q, qd, self.joint_names, self.bounds)
        if res.ok and ns > self.last_answered:  # backwards = simulator reset, handled below
            res = check_stamp_age("header.stamp", ns, self._sim_now_ns(), self.max_state_age)
        if not res.ok or nj != q.size:
            self._reject("/joint_states", res)
            return
        if ns == self.last_answered:
            self.pub_cmd.publish(self.cmd)  # re-published state: same answer
            return
        if ns < self.last_answered:
            self.get_logger().info("joint state time went backwards: simulator reset, "
                                   "restarting from the initial frame")
            fresh = {k: v for k, v in self.normals.items() if k <= ns}  # the new run's
            self.health.event("sim_reset_detected")
            self._reset_run()
            self.normals.update(fresh)
            self.last_answered = self.prev_state_ns = -1
        # one step of sensor latency: state k uses the normals of state k-1 (first state: its own)
        self.need_ns = ns if self.prev_state_ns < 0 or self.prev_state_ns > ns \
            else self.prev_state_ns
        self.prev_state_ns = ns
        self.pending = (ns, q.copy(), qd.copy())
        if self.need_ns in self.normals or not self._wait_for_normals():
            self._compute()
        else:
            if self.last_answered < 0 and self._first_wait_t is None:
                self._first_wait_t = time.monotonic()
            self._waiting = True
            self.wait_timer.reset()

    def _wait_for_normals(self) -> bool:
        if self.normals_timeout <= 0:
            return False
        now = time.monotonic()
        if now - self._pub_check_t > 1.0:
            self._pub_check_t = now
            self._has_normals_pub = self.count_publishers("/surface_normals") > 0
        return self._has_normals_pub

    def _on_wait_timeout(self) -> None:
        self.wait_timer.cancel()
        self._waiting = False
        if self.pending is not None and self.last_answered < 0 and \
                self._first_wait_t is not None and \
                time.monotonic() - self._first_wait_t < self.first_normals_timeout:
            # the first state: its normals are worth waiting for (the run would otherwise
            # start on fallback normals and differ from the runner); hand_sim holds
            self._waiting = True
            self.wait_timer.reset()
            return
        if self.pending is not None:
            self._warn(f"no /surface_normals for t={self.need_ns * 1e-9:.6f}s within "
                       f"{self.normals_timeout}s; using the latest earlier normals")
            self._compute()

    # -- the tick ----------------------------------------------------------------------------
    def _compute(self) -> None:
        self._first_wait_t = None
        if self._waiting:
            self.wait_timer.cancel()
            self._waiting = False
        assert self.pending is not None
        t0 = time.perf_counter()
        ns, q, qd = self.pending
        self.pending = None
        ctl = self.ctl
        t = ns * 1e-9
        need = self.need_ns
        nrm = self.normals.get(need)
        if nrm is None and self.normals:
            older = [k for k in self.normals if k <= need]
            nrm = self.normals[max(older)] if older else None
        if self.frame0 is None:
            self.frame0 = ctl.current_frame(
                q.copy(), nrm[1] if nrm is not None and nrm[2].all() else None)
        if not self.topic_desired and not (self._pose_t <= t < self._next_pose_t):
            # the offset is constant between two pose steps: evaluate it only on crossing one
            translation, rotation = self.scenario.pose_offset(t)
            self._pose_t = max((x for x in self._pose_times if x <= t), default=-math.inf)
            self._next_pose_t = min((x for x in self._pose_times if x > t), default=math.inf)
            offset = (*translation, *rotation)
            if offset != self.last_offset:
                pos_d, rot_d = desired_pose(self.frame0[0], self.frame0[1], translation,
                                            rotation)
                ctl.set_desired(pos_d, mat_to_quat(rot_d))
                self.last_offset = offset
        sc = self.scenario
        if (sc.compensation_on_at is not None and not self.compensation
                and t >= sc.compensation_on_at - 1e-12):
            self.compensation = True
            self.config = self.config.with_changes(gravity_compensation=True)
            ctl.set_config(self.config)
        fresh = nrm is not None and bool(nrm[2].all())
        if self.config.mode == "ipc_if":
            used = need if need in self.normals else max(
                (k for k in self.normals if k <= need), default=-1)
            fresh = self._normals_fallbacks(ns, nrm, fresh, used, need)
        out = None
        why = ""
        try:
            out = ctl.compute(q, qd, nrm[1], nrm[0]) if fresh else ctl.compute(q, qd, None, None)
        except (FloatingPointError, np.linalg.LinAlgError, IpcError, ValueError) as exc:
            why = f"control law undefined ({type(exc).__name__}: {exc})"
        tau_hand = self._safe_torque(q, qd, out, why)
        self.cmd = encode_float64_array(tau_hand[self.cmd_perm], f"{TAG_PREFIX}{ns}")
        self.pub_cmd.publish(self.cmd)
        self.trace.mark(COMMAND_OUT)
        self.last_answered = ns
        self.ticks += 1
        self.tick_time += time.perf_counter() - t0
        for k in [k for k in self.normals if k < ns]:
            del self.normals[k]
        if out is not None and self.ticks % self.diag_every == 0:  # None: the hold fallback
            self._publish_diagnostics(ns, out, nrm)
        self._record_peaks()
        if out is not None and self.ticks % 10 == 0:
            self._check_inertia()

    def _check_inertia(self) -> None:
        """cond(M) of the hand at the state just answered (every 10th tick, after the
        command is out: an eigen-decomposition is ~60 us; the hold it may trigger applies
        from the next tick)."""
        sc = self.safety
        mujoco.mj_fullM(self.ctl.model.model, self.ctl.model.data, self.mass)
        cond = inertia_condition(self.mass)
        self._fallback("inertia_ill_conditioned", cond > sc.max_inertia_condition,
                       f"cond(M) = {cond:.3g} > {sc.max_inertia_condition:g}")

    def _normals_fallbacks(self, ns: int, nrm: Any, valid: bool, used: int, need: int
                           ) -> bool:
        """IPC-IF degradation: fresh normals; else the last ones (lost contact or missing
        normals) for normals_max_age; then the IPC springs (ctl.reset forgets the normals).

        ``used`` is the stamp of the cloud ``nrm`` (``need`` the one wanted); the age that
        counts is that of the last valid cloud used. Returns whether ``nrm`` is to be passed
        to the control law."""
        if valid:
            self.normals_ok_ns = used
            if self.health.any_active:
                self._fallback("ipc_springs", False)
                self._fallback("contact_lost", False)
                if used == need:
                    self._fallback("normals_held", False)
            if used == need:
                return True
        if nrm is not None and not nrm[2].all():
            lost = [int(i) for i in np.flatnonzero(~nrm[2])]
            self._fallback("contact_lost", True, f"no valid normal for fingers {lost}")
        if self.normals_ok_ns < 0:
            if not valid:
                self._fallback("ipc_springs", True, "no valid normals received yet")
            return valid
        if ns - self.normals_ok_ns > self.normals_max_age_ns:
            self.ctl.reset()
            self._fallback("normals_held", False)
            self._fallback("ipc_springs", True, f"no fresh normals for more than "
                           f"{self.normals_max_age_ns * 1e-9:g}s")
            return False
        self._fallback("normals_held", True, f"using normals of "
                       f"t={self.normals_ok_ns * 1e-9:.6f}s or older")
        return valid

    def _safe_torque(self, q: np.ndarray, qd: np.ndarray, out: Any, why: str) -> np.ndarray:
        """Limits and fallbacks on the control law's output (hand order)."""
        ctl = self.ctl
        sc = self.safety
        if out is not None:
            self.last_conditioning = float(out.conditioning)
            if out.conditioning < sc.min_conditioning:
                why = (f"virtual frame near-singular (conditioning {out.conditioning:.3g} < "
                       f"{sc.min_conditioning:g})")
            elif not np.isfinite(out.tau_unsaturated).all():
                why = "control law output not finite"
        if not why and self.health.any_active:
            fb = self.health.fallbacks.get("inertia_ill_conditioned")
            if fb is not None and fb.active:
                why = "inertia matrix badly conditioned"
        if why or out is None:
            if self.q_hold is None:
                self.q_hold = q.copy()
            self._fallback("hold", True, why)
            try:
                ctl.model.update(q)
                grav = ctl.model.gravity
            except (FloatingPointError, ValueError, IpcError):
                grav = np.zeros_like(q)
            tau = hold_torque(q, qd, self.q_hold, grav, self.hold_kp, self.hold_kd,
                              sc.torque_limit)
            self.last_peak = float(np.max(np.abs(tau)))
            return tau
        if self.q_hold is not None or self.health.any_active:
            self.q_hold = None
            self._fallback("hold", False)
        tau = out.tau
        if out.saturated:
            rep = saturate_torques(out.tau_unsaturated, sc.torque_limit)
            self.health.event("torque_saturated")
            self._warn_key("sat", f"torque saturated at {sc.torque_limit:g} on joints "
                           f"{[self.hand.joint_names[j] for j in rep.joints]} (peak "
                           f"{rep.peak:.4g})")
        self._peaks_of = (out, math.nan)  # peak and tip-force figures: after the command
        if math.isfinite(sc.tip_force_limit):
            model = ctl.model
            peak = tip_force_peak(tau, model.jac, self.hand.n_fingers, model.gravity)
            self._peaks_of = (out, peak)
            if peak <= sc.tip_force_limit:  # the usual case: untouched, no report needed
                return tau
            rep = limit_tip_forces(tau, model.jac, self.hand.n_fingers, sc.tip_force_limit,
                                   model.gravity)
            self._peaks_of = (out, float(rep.force.max()))
            if rep.tau is not tau:  # limited (untouched returns the same array)
                tau = rep.tau
                self.health.event("tip_force_limited")
                self._warn_key("tip", f"fingertip force limited to {sc.tip_force_limit:g} N "
                               f"on fingers {list(rep.limited)} (asked "
                               f"{float(rep.force.max()):.4g} N)")
        return tau

    def _record_peaks(self) -> None:
        """The /diagnostics figures of the last tick (torque peak, largest tip force)."""
        out, tip = self._peaks_of
        self._peaks_of = (None, math.nan)
        if out is not None:
            self.last_peak = float(np.abs(out.tau_unsaturated).max())
        if not math.isnan(tip):
            self.last_tip_force = tip

    def _publish_diagnostics(self, ns: int, out: Any, nrm: Any) -> None:
        b = self._diag_buf
        if self.vf_watch.count:
            b[:3] = out.frame_pos
            qv = mat_to_quat(out.frame_rot)
            b[3:6] = qv[1:]  # geometry_msgs order x, y, z, w
            b[6] = qv[0]
            self.pub_vf.publish(self.enc_vf.encode(ns, b))
        if self.wrench_watch.count:
            b[:3] = out.force
            b[3:6] = out.torque
            self.pub_wrench.publish(self.enc_w.encode(ns, b[:6]))
        if self.internal_watch.count:
            self.pub_internal.publish(encode_float64_array(np.asarray(out.internal,
                                                                      dtype=float)))
        # a MarkerArray costs milliseconds of Python (a lockstep tick ~0.6 ms): every
        # markers_every ticks, for RViz or a recorder only
        if self.markers_every > 0 and self.ticks % self.markers_every == 0 \
                and self.markers_watch.count:
            self.pub_markers.publish(self._markers(ns, out, nrm))

    def _markers(self, ns: int, out: Any, nrm: Any) -> MarkerArray:
        """Virtual frame axes, springs / normal forces, contact normals, friction cones."""
        arr = MarkerArray()
        sec, nsec = divmod(ns, 1_000_000_000)
        scale = 0.3 * self.hand.length_unit

        def marker(ns_name: str, mid: int, mtype: int, rgba: tuple[float, ...]) -> Marker:
            mk = Marker()
            mk.header.frame_id = "world"
            mk.header.stamp.sec, mk.header.stamp.nanosec = sec, nsec
            mk.ns, mk.id, mk.type, mk.action = ns_name, mid, mtype, Marker.ADD
            mk.pose.orientation.w = 1.0
            mk.scale.x = 0.02 * self.hand.length_unit
            mk.scale.y = 0.04 * self.hand.length_unit
            mk.scale.z = 0.04 * self.hand.length_unit
            mk.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
            return mk

        def pt(v: np.ndarray) -> Point:
            return Point(x=float(v[0]), y=float(v[1]), z=float(v[2]))

        x, rot = out.frame_pos, out.frame_rot
        for k, rgba in enumerate(((1.0, 0, 0, 1.0), (0, 1.0, 0, 1.0), (0, 0, 1.0, 1.0))):
            mk = marker("virtual_frame", k, Marker.ARROW, rgba)
            mk.points = [pt(x), pt(x + scale * rot[:, k])]
            arr.markers.append(mk)
        tips = self.ctl.model.tips
        internal = np.asarray(out.internal, dtype=float)
        fmax = max(float(np.max(np.abs(internal))), 1e-9)
        if nrm is None or self.config.mode == "ipc":
            mk = marker("springs", 0, Marker.LINE_LIST, (1.0, 0.6, 0.0, 1.0))
            mk.points = [pt(v) for i in range(len(tips)) for v in (x, tips[i])]
            arr.markers.append(mk)
        else:
            pts, nr = nrm[0], nrm[1]
            for i in range(len(pts)):
                mk = marker("normal_forces", i, Marker.ARROW, (1.0, 0.6, 0.0, 1.0))
                mk.points = [pt(pts[i]), pt(pts[i] - scale * internal[i] / fmax * nr[i])]
                arr.markers.append(mk)
        if nrm is not None:
            pts, nr = nrm[0], nrm[1]
            for i in range(len(pts)):
                mk = marker("contact_normals", i, Marker.ARROW, (0.2, 0.4, 1.0, 1.0))
                mk.points = [pt(pts[i]), pt(pts[i] + scale * nr[i])]
                arr.markers.append(mk)
                # friction cone (mu = 1 by default): a line list of 8 generators
                cone = marker("friction_cones", i, Marker.LINE_LIST, (0.5, 0.5, 0.5, 0.6))
                n_in = -nr[i]
                t1 = np.cross(n_in, [1.0, 0, 0] if abs(n_in[0]) < 0.9 else [0, 1.0, 0])
                t1 /= np.linalg.norm(t1)
                t2 = np.cross(n_in, t1)
                cone.points = []
                for a in np.linspace(0, 2 * np.pi, 8, endpoint=False):
                    g = n_in + np.cos(a) * t1 + np.sin(a) * t2
                    cone.points += [pt(pts[i]), pt(pts[i] - 0.5 * scale * g / np.linalg.norm(g))]
                arr.markers.append(cone)
        return arr


def _report_ticks(node: IpcControllerNode) -> None:
    if node.ticks:
        print(f"[ipc_controller] {node.ticks} ticks, mean compute+publish "
              f"{1e6 * node.tick_time / node.ticks:.0f} us", flush=True)


def main(args: list[str] | None = None) -> int:
    return run_node("ipc_controller", IpcControllerNode, args, on_exit=_report_ticks)


if __name__ == "__main__":
    sys.exit(main())
