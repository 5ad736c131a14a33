"""Reliability of the node graph: malformed inputs, restarts, drops, signals, gains.

Every test starts its own node processes (unique ROS_DOMAIN_ID, loopback discovery, see
conftest.py), bounds every wait in wall time and ends its processes by their own PID.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers.graph_probe import LoneHandSim, node_cmds, start, stop
from helpers.graph_probe import RecordingProbe as Probe

pytestmark = pytest.mark.graph
REPO = Path(__file__).resolve().parents[2]
HELPERS = Path(__file__).resolve().parent / "helpers"
N_FUZZ = 1000
# the real-time tests run slowed down (room for the Python nodes on a shared 2-core machine)
# and at speed 1.0 as a ros2_control hand runs: states at 1 kHz, the critical path at
# SCHED_FIFO (where permitted; docs/performance.md, "Real-time benchmark")


RT_STATE_RATE = 1000.0  # [Hz] hand_sim state_rate at speed 1.0
RT_FIFO = 10  # rt_priority of hand_sim and the controller at speed 1.0


def _realtime_cmds(speed: float, **kw: Any) -> dict[str, list[str]]:
    """The nodes of a real-time test at ``speed`` (1.0: as a hand driver runs it)."""
    fast = speed >= 1.0
    cmds = node_cmds(sim_mode="realtime", speed_factor=speed, duration=1e6,
                 rt_priority=RT_FIFO if fast else 0, **kw)
    if fast:
        cmds["hand_sim"] += ["-p", f"state_rate:={RT_STATE_RATE!r}"]
    return cmds


# -- helpers ------------------------------------------------------------------------------------
@pytest.fixture()
def probe(ros_env):  # noqa: ANN001, ANN201
    pr = Probe()
    yield pr
    pr.close()


def _unpause(pr: Probe) -> None:
    from std_srvs.srv import SetBool

    cli = pr.node.create_client(SetBool, "/hand_sim/set_pause")
    assert pr.spin_until(cli.service_is_ready, 60), "hand_sim did not come up"
    fut = cli.call_async(SetBool.Request(data=False))
    assert pr.spin_until(fut.done, 20)


def _wait_connected(pr: Probe, timeout: float = 60.0) -> None:
    """Controller, normals and simulator matched (the probe's own endpoints counted too)."""
    n = pr.node
    js = 1 + ("states" in pr.topics)
    cmd = 1 + ("commands" in pr.topics)
    ok = pr.spin_until(lambda: n.count_subscribers("/joint_states") >= js
                       and n.count_publishers("/effort_controller/commands") >= 1
                       and n.count_subscribers("/effort_controller/commands") >= cmd
                       and n.count_publishers("/surface_normals") >= 1, timeout)
    assert ok, "graph did not connect"
    pr.spin_for(0.3)


# -- 1. fuzz --------------------------------------------------------------------------------------
def _fuzz_specs(strategy: Any, n: int) -> list[Any]:
    """n examples of a hypothesis strategy, derandomized (the same list on every run)."""
    from hypothesis import HealthCheck, Phase, given, settings

    out: list[Any] = []

    @settings(max_examples=n, derandomize=True, database=None, deadline=None,
              suppress_health_check=list(HealthCheck), phases=[Phase.generate])
    @given(strategy)
    def collect(x: Any) -> None:
        out.append(x)

    collect()
    return out


def _bad_value(kind: str, x: float) -> float:
    return {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}.get(kind, 1e9 * (1.0 + x))


# the fuzz counts every malformed message, so every input it feeds gets a reliable, deep
# queue through the QoS override parameters (the graph's real-time inputs keep only the
# newest message, or take a best-effort link, by design: ipc_ros_common.qos)
FUZZ_QOS = {"ipc_controller": ("/joint_states", "/surface_normals"),
            "hand_sim": ("/effort_controller/commands", "/hand_sim/external_wrench"),
            "surface_normals": ("/hand_sim/contacts",)}


def _deep_queues(topics: tuple[str, ...]) -> list[str]:
    out: list[str] = []
    for topic in topics:
        key = f"qos_overrides.{topic}.subscription"
        out += ["-p", f"{key}.reliability:=reliable", "-p", f"{key}.depth:=1000"]
    return out


@pytest.mark.parametrize("speed", [0.1, 1.0], ids=["speed0.1", "speed1.0"])
def test_fuzz_malformed_inputs_rejected_counted_no_nan(ros_env, tmp_path,
                                                       speed) -> None:  # noqa: ANN001
    from geometry_msgs.msg import PoseStamped, WrenchStamped
    from hypothesis import strategies as st
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState, PointCloud2, PointField
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    from ipc_core.io.cloud_layout import CONTACT_FIELDS, NORMAL_FIELDS
    from ipc_core.model.hand_description import thesis_hand

    hand = thesis_hand()
    names = list(hand.joint_names)
    nj, nf = hand.n_joints, hand.n_fingers
    # at speed 1.0 the probe keeps the newest states, commands and poses only (its one
    # Python executor lags 1 kHz streams by seconds, and a stale /diagnostics baseline
    # then counts a warm-up rejection as a fuzz one); its publishers stay deep, so no fuzz
    # message is overwritten before it is delivered
    pr = Probe(depth=5 if speed >= 1.0 else 2000)
    rel = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                     reliability=ReliabilityPolicy.RELIABLE)
    pubs = {
        "/joint_states": pr.node.create_publisher(JointState, "/joint_states", rel),
        "/surface_normals": pr.node.create_publisher(PointCloud2, "/surface_normals", rel),
        "desired_pose": pr.node.create_publisher(PoseStamped, "/ipc_controller/desired_pose",
                                                 rel),
        "/effort_controller/commands": pr.node.create_publisher(
            Float64MultiArray, "/effort_controller/commands", rel),
        "/hand_sim/external_wrench": pr.node.create_publisher(
            WrenchStamped, "/hand_sim/external_wrench", rel),
        "/hand_sim/contacts": pr.node.create_publisher(PointCloud2, "/hand_sim/contacts", rel),
    }
    node_of = {"/joint_states": "ipc_controller", "/surface_normals": "ipc_controller",
               "desired_pose": "ipc_controller", "/effort_controller/commands": "hand_sim",
               "/hand_sim/external_wrench": "hand_sim", "/hand_sim/contacts": "surface_normals"}
    seed = st.integers(0, 2**31 - 1)
    unit = st.floats(0.0, 1.0)
    num = st.sampled_from(["nan", "inf", "-inf", "absurd"])

    # -- message builders: every message has at least one defect --------------------------
    def joint_state(spec: tuple) -> JointState:
        kind, bad, s, x = spec
        rng = np.random.default_rng(s)
        q, qd, nm = rng.uniform(-1, 1, nj), rng.uniform(-1, 1, nj), list(names)
        i = int(rng.integers(nj))
        if kind == "position":
            q[i] = _bad_value(bad, x)
        elif kind == "velocity":
            qd[i] = _bad_value(bad, x) * 1e2
        elif kind == "length":
            q = q[: int(rng.integers(0, nj))]
        elif kind == "unknown":
            nm[i] = f"bogus_{i}"
        elif kind == "duplicate":
            nm[i] = nm[(i + 1) % nj]
        elif kind == "missing":
            del nm[i]
            q, qd = np.delete(q, i), np.delete(qd, i)
        msg = JointState(name=nm, position=q.tolist(), velocity=qd.tolist())
        msg.header.frame_id = "fuzz"
        msg.header.stamp.sec = int(rng.integers(0, 1000))
        return msg

    def cloud(fields: tuple[str, ...], arr: np.ndarray, rename: bool) -> PointCloud2:
        fl = [PointField(name=("bogus" if rename and k == 3 else n), offset=8 * k,
                         datatype=8, count=1) for k, n in enumerate(fields)]
        return PointCloud2(height=1, width=arr.shape[0], fields=fl, is_bigendian=False,
                           point_step=8 * len(fields), row_step=8 * len(fields) * arr.shape[0],
                           data=arr.astype("<f8").tobytes(), is_dense=True)

    def normals(spec: tuple) -> PointCloud2:
        kind, bad, s, x = spec
        rng = np.random.default_rng(s)
        arr = np.zeros((nf, 7))
        arr[:, :3] = rng.uniform(-0.5, 0.5, (nf, 3))
        nr = rng.standard_normal((nf, 3))
        arr[:, 3:6] = nr / np.linalg.norm(nr, axis=1)[:, None]
        arr[:, 6] = 1.0
        i = int(rng.integers(nf))
        rename = False
        if kind == "value":
            arr[i, int(rng.integers(6))] = _bad_value(bad, x)
        elif kind == "not_unit":
            arr[i, 3:6] *= 1.5 + x
        elif kind == "width":
            arr = arr[: int(rng.integers(0, nf))]
        elif kind == "fields":
            rename = True
        msg = cloud(NORMAL_FIELDS, arr, rename)
        if kind == "bytes":
            msg.data = msg.data[: -8 * (1 + int(rng.integers(6)))]
        msg.header.stamp.sec = int(rng.integers(0, 1000))
        return msg

    def desired(spec: tuple) -> PoseStamped:
        kind, bad, s, x = spec
        rng = np.random.default_rng(s)
        msg = PoseStamped()
        p, o = msg.pose.position, msg.pose.orientation
        p.x, p.y, p.z = (float(v) for v in rng.uniform(-0.1, 0.1, 3))
        o.w = 1.0
        if kind == "position":
            setattr(p, "xyz"[int(rng.integers(3))], _bad_value(bad, x))
        elif kind == "quaternion":
            o.w, o.x = 1.0, 0.5 + x
        elif kind == "quat_value":
            o.y = _bad_value(bad, x)
        elif kind == "frame":
            msg.header.frame_id = f"frame_{int(rng.integers(100))}"
        elif kind == "far":
            p.x = 5.0 + 10.0 * x  # within 'absurd' bounds but beyond max_desired_offset
        return msg

    def command(spec: tuple) -> Float64MultiArray:
        kind, bad, s, x = spec
        rng = np.random.default_rng(s)
        data = rng.uniform(-1, 1, nj)
        msg = Float64MultiArray()
        if kind == "value":
            data[int(rng.integers(nj))] = _bad_value(bad, x)
        elif kind == "length":
            data = np.append(data, np.ones(int(rng.integers(1, 5)))) if x > 0.5 \
                else data[: int(rng.integers(0, nj))]
        elif kind == "tag":
            data = np.zeros(nj)
            msg.layout.dim = [MultiArrayDimension(label=f"joints@x{int(rng.integers(99))}",
                                                  size=nj, stride=nj)]
        msg.data = data.tolist()
        return msg

    def wrench(spec: tuple) -> WrenchStamped:
        kind, bad, s, x = spec
        rng = np.random.default_rng(s)
        msg = WrenchStamped()
        vals = np.zeros(6)
        if kind == "value":
            vals[int(rng.integers(6))] = _bad_value(bad, x)
        elif kind == "frame":
            msg.header.frame_id = f"not_a_frame_{int(rng.integers(100))}"
        f, m = msg.wrench.force, msg.wrench.torque
        f.x, f.y, f.z, m.x, m.y, m.z = (float(v) for v in vals)
        return msg

    def contacts(spec: tuple) -> PointCloud2:
        kind, bad, s, x = spec
        rng = np.random.default_rng(s)
        k = int(rng.integers(1, 8))
        arr = np.zeros((k, 10))
        arr[:, :3] = rng.uniform(-0.5, 0.5, (k, 3))
        nr = rng.standard_normal((k, 3))
        arr[:, 3:6] = nr / np.linalg.norm(nr, axis=1)[:, None]
        arr[:, 6] = rng.uniform(0, 10, k)
        arr[:, 9] = rng.integers(-1, nf, k)
        i = int(rng.integers(k))
        rename = False
        if kind == "value":
            arr[i, int(rng.integers(9))] = _bad_value(bad, x)
        elif kind == "not_unit":
            arr[i, 3:6] *= 2.0 + x
        elif kind == "finger":
            arr[i, 9] = nf + int(10 * x) if x > 0.5 else 0.5
        elif kind == "negative_force":
            arr[i, 6] = -1.0 - x
        elif kind == "fields":
            rename = True
        msg = cloud(CONTACT_FIELDS, arr, rename)
        if kind == "bytes":
            msg.data = msg.data[: -8 * (1 + int(rng.integers(9)))]
        msg.header.stamp.sec = int(rng.integers(0, 1000))
        return msg

    builders = {
        "/joint_states": (joint_state, ["position", "velocity", "length", "unknown",
                                        "duplicate", "missing"]),
        "/surface_normals": (normals, ["value", "not_unit", "width", "fields", "bytes"]),
        "desired_pose": (desired, ["position", "quaternion", "quat_value", "frame", "far"]),
        "/effort_controller/commands": (command, ["value", "length", "tag"]),
        "/hand_sim/external_wrench": (wrench, ["value", "frame"]),
        "/hand_sim/contacts": (contacts, ["value", "not_unit", "finger", "negative_force",
                                          "fields", "bytes"]),
    }
    msgs = {}
    for topic, (build, kinds) in builders.items():
        specs = _fuzz_specs(st.tuples(st.sampled_from(kinds), num, seed, unit), N_FUZZ)
        assert len(specs) >= N_FUZZ
        msgs[topic] = [build(s) for s in specs[:N_FUZZ]]
    cmds = _realtime_cmds(speed, scenario="hold",
                          nodes=("hand_sim", "surface_normals", "ipc_controller"))
    for node, topics in FUZZ_QOS.items():
        cmds[node] += _deep_queues(topics)
    procs = {n: start(c, ros_env, tmp_path / f"{n}.log") for n, c in cmds.items()}
    try:
        _wait_connected(pr)
        _unpause(pr)
        # the graph is running: the controller answers hand_sim's states
        assert pr.spin_until(lambda: len(pr.commands) > 20 and all(
            n in pr.diag for n in ("hand_sim", "surface_normals", "ipc_controller")), 90), \
            "graph did not start"
        pr.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 30)
        # warm-up: a malformed message per input until every node has counted one (the
        # reader side of a fresh DDS match may lag the writer side), then the exact baseline
        end = time.monotonic() + 60
        while time.monotonic() < end and not all(
                pr.counter(node_of[t], f"rejected:{t}") > 0 for t in pubs):
            for topic, pub in pubs.items():
                pub.publish(msgs[topic][0])
            pr.spin_for(0.5)
        pr.spin_for(2.5)  # two diagnostics periods: the baseline includes every warm-up
        base = {t: pr.counter(node_of[t], f"rejected:{t}") for t in pubs}
        assert all(v > 0 for v in base.values()), base
        t0 = time.monotonic()
        k_start = len(pr.poses)
        for k in range(N_FUZZ):
            for topic, pub in pubs.items():
                pub.publish(msgs[topic][k])
            if k % 5 == 4:  # ~80 msg/s per input: a node may stall ~1 s (queue depth 100)
                pr.spin_for(0.06)
            if k % 200 == 199:  # let every node catch up (bounded) before the next chunk
                pr.spin_until(lambda k=k: all(
                    pr.counter(node_of[t], f"rejected:{t}") - base[t] >= k + 1
                    for t in pubs), 10)
        print(f"published {N_FUZZ} malformed messages on each of {len(pubs)} inputs in "
              f"{time.monotonic() - t0:.1f}s")

        def counted() -> bool:
            return all(pr.counter(node_of[t], f"rejected:{t}") - base[t] >= N_FUZZ
                       for t in pubs)

        pr.spin_until(counted, 60)
        got = {t: pr.counter(node_of[t], f"rejected:{t}") - base[t] for t in pubs}
        print("rejections counted (from /diagnostics):", got)
        for name, proc in procs.items():
            assert proc.poll() is None, f"{name} died (exit {proc.returncode})"
        assert got == {t: N_FUZZ for t in pubs}, got
        # nothing non-finite reached the commands or the simulator state
        ctl_cmds = [c for _, c in pr.commands]
        assert len(ctl_cmds) > 100
        assert all(c.size == nj and np.all(np.isfinite(c)) and np.abs(c).max() <= 500.0
                   for c in ctl_cmds)
        print(f"{len(ctl_cmds)} controller commands, all finite and within the torque limit")
        assert pr.states and all(np.all(np.isfinite(q)) and np.all(np.isfinite(qd))
                                 for _, q, qd in pr.states)
        assert pr.poses and all(np.all(np.isfinite(p)) for _, p in pr.poses[-50:])
        # the grasp survived the storm (the object is still near its initial pose)
        p0, p1 = pr.poses[k_start - 1][1], pr.poses[-1][1]
        print(f"object moved {np.linalg.norm(p1[:3] - p0[:3]):.2e} during the fuzz "
              f"({np.linalg.norm(p0[:3] - pr.poses[0][1][:3]):.2e} before it)")
        assert np.linalg.norm(p1[:3] - p0[:3]) < 0.1
    finally:
        for p in procs.values():
            stop(p)
        pr.close()


# -- 2. controller killed mid-grasp -------------------------------------------------------------
def _desired_msg(pose: np.ndarray) -> Any:
    from geometry_msgs.msg import PoseStamped

    msg = PoseStamped()
    msg.header.frame_id = "world"
    p, o = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = (float(v) for v in pose[:3])
    o.w, o.x, o.y, o.z = (float(v) for v in pose[3:])
    return msg


@pytest.mark.parametrize("speed", [0.1, 1.0], ids=["speed0.1", "speed1.0"])
def test_controller_killed_mid_grasp_watchdog_holds_and_recovers(ros_env, tmp_path,
                                                                 speed) -> None:  # noqa: ANN001
    # the newest poses and frames only: the restart is detected by the first frame after
    # the kill, which a backlog of the old controller's frames would fake
    pr = Probe(topics=("poses", "frames"), depth=5)
    cmds = _realtime_cmds(speed, scenario="hold",
                          nodes=("hand_sim", "surface_normals", "ipc_controller"))
    cmds["ipc_controller"] += ["-p", "gravity_compensation:=true", "-p", "normals_timeout:=0.01"]
    procs = {n: start(c, ros_env, tmp_path / f"{n}.log") for n, c in cmds.items()}
    try:
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters

        _wait_connected(pr)
        _unpause(pr)
        assert pr.spin_until(lambda: len(pr.frames) > 50, 60)
        # object gravity on once the controller is in charge (in real time the sim runs
        # before the first command arrives; switchable at run time)
        setc = pr.node.create_client(SetParameters, "/hand_sim/set_parameters")
        assert pr.spin_until(setc.service_is_ready, 20)
        fut = setc.call_async(SetParameters.Request(parameters=[Parameter(
            name="object_gravity", value=ParameterValue(type=ParameterType.PARAMETER_BOOL,
                                                        bool_value=True))]))
        assert pr.spin_until(fut.done, 20) and fut.result().results[0].successful
        pr.spin_for(3.0)  # grasp under gravity (sim ~0.3 s)
        pose_before = pr.poses[-1][1].copy()
        t_sim_kill = pr.poses[-1][0] * 1e-9
        # the set-point to come back to: the frame the first controller holds (its first
        # published frame may be the provisional one from the fingertip centres, taken
        # before the first normals: 8e-3 off the contact-point frame)
        desired = pr.frames[-1][1].copy()
        stop(procs["ipc_controller"], signal.SIGKILL)
        t_kill = time.monotonic()
        pr.spin_for(1.0)
        procs["ipc_controller"] = start(cmds["ipc_controller"], ros_env,
                                         tmp_path / "ipc_controller_2.log")
        n_frames = len(pr.frames)
        assert pr.spin_until(lambda: len(pr.frames) > n_frames, 60), "no restart"
        t_back = time.monotonic()
        pose_back = pr.poses[-1][1].copy()
        t_sim_back = pr.poses[-1][0] * 1e-9
        trips = pr.counter("hand_sim", "watchdog_trips")
        held = float(np.linalg.norm(pose_back[:3] - pose_before[:3]))
        print(f"controller down {t_back - t_kill:.1f}s wall ({t_sim_back - t_sim_kill:.3f}s "
              f"sim); object moved {held:.2e} meanwhile; watchdog trips {trips}")
        assert held < 0.02, "the watchdog did not hold the object"
        pub = pr.node.create_publisher(type(_desired_msg(desired)),
                                       "/ipc_controller/desired_pose", pr.qos)
        assert pr.spin_until(lambda: pub.get_subscription_count() > 0, 10)
        # a set-point stream, as a planner sends it: one message right after the writer
        # matched can be lost while the controller's reader has not matched it yet
        target = _desired_msg(desired)
        pub.publish(target)
        t0_ns = pr.frames[-1][0]
        # settled: the error below 1e-3 and staying there for 0.3 s sim (the frame may pass
        # through the set-point in the restart's transient before it settles)
        below_since: list[float] = []
        worst = [0.0]

        last_pub = [time.monotonic()]

        def settled() -> bool:
            if time.monotonic() - last_pub[0] > 0.02:
                pub.publish(target)
                last_pub[0] = time.monotonic()
            ns, f = pr.frames[-1]
            t = (ns - t0_ns) * 1e-9
            err = float(np.linalg.norm(f[:3] - desired[:3]))
            worst[0] = max(worst[0], err)
            if err >= 1e-3:
                below_since.clear()
            elif not below_since:
                below_since.append(t)
            return bool(below_since) and t > below_since[0] + 0.3
        pr.spin_until(settled, 2.0 / speed + 20)
        err_end = float(np.linalg.norm(pr.frames[-1][1][:3] - desired[:3]))
        print(f"after the restart: error below 1e-3 from {below_since} s sim on (largest "
              f"{worst[0]:.2e} before); final error {err_end:.2e}")
        assert below_since and below_since[0] <= 2.0, \
            f"not back within 2 s sim: error {err_end:.3g}"
        assert err_end < 1e-3
        assert pr.diag["hand_sim"]["active_fallbacks"] == "0" or pr.spin_until(
            lambda: pr.diag["hand_sim"]["active_fallbacks"] == "0", 5), pr.diag["hand_sim"]
        for name, proc in procs.items():
            assert proc.poll() is None, f"{name} died"
    finally:
        for p in procs.values():
            stop(p)
        pr.close()


# -- 2b. controller stalls on a hand in SI units ---------------------------------------------
def test_dlr_hand_controller_stalls_under_gravity_the_watchdog_holds(ros_env,
                                                                      tmp_path) -> None:  # noqa: ANN001
    """The DLR Hand II (SI) at speed 1.0, object gravity on, the controller stopped
    (SIGSTOP) for 0.33 s three times: hand_sim's watchdog holds with the hand's gains
    (SimulationLoopConfig.for_hand) and the sphere stays. Measured: 0.92 mm at most, the
    sag under gravity before the stalls; with the thesis hand's kp = 1000 N m/rad (once
    set in hand_sim.yaml) the first stall threw it 774 m."""
    pr = Probe(topics=("poses",), depth=5)
    cmds = _realtime_cmds(1.0, scenario="hold", hand="dlr_hand2",
                          nodes=("hand_sim", "surface_normals", "ipc_controller"))
    cmds["hand_sim"] += ["-p", "object_gravity:=true"]
    procs = {n: start(c, ros_env, tmp_path / f"{n}.log") for n, c in cmds.items()}
    try:
        _wait_connected(pr)
        _unpause(pr)
        assert pr.spin_until(lambda: len(pr.poses) > 0 and pr.poses[-1][0] * 1e-9 > 2.0,
                             60), "the run did not start"
        pose0 = pr.poses[0][1]
        ctl = procs["ipc_controller"]
        for _ in range(3):
            ctl.send_signal(signal.SIGSTOP)
            time.sleep(0.33)
            ctl.send_signal(signal.SIGCONT)
            pr.spin_for(1.5)
        pr.spin_for(1.0)
        trips = pr.counter("hand_sim", "watchdog_trips")
        moved = max(float(np.linalg.norm(p[:3] - pose0[:3])) for _, p in pr.poses)
        print(f"object moved at most {moved * 1e3:.3f} mm over "
              f"{pr.poses[-1][0] * 1e-9:.1f} s sim with 3 controller stalls; "
              f"watchdog trips {trips}")
        assert moved < 5e-3  # the sphere is 40.5 mm across
        for name, proc in procs.items():
            assert proc.poll() is None, f"{name} died"
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGCONT)
            stop(p)
        pr.close()


# -- 3. simulator restarted under a running controller ------------------------------------------
def test_simulator_restart_controller_regrasps_without_spike(ros_env, probe,
                                                             tmp_path) -> None:  # noqa: ANN001
    pr = probe
    cmds = node_cmds(scenario="hold", duration=1e6, nodes=("hand_sim", "surface_normals",
                                                       "ipc_controller", "disturbance"))
    sim_cmd = [*cmds.pop("hand_sim"), "-p", "start_paused:=false"]
    procs = {n: start(c, ros_env, tmp_path / f"{n}.log") for n, c in cmds.items()}
    try:
        assert pr.spin_until(lambda: pr.node.count_subscribers("/joint_states") >= 2
                             and pr.node.count_publishers("/surface_normals") >= 1, 60)
        procs["hand_sim"] = start(sim_cmd, ros_env, tmp_path / "hand_sim_1.log")
        assert pr.spin_until(lambda: len(pr.commands) > 200 and len(pr.poses) > 0, 90)
        first = np.array([c for _, c in pr.commands])
        peak_first = float(np.abs(first).max())
        pose0 = pr.poses[0][1]
        stop(procs["hand_sim"])
        n_cmd = len(pr.commands)
        procs["hand_sim"] = start(sim_cmd, ros_env, tmp_path / "hand_sim_2.log")
        assert pr.spin_until(lambda: len(pr.commands) > n_cmd + 400, 90), "no regrasp"
        after = np.array([c for _, c in pr.commands[n_cmd:]])
        peak_after = float(np.abs(after).max())
        pr.spin_until(lambda: pr.counter("ipc_controller", "event:sim_reset_detected") >= 1, 5)
        resets = pr.counter("ipc_controller", "event:sim_reset_detected")
        moved = float(np.linalg.norm(pr.poses[-1][1][:3] - pose0[:3]))
        print(f"torque peak first run {peak_first:.1f}, after the simulator restart "
              f"{peak_after:.1f} (limit 500); resets detected {resets}; object moved "
              f"{moved:.2e} from the initial grasp after {len(after)} ticks")
        assert resets == 1
        assert peak_after <= 500.0 and peak_after <= 1.05 * peak_first
        assert moved < 0.02
        assert pr.spin_until(lambda: all(n in pr.diag for n in (
            "hand_sim", "surface_normals", "ipc_controller", "disturbance")), 5), pr.diag.keys()
        for name, proc in procs.items():
            assert proc.poll() is None, f"{name} died"
    finally:
        for p in procs.values():
            stop(p)


# -- 4. 20 % of the joint states dropped, real time ----------------------------------------------
@pytest.mark.parametrize("speed", [0.1, 1.0], ids=["speed0.1", "speed1.0"])
def test_grasp_holds_with_20_percent_joint_states_dropped(ros_env, probe, tmp_path,
                                                         speed) -> None:  # noqa: ANN001
    pr = probe
    sim_seconds = 10.0
    cmds = _realtime_cmds(speed, scenario="hold",
                          nodes=("hand_sim", "surface_normals", "ipc_controller"))
    cmds["hand_sim"] += ["-p", f"speed_factor:={speed}",
                         "-r", "/joint_states:=/hand_sim/joint_states_raw"]
    cmds["ipc_controller"] += ["-p", "normals_timeout:=0.01"]
    # the lossy link in a process of its own, at the nodes' priority (helpers/drop_relay.py)
    counts = tmp_path / "relay.json"
    relay = [sys.executable, str(HELPERS / "drop_relay.py"), "--in-topic",
             "/hand_sim/joint_states_raw", "--out-topic", "/joint_states", "--drop", "0.2",
             "--seed", "20", "--rt-priority", str(RT_FIFO if speed >= 1.0 else 0),
             "--out", str(counts)]
    procs = {n: start(c, ros_env, tmp_path / f"{n}.log") for n, c in cmds.items()}
    procs["relay"] = start(relay, ros_env, tmp_path / "relay.log")
    try:
        _wait_connected(pr)
        assert pr.spin_until(lambda: pr.node.count_publishers("/joint_states") >= 1
                             and pr.node.count_subscribers("/hand_sim/joint_states_raw") >= 1,
                             30)
        _unpause(pr)
        assert pr.spin_until(lambda: len(pr.poses) > 0, 30)
        pose0 = pr.poses[0][1]
        ok = pr.spin_until(lambda: pr.poses[-1][0] * 1e-9 >= sim_seconds,
                           sim_seconds / speed + 40)
        assert ok, "the run did not reach 10 s sim"
        moved = max(float(np.linalg.norm(p[:3] - pose0[:3])) for _, p in pr.poses)
        assert stop(procs.pop("relay")) == 0
        stats = json.loads(counts.read_text())
        dropped = 1 - stats["out"] / max(stats["in"], 1)
        print(f"{stats['in']} states, {100 * dropped:.1f}% dropped; object moved at most "
              f"{moved:.2e} in {pr.poses[-1][0] * 1e-9:.2f}s sim; watchdog trips "
              f"{pr.counter('hand_sim', 'watchdog_trips')}")
        assert 0.15 < dropped < 0.25
        assert moved < 0.02
        for name, proc in procs.items():
            assert proc.poll() is None, f"{name} died"
    finally:
        for p in procs.values():
            stop(p)


# -- 5. bag complete on SIGTERM: tests/graph/test_bag.py::test_bag_stopped_by_signal_is_complete


# -- 6. gains refused with a reason ---------------------------------------------------------
BAD_GAINS: dict[str, list[Any]] = {
    "mode": ["foo"],
    "stiffness_translational": [[-5.0, 700.0, 700.0], [math.nan, 1.0, 1.0],
                                [1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0], [1.0, 2.0]],
    "stiffness_rotational": [[0.0, 200.0, 200.0], [200.0, 200.0, -1.0]],
    "damping_ratio": [[1.5, 0.9, 0.9], [-0.1, 0.9, 0.9], [0.9, 0.9]],
    "connection_stiffness": [[0.0], [-800.0], [800.0, 800.0], []],
    "rest_length": [[-0.1], [math.inf]],
    "internal_force": [[-1.0], [math.nan]],
    "null_stiffness": [-1.0, math.nan],
    "null_damping": [-1.0],
    "coupling": [1.5, -0.5],
    "gravity_compensation": ["yes"],
    "object_mass": [0.0, -1.0, math.inf],
    "object_inertia": [-1.0],
    "torque_limit": [0.0, -5.0, math.nan],
    "tip_force_limit": [0.0, -1.0],
    "grasp_rank_tol": [0.5, 0.0],
    "fingertip_force_limit": [0.0, -30.0],
    "internal_force_mode": ["cone", ""],
    "friction_coefficient": [0.0, -0.5, math.nan],
    "friction_cone_margin": [0.0, 1.5],
    "internal_force_max_scale": [0.5, math.inf],
}


def test_every_gain_refuses_bad_values_with_a_reason(ros_env, probe) -> None:  # noqa: ANN001
    import sys

    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters

    from ipc_controller_pkg.ipc_controller_node import GAINS

    assert set(GAINS) <= set(BAD_GAINS), set(GAINS) - set(BAD_GAINS)
    pr = probe
    cmd = [sys.executable, "-m", "ipc_controller_pkg.ipc_controller_node", "--ros-args",
           "--params-file", str(REPO / "ipc_controller_pkg/config/ipc_controller.yaml"),
           "-p", "use_sim_time:=false"]
    proc = subprocess.Popen(cmd, env=ros_env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        setc = pr.node.create_client(SetParameters, "/ipc_controller/set_parameters")
        getc = pr.node.create_client(GetParameters, "/ipc_controller/get_parameters")
        assert pr.spin_until(lambda: setc.service_is_ready() and getc.service_is_ready(), 30)

        def call(cli: Any, req: Any) -> Any:
            fut = cli.call_async(req)
            assert pr.spin_until(fut.done, 10)
            return fut.result()

        def value(v: Any) -> Any:
            if isinstance(v, str):
                return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=v)
            if isinstance(v, list):
                return ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                                      double_array_value=v)
            return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v)

        names = list(BAD_GAINS)
        before = call(getc, GetParameters.Request(names=names)).values
        refused = 0
        for name, bads in BAD_GAINS.items():
            for bad in bads:
                res = call(setc, SetParameters.Request(
                    parameters=[Parameter(name=name, value=value(bad))])).results[0]
                assert not res.successful, f"{name} = {bad!r} was accepted"
                assert res.reason, f"{name} = {bad!r}: refused without a reason"
                assert name in res.reason or "type" in res.reason.lower() \
                    or "range" in res.reason.lower(), f"{name}: {res.reason}"
                refused += 1
        after = call(getc, GetParameters.Request(names=names)).values
        assert [str(v) for v in before] == [str(v) for v in after]  # nothing changed
        print(f"{refused} bad values refused for {len(BAD_GAINS)} parameters")
        assert proc.poll() is None
    finally:
        stop(proc)


# -- 7. a diverging simulator restores its last good state ----------------------------------
def test_diverging_simulator_restores_last_good_state(ros_env, probe, tmp_path) -> None:  # noqa: ANN001
    pr = probe
    sim = LoneHandSim(pr, ros_env, tmp_path / "hand_sim.log")
    try:
        sim.wait_ready()
        sim.step(120)
        sim.diverge()
        pr.spin_for(0.2)
        sim.step(30)
        assert pr.spin_until(lambda: pr.counter("hand_sim", "event:divergence") >= 1, 5)
        stamps = [s for s, _, _ in pr.states]
        assert all(np.all(np.isfinite(q)) and np.all(np.isfinite(qd)) for _, q, qd in pr.states)
        assert all(b >= a for a, b in zip(stamps, stamps[1:], strict=False)), "time went back"
        assert sim.proc.poll() is None
        print(f"divergences {pr.counter('hand_sim', 'event:divergence')}; {len(stamps)} "
              "states, all finite, stamps monotonic")
    finally:
        sim.stop()
