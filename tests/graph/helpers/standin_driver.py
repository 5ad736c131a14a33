"""A stand-in for a real hand driver and an object tracker, for the graph tests.

An rclpy node, in its own process, that behaves like a ros2_control hand with a
JointGroupEffortController and a vision pipeline beside it, not like ``hand_sim``:

* it steps :class:`ipc_core.sim.simulation.HandSimulation` in real time (the wall clock),
  applying the last command received between states (zero-order hold, any tag ignored);
* it publishes ``/joint_states`` at ``--state-rate`` with a seeded random jitter of each
  publication time (uniform in +-``--jitter`` periods), stamped with the sim time;
* it publishes ``/surface_normals`` at ``--normals-rate`` from the object geometry (the
  core's geometry extractor on the true object pose and the fingertips), stamped with the
  sim time it was computed at: not the stamp of any joint state;
* before the first command it does not step (the grasp would run unsqueezed) and
  re-publishes the initial state;
* when this process falls more than two state periods behind the wall clock (a stall of a
  loaded machine), the simulated world pauses with it instead of catching up in one burst
  of open-loop steps that no controller could see (``hand_sim`` drops a backlog alike): a
  real hand's physics never stalls, the controller then sees a late state.

* with ``--driver-names``, ``/joint_states`` lists the hand's joints in a seeded shuffled
  order with extra joints of other devices interleaved (NaN and absurd values: a
  controller must ignore them, not check them), as a driver of a hand on an arm does; with
  ``--command-order``, the command is read in that joint order (the controller's
  ``joints`` parameter), as a JointGroupEffortController's ``joints`` list.

It ends by itself when the simulation reaches ``--duration`` sim seconds after the first
command (or ``--wall-limit`` wall seconds passed) and writes what it measured to ``--out``
(JSON): the object's largest displacement from its pose at the first command, the fewest
fingers in contact at a state once object gravity is on, states published, commands
received.
"""

from __future__ import annotations

import argparse
import json
import threading
import time
from typing import Any

import numpy as np

# joints of other devices a driver may list beside the hand's (an arm, a wrist)
EXTRA_JOINTS = ("arm_shoulder", "arm_elbow", "wrist_pitch")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="sim s after the 1st command")
    ap.add_argument("--wall-limit", type=float, default=60.0,
                    help="end after this many wall s of stepping in any case")
    ap.add_argument("--state-rate", type=float, default=200.0, help="joint states [Hz]")
    ap.add_argument("--jitter", type=float, default=0.3, help="+- fraction of the period")
    ap.add_argument("--normals-rate", type=float, default=30.0, help="normals [Hz], 0 = none")
    ap.add_argument("--gravity-on-at", type=float, default=0.5,
                    help="object gravity on at this sim time [s]")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--start-timeout", type=float, default=60.0,
                    help="give up if no command came within this [wall s]")
    ap.add_argument("--driver-names", action="store_true",
                    help="joint states in a shuffled order, with extra joints")
    ap.add_argument("--command-order", default="",
                    help="comma-separated joint names of the command (default: the hand's)")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState, PointCloud2
    from std_msgs.msg import Float64MultiArray

    from ipc_core.io.cloud_layout import NORMAL_FIELDS, pack_normals
    from ipc_core.model.dh_kinematics import hand_tips_and_jacobian
    from ipc_core.model.hand_description import thesis_hand
    from ipc_core.model.objects import ObjectSpec
    from ipc_core.sim.normals import NormalExtractor, NormalsConfig
    from ipc_core.sim.simulation import HandSimulation
    from ipc_ros_common.cdr import CloudCodec, JointStateCodec

    hand = thesis_hand()
    obj = ObjectSpec()
    sim = HandSimulation(hand, obj)
    nj, dt = hand.n_joints, hand.timestep
    extractor = NormalExtractor(NormalsConfig(n_fingers=hand.n_fingers, source="geometry"),
                                obj, hand.tip_radius)
    rng = np.random.default_rng(args.seed)

    rclpy.init()
    node = rclpy.create_node("standin_driver")
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                     reliability=ReliabilityPolicy.RELIABLE)
    pub_js = node.create_publisher(JointState, "/joint_states", qos)
    pub_n = node.create_publisher(PointCloud2, "/surface_normals", qos)
    names = list(hand.joint_names)
    state_perm = np.arange(nj)
    n_extra = 0
    if args.driver_names:
        names += list(EXTRA_JOINTS)
        n_extra = len(EXTRA_JOINTS)
        state_perm = np.random.default_rng(args.seed + 1).permutation(len(names))
        names = [names[i] for i in state_perm]
    extra_values = np.tile([np.nan, 1e12, -np.inf], n_extra)[:n_extra]
    enc_js = JointStateCodec(tuple(names))
    order = args.command_order.split(",") if args.command_order else list(hand.joint_names)
    if sorted(order) != sorted(hand.joint_names):
        raise SystemExit(f"--command-order must be a permutation of {hand.joint_names}")
    cmd_to_hand = np.argsort([hand.joint_names.index(j) for j in order])  # tau = data[.]
    enc_n = CloudCodec(NORMAL_FIELDS, "world")
    lock = threading.Lock()
    got: dict[str, Any] = {"tau": None, "commands": 0, "bad": 0, "first": None}

    def on_cmd(msg: Float64MultiArray) -> None:
        data = np.asarray(msg.data, dtype=float)
        if data.size != nj or not np.all(np.isfinite(data)):
            got["bad"] += 1
            return
        with lock:
            got["tau"] = data[cmd_to_hand]
            got["commands"] += 1
            if got["first"] is None:
                got["first"] = time.monotonic()

    node.create_subscription(Float64MultiArray, "/effort_controller/commands", on_cmd, qos)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    spinner = threading.Thread(target=ex.spin, daemon=True)
    spinner.start()

    period = 1.0 / args.state_rate
    n_period = 1.0 / args.normals_rate if args.normals_rate > 0 else float("inf")

    def stamp() -> int:
        return int(round(sim.time * 1e9))

    def publish_state() -> None:
        values = [np.concatenate([v, extra_values])[state_perm]
                  for v in (sim.q, sim.qd, sim.applied_torque[:nj])]
        pub_js.publish(enc_js.encode(stamp(), *values))

    def publish_normals() -> None:
        tips, _ = hand_tips_and_jacobian(hand.fingers, sim.q.copy())
        res = extractor.from_geometry(sim.object_pos.copy(), sim.object_quat.copy(), tips,
                                      sim.time)
        pub_n.publish(enc_n.encode(stamp(), pack_normals(res.points, res.normals, res.valid)))

    out: dict[str, Any] = {"status": "no command"}
    try:
        # until the first command: the initial state (and its normals), no physics
        deadline = time.monotonic() + args.start_timeout
        while got["first"] is None and time.monotonic() < deadline:
            publish_state()
            publish_normals()
            time.sleep(period)
        if got["first"] is not None:
            out = run(args, sim, got, lock, rng, period, n_period, dt, publish_state,
                      publish_normals)
    finally:
        with open(args.out, "w", encoding="utf-8") as fh:
            json.dump(out, fh, indent=1)
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def run(args: argparse.Namespace, sim: Any, got: dict[str, Any], lock: threading.Lock,
        rng: np.random.Generator, period: float, n_period: float, dt: float,
        publish_state: Any, publish_normals: Any) -> dict[str, Any]:
    """The real-time loop: physics on the wall clock, states and normals on their schedules."""
    pos0 = sim.object_pos.copy()
    t0 = t_start = time.monotonic()  # t0: the wall time of sim time 0 (moves at a pause)
    k_state, k_normals = 1, 1
    next_state = t0 + period * (1 + rng.uniform(-args.jitter, args.jitter))
    next_normals = t0 + n_period
    moved, states, late, paused = 0.0, 0, 0, 0
    fingers_min = sim.hand.n_fingers
    intervals: list[float] = []
    last_pub = t0
    gravity = False
    status = "done"
    while True:
        now = time.monotonic()
        if sim.time >= args.duration:
            break
        if now - t_start >= args.wall_limit:
            status = "wall limit"
            break
        with lock:
            tau = got["tau"]
        if now - t0 - sim.time > 2 * period:  # stalled: the world paused meanwhile
            t0 = now - sim.time
            paused += 1
        # the physics follows the wall clock, each step with the last command received
        n = 0
        while sim.time + 0.5 * dt <= now - t0 and n < 100:
            if not gravity and sim.time >= args.gravity_on_at:
                sim.set_object_gravity(True)
                gravity = True
            sim.step(tau)
            n += 1
        if n == 100:
            late += 1
        if now >= next_state:
            publish_state()
            states += 1
            intervals.append(now - last_pub)
            last_pub = now
            moved = max(moved, float(np.linalg.norm(sim.object_pos - pos0)))
            if gravity:
                fingers = {f for f in sim.contacts().finger.tolist() if f >= 0}
                fingers_min = min(fingers_min, len(fingers))
            k_state += 1
            next_state = t0 + period * (k_state + rng.uniform(-args.jitter, args.jitter))
        if now >= next_normals:
            publish_normals()
            k_normals += 1
            next_normals = t0 + n_period * k_normals
        wake = min(next_state, next_normals, t0 + sim.time + dt)
        time.sleep(max(0.0, wake - time.monotonic()))
    iv = np.array(intervals[1:]) if len(intervals) > 1 else np.array([period])
    return {"status": status, "sim_time": sim.time, "states": states,
            "commands": got["commands"], "bad_commands": got["bad"],
            "max_object_displacement": moved,
            "final_object_displacement": float(np.linalg.norm(sim.object_pos - pos0)),
            "min_fingers_in_contact": fingers_min,
            "object_gravity": gravity, "physics_backlog_ticks": late, "pauses": paused,
            "state_interval_s": {"median": float(np.median(iv)), "min": float(iv.min()),
                                 "max": float(iv.max())}}


if __name__ == "__main__":
    raise SystemExit(main())
