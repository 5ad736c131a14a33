"""ROS 2 node ``ipc_controller``: IPC / IPC-IF / gravity compensation (ROS plumbing of
:class:`ipc_core.loop.controller_loop.ControllerLoop`, the policy the in-process runner runs).

Inputs: ``/joint_states`` (q, qd in hand order; reordered by name if needed),
``/surface_normals`` (one point per finger), ``/ipc_controller/desired_pose``.
Outputs: ``/effort_controller/commands`` (Float64MultiArray in the order of the ``joints``
parameter; ``layout.dim[0].label = "joints@<stamp ns>"`` tags the state it answers) and the
diagnostics ``~/virtual_frame``, ``~/object_wrench``, ``~/internal_forces``, ``~/markers``.

Each joint state k (stamp t_k) is decoded and checked, then ``loop.step`` answers it.
``sensor_pairing: latest`` (the default: real time, a real hand) pairs it with the latest
normals not newer than t_k within ``sensor_max_age``, never waiting. ``exact`` (lockstep)
pairs it with the normals of the previous state t_{k-1} (its own at the first state: the
normals extractor runs one step behind, in parallel with the controller, off the critical
path) and waits up to ``normals_timeout`` wall seconds only if that cloud has not arrived
yet (never without a ``/surface_normals`` publisher). The node publishes the command, then
the diagnostics. A ``desired_pose`` message overrides the scenario's pose steps.

Safe stop: when no joint state came for ``state_timeout`` wall seconds after one was
answered, and at SIGINT / SIGTERM before the node exits, it publishes ``safe_command``
(tagged with the last answered state) and reports the ``state_timeout`` or ``shutdown``
fallback (ERROR) on ``/diagnostics``. QoS: :mod:`ipc_ros_common.qos`.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import replace
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import JointState, PointCloud2
from std_msgs.msg import Float64MultiArray

from ipc_controller_pkg.inputs import JointStateDecoder, NormalsDecoder
from ipc_controller_pkg.parameters import GAINS, RANGES, declare, parse_update
from ipc_controller_pkg.tick_outputs import QOS, TickDiagnostics
from ipc_core.control.safety import warm_up as safety_warm_up
from ipc_core.errors import IpcError
from ipc_core.io.health import Health
from ipc_core.io.input_checks import (
    CheckResult,
    InputBounds,
    check_joint_state,
    check_pose,
    check_stamp_age,
)
from ipc_core.loop.controller_loop import ControllerLoop
from ipc_core.model.hand_description import hand_by_name
from ipc_core.model.rotations import quat_to_mat
from ipc_ros_common.cdr import encode_float64_array
from ipc_ros_common.cycle_trace import COMMAND_OUT, STATE_IN, CycleTrace
from ipc_ros_common.node_runtime import (
    publish_health,
    rt_priority_descriptor,
    run_node,
)
from ipc_ros_common.qos import OVERRIDES, control_publisher, newest_input, sensor_input

__all__ = ["IpcControllerNode", "GAINS", "RANGES", "main"]

TAG_PREFIX = "joints@"


def _ns(stamp: Any) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class IpcControllerNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("ipc_controller", **kwargs)
        config, loop_config = declare(self)
        self.declare_parameter("rt_priority", 0, rt_priority_descriptor())
        gp = self.get_parameter
        self.rt_priority = int(gp("rt_priority").value)
        hand = self.hand = hand_by_name(gp("hand").value)
        self.joints = list(gp("joints").value)
        if sorted(self.joints) != sorted(hand.joint_names):
            raise IpcError(f"ipc_controller.joints = {self.joints}: must be a permutation of "
                           f"{list(hand.joint_names)}")
        self.cmd_perm = np.array([hand.joint_names.index(j) for j in self.joints])
        self.health = Health("ipc_controller")
        self.loop = ControllerLoop(hand, config, loop_config, health=self.health,
                                   notify=self._notify)
        # load (or compile, the first time on a machine) the compiled tick before any state
        t_warm = time.perf_counter()
        safety_warm_up()
        self.bounds = InputBounds(position=float(gp("max_position_abs").value),
                                  velocity=float(gp("max_velocity_abs").value))
        self.dec_normals = NormalsDecoder(hand.n_fingers, self.bounds)  # loads its kernel
        ctl = self.loop.controller
        self.get_logger().info(f"controller tick path {ctl.tick_path}, warm-up "
                               f"{ctl.warm_up() + time.perf_counter() - t_warm:.2f} s")
        self.add_on_set_parameters_callback(self._on_set)
        self.max_state_age = float(gp("max_state_age").value)
        self._use_sim_time = bool(gp("use_sim_time").value)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(float(gp("diagnostics_period").value), self._publish_health,
                          clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.pub_cmd = self.create_publisher(Float64MultiArray, "effort_controller/commands",
                                             control_publisher(),
                                             qos_overriding_options=OVERRIDES)
        # the per-tick diagnostics, built and published only while somebody subscribes
        self.diag = TickDiagnostics(self, self.loop, max(1, int(gp("diagnostics_every").value)),
                                    int(gp("markers_every").value))
        # raw: state and normals are decoded by ipc_ros_common.cdr (the lockstep critical
        # path); anything but the expected layout goes through rclpy and the general path
        self.joint_names = tuple(hand.joint_names)
        self.dec_js = JointStateDecoder(self.joint_names)
        # exact pairing must see every sample (RELIABLE); latest takes them as they come,
        # from best-effort publishers too
        exact = self.loop.waits_for_normals
        self.create_subscription(JointState, "joint_states", self._on_joints_raw,
                                 newest_input(exact), raw=True,
                                 qos_overriding_options=OVERRIDES)
        self.create_subscription(PointCloud2, "surface_normals", self._on_normals_raw,
                                 sensor_input(exact), raw=True,
                                 qos_overriding_options=OVERRIDES)
        self.create_subscription(PoseStamped, "~/desired_pose", self._on_desired, QOS)
        if loop_config.object_feedback:  # a pose tracker's; hand_sim's in simulation
            self.create_subscription(PoseStamped, "hand_sim/object_pose", self._on_object_pose,
                                     sensor_input(exact), qos_overriding_options=OVERRIDES)
        # wall-clock timer: in lockstep the sim clock does not advance while we wait
        self.wait_timer = self.create_timer(loop_config.normals_timeout or 1e-3,
                                            self._on_wait_timeout,
                                            clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.wait_timer.cancel()
        self._waiting = False  # wait_timer armed (cancel() costs a lock and a C call)
        # the command goes out pre-serialized (ipc_ros_common.cdr)
        self.cmd = encode_float64_array(np.zeros(hand.n_joints), "joints")
        self.trace = CycleTrace("ipc_controller")  # IPC_TRACE_DIR: bench.py cycle budget
        self.pending: tuple[int, np.ndarray, np.ndarray] | None = None
        self.need_ns = -1  # stamp of the normals the pending state waits for
        self._now_read_at = -math.inf
        self._now_ns = 0
        self.tick_time = 0.0
        self.safe_commands = 0
        if loop_config.safe_command != "none":
            self.create_timer(min(0.05, 0.5 * loop_config.state_timeout),
                              self._check_state_age,
                              clock=RosClock(clock_type=ClockType.STEADY_TIME))
        sc = loop_config.scenario
        self.get_logger().info(f"ipc_controller ready: mode={config.mode} "
                               f"scenario={sc.name} steps={len(sc.pose_steps)}")

    @property
    def ticks(self) -> int:
        return self.loop.ticks

    # -- logging, health ------------------------------------------------------------------------
    def _notify(self, level: str, key: str, text: str) -> None:
        msg = self.health.warn_due(key, text)
        if msg is None:
            return
        # one logging call site per severity (rclpy refuses a site that changes it)
        if level == "info":
            self.get_logger().info(msg)
        elif level == "error":
            self.get_logger().error(msg)
        else:
            self.get_logger().warning(msg)

    def _reject(self, source: str, result: CheckResult) -> None:
        """Count a rejected message; throttled warning naming the field and the value."""
        text = self.health.reject(source, result)
        if text is not None:
            self.get_logger().warning(text + "; keeping the last good state")

    def _sim_now_ns(self) -> int:
        """Sim time now with use_sim_time, else 0 (no stale-stamp checks on wall time).

        Read from the node's clock at most every 50 ms of wall time (``Clock.now()`` is a
        stack of Python calls): the stale-state bound it serves is ``max_state_age``
        (0.5 s), and a reading up to 50 ms old only makes that check that much more
        lenient."""
        if not self._use_sim_time:
            return 0
        wall = time.monotonic()
        if wall - self._now_read_at > 0.05:
            self._now_read_at = wall
            self._now_ns = self.get_clock().now().nanoseconds
        return self._now_ns

    def _publish_health(self) -> None:
        lp, lc = self.loop, self.loop.loop_config
        extra = {
            "ticks": lp.ticks, "mode": lp.config.mode,
            "torque_peak": f"{lp.torque_peak:.6g}", "torque_limit": lp.config.torque_limit,
            "tip_force_max": f"{lp.last_tip_force:.6g}",
            "tip_force_limit": lc.tip_force_limit,
            "frame_conditioning": f"{lp.last_conditioning:.6g}"}
        publish_health(self, self.pub_diag, self.health, self.hand.name, extra)

    # -- parameters ---------------------------------------------------------------------------
    def _on_set(self, params: list[Any]) -> SetParametersResult:
        upd = parse_update(params)
        if isinstance(upd, str):
            return SetParametersResult(successful=False, reason=upd)
        if upd.gains:
            try:
                self.loop.set_config(self.loop.config.with_changes(**upd.gains))
            except IpcError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            self.get_logger().info(f"gains changed: {sorted(upd.gains)}")
        lc = self.loop.loop_config
        if upd.tip_force_limit is not None:
            lc = replace(lc, tip_force_limit=upd.tip_force_limit)
        if upd.normals_timeout is not None:
            lc = replace(lc, normals_timeout=upd.normals_timeout)
        if lc is not self.loop.loop_config:
            self.loop.set_loop_config(lc)
        if upd.diagnostics_every is not None:
            self.diag.diag_every = upd.diagnostics_every
        if upd.markers_every is not None:
            self.diag.markers_every = upd.markers_every
        return SetParametersResult(successful=True)

    # -- inputs ------------------------------------------------------------------------------
    def _pose_in(self, msg: PoseStamped) -> tuple[int, np.ndarray, np.ndarray, CheckResult]:
        """(stamp ns, position, quaternion w-first, check) of a pose message: finite, unit
        quaternion, a palm frame_id, not older than max_state_age (both pose inputs)."""
        p, o = msg.pose.position, msg.pose.orientation
        pos = np.array([p.x, p.y, p.z])
        quat = np.array([o.w, o.x, o.y, o.z])
        ns = _ns(msg.header.stamp)
        res = check_pose(pos, quat, self.bounds)
        if res.ok and msg.header.frame_id not in ("", "world", "palm"):
            res = CheckResult.bad("header.frame_id", msg.header.frame_id,
                                  "must be world, palm or empty")
        if res.ok:
            res = check_stamp_age("header.stamp", ns, self._sim_now_ns(), self.max_state_age)
        return ns, pos, quat, res

    def _on_desired(self, msg: PoseStamped) -> None:
        _, pos, quat, res = self._pose_in(msg)
        if res.ok:
            res = self.loop.check_desired(pos)
        if not res.ok:
            self._reject("desired_pose", res)
            return
        self.loop.set_desired(pos, quat)

    def _on_object_pose(self, msg: PoseStamped) -> None:
        ns, pos, quat, res = self._pose_in(msg)
        if not res.ok:
            self._reject("/hand_sim/object_pose", res)
            return
        self.loop.offer_object_pose(ns, pos, quat_to_mat(quat))
        if self.pending is not None and self.need_ns == ns and self.loop.has_inputs(ns):
            self._compute()

    def _on_normals_raw(self, raw: bytes) -> None:
        got = self.dec_normals.decode(raw)
        if isinstance(got, CheckResult):
            self._reject("/surface_normals", got)
            return
        ns, normals = got
        self.loop.offer_normals(ns, normals)
        if self.pending is not None and self.need_ns == ns and self.loop.has_inputs(ns):
            self._compute()

    def _on_joints_raw(self, raw: bytes) -> None:
        self.trace.mark(STATE_IN)
        got = self.dec_js.decode(raw)
        if isinstance(got, CheckResult):
            self._reject("/joint_states", got)
            return
        ns, (names, q, qd) = got
        self._joints_in(ns, names, q, qd)

    def _joints_in(self, ns: int, names: Any, q: np.ndarray, qd: np.ndarray) -> None:
        res, q, qd = check_joint_state(names, q, qd, self.joint_names, self.bounds)
        answered = self.loop.last_answered
        if res.ok and ns > answered:  # backwards = simulator reset, handled by the loop
            res = check_stamp_age("header.stamp", ns, self._sim_now_ns(), self.max_state_age)
        if not res.ok or self.hand.n_joints != q.size:
            self._reject("/joint_states", res)
            return
        if ns == answered:
            self.pub_cmd.publish(self.cmd)  # re-published state: same answer
            return
        self.need_ns, was_reset = self.loop.expect(ns, time.monotonic())
        if was_reset:
            self.get_logger().info("joint state time went backwards: simulator reset, "
                                   "restarting from the initial frame")
        self.pending = (ns, q.copy(), qd.copy())
        if self.loop.wait_for_normals(time.monotonic(), self._input_publishers):
            self._waiting = True
            self.wait_timer.reset()
        else:
            self._compute()

    def _input_publishers(self) -> int:
        """Publishers of the inputs a state waits for (a wait is pointless while one has
        none): the normals, and the object pose with object_feedback."""
        n = self.count_publishers("surface_normals")
        if self.loop.feedback is not None:
            n = min(n, self.count_publishers("hand_sim/object_pose"))
        return n

    def _on_wait_timeout(self) -> None:
        self.wait_timer.cancel()
        self._waiting = False
        if self.pending is None:
            return
        if not self.loop.wait_expired(time.monotonic(), self._input_publishers):
            self._waiting = True  # the first state: hand_sim holds
            self.wait_timer.reset()
            return
        missing = " or ".join(self.loop.missing_inputs(self.need_ns)) or "/surface_normals"
        self.get_logger().warning(
            f"no {missing} for t={self.need_ns * 1e-9:.6f}s within "
            f"{self.loop.loop_config.normals_timeout}s; ticking with the latest earlier ones",
            throttle_duration_sec=2.0)
        self._compute()

    # -- safe stop ---------------------------------------------------------------------------
    def _check_state_age(self) -> None:
        """The state watchdog (steady timer): the safe command while the states have stopped
        (re-published every check, against a lost message; a driver holds it anyway)."""
        if self.loop.safe_stop_due(time.monotonic()):
            self._publish_safe()

    def _publish_safe(self, tau: np.ndarray | None = None) -> bool:
        """Publish the loop's safe command (or ``tau``), tagged with the last answered state
        (a lockstep simulator then drops it as the stale answer it is); False if none."""
        tau = self.loop.safe_command() if tau is None else tau
        if tau is None:
            return False
        self.pub_cmd.publish(encode_float64_array(
            tau[self.cmd_perm], f"{TAG_PREFIX}{self.loop.last_answered}"))
        self.safe_commands += 1
        return True

    def safe_stop(self, why: str) -> None:
        """At SIGINT/SIGTERM: the safe command and the ``shutdown`` fallback on /diagnostics,
        both waited for (acknowledged by the subscribers, 0.5 s at most each)."""
        tau = self.loop.shutdown(why)
        if tau is None:
            return
        self._publish_safe(tau)
        self._publish_health()
        for pub in (self.pub_cmd, self.pub_diag):
            pub.wait_for_all_acked(Duration(seconds=0.5))

    # -- the tick ----------------------------------------------------------------------------
    def _compute(self) -> None:
        if self._waiting:
            self.wait_timer.cancel()
            self._waiting = False
        assert self.pending is not None
        t0 = time.perf_counter()
        ns, q, qd = self.pending
        self.pending = None
        res = self.loop.step(ns, q, qd)
        self.cmd = encode_float64_array(res.tau[self.cmd_perm], f"{TAG_PREFIX}{ns}")
        self.pub_cmd.publish(self.cmd)
        self.trace.mark(COMMAND_OUT)
        self.tick_time += time.perf_counter() - t0
        self.diag.publish(ns, res)
        self.loop.after_tick(res)


def _report_ticks(node: IpcControllerNode) -> None:
    if node.ticks:
        fallbacks = {k: f.activations for k, f in node.health.fallbacks.items()
                     if f.activations}
        print(f"[ipc_controller] {node.ticks} ticks, mean compute+publish "
              f"{1e6 * node.tick_time / node.ticks:.0f} us, fallback activations {fallbacks}, "
              f"events {dict(node.health.events)}, safe commands {node.safe_commands}",
              flush=True)


def main(args: list[str] | None = None) -> int:
    return run_node("ipc_controller", IpcControllerNode, args, on_exit=_report_ticks,
                    on_signal=lambda node, sig: node.safe_stop(sig))


if __name__ == "__main__":
    sys.exit(main())
