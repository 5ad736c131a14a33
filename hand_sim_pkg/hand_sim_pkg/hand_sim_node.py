"""ROS 2 node ``hand_sim``: the MuJoCo hand + object simulation (ROS plumbing of
:class:`ipc_core.loop.simulation_loop.SimulationLoop`, the policy the in-process runner runs).

Publishes ``/joint_states``, ``/clock``, ``/hand_sim/object_pose``, ``/hand_sim/contacts``;
takes ``/effort_controller/commands`` (Float64MultiArray, ros2_control
JointGroupEffortController contract) and ``/hand_sim/external_wrench``; services
``~/reset`` (std_srvs/Trigger) and ``~/set_pause`` (std_srvs/SetBool).

Lockstep protocol (``mode: lockstep``): the node publishes state k (clock, contacts, object
pose, joint states, all stamped with the same sim time t_k) and steps only when the command
for state k has arrived. A command is matched to its state by the tag
``layout.dim[0].label == "joints@<t_k in ns>"`` that ``ipc_controller`` writes; an untagged
command (a plain ros2_control client) is taken as the answer to the latest state. Until
the first command ever arrives, state 0 is re-published every ``handshake_period`` s.

Real time (``mode: realtime``): a state at every physics step, or ``state_rate`` states
per sim second, on an absolute wall schedule; the physics is stepped in between with the
latest command (zero-order hold). The state rate, late and skipped states, the publication
interval error and the answer latency are in the stats file and on ``/diagnostics``
(:mod:`ipc_core.loop.state_schedule`).

Command watchdog: when no (matching) command arrived for ``command_timeout`` seconds of wall
time (lockstep) or the last command is older than ``command_timeout`` wall or
``command_max_age`` sim seconds (real time), the hand is
NOT left limp: the loop holds the joints where they were when the watchdog tripped with the
core's hold law (``safety.hold_torque``: MuJoCo's bias forces, the last command's grasp
forces as a feed-forward (``watchdog_hold_command``) and a PD term ``watchdog_kp``,
``watchdog_kd``, clipped to the torque limit); the node logs an error naming the timeout,
counts the trips, and in lockstep keeps stepping one step per timeout. A fresh command
resumes normal operation (logged). A diverged state is restored from the loop's last
checkpoint (``checkpoint_every``).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import replace
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger

from hand_sim_pkg.inputs import CommandDecoder, WrenchDecoder
from hand_sim_pkg.parameters import configs, declare, refused, settings
from hand_sim_pkg.run_record import RunRecord
from hand_sim_pkg.state_out import STATE_QOS, StatePublisher
from hand_sim_pkg.visualization import SimulationView
from ipc_core.io.health import Health
from ipc_core.io.input_checks import CheckResult
from ipc_core.loop.simulation_loop import (
    HOLD,
    REPUBLISH,
    SimulationLoop,
    answer_matches,
    stamp_ns_of,
)
from ipc_core.loop.state_schedule import StateSchedule, StateScheduleConfig
from ipc_core.sim.simulation import HandSimulation
from ipc_ros_common.cycle_trace import COMMAND_IN, STATE_OUT, CycleTrace
from ipc_ros_common.node_runtime import publish_health, run_node, spin
from ipc_ros_common.qos import OVERRIDES, newest_input


class HandSimNode(Node):
    """The simulator node; see the module docstring for the protocol."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("hand_sim", **kwargs)
        declare(self)
        g = self.get_parameter
        self.rt_priority = int(g("rt_priority").value)
        hand, obj, loop_config = configs(self)
        self.hand = hand
        self.sim = HandSimulation(hand, obj)
        st = settings(self, hand)
        self.mode, self.lockstep = st.mode, st.mode == "lockstep"
        self.speed, self.timeout = st.speed, st.timeout  # changeable at run time
        self.handshake, self.wrench_lockstep = st.handshake, st.wrench_lockstep
        self.max_steps, self.paused = st.max_steps, st.paused
        self.handshake_republished = 0  # lockstep states re-published before any command
        self.sim.set_object_gravity(bool(g("object_gravity").value))
        self.health = Health("hand_sim")
        self.loop = SimulationLoop(self.sim, loop_config, self.health, self._notify)
        self.add_on_set_parameters_callback(self._on_set)

        self.record = RunRecord(hand.timestep, g("trajectory_file").value,
                                g("stats_file").value, list(hand.joint_names))
        # pose and contacts: built and published while somebody subscribes; the joint state
        # and the clock always (hand_sim_pkg.state_out)
        self.out = StatePublisher(self, self.sim, st.clock_every, self.lockstep)
        # raw: the command is decoded by ipc_ros_common.cdr (the lockstep critical path)
        # the newest command only (a torque that waited behind a newer one is stale)
        self.create_subscription(Float64MultiArray, "effort_controller/commands",
                                 self._on_command_raw, newest_input(True), raw=True,
                                 qos_overriding_options=OVERRIDES)
        self.create_subscription(WrenchStamped, "hand_sim/external_wrench", self._on_wrench,
                                 STATE_QOS, qos_overriding_options=OVERRIDES)
        self.create_service(Trigger, "~/reset", self._srv_reset)
        self.create_service(SetBool, "~/set_pause", self._srv_pause)
        self.trace = CycleTrace("hand_sim")  # IPC_TRACE_DIR: the cycle budget of bench.py

        self.wrench_stamp_ns = -1
        self.pending_tau: np.ndarray | None = None
        self.state_ns = 0
        self.t_published = time.monotonic()
        self.t_last_cmd = -math.inf
        self.bad_msgs = 0
        self.dec_cmd = CommandDecoder(hand.n_joints, st.bounds)
        self.dec_wrench = WrenchDecoder(st.bounds, st.wrench_max_age)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(st.diagnostics_period, self._publish_health,
                          clock=RosClock(clock_type=ClockType.STEADY_TIME))
        # for RViz: robot_description and the scene markers (hand_sim_pkg.visualization);
        # not in `published`, which counts the per-state topics
        self.view = SimulationView(self, self.sim, hand)
        self.finished = False
        self.done = Future()
        # real time: states on an absolute schedule, the physics stepped in between; the
        # late steps and the answers to the states are counted there too
        self.schedule = StateSchedule(StateScheduleConfig(
            hand.timestep, st.state_rate, self.speed))
        self.t_state_out = -math.inf  # when the latest /joint_states went out
        self.rt_timer: Any = None
        if self.lockstep:
            self.create_timer(0.02, self._lockstep_watch)
        else:
            self._arm_realtime_timer()
        self.create_timer(2.0, self._report)
        if not self.paused:
            self._start()
        self.get_logger().info(
            f"hand_sim ready: hand={hand.name} object={obj.shape} dt={hand.timestep:.6g}s "
            f"mode={self.mode} speed={self.speed} paused={self.paused}")

    @property
    def steps(self) -> int:
        return self.loop.steps

    # -- parameters and services ---------------------------------------------------------
    def _on_set(self, params: list[Any]) -> SetParametersResult:
        reason = refused(params)
        if reason is not None:
            return SetParametersResult(successful=False, reason=reason)
        for prm in params:
            if prm.name == "object_gravity":
                self.sim.set_object_gravity(bool(prm.value))
                self.get_logger().info(f"object gravity {'on' if prm.value else 'off'}")
            elif prm.name == "speed_factor":
                self.speed = float(prm.value)
                self.schedule.set_config(replace(self.schedule.config, speed=self.speed),
                                         time.monotonic(), self.sim.time)
                if not self.lockstep:
                    self._arm_realtime_timer()
            elif prm.name == "command_timeout":
                self.timeout = float(prm.value)
            elif prm.name in ("watchdog_kp", "watchdog_kd", "command_max_age"):
                self.loop.set_config(replace(self.loop.config,
                                             **{prm.name: float(prm.value)}))
        return SetParametersResult(successful=True)

    def _srv_reset(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        self.loop.reset()  # the initial grasp, gravity and wrench, no hold, no command yet
        self.dec_wrench.stamps.reset()
        self.health.event("reset_service")
        self.pending_tau = None
        self.record.traj.clear()
        self._publish_state()
        self.schedule.restart(time.monotonic(), self.sim.time)
        resp.success, resp.message = True, "simulation reset to the initial grasp"
        return resp

    def _srv_pause(self, req: SetBool.Request, resp: SetBool.Response) -> SetBool.Response:
        was = self.paused
        self.paused = bool(req.data)
        if was and not self.paused:
            self._start()
        resp.success, resp.message = True, "paused" if self.paused else "running"
        return resp

    def _start(self) -> None:
        self.schedule.restart(time.monotonic(), self.sim.time)
        if self.lockstep:
            self._publish_state()

    # -- messages in -----------------------------------------------------------------------
    def _notify(self, level: str, _key: str, text: str) -> None:
        # one logging call site per severity (rclpy refuses a site that changes it)
        if level == "error":
            self.get_logger().error(text)
        elif level == "warning":
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def _reject(self, source: str, result: CheckResult) -> None:
        """Count a rejected message; throttled warning naming the field and the value."""
        self.bad_msgs += 1
        text = self.health.reject(source, result)
        if text is not None:
            self.get_logger().warning(text + "; keeping the last good input")

    def _publish_health(self) -> None:
        extra = {
            "watchdog_trips": self.loop.watchdog_trips, "steps": self.steps,
            "sim_time": f"{self.sim.time:.6f}", "late_steps": self.schedule.late_steps}
        if not self.lockstep:
            extra.update(self.schedule.diagnostics(self.record.elapsed()))
        publish_health(self, self.pub_diag, self.health, self.hand.name, extra)

    def _on_wrench(self, msg: WrenchStamped) -> None:
        got = self.dec_wrench.decode(msg, self.state_ns, self.sim.object_quat)
        if isinstance(got, CheckResult):
            self._reject("/hand_sim/external_wrench", got)
            return
        self.loop.set_external_wrench(got[0])
        self.wrench_stamp_ns = got[1]
        if self.wrench_lockstep and self.pending_tau is not None:
            self._try_step()

    def _on_command_raw(self, raw: bytes) -> None:
        self.trace.mark(COMMAND_IN)
        got = self.dec_cmd.decode(raw)
        if isinstance(got, CheckResult):
            self._reject("/effort_controller/commands", got)
            return
        data, ns = got
        if ns is not None:  # tagged: the answer to the state stamped ns
            if not answer_matches(ns, self.state_ns, self.lockstep):
                self.health.event("stale_command")
                return
            self.schedule.answer(ns, self.state_ns, time.monotonic())
        self.t_last_cmd = time.monotonic()
        self.record.command(self.steps, not self.loop.ever_commanded)
        self.loop.command(data)
        if self.lockstep and not self.paused and not self.finished:
            self.pending_tau = self.loop.last_tau
            self._try_step()

    # -- stepping ---------------------------------------------------------------------------
    def _try_step(self) -> None:
        if self.wrench_lockstep and self.wrench_stamp_ns != self.state_ns:
            return
        tau, self.pending_tau = self.pending_tau, None
        self._advance(tau)
        if not self.finished:
            self._publish_state()

    def _advance(self, tau: np.ndarray | None, why: str = "") -> None:
        """One step with ``tau``, or the watchdog hold (None; ``why`` trips it)."""
        self.loop.step(tau, why)
        if self.max_steps >= 0 and self.steps >= self.max_steps:
            self._finish()

    def _lockstep_watch(self) -> None:
        if self.paused or self.finished:
            return
        waited = time.monotonic() - self.t_published
        act = self.loop.command_wait(waited, self.handshake, self.timeout)
        if act == REPUBLISH:
            self._publish_state()  # handshake: somebody may have subscribed late
            self.handshake_republished += 1
        elif act == HOLD:
            self.pending_tau = None
            self._advance(None, f"no command for state t={self.state_ns * 1e-9:.6f}s within "
                                f"{self.timeout}s")
            if not self.finished:
                self._publish_state()

    def _arm_realtime_timer(self) -> None:
        """The pacing timer, one wake-up per state period (rcl timers keep an absolute
        schedule: a late callback does not delay the next)."""
        if self.rt_timer is not None:
            self.destroy_timer(self.rt_timer)
        self.rt_timer = self.create_timer(self.schedule.config.wall_period,
                                          self._realtime_tick)

    def _realtime_tick(self) -> None:
        if self.paused or self.finished:
            return
        now = time.monotonic()
        sched = self.schedule
        if not self.loop.ever_commanded:
            # no physics before the first command: the grasp would run unsqueezed (and an
            # object under gravity slide out) while the controller starts up; the state is
            # re-published every handshake_period, as in lockstep
            if self.loop.command_wait(now - self.t_published, self.handshake,
                                       self.timeout) == REPUBLISH:
                self._publish_state()
            sched.restart(now, self.sim.time)
            return
        target = sched.next_state(now)
        if target is None:
            return
        fresh = self.loop.command_fresh(now - self.t_last_cmd, self.timeout, self.speed)
        n = self.loop.advance_to(target, fresh, sched, now, self.max_steps, "" if fresh else
                                 f"last command older than {self.timeout}s wall or "
                                 f"{self.loop.config.command_max_age:.3g}s sim")
        if 0 <= self.max_steps <= self.steps:
            self._finish()
        elif n:
            self._publish_state()
            sched.state_out(self.state_ns, self.t_state_out)

    # -- messages out ------------------------------------------------------------------------
    def _publish_state(self) -> None:
        sim = self.sim
        ns = self.state_ns = stamp_ns_of(sim.time)
        self.out.joint_state(ns)  # first: the controller's critical-path input
        self.t_state_out = time.monotonic()
        self.trace.mark(STATE_OUT)
        self.out.rest(ns, self.steps, self.finished)
        self.record.state(sim)
        if not self.finished:
            # the control-independent half of the next step, while the controller computes
            # (bit-identical to a plain mj_step; after the contacts above were read)
            sim.prepare_step()
        self.t_published = time.monotonic()

    def _report(self) -> None:
        st = self.stats(with_cpu=False)
        self.get_logger().info(
            f"t={st['sim_time']:.3f}s steps={st['steps']} rtf={st['rtf']:.3f} "
            f"rate={st['rate_hz']:.0f}Hz late={st['late_steps']} "
            f"watchdog_trips={st['watchdog_trips']}", throttle_duration_sec=5.0)

    def stats(self, with_cpu: bool = True) -> dict[str, Any]:
        """Run statistics; ``cpu_s`` reads /proc (~20 files): not for the periodic log."""
        fig = self.record.figures(self.steps, with_cpu)
        return {"sim_time": self.sim.time, "steps": self.steps, **fig,
                "late_steps": self.schedule.late_steps,
                "watchdog_trips": self.loop.watchdog_trips,
                "mode": self.mode, "speed_factor": self.speed, "timestep": self.hand.timestep,
                "published": dict(self.out.published), "rejected_messages": self.bad_msgs,
                "divergences": self.health.events.get("divergence", 0),
                "handshake_republished": self.handshake_republished,
                **({"realtime": self.schedule.figures(fig["wall_time"])}
                   if not self.lockstep and with_cpu else {})}

    def _finish(self) -> None:
        self.finished = True
        self.done.set_result(True)
        # publish the final state too, so recorders see every state the sim reached
        self._publish_state()
        self.write_outputs()

    def write_outputs(self) -> None:
        self.record.write(self.stats())
        st = self.stats()
        print(f"[hand_sim] finished: sim_time={st['sim_time']:.4f}s steps={st['steps']} "
              f"rtf={st['rtf']:.3f} rate={st['rate_hz']:.1f}Hz late={st['late_steps']}",
              flush=True)


def _run(node: HandSimNode, executor: Any) -> None:
    spin(executor, node.done)
    # let the last publications go out before the participant disappears
    if rclpy.ok():
        linger = Future()
        node.create_timer(0.3, lambda: linger.set_result(True))
        spin(executor, linger)


def _interrupted(node: HandSimNode) -> None:
    if not node.finished:
        node.write_outputs()


def main(args: list[str] | None = None) -> int:
    return run_node("hand_sim", HandSimNode, args, run=_run,
                    on_interrupt=_interrupted)


if __name__ == "__main__":
    sys.exit(main())
