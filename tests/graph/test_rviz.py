"""What RViz reads from a running graph: /robot_description and the scene markers."""

from __future__ import annotations

import threading
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest
import yaml

from ipc_bringup.graph import GraphOptions, run_graph

pytestmark = pytest.mark.graph
REPO = Path(__file__).resolve().parents[2]
#: marker poses against MuJoCo's geom poses: both come from the same float64 state through
#: a few products, and the orientation through one quaternion round trip
POSE_TOL = 1e-9
#: wall-time bound of the probe's wait for the graph run [s]
RUN_BOUND_S = 180.0


def _stamp_ns(header: Any) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


class _Observation:
    """A short default launch, watched by a node of the test's own: the joint states and
    object poses by stamp, the scene markers, and /robot_description subscribed (transient
    local) only after the first joint state, i.e. after hand_sim published it."""

    def __init__(self, env: dict[str, str]) -> None:
        import rclpy
        from geometry_msgs.msg import PoseStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import (
            DurabilityPolicy,
            HistoryPolicy,
            QoSProfile,
            ReliabilityPolicy,
        )
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String
        from visualization_msgs.msg import MarkerArray

        self.states: dict[int, tuple[list[str], np.ndarray]] = {}
        self.poses: dict[int, np.ndarray] = {}
        self.markers: list[Any] = []
        self.descriptions: list[str] = []
        ctx = rclpy.Context()
        rclpy.init(context=ctx)
        node = rclpy.create_node("rviz_probe", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                         reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        late: list[Any] = []

        def on_state(msg: Any) -> None:
            self.states[_stamp_ns(msg.header)] = (list(msg.name),
                                                  np.array(msg.position, dtype=float))
            if not late:
                late.append(node.create_subscription(
                    String, "/robot_description",
                    lambda m: self.descriptions.append(m.data), latched))

        def on_pose(msg: Any) -> None:
            p, o = msg.pose.position, msg.pose.orientation
            self.poses[_stamp_ns(msg.header)] = np.array([p.x, p.y, p.z, o.w, o.x, o.y, o.z])

        node.create_subscription(JointState, "/joint_states", on_state, qos)
        node.create_subscription(PoseStamped, "/hand_sim/object_pose", on_pose, qos)
        node.create_subscription(MarkerArray, "/hand_sim/scene_markers",
                                 self.markers.append, qos)
        opts = GraphOptions(scenario="rotz", duration=1.0, quiet=True, timeout=150.0)
        result: dict[str, Any] = {}
        runner = threading.Thread(target=lambda: result.update(run_graph(opts, env)),
                                  daemon=True)
        try:
            runner.start()
            end = time.monotonic() + RUN_BOUND_S
            while runner.is_alive() and time.monotonic() < end:
                ex.spin_once(timeout_sec=0.01)
            runner.join(timeout=max(0.0, end - time.monotonic()))
            for _ in range(20):  # what is still in flight
                ex.spin_once(timeout_sec=0.01)
        finally:
            ex.shutdown()
            node.destroy_node()
            rclpy.try_shutdown(context=ctx)
        assert not runner.is_alive(), "the graph run did not end within its bound"
        assert result.get("status") == "done", result
        self.result = result


def test_robot_description_is_urdf_with_the_joint_states_names(ros_env) -> None:  # noqa: ANN001
    obs = _Observation(ros_env)
    assert obs.descriptions, "no /robot_description for a transient-local late subscriber"
    from ipc_core.model.hand_description import thesis_hand

    robot = ET.fromstring(obs.descriptions[-1])
    assert robot.tag == "robot" and robot.get("name") == thesis_hand().name
    links = {lk.get("name") for lk in robot.iter("link")}
    joints = list(robot.iter("joint"))
    children = [j.find("child").get("link") for j in joints]
    for j in joints:  # a tree over the declared links: each link the child of one joint
        assert j.find("parent").get("link") in links and j.find("child").get("link") in links
    assert len(children) == len(set(children)) == len(links) - 1
    movable = [j.get("name") for j in joints if j.get("type") != "fixed"]
    names = {tuple(n) for n, _ in obs.states.values()}
    assert len(names) == 1, names
    (js_names,) = names
    assert len(js_names) == 16
    assert sorted(movable) == sorted(js_names) and len(set(movable)) == len(movable)


def _local_model() -> Any:
    from ipc_core.model.hand_description import thesis_hand
    from ipc_core.model.objects import ObjectSpec
    from ipc_core.sim.simulation import HandSimulation

    return mujoco.MjModel.from_xml_string(HandSimulation(thesis_hand(), ObjectSpec()).xml)


def test_scene_markers_poses_equal_mujocos_geom_poses(ros_env) -> None:  # noqa: ANN001
    obs = _Observation(ros_env)
    model = _local_model()
    data = mujoco.MjData(model)
    obj = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "object")
    oadr = int(model.jnt_qposadr[obj])
    geoms = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in range(model.ngeom)}
    assert len(obs.markers) >= 5, f"{len(obs.markers)} scene marker messages"
    compared, stamps = 0, set()
    worst = 0.0
    for arr in obs.markers:
        stamp = _stamp_ns(arr.markers[0].header)
        assert all(_stamp_ns(mk.header) == stamp for mk in arr.markers)
        assert {mk.header.frame_id for mk in arr.markers} == {"world"}
        assert {mk.ns for mk in arr.markers} == geoms  # every geom of the scene
        if stamp not in obs.states or stamp not in obs.poses:
            continue  # a state the probe's subscriptions did not get (e.g. not yet matched)
        names, q = obs.states[stamp]
        for name, value in zip(names, q, strict=True):
            j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            data.qpos[model.jnt_qposadr[j]] = value
        data.qpos[oadr:oadr + 7] = obs.poses[stamp]
        mujoco.mj_kinematics(model, data)
        for mk in arr.markers:
            g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, mk.ns)
            rot = data.geom_xmat[g].reshape(3, 3)
            pos = data.geom_xpos[g].copy()
            if mk.id:  # a capsule's end sphere, at +/- the half length along the geom's z
                assert model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE, mk.ns
                pos += (1.0 if mk.id == 1 else -1.0) * model.geom_size[g][1] * rot[:, 2]
            p, o = mk.pose.position, mk.pose.orientation
            got_rot = np.zeros(9)
            mujoco.mju_quat2Mat(got_rot, np.array([o.w, o.x, o.y, o.z]))
            err = max(np.abs(np.array([p.x, p.y, p.z]) - pos).max(),
                      np.abs(got_rot.reshape(3, 3) - rot).max())
            assert err < POSE_TOL, (mk.ns, mk.id, stamp, err)
            worst = max(worst, err)
        compared += 1
        stamps.add(stamp)
    print(f"{compared} of {len(obs.markers)} marker arrays compared "
          f"({len(stamps)} states), worst pose difference {worst:.3g}")
    assert compared >= 3 and len(stamps) >= 2, (compared, stamps)


def test_rviz_configuration_shows_the_scene_and_the_controller_in_world() -> None:
    config = yaml.safe_load((REPO / "hand_sim_pkg/rviz/ipc_hand.rviz").read_text())
    manager = config["Visualization Manager"]
    assert manager["Global Options"]["Fixed Frame"] == "world"
    topics = {d["Topic"]["Value"]: d for d in manager["Displays"]
              if d["Class"] == "rviz_default_plugins/MarkerArray"}
    assert set(topics) == {"/hand_sim/scene_markers", "/ipc_controller/markers"}
    assert all(d["Enabled"] and d["Topic"]["Reliability Policy"] == "Reliable"
               for d in topics.values())
