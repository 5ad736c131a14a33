"""In-process closed loop: the simulation loop, the normals extractor and the controller loop.

A short driver of :class:`~ipc_core.loop.simulation_loop.SimulationLoop` and
:class:`~ipc_core.loop.controller_loop.ControllerLoop`, the objects the ``hand_sim`` and
``ipc_controller`` nodes run, in the ROS graph's lockstep order, so both backends give the
same trajectory, fallbacks included: state k goes to the controller loop, whose tick uses
the normals extracted from the contacts of state k-1 (state 0's for ticks 0 and 1: a
one-deep queue of normals, the extractor running one step behind, off the critical path, as
a sensor pipeline with latency would deliver them); then the simulation steps with the
command, and the normals of the new state are extracted (the scenario's normals dropouts
applied, as the ``surface_normals`` node does) and offered to the controller loop. Stamps
are the graph's integer nanoseconds (:func:`~ipc_core.loop.simulation_loop.stamp_ns_of`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..control.controller import ControlOutput, IpcController
from ..control.controller_config import ControllerConfig
from ..control.virtual_frame import virtual_frame
from ..io.cli_specs import parse_object_spec
from ..io.cloud_layout import contact_rows
from ..jit import load_kernel
from ..model.dh_kinematics import hand_tips_and_jacobian
from ..model.grasp import GraspSpec, InitialGrasp
from ..model.hand_description import HandDescription, thesis_hand
from ..model.hand_model import HandModel
from ..model.mjcf import ContactParams
from ..model.objects import ObjectSpec
from ..model.rotations import mat_to_quat, quat_to_mat
from ..model.scales import default_object
from ..sim.normals import (
    SUM_COUNT,
    SUM_NORMAL,
    SUM_ROWS,
    NormalExtractor,
    NormalsConfig,
    finger_sums,
)
from ..sim.simulation import HandSimulation
from .controller_loop import ControllerLoop, ControllerLoopConfig, Normals
from .normals_loop import NormalsLoop, NormalsLoopConfig
from .scenario import Scenario
from .simulation_loop import SimulationLoop, SimulationLoopConfig, stamp_ns_of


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
    if hand.is_dh:
        tips, _ = hand_tips_and_jacobian(hand.fingers, initial.q)  # type: ignore[arg-type]
    else:
        model = HandModel(hand)
        model.update(initial.q)
        tips = model.tips.copy()
    if contact_points:
        tips = tips - np.asarray(hand.tip_radius)[:, None] * initial.contact_normals
    vf = virtual_frame(tips, hand.frame_pairs)
    return vf.rot.T @ (initial.object_pos - vf.pos)


def controller_config_for(hand: HandDescription, obj: ObjectSpec, initial: InitialGrasp,
                          **overrides: Any) -> ControllerConfig:
    """Controller defaults for ``hand`` (:meth:`ControllerConfig.for_hand`: the section 4.2
    gains carried over by the hand's scales, checked at its control period with the fingers'
    inertias at the initial grasp) with the object's mass, inertia and COM.

    The COM lever arm is computed for the frame the chosen mode controls (tip sites for IPC,
    contact points for IPC-IF with contact-point kinematics) unless given in ``overrides``.
    """
    probe = ControllerConfig(**{"n_fingers": hand.n_fingers,
                                **{k: v for k, v in overrides.items()
                                   if k in ("mode", "contact_point_kinematics")}})
    on_contacts = probe.mode == "ipc_if" and probe.contact_point_kinematics
    base: dict[str, Any] = {
        "object_mass": obj.mass,
        "object_inertia": float(np.mean(obj.inertia_diag)),
        "object_com_virtual": tuple(object_com_in_virtual_frame(hand, initial, on_contacts)),
    }
    base.update(overrides)
    return ControllerConfig.for_hand(hand, initial.q, **base)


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

#: per-step policy flags (1.0 = on): the controller loop's fallbacks after the tick, and the
#: tip-force limit scaling the tick's command
FLAGS = ("hold", "normals_held", "ipc_springs", "contact_lost", "tip_force_limited")


def _is_method(bound: Any, function: Any) -> bool:
    """``bound`` is ``function`` bound to an instance (not an override or a replacement)."""
    return getattr(bound, "__func__", None) is function


class InProcessRunner:
    """Runs a :class:`Scenario` on a hand/object pair with IPC or IPC-IF.

    Args:
        hand: hand description (default: the thesis hand).
        obj: object, or its ``sphere:D:M | cylinder:D:H:M | box:X:Y:Z:M`` specification
            (``ipc_core.io.cli_specs``; default: the hand's default object, else the
            thesis's sphere at the hand's scales, :func:`~ipc_core.model.scales.default_object`).
        config_overrides: ControllerConfig fields to change from the defaults.
        grasp: initial-grasp placement.
        normals: normal extractor settings (default: from contacts).
        record_energy: also record the kinetic energy (costs one mass-matrix product a step).
        contact: contact model settings of the simulation (default: ContactParams()).
        loop_config: the controller loop's policy settings (default: the hand's, the
            ``ipc_controller`` node's defaults); its scenario is replaced by the run's.
    """

    def __init__(self, hand: HandDescription | None = None,
                 obj: ObjectSpec | str | None = None,
                 config_overrides: dict[str, Any] | None = None,
                 grasp: GraspSpec | None = None, normals: NormalsConfig | None = None,
                 record_energy: bool = False, contact: ContactParams | None = None,
                 loop_config: ControllerLoopConfig | None = None) -> None:
        self.hand = hand or thesis_hand()
        self.obj = parse_object_spec(obj) if isinstance(obj, str) \
            else (obj or default_object(self.hand))
        self.sim = HandSimulation(self.hand, self.obj, grasp, contact)
        # the friction-cone terms of the law assume the friction the simulation has
        self.config = controller_config_for(self.hand, self.obj, self.sim.initial, **{
            "friction_coefficient": self.sim.contact_friction, **(config_overrides or {})})
        self.controller = IpcController(self.hand, self.config)
        ncfg = normals or NormalsConfig(n_fingers=self.hand.n_fingers)
        self.extractor = NormalExtractor(ncfg, self.obj, self.hand.tip_radius)
        self.record_energy = record_energy
        self.loop_config = loop_config or ControllerLoopConfig.for_hand(self.hand)
        #: the loops of the last run (their health counters: the run's fallbacks, events)
        self.controller_loop: ControllerLoop | None = None
        self.simulation_loop: SimulationLoop | None = None

    def run(self, scenario: Scenario, progress: Any = None) -> Recording:
        """Run the scenario from the initial grasp; returns the recording."""
        sim, ctl = self.sim, self.controller
        sim.reset()
        self.extractor.reset()
        loop = ControllerLoop(self.hand, self.config, replace(self.loop_config,
                                                              scenario=scenario), ctl)
        sim_loop = SimulationLoop(sim, SimulationLoopConfig.for_hand(self.hand, scenario=scenario))
        self.controller_loop, self.simulation_loop = loop, sim_loop
        health = loop.health
        n, nj = self.hand.n_fingers, self.hand.n_joints
        steps = int(round(scenario.duration / self.hand.timestep))
        # one row per step: the columns of every recorded series, in the order of ``layout``
        layout = list(RECORDED.items()) + [("internal", n), ("tau", nj), ("q", nj),
                                           ("contact_force", n), ("contact_count", n)]
        width = sum(w for _, w in layout)
        post = width - 2 * n  # contact_force, contact_count: filled in after the step
        buf = np.zeros((steps, width))
        flags = np.zeros((steps, len(FLAGS)))
        fallback_flags = FLAGS[:-1]
        normals = _NormalsStage(self, scenario)
        ns = stamp_ns_of(sim.time)
        loop.offer_normals(ns, normals.initial(ns))
        tracker = loop.feedback is not None  # the object's pose, as a tracker would see it
        if tracker:
            loop.offer_object_pose(ns, sim.object_pos.copy(), quat_to_mat(sim.object_quat))
        qpos = sim.data.qpos
        obj = sim._obj_qpos
        desired_rot: Any = None
        desired_quat: list[float] = []
        desired_quat_arr = np.zeros(4)
        # compiled recording (None: the Python lists below); bit-identical rows, tested
        row_kernel = load_kernel("loop.runner_kernel")
        data = sim.data
        q, qd = sim.q, sim.qd  # views of the live state (the same arrays every step)
        record_energy = self.record_energy
        for k in range(steps):
            t = data.time
            wrench = sim_loop.events()
            res = loop.step(ns, q, qd)
            out = res.output
            if out is None:  # the law raised: the hold's command, NaN for the law's figures
                out = _undefined_output(res.tau, n)
            # record the state the controller saw and what it commanded
            if ctl.rot_des is not desired_rot:
                desired_rot = ctl.rot_des
                desired_quat_arr = mat_to_quat(desired_rot)
                desired_quat = desired_quat_arr.tolist()
            kinetic = sim.kinetic_energy() if record_energy else 0.0
            gravity_f = 1.0 if sim.object_gravity else 0.0
            compensation = 1.0 if loop.compensation_switched else 0.0
            row = buf[k, :post]
            if row_kernel is None or row_kernel.record_row(
                    row, t, qpos, obj, nj, out.frame_pos, out.frame_rot, ctl.pos_des,
                    desired_quat_arr, out.force, out.torque, out.quat_error, out.potential,
                    kinetic, wrench, gravity_f, compensation, float(out.saturated),
                    out.internal, res.tau) != post:
                ql = qpos.tolist()
                row[:] = (
                    [t] + ql[obj:obj + 7] + out.frame_pos.tolist()
                    + mat_to_quat(out.frame_rot).tolist() + ctl.pos_des.tolist()
                    + desired_quat + out.force.tolist() + out.torque.tolist()
                    + out.quat_error.tolist() + [out.potential, kinetic] + wrench.tolist()
                    + [gravity_f, compensation, float(out.saturated)]
                    + out.internal.tolist() + res.tau.tolist() + ql[:nj])
            if health.any_active or res.tip_force_limited:
                fbs = health.fallbacks
                for j, name in enumerate(fallback_flags):
                    fb = fbs.get(name)
                    if fb is not None and fb.active:
                        flags[k, j] = 1.0
                flags[k, -1] = float(res.tip_force_limited)
            sim_loop.step(res.tau)
            loop.after_tick(res)
            ns = stamp_ns_of(data.time)
            loop.offer_normals(ns, normals.after_step(ns, buf[k, post:]))
            if tracker:
                loop.offer_object_pose(ns, sim.object_pos.copy(),
                                       quat_to_mat(sim.object_quat))
            if progress is not None:
                progress(k, steps)
                # the callback may change the simulation: re-apply the events' effects
                sim_loop.forget_applied()
        rec: dict[str, NDArray[np.float64]] = {}
        col = 0
        for key, w in layout:
            rec[key] = buf[:, col:col + w].copy()
            col += w
        for key in ("t", "potential", "kinetic", "object_gravity", "compensation", "saturated"):
            rec[key] = rec[key][:, 0]
        for j, key in enumerate(FLAGS):
            rec[key] = flags[:, j].copy()
        meta = {"scenario": scenario.name, "mode": loop.config.mode, "hand": self.hand.name,
                "object": self.obj.shape, "timestep": self.hand.timestep,
                "fallback_activations": {k: f.activations
                                         for k, f in health.fallbacks.items()},
                "events": dict(health.events)}
        return Recording(rec, meta)


class _NormalsStage:
    """The normals of each new state, as the ``surface_normals`` node makes them: its
    :class:`~ipc_core.loop.normals_loop.NormalsLoop` (the extractor on the contacts, or the
    geometry, then the scenario's normals dropouts), on the simulation's contacts.

    Also writes each step's per-finger contact force sums and counts into the recording.
    """

    def __init__(self, runner: InProcessRunner, scenario: Scenario) -> None:
        self.sim, self.ext, self.hand = runner.sim, runner.extractor, runner.hand
        self.loop = NormalsLoop(self.ext, self.hand.fingers,
                                NormalsLoopConfig(dropouts=tuple(scenario.normals_dropouts)))
        self.geometry = self.ext.config.source == "geometry"
        self.sums = np.empty((SUM_ROWS, self.hand.n_fingers))
        # from_simulation gives what contacts() and from_contacts() give; it is taken unless
        # they are replaced (by a subclass, or on the instance, e.g. a spy)
        self.one_call = (not self.geometry
                         and _is_method(self.sim.contacts, HandSimulation.contacts)
                         and _is_method(self.ext.from_contacts, NormalExtractor.from_contacts))

    def _extract(self, ns: int) -> Normals:
        sim = self.sim
        if self.geometry:
            tips = np.array([sim.data.site(s).xpos for s in self.hand.tip_sites])
            return self.loop.from_geometry(ns, sim.object_pos, sim.object_quat, tips, sim.time)
        return self.loop.from_contacts(ns, sim.contacts(), sim.time)

    def initial(self, ns: int) -> Normals:
        """The normals of the initial state (stamped ``ns``)."""
        return self._extract(ns)

    def after_step(self, ns: int, totals: NDArray[np.float64]) -> Normals:
        """The normals of the state just stepped to (stamped ``ns``); its per-finger
        contact force sums and counts into ``totals`` (2N,)."""
        sim, sums = self.sim, self.sums
        n = self.hand.n_fingers
        if self.one_call:
            # contacts -> normals and per-finger sums (one compiled call when the kernels
            # apply; no Contacts object in between)
            fresh = self.loop.from_simulation(ns, sim, sums)
        else:
            contacts = sim.contacts()
            sums[:] = finger_sums(contact_rows(contacts), n)
            fresh = (self._extract(ns) if self.geometry
                     else self.loop.from_contacts(ns, contacts, sim.time))
        totals[:n] = sums[SUM_NORMAL]
        totals[n:] = sums[SUM_COUNT]
        return fresh


def _undefined_output(tau: NDArray[np.float64], n: int) -> ControlOutput:
    """A ControlOutput of NaN figures around the hold's command (the law raised)."""
    nan3 = np.full(3, np.nan)
    return ControlOutput(tau, tau, False, nan3, np.full((3, 3), np.nan), nan3, nan3,
                         np.full(n, np.nan), nan3, math.nan, "hold", math.nan,
                         np.full((n, 3), np.nan), math.nan, False)


#: the two ways to run a scenario, as the scripts' ``--backend`` names them
BACKENDS = {
    "inprocess": "the closed loop in one process without ROS (InProcessRunner)",
    "ros": "the ROS 2 node graph through the launcher (ipc_bringup), lockstep, bag recorded",
}
