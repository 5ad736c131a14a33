"""A lockstep run's rosbag2 bag back into the arrays of the in-process runner's recording."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import yaml
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from ipc_bringup.graph import topic_name
from ipc_core.io.cloud_layout import (
    CONTACT_FINGER,
    CONTACT_FORCE_NORMAL,
    CONTACT_WIDTH,
    unpack_normals,
)
from ipc_core.loop.scenario import desired_pose
from ipc_core.model.rotations import mat_to_quat, quat_to_mat


def bag_custom_data(bag: str | Path) -> dict[str, str]:
    """The ``custom_data`` of a bag's metadata ({} when it has none)."""
    meta = yaml.safe_load((Path(bag) / "metadata.yaml").read_text(encoding="utf-8"))
    return dict(meta["rosbag2_bagfile_information"].get("custom_data") or {})


def read_bag_arrays(bag: str | Path, scenario: Any, timestep: float,
                    n_fingers: int = 4, namespace: str | None = None) -> dict[str, Any]:
    """Read a lockstep run's bag back into the arrays of ``runner.Recording.arrays``.

    Row k is the controller tick at state k (k < round(duration / timestep)), as the
    in-process runner records: the state the controller saw (t, object pose, q, qd), what it
    computed and commanded (frame pose, impedance force/torque, internal forces, tau), the
    desired pose (initial virtual frame + the scenario's offset at t, as the controller
    sets it), the external wrench applied in the step from state k, object gravity /
    compensation flags, and the contacts after the step (published with state k+1):
    ``contact_force`` (sum of normal forces) and ``contact_count`` per finger.
    ``potential``, ``kinetic``, ``quat_error`` and ``saturated`` are not on any topic.

    Args:
        bag: the bag directory (recorded with diagnostics every tick).
        scenario: the ipc_core ``Scenario`` that was run (desired pose, event times).
        timestep: the simulation timestep [s].
        n_fingers: the hand's number of fingers (columns of the contact arrays).
        namespace: the graph's namespace (None: the one the bag's ``custom_data`` names,
            else the root).

    Returns:
        Key -> array with one row per controller tick.

    Raises:
        RuntimeError: the bag holds fewer states than the duration, or a state without the
            controller's output, its wrench or internal forces, or the object's pose.
    """
    ts = get_typestore(Stores.ROS2_JAZZY)
    steps = int(round(scenario.duration / timestep))

    def ns_of(stamp: Any) -> int:
        return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)

    js: dict[int, tuple[Any, Any]] = {}
    pose: dict[int, tuple[list[float], list[float]]] = {}
    cmd: dict[int, Any] = {}
    vf: list[tuple[int, list[float], list[float]]] = []
    wrench_obj: dict[int, list[float]] = {}
    internal: list[Any] = []
    ext: dict[int, list[float]] = {}
    contacts: dict[int, tuple[Any, Any]] = {}
    normals_at: dict[int, tuple[Any, Any, Any]] = {}
    want = {"/joint_states", "/hand_sim/object_pose", "/effort_controller/commands",
            "/ipc_controller/virtual_frame", "/ipc_controller/object_wrench",
            "/ipc_controller/internal_forces", "/hand_sim/external_wrench",
            "/hand_sim/contacts", "/surface_normals"}
    if namespace is None:
        namespace = bag_custom_data(bag).get("namespace", "")
    names = {topic_name(t, namespace): t for t in want}  # bag topic -> root name
    with Reader(Path(bag)) as reader:
        conns = [c for c in reader.connections if c.topic in names]
        for conn, _t, raw in reader.messages(connections=conns):
            msg = ts.deserialize_cdr(raw, conn.msgtype)
            topic = names[conn.topic]
            if topic == "/joint_states":
                js.setdefault(ns_of(msg.header.stamp),
                              (np.array(msg.position), np.array(msg.velocity)))
            elif topic == "/hand_sim/object_pose":
                p, o = msg.pose.position, msg.pose.orientation
                pose.setdefault(ns_of(msg.header.stamp),
                                ([p.x, p.y, p.z], [o.w, o.x, o.y, o.z]))
            elif topic == "/effort_controller/commands":
                label = msg.layout.dim[0].label if len(msg.layout.dim) else ""
                if label.startswith("joints@"):
                    cmd.setdefault(int(label[len("joints@"):]), np.array(msg.data))
            elif topic == "/ipc_controller/virtual_frame":
                p, o = msg.pose.position, msg.pose.orientation
                vf.append((ns_of(msg.header.stamp), [p.x, p.y, p.z], [o.w, o.x, o.y, o.z]))
            elif topic == "/ipc_controller/object_wrench":
                f, m = msg.wrench.force, msg.wrench.torque
                wrench_obj.setdefault(ns_of(msg.header.stamp), [f.x, f.y, f.z, m.x, m.y, m.z])
            elif topic == "/ipc_controller/internal_forces":
                internal.append(np.array(msg.data))
            elif topic == "/hand_sim/external_wrench":
                f, m = msg.wrench.force, msg.wrench.torque
                ext[ns_of(msg.header.stamp)] = [f.x, f.y, f.z, m.x, m.y, m.z]
            elif topic == "/hand_sim/contacts":
                # by the layout's columns: a tick without any contact is an empty cloud
                arr = np.frombuffer(bytes(msg.data), dtype="<f8").reshape(
                    msg.width * msg.height, CONTACT_WIDTH)
                contacts.setdefault(ns_of(msg.header.stamp),
                                    (arr[:, CONTACT_FINGER], arr[:, CONTACT_FORCE_NORMAL]))
            elif topic == "/surface_normals":
                normals_at.setdefault(ns_of(msg.header.stamp), unpack_normals(
                    bytes(msg.data), msg.width * msg.height))
    stamps = sorted(js)
    if len(stamps) < steps + 1:
        raise RuntimeError(f"bag {bag}: {len(stamps)} joint states, need {steps + 1}")
    stamps, after = stamps[:steps], stamps[1:steps + 1]
    # internal_forces has no header: its i-th message belongs to the i-th virtual_frame one
    internal_at = {vf[i][0]: internal[i] for i in range(min(len(vf), len(internal)))}
    vf_at = {ns: (p, q) for ns, p, q in reversed(vf)}
    missing = [ns for ns in stamps if ns not in vf_at or ns not in cmd]
    if missing:
        raise RuntimeError(f"bag {bag}: no controller output for {len(missing)} states (first "
                           f"t={missing[0] * 1e-9:.6f}s); record with diagnostics_every 1")
    for topic, have in (("/hand_sim/object_pose", pose),
                        ("/ipc_controller/object_wrench", wrench_obj),
                        ("/ipc_controller/internal_forces", internal_at)):
        lost = [ns for ns in stamps if ns not in have]
        if lost:
            raise RuntimeError(f"bag {bag}: no {topic} for {len(lost)} states (first "
                               f"t={lost[0] * 1e-9:.6f}s)")
    rec: dict[str, Any] = {"t": np.array(stamps, dtype=float) * 1e-9}
    rec["object_pos"] = np.array([pose[ns][0] for ns in stamps])
    rec["object_quat"] = np.array([pose[ns][1] for ns in stamps])
    rec["q"] = np.array([js[ns][0] for ns in stamps])
    rec["qd"] = np.array([js[ns][1] for ns in stamps])
    rec["frame_pos"] = np.array([vf_at[ns][0] for ns in stamps])
    rec["frame_quat"] = np.array([vf_at[ns][1] for ns in stamps])
    w = np.array([wrench_obj[ns] for ns in stamps])
    rec["force"], rec["torque"] = w[:, :3], w[:, 3:]
    rec["internal"] = np.array([internal_at[ns] for ns in stamps])
    rec["tau"] = np.array([cmd[ns] for ns in stamps])
    # the normals the controller used at state k: those stamped t_(k-1) (t_0 at k = 0)
    if all(ns in normals_at for ns in stamps[:-1]):
        used = [normals_at[stamps[max(k - 1, 0)]] for k in range(len(stamps))]
        rec["points"] = np.array([u[0] for u in used])
        rec["normals"] = np.array([u[1] for u in used])
        rec["normals_valid"] = np.array([float(u[2].all()) for u in used])
    # the desired pose: offsets from the initial virtual frame, as the controller plays them
    pos0, rot0 = rec["frame_pos"][0], quat_to_mat(rec["frame_quat"][0])
    des_p, des_q, cache = [], [], {}
    for t in rec["t"]:
        off = scenario.pose_offset(float(t))
        key = (*off[0], *off[1])
        if key not in cache:
            pd, rd = desired_pose(pos0, rot0, off[0], off[1])
            cache[key] = (np.asarray(pd, dtype=float), mat_to_quat(rd))
        des_p.append(cache[key][0])
        des_q.append(cache[key][1])
    rec["desired_pos"], rec["desired_quat"] = np.array(des_p), np.array(des_q)
    ext_times = sorted(ext)
    cur, j, ew = [0.0] * 6, 0, []
    for ns in stamps:  # the latest wrench stamped at or before the state
        while j < len(ext_times) and ext_times[j] <= ns:
            cur = ext[ext_times[j]]
            j += 1
        ew.append(cur)
    rec["external_wrench"] = np.array(ew, dtype=float)
    t = rec["t"]
    g_on, c_on = scenario.gravity_on_at, scenario.compensation_on_at
    rec["object_gravity"] = (t >= g_on - 1e-12).astype(float) if g_on is not None \
        else np.zeros(len(t))
    rec["compensation"] = (t >= c_on - 1e-12).astype(float) if c_on is not None \
        else np.zeros(len(t))
    cf = np.zeros((len(after), n_fingers))
    cc = np.zeros((len(after), n_fingers))
    for k, ns in enumerate(after):
        if ns in contacts:
            finger, fn = contacts[ns]
            for f, v in zip(finger.astype(int).tolist(), fn.tolist(), strict=True):
                if 0 <= f < n_fingers:
                    cf[k, f] += v
                    cc[k, f] += 1.0
    rec["contact_force"], rec["contact_count"] = cf, cc
    return rec
