"""What the tests of the real ``ipc_controller`` process against inputs out of lockstep
share (tests/graph/test_realtime_controller.py, test_driver_joint_names.py): its command
line, its exit report, the stand-in driver, the probe node that records its commands, and
the core loop it is compared with, fed the same inputs."""

from __future__ import annotations

import ast
import json
import re
import signal
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from .graph_probe import Probe, start, stop

REPO = Path(__file__).resolve().parents[3]
HELPER = Path(__file__).resolve().parent / "standin_driver.py"
# a held object stays within this distance of its pose at the first command [thesis length
# units]: the reliability tests' bound, 3.7 % of the sphere's 0.54 diameter. It covers the
# sag when object gravity switches on (the in-process lockstep runner's peak under the same
# switch is the same transient, below it); a sphere that slips out falls away from the hand
# without bound
HELD = 0.02


def controller_cmd(*extra: str) -> list[str]:
    """The controller's command line on its shipped parameters, on the wall clock."""
    return [sys.executable, "-m", "ipc_controller_pkg.ipc_controller_node", "--ros-args",
            "--params-file", str(REPO / "ipc_controller_pkg/config/ipc_controller.yaml"),
            "-p", "use_sim_time:=false", *extra]


def exit_report(log: Path) -> tuple[dict[str, int], int]:
    """(fallback activations, safe commands) from the controller's exit line."""
    text = log.read_text(encoding="utf-8", errors="replace")
    m = re.search(r"fallback activations (\{.*?\}), events \{.*?\}, safe commands (\d+)", text)
    assert m is not None, f"no exit report in the controller's log:\n{text[-2000:]}"
    return ast.literal_eval(m.group(1)), int(m.group(2))


def run_standin(env: dict[str, str], tmp_path: Path, ctl_params: tuple[str, ...],
                driver_args: list[str], timeout: float) -> tuple[dict[str, Any], int]:
    """The controller (``ctl_params``) against the stand-in driver (``driver_args``) until
    the driver ends (<= ``timeout`` wall s); the driver's measurements and the controller's
    exit code. The controller's log is ``tmp_path/ipc_controller.log``."""
    ctl = start(controller_cmd(*ctl_params), env, tmp_path / "ipc_controller.log")
    out = tmp_path / "standin.json"
    drv = start([sys.executable, str(HELPER), *driver_args, "--out", str(out)], env,
                tmp_path / "standin.log")
    try:
        drv.wait(timeout=timeout)
        assert ctl.poll() is None, "the controller died"
    finally:
        stop(drv, signal.SIGKILL)
        code = stop(ctl)
    return json.loads(out.read_text()), code


class ControllerProbe(Probe):
    """The test's node: commands (arrival time, tag, data) and /diagnostics by status name."""

    def __init__(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from std_msgs.msg import Float64MultiArray

        super().__init__("realtime_probe", spin_period=0.01)
        self.commands: list[tuple[float, int, np.ndarray]] = []
        self.diag: list[tuple[float, str, int, dict[str, str]]] = []
        self.node.create_subscription(Float64MultiArray, "/effort_controller/commands",
                                      self._on_cmd, 100)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 100)

    def _on_cmd(self, msg: Any) -> None:
        label = msg.layout.dim[0].label if msg.layout.dim else ""
        tag = int(label[7:]) if label.startswith("joints@") else -1
        self.commands.append((time.monotonic(), tag, np.array(msg.data, dtype=float)))

    def _on_diag(self, msg: Any) -> None:
        for st in msg.status:
            level = st.level[0] if isinstance(st.level, bytes) else int(st.level)
            self.diag.append((time.monotonic(), st.name, level,
                              {kv.key: kv.value for kv in st.values}))

    def controller_status(self, since: float = 0.0) -> list[tuple[int, dict[str, str]]]:
        return [(lv, kv) for t, name, lv, kv in self.diag
                if name == "ipc_controller" and t >= since]


class CoreTwin:
    """The core's IPC-IF ``ControllerLoop`` (latest pairing) that a controller process on
    the same ages is compared with, the probe's publishers of its states and normals, and
    the initial grasp's normals.

    Args:
        probe: the test's node, which publishes the inputs.
        sensor_max_age: the loop's and the process's ``sensor_max_age`` [s].
        normals_max_age: their ``normals_max_age`` [s].
        state_timeout: their ``state_timeout`` [s].
    """

    def __init__(self, probe: ControllerProbe, sensor_max_age: float, normals_max_age: float,
                 state_timeout: float) -> None:
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState, PointCloud2

        from ipc_core.loop.controller_loop import ControllerLoop, ControllerLoopConfig
        from ipc_core.loop.runner import InProcessRunner

        self.probe = probe
        self.runner = InProcessRunner(config_overrides={"mode": "ipc_if"})
        hand = self.hand = self.runner.hand
        res = self.runner.extractor.from_contacts(self.runner.sim.contacts(), 0.0)
        self.cloud = (res.points.copy(), res.normals.copy(), res.valid.copy())
        self.loop = ControllerLoop(hand, self.runner.config, ControllerLoopConfig.for_hand(
            hand, sensor_pairing="latest", sensor_max_age=sensor_max_age,
            normals_max_age=normals_max_age, state_timeout=state_timeout))
        self.params = ("-p", f"sensor_max_age:={sensor_max_age}",
                       "-p", f"normals_max_age:={normals_max_age}",
                       "-p", f"state_timeout:={state_timeout}")
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE)
        self.pub_js = probe.node.create_publisher(JointState, "/joint_states", qos)
        self.pub_n = probe.node.create_publisher(PointCloud2, "/surface_normals", qos)
        self.q0, self.qd0 = self.runner.sim.q.copy(), self.runner.sim.qd.copy()

    def wait_matched(self) -> None:
        """Until the controller has matched both publishers and offers its command (<= 60 s),
        then a settling pause."""
        probe = self.probe
        assert probe.spin_until(lambda: self.pub_js.get_subscription_count() > 0
                                and self.pub_n.get_subscription_count() > 0
                                and probe.node.count_publishers(
                                    "/effort_controller/commands") > 0, 60)
        probe.spin_until(lambda: False, 0.3)

    def perturbed(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """The initial joint state moved by 1e-3 standard normal noise (q, then qd)."""
        n = self.hand.n_joints
        q = self.q0 + 1e-3 * rng.standard_normal(n)
        qd = self.qd0 + 1e-3 * rng.standard_normal(n)
        return q, qd

    def answer(self, k: int, ns: int, q: np.ndarray, qd: np.ndarray, state: Any
               ) -> tuple[int, np.ndarray, Any]:
        """Publish ``state`` (the joint state ``q, qd`` at ``ns``), wait (<= 10 s) for the
        controller's next command; (its tag, its torques, the core loop's tick on the same
        state)."""
        probe = self.probe
        n = len(probe.commands)
        self.pub_js.publish(state)
        assert probe.spin_until(lambda: len(probe.commands) > n, 10), k
        _, tag, tau = probe.commands[-1]
        want = self.loop.step(ns, q, qd)
        self.loop.after_tick(want)
        return tag, tau, want
