"""The controller against inputs out of lockstep, as a real hand gives them (issue 12).

The real ``ipc_controller`` process (``sensor_pairing: latest``, its default) against a
stand-in hand driver and normals source (tests/graph/helpers/standin_driver.py), a
best-effort state publisher, states that stop, SIGTERM, and normals that go stale. Every
process is bounded in wall time and ended by its own PID; each test has its own
ROS_DOMAIN_ID (conftest.py).
"""

from __future__ import annotations

import re
import signal
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers.controller_probe import (
    HELD,
    REPO,
    CoreTwin,
    controller_cmd,
    exit_report,
    run_standin,
)
from helpers.controller_probe import ControllerProbe as Probe
from helpers.graph_probe import start, stop

pytestmark = pytest.mark.graph


@pytest.fixture()
def probe(ros_env):  # noqa: ANN001, ANN201
    pr = Probe()
    yield pr
    pr.close()


def _setup() -> tuple[Any, Any, Any]:
    from ipc_core.model.grasp import solve_initial_grasp
    from ipc_core.model.hand_description import thesis_hand
    from ipc_core.model.objects import ObjectSpec

    hand = thesis_hand()
    obj = ObjectSpec()
    return hand, obj, solve_initial_grasp(hand, obj)


def _state_bytes(hand: Any, ns: int, q: np.ndarray, qd: np.ndarray) -> bytes:
    from ipc_ros_common.cdr import JointStateCodec

    return JointStateCodec(tuple(hand.joint_names)).encode(ns, q, qd, np.zeros(q.size))


def _gravity_hold(hand: Any, obj: Any, q: np.ndarray, limit: float) -> np.ndarray:
    """The expected gravity hold: the hand's gravity torques at q from the simulator's
    MuJoCo model (built by the simulation, not the controller's model), clipped."""
    import mujoco

    from ipc_core.sim.simulation import HandSimulation

    sim = HandSimulation(hand, obj)
    d = mujoco.MjData(sim.model)
    d.qpos[:] = sim.model.key_qpos[0]
    d.qpos[: q.size] = q
    mujoco.mj_forward(sim.model, d)
    return np.clip(d.qfrc_bias[: q.size], -limit, limit)


# -- (a) a stand-in driver at 200 Hz with jitter, normals at 30 Hz ---------------------------------
def test_standin_driver_200hz_jittered_and_30hz_normals_keep_the_sphere_held(
        ros_env: dict[str, str], tmp_path: Path) -> None:
    """10 s of sim (object gravity on from 0.5 s) with the real controller process."""
    res, code = run_standin(
        ros_env, tmp_path, ("-p", "gravity_compensation:=true"),
        ["--duration", "10", "--state-rate", "200", "--jitter", "0.3", "--normals-rate", "30",
         "--seed", "12", "--wall-limit", "60", "--start-timeout", "90"],
        timeout=200)  # start-up (<= 90 s) + 10 s sim (<= 60 s wall) + slack
    fallbacks, safe = exit_report(tmp_path / "ipc_controller.log")
    print(f"stand-in driver: {res}; controller exit {code}, fallback activations "
          f"{fallbacks}, safe commands {safe}")
    assert res["status"] == "done", res
    assert res["sim_time"] >= 10.0 and res["object_gravity"]
    assert res["commands"] > 0 and res["bad_commands"] == 0
    assert res["min_fingers_in_contact"] == 4, "a finger lost its contact"
    assert res["max_object_displacement"] < HELD
    assert res["final_object_displacement"] < HELD
    assert code == 0


# -- (b) a best-effort publisher of joint states -----------------------------------------------
def test_best_effort_joint_states_are_taken(ros_env: dict[str, str], probe: Probe,
                                            tmp_path: Path) -> None:
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    hand, _obj, initial = _setup()
    best_effort = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.BEST_EFFORT)
    reliable = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                          reliability=ReliabilityPolicy.RELIABLE)
    pub_be = probe.node.create_publisher(JointState, "/joint_states", best_effort)
    ctl = start(controller_cmd(), ros_env, tmp_path / "ipc_controller.log")
    try:
        assert probe.spin_until(lambda: pub_be.get_subscription_count() > 0
                                and probe.node.count_publishers(
                                    "/effort_controller/commands") > 0, 60)
        probe.spin_until(lambda: False, 0.3)
        for k in range(5):
            ns = 1_000_000 * (k + 1)
            pub_be.publish(_state_bytes(hand, ns, initial.q, np.zeros(hand.n_joints)))
            assert probe.spin_until(lambda ns=ns: any(t == ns for _, t, _ in probe.commands),
                                    10), f"best-effort state {k} not answered"
    finally:
        stop(ctl)
    # the same controller with its state input overridden to RELIABLE (the QoS override
    # parameters): a best-effort publisher no longer matches it, a reliable one does
    pub_rel = probe.node.create_publisher(JointState, "/joint_states", reliable)
    ctl = start(controller_cmd(
        "-p", "qos_overrides./joint_states.subscription.reliability:=reliable"), ros_env,
        tmp_path / "ipc_controller_reliable.log")
    try:
        assert probe.spin_until(lambda: pub_rel.get_subscription_count() > 0, 60)
        probe.spin_until(lambda: False, 1.0)  # discovery has settled
        assert pub_be.get_subscription_count() == 0
    finally:
        stop(ctl)


# -- (c) the safe command after the states stop, and at SIGTERM ---------------------------------
STATE_TIMEOUT = 0.2  # [wall s]
# the bound on the age of the last state when the controller publishes its safe command (the
# age it logs, on its own wall clock): state_timeout plus the watchdog's check period
# (0.05 s) and the scheduling of a shared, loaded 2-core machine, generously: what is shown
# is that it comes, after the timeout
MARGIN = 2.0
# the bound on its arrival at the test's node: delivery adds DDS's repair of a lost sample
# (heartbeat periods of seconds) and the stalls of the test process itself
DELIVERY = 30.0


def test_safe_command_after_states_stop_and_at_sigterm(ros_env: dict[str, str],
                                                      probe: Probe, tmp_path: Path) -> None:
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    hand, obj, initial = _setup()
    limit = 500.0  # the thesis hand's torque_limit (the yaml's default)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                     reliability=ReliabilityPolicy.RELIABLE)
    pub = probe.node.create_publisher(JointState, "/joint_states", qos)
    log = tmp_path / "ipc_controller.log"
    ctl = start(controller_cmd("-p", f"state_timeout:={STATE_TIMEOUT}",
                                "-p", "diagnostics_period:=0.2"), ros_env, log)
    rng = np.random.default_rng(5)
    sent: dict[int, np.ndarray] = {}
    k = 0

    def send() -> tuple[int, float]:
        nonlocal k
        k += 1
        ns = 2_000_000 * k
        q = initial.q + 0.01 * rng.standard_normal(hand.n_joints)
        sent[ns] = q
        pub.publish(_state_bytes(hand, ns, q, np.zeros(hand.n_joints)))
        return ns, time.monotonic()

    def answered(ns: int) -> bool:
        return any(t == ns for _, t, _ in probe.commands)

    try:
        assert probe.spin_until(lambda: pub.get_subscription_count() > 0
                                and probe.node.count_publishers(
                                    "/effort_controller/commands") > 0, 60)
        probe.spin_until(lambda: False, 0.3)
        for _ in range(20):  # states, each answered by the control law
            ns, t_last = send()
            assert probe.spin_until(lambda ns=ns: answered(ns), 10)
        n_ctl = len(probe.commands)
        # the states stop: the safe command, tagged with the last state, after the timeout
        want = _gravity_hold(hand, obj, sent[ns], limit)
        assert probe.spin_until(lambda: len(probe.commands) > n_ctl, STATE_TIMEOUT + DELIVERY)
        t_safe, tag, tau = probe.commands[n_ctl]
        print(f"safe command {t_safe - t_last:.3f} s after the last state (state_timeout "
              f"{STATE_TIMEOUT} s)")
        assert tag == ns
        np.testing.assert_allclose(tau, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
        assert t_safe - t_last >= STATE_TIMEOUT  # never before the timeout
        # ... reported at ERROR on /diagnostics while the states stay away
        assert probe.spin_until(lambda: any(
            lv == 2 and "state_timeout" in kv.get("active_fallback_names", "")
            for lv, kv in probe.controller_status()), 10), probe.controller_status()[-3:]
        # the states come back: the control law again, the error ends
        for _ in range(5):
            ns, _t = send()
            assert probe.spin_until(lambda ns=ns: answered(ns), 10)
        _, tag, tau = probe.commands[-1]
        assert tag == ns and not np.allclose(tau, _gravity_hold(hand, obj, sent[ns], limit))
        t_back = time.monotonic()
        # SIGTERM while states still come: the last command out is the safe command
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            ns, _t = send()
            probe.spin_until(lambda ns=ns: answered(ns), 1.0)
        ctl.send_signal(signal.SIGTERM)
        t_term = time.monotonic()
        end = time.monotonic() + 15
        while ctl.poll() is None and time.monotonic() < end:
            send()
            probe.spin_until(lambda: False, 0.01)
        probe.spin_until(lambda: False, 1.0)  # what is still in flight
        assert ctl.poll() == 0, f"exit {ctl.poll()}"
        after = [c for c in probe.commands if c[0] > t_term]
        assert after, "nothing published after SIGTERM"
        _, tag, tau = after[-1]
        np.testing.assert_allclose(tau, _gravity_hold(hand, obj, sent[tag], limit), rtol=1e-9,
                                   atol=1e-9 * np.abs(tau).max())
        statuses = probe.controller_status(since=t_back)
        assert any(lv == 2 and "shutdown" in kv.get("active_fallback_names", "")
                   for lv, kv in statuses), statuses[-3:]
        assert any(lv < 2 and "state_timeout" not in kv.get("active_fallback_names", "")
                   for lv, kv in statuses), "the state timeout did not end"  # states back
    finally:
        stop(ctl)
    fallbacks, safe = exit_report(log)
    fired = re.search(r"fallback state_timeout active: no joint state for ([0-9.]+) s",
                      log.read_text(encoding="utf-8", errors="replace"))
    assert fired is not None
    age = float(fired.group(1))
    print(f"fallback activations {fallbacks}, safe commands {safe}; the first safe command "
          f"went out with the last state {age} s old")
    assert STATE_TIMEOUT < age <= STATE_TIMEOUT + MARGIN
    assert fallbacks.get("state_timeout", 0) >= 1 and fallbacks.get("shutdown") == 1


# -- (d) stale normals beyond sensor_max_age ---------------------------------------------------
def test_stale_normals_fall_back_as_documented(ros_env: dict[str, str], probe: Probe,
                                               tmp_path: Path) -> None:
    """Normals at stamps 0 and 0.3 s, states every 10 ms: fresh while at most sensor_max_age
    (0.05 s) old, then held (normals_held) until normals_max_age (0.2 s), then the IPC
    springs, fresh again from 0.3 s. The commands equal the core loop's fed the same
    inputs, bit for bit, and the exit report counts one activation of each fallback."""
    from ipc_core.io.cloud_layout import NORMAL_FIELDS, pack_normals
    from ipc_ros_common.cdr import CloudCodec

    twin = CoreTwin(probe, sensor_max_age=0.05, normals_max_age=0.2, state_timeout=10.0)
    hand, cloud, loop = twin.hand, twin.cloud, twin.loop
    assert cloud[2].all()
    enc = CloudCodec(NORMAL_FIELDS, "world")
    log = tmp_path / "ipc_controller.log"
    ctl = start(controller_cmd(*twin.params), ros_env, log)
    rng = np.random.default_rng(7)
    try:
        twin.wait_matched()
        for k in range(36):  # the last state pairs with the cloud of 0.3 s, 0.05 s old
            ns = 10_000_000 * k
            if k in (0, 30):  # the cloud well before the state it pairs with
                twin.pub_n.publish(enc.encode(ns, pack_normals(*cloud)))
                loop.offer_normals(ns, cloud)
                probe.spin_until(lambda: False, 0.3)
            q, qd = twin.perturbed(rng)
            tag, tau, want = twin.answer(k, ns, q, qd, _state_bytes(hand, ns, q, qd))
            assert tag == ns
            assert np.array_equal(tau, want.tau), f"state {k}: the node differs from the core"
    finally:
        code = stop(ctl)
    fallbacks, safe = exit_report(log)
    core = {k: f.activations for k, f in loop.health.fallbacks.items() if f.activations}
    print(f"graph fallback activations {fallbacks}, core {core}")
    assert code == 0
    assert core["normals_held"] == 1 and core["ipc_springs"] == 1, core
    for name in ("normals_held", "ipc_springs"):
        assert fallbacks.get(name) == core[name], (name, fallbacks, core)


# -- the geometry source pairs the object pose the same way ---------------------------------------
def test_geometry_normals_pair_the_latest_pose_not_newer_than_the_state(
        ros_env: dict[str, str], probe: Probe, tmp_path: Path) -> None:
    """surface_normals (geometry, latest): each joint state with the latest object pose not
    newer than it within sensor_max_age (0.05 s), the cloud stamped as the state and equal
    to the core extractor's; no cloud for a state whose poses are all stale or newer."""
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState, PointCloud2

    from ipc_core.io.cloud_layout import pack_normals
    from ipc_core.model.dh_kinematics import hand_tips_and_jacobian
    from ipc_core.sim.normals import NormalExtractor, NormalsConfig

    hand, obj, initial = _setup()
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                     reliability=ReliabilityPolicy.RELIABLE)
    pub_pose = probe.node.create_publisher(PoseStamped, "/hand_sim/object_pose", qos)
    pub_js = probe.node.create_publisher(JointState, "/joint_states", qos)
    clouds: list[tuple[int, bytes]] = []
    probe.node.create_subscription(
        PointCloud2, "/surface_normals",
        lambda m: clouds.append((m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec,
                                 bytes(m.data))), qos)
    cmd = [sys.executable, "-m", "surface_normals_pkg.surface_normals_node", "--ros-args",
           "--params-file", str(REPO / "surface_normals_pkg/config/surface_normals.yaml"),
           "-p", "use_sim_time:=false", "-p", "source:=geometry", "-p", "sensor_max_age:=0.05"]
    proc = start(cmd, ros_env, tmp_path / "surface_normals.log")
    ref = NormalExtractor(NormalsConfig(n_fingers=hand.n_fingers, source="geometry"), obj,
                          hand.tip_radius)
    poses: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def pose(ns: int, offset: float) -> None:
        pos = np.asarray(initial.object_pos, dtype=float) + [offset, 0.0, 0.0]
        quat = np.asarray(initial.object_quat, dtype=float)
        msg = PoseStamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        p, o = msg.pose.position, msg.pose.orientation
        p.x, p.y, p.z = (float(v) for v in pos)
        o.w, o.x, o.y, o.z = (float(v) for v in quat)
        poses[ns] = (pos, quat)
        pub_pose.publish(msg)
        probe.spin_until(lambda: False, 0.3)  # delivered before the states that follow

    def state(ns: int, with_pose: int | None) -> None:
        q = initial.q + 1e-3 * (ns // 10_000_000)
        n = len(clouds)
        pub_js.publish(_state_bytes(hand, ns, q, np.zeros(hand.n_joints)))
        if with_pose is None:  # stale: no cloud (waited for a while)
            probe.spin_until(lambda: len(clouds) > n, 1.0)
            assert len(clouds) == n, f"a cloud for state {ns} without a fresh pose"
            return
        assert probe.spin_until(lambda: len(clouds) > n, 10), f"no cloud for state {ns}"
        stamp, data = clouds[-1]
        tips, _ = hand_tips_and_jacobian(hand.fingers, q)
        res = ref.from_geometry(*poses[with_pose], tips, ns * 1e-9)
        assert stamp == ns
        assert data == pack_normals(res.points, res.normals, res.valid), ns

    try:
        assert probe.spin_until(lambda: pub_js.get_subscription_count() > 0
                                and pub_pose.get_subscription_count() > 0
                                and probe.node.count_publishers("/surface_normals") > 0, 60)
        probe.spin_until(lambda: False, 0.3)
        pose(0, 0.0)
        for k in range(1, 6):  # up to 0.05 s after the pose
            state(10_000_000 * k, 0)
        state(60_000_000, None)  # 0.06 s: stale
        pose(100_000_000, 0.01)  # a newer pose ...
        state(90_000_000, None)  # ... does not pair with an older state (0.09 s)
        state(120_000_000, 100_000_000)
    finally:
        stop(proc)
