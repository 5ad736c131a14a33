"""ROS 2 node ``disturbance``: external wrench profiles on ``/hand_sim/external_wrench``.

Runs on sim time: for every ``/clock`` tick t it publishes ``WrenchProfile(t)`` stamped t
(none, step, impulse, sine, staircase; see ipc_core.sim.disturbance). With ``kind: none`` it
publishes one zero wrench on the first tick only. ``scenario: <name>`` takes the profile of a
built-in scenario instead of the individual parameters. ``hand_sim`` with
``wrench_lockstep: true`` waits for the wrench stamped t_k before stepping, so a disturbed
lockstep run is deterministic too.
"""

from __future__ import annotations

import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from ipc_core.errors import IpcError
from ipc_core.io.health import Health
from ipc_core.io.input_checks import CheckResult, check_vector
from ipc_core.loop.scenario import scenario_by_name
from ipc_core.model.hand_description import hand_by_name
from ipc_core.sim.disturbance import WrenchProfile
from ipc_ros_common.node_runtime import publish_health, run_node

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                 reliability=ReliabilityPolicy.RELIABLE)
PROFILE_PARAMS = ("kind", "wrench", "start", "duration", "frequency", "force_step",
                  "torque_step", "step_time", "steps_per_axis", "rest_time")


MATCH_WAIT = 2.0  # [wall s] the longest the one zero wrench waits for its subscribers


class DisturbanceNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("disturbance", **kwargs)
        d = WrenchProfile()
        for name in PROFILE_PARAMS:
            value = getattr(d, name)
            if isinstance(value, tuple):
                value = [float(v) for v in value]
            self.declare_parameter(name, value, ParameterDescriptor(
                description=f"WrenchProfile.{name} (see ipc_core.sim.disturbance)"))
        self.declare_parameter("scenario", "", ParameterDescriptor(
            description="take the wrench profile of this built-in scenario", read_only=True))
        self.declare_parameter("hand", "thesis", ParameterDescriptor(
            description="hand (the scenario's length unit; the diagnostics' hardware_id)",
            read_only=True))
        self.declare_parameter("frame_id", "world", ParameterDescriptor(
            description="frame of the published wrench (world/palm or object)"))
        hand = hand_by_name(self.get_parameter("hand").value)
        self.hardware_id = hand.name  # /diagnostics names the hand
        scen = self.get_parameter("scenario").value
        if scen:
            self.profile = scenario_by_name(scen, hand.length_unit).wrench
        else:
            self.profile = self._build({})
        self.frame_id = self.get_parameter("frame_id").value
        self.add_on_set_parameters_callback(self._on_set)
        self.pub = self.create_publisher(WrenchStamped, "hand_sim/external_wrench", QOS)
        self.create_subscription(Clock, "/clock", self._on_clock, QOS)
        self.msg = WrenchStamped()
        self.sent_zero = False
        self.last_ns = -1
        self.health = Health("disturbance")
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(1.0, self._publish_health,
                          clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"disturbance ready: {self.profile}")

    def _reject(self, source: str, result: CheckResult) -> None:
        text = self.health.reject(source, result)
        if text is not None:
            self.get_logger().warning(text)

    def _publish_health(self) -> None:
        extra = {"last_stamp": self.last_ns, "kind": self.profile.kind}
        publish_health(self, self.pub_diag, self.health, self.hardware_id, extra)

    def _build(self, changes: dict[str, Any]) -> WrenchProfile:
        kw = {n: changes.get(n, self.get_parameter(n).value) for n in PROFILE_PARAMS}
        kw["wrench"] = tuple(kw["wrench"])
        return WrenchProfile(**kw)

    def _on_set(self, params: list[Any]) -> SetParametersResult:
        changes = {p.name: p.value for p in params if p.name in PROFILE_PARAMS}
        if changes:
            try:
                self.profile = self._build(changes)
            except (IpcError, TypeError) as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            self.sent_zero = False
        for p in params:
            if p.name == "frame_id":
                self.frame_id = p.value
        return SetParametersResult(successful=True)

    def _on_clock(self, msg: Clock) -> None:
        if msg.clock.nanosec >= 1_000_000_000 or msg.clock.sec < 0:
            self._reject("/clock", CheckResult.bad("clock", f"{msg.clock.sec}s "
                                                   f"{msg.clock.nanosec}ns",
                                                   "nanosec must be < 1e9, sec >= 0"))
            return
        ns = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec
        if ns == self.last_ns:
            self.pub.publish(self.msg)  # re-published state: answer again
            return
        self.last_ns = ns
        if self.profile.kind == "none":
            if self.sent_zero:
                return
            self.sent_zero = True
        w = self.profile(ns * 1e-9)
        chk = check_vector("wrench", w, 6, 1e300)
        if not chk.ok:  # never publish a non-finite wrench
            self._reject("profile", chk)
            return
        m = self.msg
        m.header.stamp = msg.clock
        m.header.frame_id = self.frame_id
        f, t = m.wrench.force, m.wrench.torque
        f.x, f.y, f.z, t.x, t.y, t.z = (float(v) for v in w)
        if self.profile.kind == "none" and self._unmatched():
            # the one zero wrench of a run: a subscriber that this writer has discovered
            # but not matched yet (a recorder on a loaded machine) would miss it for good
            self._defer_until = time.monotonic() + MATCH_WAIT
            self._retry = self.create_timer(0.01, self._publish_when_matched)
            return
        self.pub.publish(m)

    def _unmatched(self) -> bool:
        return self.pub.get_subscription_count() < self.count_subscribers(self.pub.topic_name)

    def _publish_when_matched(self) -> None:
        if self._unmatched() and time.monotonic() < self._defer_until:
            return
        self.destroy_timer(self._retry)
        self.pub.publish(self.msg)


def main(args: list[str] | None = None) -> int:
    return run_node("disturbance", DisturbanceNode, args)


if __name__ == "__main__":
    sys.exit(main())
