"""What the graph tests share: node processes started and ended by their own PID, and the
test's own rclpy node (:class:`Probe`, in a context of its own) that a test subclasses with
its subscriptions (:class:`RecordingProbe`: the reliability and diagnostics tests')."""

from __future__ import annotations

import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np


def node_cmds(**kw: Any) -> dict[str, list[str]]:
    """The launcher's command line of every node for ``GraphOptions(**kw)``."""
    from ipc_bringup.graph import GraphOptions, node_commands

    return node_commands(GraphOptions(**kw))


def start(cmd: list[str], env: dict[str, str], log: Path) -> subprocess.Popen[bytes]:
    """Start ``cmd`` with ``env``, its output appended to ``log``."""
    fh = open(log, "ab")  # noqa: SIM115 - closed with the process
    # cwd: MuJoCo writes MUJOCO_LOG.TXT into the working directory on a warning
    return subprocess.Popen(cmd, env=env, stdout=fh, stderr=subprocess.STDOUT, cwd=log.parent)


def stop(proc: subprocess.Popen[bytes], sig: int = signal.SIGINT, timeout: float = 15.0
         ) -> int:
    """Send ``sig`` to the process (by its PID), kill it after ``timeout`` s; its exit code."""
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return int(proc.returncode)


class Probe:
    """The test's node, spun by hand (bounded in wall time); subclasses subscribe.

    Args:
        name: the node's name.
        spin_period: the executor's wait per spin of :meth:`spin_until` [s].
    """

    def __init__(self, name: str = "graph_probe", spin_period: float = 0.02) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node(name, context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.spin_period = spin_period

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.01)

    def spin_until(self, cond: Callable[[], bool], timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=self.spin_period)
            if cond():
                return True
        return False

    def close(self) -> None:
        import rclpy

        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


class RecordingProbe(Probe):
    """The reliability tests' node: recorders of the controller's (tagged) commands, the
    states, the object poses, the virtual frames and the latest /diagnostics by name."""

    def __init__(self, name: str = "reliability_probe",
                 topics: tuple[str, ...] = ("commands", "states", "poses", "frames"),
                 depth: int = 2000) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        super().__init__(name)
        self.topics = topics
        # depth: 2000 records every message of a slowed-down run; a small depth keeps
        # only the newest, so the probe's view of a run at speed 1.0 does not lag
        self.qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                              reliability=ReliabilityPolicy.RELIABLE)
        self.diag: dict[str, dict[str, str]] = {}
        self.commands: list[tuple[float, np.ndarray]] = []  # the controller's (tagged)
        self.foreign_commands = 0
        self.states: list[tuple[int, np.ndarray, np.ndarray]] = []
        self.poses: list[tuple[int, np.ndarray]] = []
        self.frames: list[tuple[int, np.ndarray]] = []
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 100)
        # only the topics a test reads: each is a 1 kHz stream at speed 1.0, and this one
        # Python executor falls behind on all four (its view of the graph then lags by
        # seconds)
        if "commands" in topics:
            self.node.create_subscription(Float64MultiArray, "/effort_controller/commands",
                                          self._on_cmd, self.qos)
        if "states" in topics:
            self.node.create_subscription(JointState, "/joint_states", self._on_js, self.qos)
        if "poses" in topics:
            self.node.create_subscription(PoseStamped, "/hand_sim/object_pose",
                                          lambda m: self.poses.append(self._pose(m)), self.qos)
        if "frames" in topics:
            self.node.create_subscription(PoseStamped, "/ipc_controller/virtual_frame",
                                          lambda m: self.frames.append(self._pose(m)), self.qos)

    @staticmethod
    def _pose(m: Any) -> tuple[int, np.ndarray]:
        p, o = m.pose.position, m.pose.orientation
        ns = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        return ns, np.array([p.x, p.y, p.z, o.w, o.x, o.y, o.z])

    def _on_diag(self, msg: Any) -> None:
        for st in msg.status:
            self.diag[st.name] = {kv.key: kv.value for kv in st.values} | {
                "_level": str(st.level[0] if isinstance(st.level, bytes) else st.level),
                "_message": st.message}

    def _on_cmd(self, msg: Any) -> None:
        label = msg.layout.dim[0].label if msg.layout.dim else ""
        if label.startswith("joints@") and label[7:].isdigit():
            self.commands.append((time.monotonic(), np.array(msg.data, dtype=float)))
        else:
            self.foreign_commands += 1  # e.g. the fuzz's own malformed commands

    def _on_js(self, msg: Any) -> None:
        if msg.header.frame_id == "fuzz":
            return  # our own malformed messages
        ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self.states.append((ns, np.array(msg.position, dtype=float),
                            np.array(msg.velocity, dtype=float)))

    def counter(self, node: str, key: str) -> int:
        return int(self.diag.get(node, {}).get(key, "0"))


class LoneHandSim:
    """hand_sim alone, in lockstep, unpaused, stepped by a probe's zero commands; the
    external-wrench bound raised so that :meth:`diverge` can overflow MuJoCo, with a
    checkpoint every 50 steps to restore from (the diagnostics and reliability tests').

    Starts the process; a test then calls :meth:`wait_ready` and, at the end (``finally``),
    :meth:`stop`.

    Args:
        pr: the probe whose recorded states the steps wait for.
        env: the environment of the process.
        log: its log file.
        params: further ``key:=value`` parameters of hand_sim.
    """

    def __init__(self, pr: RecordingProbe, env: dict[str, str], log: Path, *params: str
                 ) -> None:
        from geometry_msgs.msg import WrenchStamped
        from std_msgs.msg import Float64MultiArray

        self.pr = pr
        self.pub = pr.node.create_publisher(Float64MultiArray, "/effort_controller/commands",
                                            pr.qos)
        self.wpub = pr.node.create_publisher(WrenchStamped, "/hand_sim/external_wrench", pr.qos)
        self.zero = Float64MultiArray(data=[0.0] * 16)  # untagged: answers the latest state
        cmd = node_cmds(scenario="hold", duration=1e6, nodes=("hand_sim",))["hand_sim"]
        for p in ("start_paused:=false", *params, "max_wrench_abs:=1e300",
                  "checkpoint_every:=50"):
            cmd += ["-p", p]
        self.proc = start(cmd, env, log)

    def wait_ready(self) -> None:
        """Until hand_sim has matched both publishers and sent a state (<= 60 s)."""
        assert self.pr.spin_until(lambda: self.pub.get_subscription_count() > 0
                                  and self.wpub.get_subscription_count() > 0
                                  and self.pr.states, 60)

    def stop(self) -> int:
        """End the process by its PID; its exit code."""
        return stop(self.proc)

    def step(self, n: int) -> None:
        """n zero commands, each after the state the previous one answered (<= 2 s each)."""
        for _ in range(n):
            k = len(self.pr.states)
            self.pub.publish(self.zero)
            self.pr.spin_until(lambda k=k: len(self.pr.states) > k, 2.0)

    def diverge(self) -> None:
        """An external force of 1e300 at the latest state's stamp: accepted by the raised
        bound, it overflows MuJoCo's qacc."""
        from geometry_msgs.msg import WrenchStamped

        w = WrenchStamped()
        w.header.stamp.sec, w.header.stamp.nanosec = divmod(self.pr.states[-1][0],
                                                            1_000_000_000)
        w.wrench.force.x = 1e300
        self.wpub.publish(w)
