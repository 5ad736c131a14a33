"""Controller parameters on the running node, controller against a stand-in driver, real time."""

from __future__ import annotations

import array
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.graph
REPO = Path(__file__).resolve().parents[2]


def _start_controller(env: dict[str, str], *extra: str) -> subprocess.Popen[bytes]:
    cmd = [sys.executable, "-m", "ipc_controller_pkg.ipc_controller_node", "--ros-args",
           "--params-file", str(REPO / "ipc_controller_pkg/config/ipc_controller.yaml"),
           "-p", "use_sim_time:=false", *extra]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _stop(proc: subprocess.Popen[bytes]) -> None:
    import signal

    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _spin_until(ex, cond, timeout: float) -> bool:  # noqa: ANN001
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
        if cond():
            return True
    return False


@pytest.fixture()
def rcl(ros_env):  # noqa: ANN001, ANN201
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("graph_test", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    yield node, ex
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


def test_controller_parameters_validated_on_set(ros_env, rcl) -> None:  # noqa: ANN001
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters

    node, ex = rcl
    proc = _start_controller(ros_env)
    try:
        setc = node.create_client(SetParameters, "/ipc_controller/set_parameters")
        getc = node.create_client(GetParameters, "/ipc_controller/get_parameters")
        assert _spin_until(ex, lambda: setc.service_is_ready() and getc.service_is_ready(), 30)

        def call(cli, req):  # noqa: ANN001, ANN202
            fut = cli.call_async(req)
            assert _spin_until(ex, fut.done, 10)
            return fut.result()

        def set_vec(name: str, vals: list[float]):  # noqa: ANN202
            val = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                                 double_array_value=vals)
            return call(setc, SetParameters.Request(
                parameters=[Parameter(name=name, value=val)])).results[0]

        def get(name: str) -> list[float]:
            return list(call(getc, GetParameters.Request(names=[name])).values[0]
                        .double_array_value)

        bad = set_vec("stiffness_translational", [-5.0, 700.0, 700.0])
        assert not bad.successful
        assert "stiffness_translational" in bad.reason and "positive definite" in bad.reason
        assert get("stiffness_translational") == [700.0, 700.0, 700.0]  # old value kept
        zero = set_vec("stiffness_rotational", [0.0, 200.0, 200.0])
        assert not zero.successful and "stiffness_rotational" in zero.reason
        good = set_vec("stiffness_translational", [500.0, 600.0, 700.0])
        assert good.successful, good.reason
        assert get("stiffness_translational") == [500.0, 600.0, 700.0]
    finally:
        _stop(proc)


def test_controller_runs_against_a_minimal_driver(ros_env, rcl) -> None:  # noqa: ANN001
    """Swap: a stand-in driver that only speaks /joint_states and the effort commands."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from ipc_core.control.controller import IpcController
    from ipc_core.loop.runner import controller_config_for
    from ipc_core.model.grasp import solve_initial_grasp
    from ipc_core.model.hand_description import thesis_hand
    from ipc_core.model.objects import ObjectSpec
    from ipc_core.model.rotations import mat_to_quat

    node, ex = rcl
    hand = thesis_hand()
    obj = ObjectSpec()
    initial = solve_initial_grasp(hand, obj)
    proc = _start_controller(ros_env)
    got: list[Float64MultiArray] = []
    try:
        pub = node.create_publisher(JointState, "/joint_states", 10)
        node.create_subscription(Float64MultiArray, "/effort_controller/commands",
                                 got.append, 10)
        assert _spin_until(ex, lambda: pub.get_subscription_count() > 0
                           and node.count_publishers("/effort_controller/commands") > 0, 30)
        time.sleep(0.3)
        rng = np.random.default_rng(0)
        states = []
        for k in range(5):
            q = initial.q + 0.01 * rng.standard_normal(hand.n_joints)
            qd = 0.1 * rng.standard_normal(hand.n_joints)
            msg = JointState(name=list(hand.joint_names), position=array.array("d", q.tobytes()),
                             velocity=array.array("d", qd.tobytes()))
            msg.header.stamp.nanosec = 1000 * (k + 1)
            states.append((q, qd))
            n_before = len(got)
            pub.publish(msg)
            assert _spin_until(ex, lambda n=n_before: len(got) > n, 10), f"no answer to {k}"
        assert len(got) == 5
        # the same commands as the core controller given the same inputs (no normals: IPC-IF
        # falls back to the connection springs)
        ctl = IpcController(hand, controller_config_for(hand, obj, initial))
        pos0, rot0 = ctl.current_frame(states[0][0].copy())
        ctl.set_desired(pos0, mat_to_quat(rot0))
        for (q, qd), cmd in zip(states, got, strict=True):
            assert len(cmd.data) == hand.n_joints
            assert cmd.layout.dim[0].label.startswith("joints@")
            np.testing.assert_array_equal(np.asarray(cmd.data), ctl.compute(q, qd).tau)
    finally:
        _stop(proc)


def test_realtime_mode_reports_rtf(ros_env) -> None:  # noqa: ANN001
    from ipc_bringup.graph import GraphOptions, run_graph

    opts = GraphOptions(scenario="hold", sim_mode="realtime", speed_factor=0.1,
                        duration=0.1, quiet=True, timeout=120.0)
    res = run_graph(opts, ros_env)
    assert res["status"] == "done", res
    st = res["stats"]
    print("realtime stats:", st)
    assert st["mode"] == "realtime" and st["speed_factor"] == 0.1
    assert st["steps"] == round(0.1 / st["timestep"])
    # the real-time factor is reported (its value is the wall clock's: scripts/bench.py
    # measures it; a test asserts no timing)
    assert math.isfinite(st["rtf"]) and st["rtf"] > 0.0
