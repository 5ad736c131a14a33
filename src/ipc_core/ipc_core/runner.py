"""In-process closed loop: simulation + normal extractor + controller, no ROS.

The loop order is the same as the ROS graph's in lockstep mode, so both give the same
trajectory: at tick k the controller sees state k and the normals extracted from the contacts
published with state k-1 (MuJoCo's contacts of the step that produced state k-1; state 0's
for ticks 0 and 1), i.e. a one-deep queue of normals: the surface-normal extractor runs one
step behind, off the critical path, as a sensor pipeline with latency would deliver them;
then the simulator steps with the torques.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .controller import IpcController
from .controller_config import ControllerConfig
from .dh_kinematics import hand_tips_and_jacobian
from .grasp import GraspSpec, InitialGrasp
from .hand_description import HandDescription, thesis_hand
from .mjcf import ContactParams
from .normals import NormalExtractor, NormalsConfig
from .objects import ObjectSpec
from .rotations import mat_to_quat
from .scenario import Scenario, desired_pose
from .simulation import HandSimulation
from .virtual_frame import virtual_frame


def object_com_in_virtual_frame(hand: HandDescription, initial: InitialGrasp,
                                contact_points: bool = False) -> NDArray[np.float64]:
    """The object's centre of mass in the initial virtual frame (for gravity compensation).

    Args:
        hand: the hand.
        initial: the initial grasp.
        contact_points: build the frame from the contact points on the fingertip surfaces
            (tip sites minus tip radius along the normals), as IPC-IF with contact-point
            kinematics does, instead of from the tip sites.
    """
    tips, _ = hand_tips_and_jacobian(hand.fingers, initial.q)
    if contact_points:
        tips = tips - np.asarray(hand.tip_radius)[:, None] * initial.contact_normals
    vf = virtual_frame(tips, hand.frame_pairs)
    return vf.rot.T @ (initial.object_pos - vf.pos)


def controller_config_for(hand: HandDescription, obj: ObjectSpec, initial: InitialGrasp,
                          **overrides: Any) -> ControllerConfig:
    """Controller defaults (section 4.2 gains) with the object's mass, inertia and COM.

    The COM lever arm is computed for the frame the chosen mode controls (tip sites for IPC,
    contact points for IPC-IF with contact-point kinematics) unless given in ``overrides``.
    """
    probe = ControllerConfig(**{"n_fingers": hand.n_fingers,
                                **{k: v for k, v in overrides.items()
                                   if k in ("mode", "contact_point_kinematics")}})
    on_contacts = probe.mode == "ipc_if" and probe.contact_point_kinematics
    base: dict[str, Any] = {
        "n_fingers": hand.n_fingers,
        "object_mass": obj.mass,
        "object_inertia": float(np.mean(obj.inertia_diag)),
        "object_com_virtual": tuple(object_com_in_virtual_frame(hand, initial, on_contacts)),
        "gravity": hand.gravity,
        "torque_limit": hand.torque_limit,
        "rest_length": 0.15 * hand.length_unit,
    }
    base.update(overrides)
    return ControllerConfig(**base)


@dataclass
class Recording:
    """Time series of one run; every array has the run's steps along axis 0."""

    arrays: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, key: str) -> NDArray[np.float64]:
        return self.arrays[key]

    def save(self, path: str) -> None:
        np.savez_compressed(path, **self.arrays)


RECORDED = {
    "t": 1, "object_pos": 3, "object_quat": 4, "frame_pos": 3, "frame_quat": 4,
    "desired_pos": 3, "desired_quat": 4, "force": 3, "torque": 3, "quat_error": 3,
    "potential": 1, "kinetic": 1, "external_wrench": 6, "object_gravity": 1,
    "compensation": 1, "saturated": 1,
}


class InProcessRunner:
    """Runs a :class:`Scenario` on a hand/object pair with IPC or IPC-IF.

    Args:
        hand: hand description (default: the thesis hand).
        obj: object (default: the thesis's sphere).
        config_overrides: ControllerConfig fields to change from the defaults.
        grasp: initial-grasp placement.
        normals: normal extractor settings (default: from contacts).
        record_energy: also record the kinetic energy (costs one mass-matrix product a step).
        contact: contact model settings of the simulation (default: ContactParams()).
    """

    def __init__(self, hand: HandDescription | None = None, obj: ObjectSpec | None = None,
                 config_overrides: dict[str, Any] | None = None,
                 grasp: GraspSpec | None = None, normals: NormalsConfig | None = None,
                 record_energy: bool = False, contact: ContactParams | None = None) -> None:
        self.hand = hand or thesis_hand()
        self.obj = obj or ObjectSpec()
        self.sim = HandSimulation(self.hand, self.obj, grasp, contact)
        self.config = controller_config_for(self.hand, self.obj, self.sim.initial,
                                            **(config_overrides or {}))
        self.controller = IpcController(self.hand, self.config)
        ncfg = normals or NormalsConfig(n_fingers=self.hand.n_fingers)
        self.extractor = NormalExtractor(ncfg, self.obj, self.hand.tip_radius)
        self.record_energy = record_energy

    def _normals(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        sim = self.sim
        if self.extractor.config.source == "geometry":
            tips = np.array([sim.data.site(s).xpos for s in self.hand.tip_sites])
            res = self.extractor.from_geometry(sim.object_pos, sim.object_quat, tips, sim.time)
        else:
            res = self.extractor.from_contacts(sim.contacts(), sim.time)
        return res.normals, res.points, res.valid

    def run(self, scenario: Scenario, progress: Any = None) -> Recording:
        """Run the scenario from the initial grasp; returns the recording."""
        sim, ctl = self.sim, self.controller
        sim.reset()
        self.extractor.reset()
        ctl.reset()
        ctl.set_config(self.config)
        n, nj = self.hand.n_fingers, self.hand.n_joints
        steps = int(round(scenario.duration / self.hand.timestep))
        # one row per step: the columns of every recorded series, in the order of ``layout``
        layout = list(RECORDED.items()) + [("internal", n), ("tau", nj), ("q", nj),
                                           ("contact_force", n), ("contact_count", n)]
        width = sum(w for _, w in layout)
        post = width - 2 * n  # contact_force, contact_count: filled in after the step
        buf = np.zeros((steps, width))
        normals, points, valid = self._normals()
        # one-deep queue: tick k uses the normals of state max(k-1, 0); `latest` is state k's
        latest = (normals, points, valid)
        pos0, rot0 = ctl.current_frame(sim.q.copy(), normals if valid.all() else None)
        geometry = self.extractor.config.source == "geometry"
        qpos = sim.data.qpos
        obj = sim._obj_qpos
        # pose_offset(t) only changes when t passes one of the (sorted) step times
        fast_pose = type(scenario).pose_offset is Scenario.pose_offset
        step_times = [s.time for s in scenario.pose_steps]
        active = -2
        last_offset: tuple[float, ...] | None = None
        desired_rot: Any = None
        desired_quat: list[float] = []
        compensation = False
        for k in range(steps):
            t = sim.time
            index = bisect.bisect_right(step_times, t) if fast_pose else -1
            if index != active or not fast_pose:
                active = index
                translation, rotation = scenario.pose_offset(t)
                offset = (*translation, *rotation)
                if offset != last_offset:
                    pos_d, rot_d = desired_pose(pos0, rot0, translation, rotation)
                    ctl.set_desired(pos_d, mat_to_quat(rot_d))
                    last_offset = offset
            if scenario.gravity_on_at is not None and t >= scenario.gravity_on_at - 1e-12:
                if not sim.object_gravity:
                    sim.set_object_gravity(True)
            if (scenario.compensation_on_at is not None and not compensation
                    and t >= scenario.compensation_on_at - 1e-12):
                compensation = True
                ctl.set_config(ctl.config.with_changes(gravity_compensation=True))
            wrench = scenario.wrench(t)
            sim.set_external_wrench(wrench[:3], wrench[3:])
            all_valid = bool(valid.all())
            out = ctl.compute(sim.q, sim.qd, normals if all_valid else None,
                              points if all_valid else None)
            # record the state the controller saw and what it commanded
            if ctl.rot_des is not desired_rot:
                desired_rot = ctl.rot_des
                desired_quat = mat_to_quat(desired_rot).tolist()
            ql = qpos.tolist()
            buf[k, :post] = (
                [t] + ql[obj:obj + 7] + out.frame_pos.tolist()
                + mat_to_quat(out.frame_rot).tolist() + ctl.pos_des.tolist() + desired_quat
                + out.force.tolist() + out.torque.tolist() + out.quat_error.tolist()
                + [out.potential, sim.kinetic_energy() if self.record_energy else 0.0]
                + np.asarray(wrench, dtype=float).tolist()
                + [float(sim.object_gravity), float(compensation), float(out.saturated)]
                + out.internal.tolist() + out.tau.tolist() + ql[:nj])
            sim.step(out.tau)
            contacts = sim.contacts()
            force_sum = [0.0] * n
            count = [0.0] * n
            for f, fn in zip(contacts.finger.tolist(), contacts.force_normal.tolist(),
                             strict=True):
                if 0 <= f < n:
                    force_sum[f] += fn
                    count[f] += 1.0
            buf[k, post:] = force_sum + count
            normals, points, valid = latest  # the normals of state k for tick k+1
            if geometry:
                latest = self._normals()
            else:
                res = self.extractor.from_contacts(contacts, sim.time)
                latest = (res.normals, res.points, res.valid)
            if progress is not None:
                progress(k, steps)
        rec: dict[str, NDArray[np.float64]] = {}
        col = 0
        for key, w in layout:
            rec[key] = buf[:, col:col + w].copy()
            col += w
        for key in ("t", "potential", "kinetic", "object_gravity", "compensation", "saturated"):
            rec[key] = rec[key][:, 0]
        meta = {"scenario": scenario.name, "mode": ctl.config.mode, "hand": self.hand.name,
                "object": self.obj.shape, "timestep": self.hand.timestep}
        return Recording(rec, meta)
