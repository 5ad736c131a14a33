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

from ..control.controller import IpcController
from ..control.controller_config import ControllerConfig
from ..control.virtual_frame import virtual_frame
from ..io.cloud_layout import contact_rows
from ..jit import load_kernel
from ..model.dh_kinematics import hand_tips_and_jacobian
from ..model.grasp import GraspSpec, InitialGrasp
from ..model.hand_description import HandDescription, thesis_hand
from ..model.mjcf import ContactParams
from ..model.objects import ObjectSpec
from ..model.rotations import mat_to_quat
from ..sim.disturbance import WrenchProfile
from ..sim.normals import (
    SUM_COUNT,
    SUM_NORMAL,
    SUM_ROWS,
    NormalExtractor,
    NormalsConfig,
    finger_sums,
)
from ..sim.simulation import HandSimulation
from .scenario import Scenario, desired_pose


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


def _is_method(bound: Any, function: Any) -> bool:
    """``bound`` is ``function`` bound to an instance (not an override or a replacement)."""
    return getattr(bound, "__func__", None) is function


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
        desired_quat_arr = np.zeros(4)
        compensation = False
        # compiled recording (None: the Python lists below); bit-identical rows, tested
        row_kernel = load_kernel("loop.runner_kernel")
        gravity_f = float(sim.object_gravity)
        applied: bytes | None = None  # the wrench in xfrc_applied (bytes: exact, -0.0 too)
        no_wrench = (np.asarray(scenario.wrench(0.0), dtype=float)
                     if type(scenario.wrench) is WrenchProfile and scenario.wrench.kind == "none"
                     else None)
        ext = self.extractor
        sums = np.empty((SUM_ROWS, n))
        # the contacts cloud path gives what contacts() and from_contacts() give; it is
        # taken unless they are replaced (by a subclass, or on the instance, e.g. a spy)
        one_call = (not geometry and _is_method(sim.contacts, HandSimulation.contacts)
                    and _is_method(ext.from_contacts, NormalExtractor.from_contacts))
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
                    gravity_f = float(sim.object_gravity)
            if (scenario.compensation_on_at is not None and not compensation
                    and t >= scenario.compensation_on_at - 1e-12):
                compensation = True
                ctl.set_config(ctl.config.with_changes(gravity_compensation=True))
            # a 'none' profile is zeros at every t (one array, only read below)
            wrench = no_wrench if no_wrench is not None \
                else np.asarray(scenario.wrench(t), dtype=float)
            wrench_bytes = wrench.tobytes()
            if wrench_bytes != applied:  # mostly constant: set only when it changes
                sim.set_external_wrench(wrench[:3], wrench[3:])
                applied = wrench_bytes
            all_valid = False not in valid.tolist()  # valid.all(), without a numpy call
            out = ctl.compute(sim.q, sim.qd, normals if all_valid else None,
                              points if all_valid else None)
            # record the state the controller saw and what it commanded
            if ctl.rot_des is not desired_rot:
                desired_rot = ctl.rot_des
                desired_quat_arr = mat_to_quat(desired_rot)
                desired_quat = desired_quat_arr.tolist()
            kinetic = sim.kinetic_energy() if self.record_energy else 0.0
            row = buf[k, :post]
            if row_kernel is None or row_kernel.record_row(
                    row, t, qpos, obj, nj, out.frame_pos, out.frame_rot, ctl.pos_des,
                    desired_quat_arr, out.force, out.torque, out.quat_error, out.potential,
                    kinetic, wrench, gravity_f, float(compensation), float(out.saturated),
                    out.internal, out.tau) != post:
                ql = qpos.tolist()
                row[:] = (
                    [t] + ql[obj:obj + 7] + out.frame_pos.tolist()
                    + mat_to_quat(out.frame_rot).tolist() + ctl.pos_des.tolist()
                    + desired_quat + out.force.tolist() + out.torque.tolist()
                    + out.quat_error.tolist() + [out.potential, kinetic] + wrench.tolist()
                    + [gravity_f, float(compensation), float(out.saturated)]
                    + out.internal.tolist() + out.tau.tolist() + ql[:nj])
            sim.step(out.tau)
            normals, points, valid = latest  # the normals of state k for tick k+1
            if one_call:
                # contacts -> normals and per-finger sums (one compiled call when the
                # kernels apply; no Contacts object in between)
                res = ext.from_simulation(sim, sums)
                fresh = (res.normals, res.points, res.valid)
            else:
                contacts = sim.contacts()
                sums[:] = finger_sums(contact_rows(contacts), n)
                if geometry:
                    fresh = self._normals()
                else:
                    res = ext.from_contacts(contacts, sim.time)
                    fresh = (res.normals, res.points, res.valid)
            buf[k, post:post + n] = sums[SUM_NORMAL]
            buf[k, post + n:] = sums[SUM_COUNT]
            latest = fresh
            if progress is not None:
                progress(k, steps)
                # the callback may change the simulation: re-read what is cached above
                gravity_f = float(sim.object_gravity)
                applied = None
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
