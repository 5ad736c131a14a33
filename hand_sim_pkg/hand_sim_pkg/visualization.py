"""What RViz needs from ``hand_sim``: the hand's URDF and the scene as world-posed markers.

* ``robot_description`` (std_msgs/String, reliable, transient local, depth 1: the QoS of
  robot_state_publisher, so that a late subscriber such as RViz's RobotModel display
  still gets it): the URDF of the hand-only MuJoCo model
  (:func:`ipc_core.model.urdf.urdf_from_model`); the grasped object is not part of the
  robot.
* ``hand_sim/scene_markers`` (visualization_msgs/MarkerArray): every geom of the
  simulation model (palm, finger links with their fingertip caps, object) as primitives
  posed in ``world`` (:mod:`ipc_core.sim.scene`), so that RViz with Fixed Frame ``world``
  shows the moving hand without a TF tree. A steady-clock (wall) timer publishes them at
  :data:`SCENE_MARKERS_RATE` while somebody subscribes; each message is stamped with the
  simulation time of the state it shows (the stamp of that state's ``/joint_states``).

Marker ``ns`` is the geom's name and ``id`` the primitive within it: 0 the geom itself, 1
and 2 a capsule's end spheres at +/- its half length along the geom's z axis.
"""

from __future__ import annotations

import mujoco
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

from ipc_core.loop.simulation_loop import stamp_ns_of
from ipc_core.model.hand_description import HandDescription
from ipc_core.model.mjcf import build_mjcf
from ipc_core.model.urdf import urdf_from_model
from ipc_core.sim.scene import ScenePrimitive, primitive_poses, scene_primitives
from ipc_core.sim.simulation import HandSimulation
from ipc_ros_common.node_runtime import watched_publisher

ROBOT_DESCRIPTION_TOPIC = "robot_description"
SCENE_MARKERS_TOPIC = "hand_sim/scene_markers"
#: scene marker messages per wall second while subscribed [Hz] (a display's rate)
SCENE_MARKERS_RATE = 30.0
WORLD_FRAME = "world"

ROBOT_DESCRIPTION_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                                   reliability=ReliabilityPolicy.RELIABLE,
                                   durability=DurabilityPolicy.TRANSIENT_LOCAL)
SCENE_MARKERS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                               reliability=ReliabilityPolicy.RELIABLE)

_MARKER_TYPES = {"sphere": Marker.SPHERE, "box": Marker.CUBE, "cylinder": Marker.CYLINDER}


def robot_description(hand: HandDescription) -> str:
    """The URDF of ``hand`` (the hand-only model the controller uses; no object)."""
    model = mujoco.MjModel.from_xml_string(build_mjcf(hand))
    return urdf_from_model(model, hand.name)


def _primitive_ids(model: mujoco.MjModel, prims: list[ScenePrimitive]
                   ) -> list[tuple[str, int]]:
    """(ns, id) of each primitive: the geom's name, 0 for the geom, 1, 2 for its caps."""
    ids = []
    for p in prims:
        geom = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, p.geom) or f"geom{p.geom}"
        ids.append((geom, 0 if p.offset == 0.0 else (1 if p.offset > 0.0 else 2)))
    return ids


class SceneMarkers:
    """The scene's markers, built once; :meth:`update` only moves them.

    Args:
        model: the simulation model (hand and object).
        frame_id: the frame every marker is posed in.
    """

    def __init__(self, model: mujoco.MjModel, frame_id: str = WORLD_FRAME) -> None:
        self.model = model
        # a data of its own: the simulator's MjData may hold the next step's half-done
        # kinematics (prepare_step) or positions newer than its geom poses (after mj_step)
        self.data = mujoco.MjData(model)
        self.prims = scene_primitives(model)
        self.msg = MarkerArray()
        for (ns, mid), p in zip(_primitive_ids(model, self.prims), self.prims, strict=True):
            mk = Marker()
            mk.header.frame_id = frame_id
            mk.ns, mk.id, mk.type, mk.action = ns, mid, _MARKER_TYPES[p.shape], Marker.ADD
            mk.scale.x, mk.scale.y, mk.scale.z = (float(v) for v in p.scale)
            mk.color.r, mk.color.g, mk.color.b, mk.color.a = (float(v) for v in p.rgba)
            self.msg.markers.append(mk)

    def update(self, qpos: np.ndarray, stamp_ns: int) -> MarkerArray:
        """The markers at generalized positions ``qpos`` (nq,), stamped ``stamp_ns``."""
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        pos, quat = primitive_poses(self.model, self.data, self.prims)
        sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
        for mk, p, q in zip(self.msg.markers, pos.tolist(), quat.tolist(), strict=True):
            mk.header.stamp.sec, mk.header.stamp.nanosec = sec, nanosec
            pose = mk.pose
            pose.position.x, pose.position.y, pose.position.z = p
            o = pose.orientation
            o.w, o.x, o.y, o.z = q
        return self.msg


class SimulationView:
    """The RViz publications of a ``hand_sim`` node (see the module docstring).

    Args:
        node: the node that publishes.
        sim: the simulation it shows (read in the timer: the state last published).
        hand: the hand (its URDF goes on ``robot_description``).
    """

    def __init__(self, node: Node, sim: HandSimulation, hand: HandDescription) -> None:
        self.sim = sim
        self.pub_description = node.create_publisher(String, ROBOT_DESCRIPTION_TOPIC,
                                                     ROBOT_DESCRIPTION_QOS)
        self.pub_description.publish(String(data=robot_description(hand)))
        self.markers = SceneMarkers(sim.model)
        self.pub_markers, self.watch = watched_publisher(node, MarkerArray,
                                                         SCENE_MARKERS_TOPIC,
                                                         SCENE_MARKERS_QOS)
        self.published = 0
        # wall time: RViz wants a steady picture whatever the simulation's speed, and a
        # paused or lockstep-stalled simulation still answers a newly opened display
        self.timer = node.create_timer(1.0 / SCENE_MARKERS_RATE, self._tick,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _tick(self) -> None:
        if not self.watch.any:
            return
        sim = self.sim
        self.pub_markers.publish(self.markers.update(sim.data.qpos, stamp_ns_of(sim.time)))
        self.published += 1
