"""The simulator's state messages (the encode half of the node's decode -> loop -> encode).

Each state goes out pre-serialized (``ipc_ros_common.cdr``: a Python message object costs
several times the CPU), all stamped with the state's sim time: ``/joint_states`` first (the
controller's critical-path input; its normals come from the previous state's contacts),
then ``/clock`` (the disturbance answers it; every ``clock_every`` states), the contacts and
the object pose (built only while somebody subscribes: the normals node, a recorder).
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState, PointCloud2

from ipc_core.io.cloud_layout import CONTACT_FIELDS
from ipc_core.sim.simulation import HandSimulation
from ipc_ros_common.cdr import CloudCodec, JointStateCodec, StampedDoublesCodec, encode_clock
from ipc_ros_common.node_runtime import watched_publisher
from ipc_ros_common.qos import OVERRIDES, control_publisher

STATE_QOS = control_publisher()  # ipc_ros_common.qos: RELIABLE, KEEP_LAST 100


class StatePublisher:
    """The publishers of the per-state topics of ``node`` and their counts (``published``).

    Args:
        node: the node.
        sim: the simulation whose state goes out.
        clock_every: ``/clock`` every this many states (>= 1; the final state always).
        lockstep: count the states by step (a re-published state 0 keeps its clock), else
            by state published (with ``state_rate`` a state is not every step).
    """

    def __init__(self, node: Node, sim: HandSimulation, clock_every: int, lockstep: bool
                 ) -> None:
        self.sim = sim
        self.nj = sim.hand.n_joints
        self.clock_every = clock_every
        self.lockstep = lockstep
        self.pub_js = node.create_publisher(JointState, "joint_states", STATE_QOS,
                                            qos_overriding_options=OVERRIDES)
        self.pub_clock = node.create_publisher(Clock, "/clock", STATE_QOS)
        self.pub_pose, self.pose_watch = watched_publisher(node, PoseStamped,
                                                           "hand_sim/object_pose", STATE_QOS)
        self.pub_contacts, self.contacts_watch = watched_publisher(
            node, PointCloud2, "hand_sim/contacts", STATE_QOS)
        self.enc_js = JointStateCodec(list(sim.hand.joint_names))
        self.enc_pose = StampedDoublesCodec(7, "world")
        self.enc_cloud = CloudCodec(CONTACT_FIELDS, "world")
        self._pose_buf = np.empty(7)
        self.published = {"/joint_states": 0, "/clock": 0, "/hand_sim/object_pose": 0,
                          "/hand_sim/contacts": 0}

    def joint_state(self, ns: int) -> None:
        """``/joint_states`` of the current state, stamped ``ns``."""
        sim = self.sim
        self.pub_js.publish(self.enc_js.encode(ns, sim.q, sim.qd,
                                               sim.applied_torque[: self.nj]))

    def rest(self, ns: int, steps: int, final: bool) -> None:
        """After :meth:`joint_state`: the clock (when due), the contacts and the pose."""
        sim, pub = self.sim, self.published
        k = steps if self.lockstep else pub["/joint_states"]
        pub["/joint_states"] += 1
        if self.clock_every == 1 or k % self.clock_every == 0 or final:
            self.pub_clock.publish(encode_clock(ns))
            pub["/clock"] += 1
        if self.contacts_watch.any:
            self.pub_contacts.publish(self.enc_cloud.encode(ns, sim.contact_rows().tobytes()))
            pub["/hand_sim/contacts"] += 1
        if self.pose_watch.any:
            pos, quat = sim.object_pos, sim.object_quat
            pb = self._pose_buf
            pb[:3] = pos
            pb[3:6] = quat[1:]  # geometry_msgs order x, y, z, w
            pb[6] = quat[0]
            self.pub_pose.publish(self.enc_pose.encode(ns, pb))
            pub["/hand_sim/object_pose"] += 1
