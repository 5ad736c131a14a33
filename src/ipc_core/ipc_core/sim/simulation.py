"""MuJoCo simulation of the hand holding an object (what the ``hand_sim`` node steps).

Torque (motor) actuation, an external wrench on the object's centre of mass, object gravity
switchable at run time (through MuJoCo's per-body gravity compensation, which cancels gravity
on the object exactly while the hand keeps its own), and contact extraction in the message
layout of ``/hand_sim/contacts``.

Contact extraction: :meth:`HandSimulation.contacts_reference` (one ``mj_contactForce`` per
contact, any friction cone) is the specification; ``contact_kernels.contact_rows`` is its
kernel for the elliptic cone, bit-identical (``tests/unit/test_loop_kernel.py``), which
:meth:`HandSimulation.contact_rows` and :meth:`HandSimulation.contacts` run when it is
loaded and the model's cone is elliptic.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from ..errors import ModelError
from ..io.cloud_layout import contact_rows, contacts_from_rows
from ..io.contacts import Contacts
from ..jit import load_kernel
from ..model.grasp import GraspSpec, InitialGrasp, solve_initial_grasp
from ..model.hand_description import HandDescription
from ..model.mjcf import OBJECT_BODY, ContactParams, build_mjcf
from ..model.objects import ObjectSpec

_ELLIPTIC = int(mujoco.mjtCone.mjCONE_ELLIPTIC)
_W = mujoco.mjtWarning
#: the warnings MuJoCo counts a non-finite (or huge) qpos, qvel or qacc in, then resetting
#: the data itself (:meth:`HandSimulation.bad_state`)
BAD_STATE_WARNINGS = (int(_W.mjWARN_BADQPOS), int(_W.mjWARN_BADQVEL),
                      int(_W.mjWARN_BADQACC))


class HandSimulation:
    """The hand and the object in MuJoCo.

    Args:
        hand: the hand description.
        obj: the object.
        grasp: how the initial grasp is placed.
        contact: contact settings.
    """

    def __init__(self, hand: HandDescription, obj: ObjectSpec, grasp: GraspSpec | None = None,
                 contact: ContactParams | None = None) -> None:
        self.hand = hand
        self.obj = obj
        self.initial: InitialGrasp = solve_initial_grasp(hand, obj, grasp)
        self.xml = build_mjcf(hand, obj, self.initial.object_pos, self.initial.object_quat,
                              self.initial.q, contact)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.nu = hand.n_joints
        self.object_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY)
        self.object_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, OBJECT_BODY)
        jnt = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, OBJECT_BODY)
        self._obj_qpos = int(m.jnt_qposadr[jnt])
        self._obj_qvel = int(m.jnt_dofadr[jnt])
        # the hand's geoms are those of its bodies (not the world's, not the object's); a
        # contact counts for finger i on the geoms of the body that carries its tip site
        tip_body = {int(m.site_bodyid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s)]): i
                    for i, s in enumerate(hand.tip_sites)}
        body_of = m.geom_bodyid
        self._geom_finger = np.array([tip_body.get(int(b), -1) for b in body_of],
                                     dtype=np.int64)
        self._hand_geoms = (body_of != 0) & (body_of != self.object_body)
        if self._obj_qpos != hand.n_joints:
            raise ModelError("the object's free joint must follow the hand joints in qpos")
        self._force6 = np.zeros(6)
        self._hand_list: list[bool] = self._hand_geoms.tolist()
        self._finger_list: list[int] = self._geom_finger.tolist()
        # cached views of MjData arrays (each attribute access of the bindings builds a new
        # array object; the views stay valid for the lifetime of self.data), returned by the
        # properties below
        self._qpos_all = self.data.qpos
        self._qvel_all = self.data.qvel
        o = self._obj_qpos
        self._q, self._qd = self._qpos_all[:self.nu], self._qvel_all[:self.nu]
        self._obj_pos, self._obj_quat = self._qpos_all[o:o + 3], self._qpos_all[o + 3:o + 7]
        self._ctrl = self.data.ctrl
        self._gravcomp = self.model.body_gravcomp
        # is_finite: x . 0 is 0 for finite x and NaN for inf or NaN
        self._zero_qpos, self._zero_qvel = np.zeros(m.nq), np.zeros(m.nv)
        self._xfrc = self.data.xfrc_applied
        self._xfrc_object = self._xfrc[self.object_body]  # the object's row (a view)
        self._opt = self.model.opt
        self._prepared = False  # mj_step1 of the next step already done (prepare_step)
        # the compiled contact extraction (None: the reference path); see contact_kernels.py
        self._kernel = load_kernel("sim.contact_kernels")
        self._state_kernel = load_kernel("sim.state_kernel")
        self._warning_number = self.data.warning.number  # a live view of the counts
        self.reset()
        if self._kernel is not None:
            # load (or compile, ~1.5 s the first time on a checkout) the kernel now, not in
            # the first contacts() call (e.g. inside the hand_sim node's lockstep start-up),
            # for both typings of MuJoCo's contact arrays: strided views of the contact
            # structs, and contiguous ones when a single contact makes them so
            args = self.contact_arrays()
            if args is not None:
                self._kernel.contact_rows(*args)
                self._kernel.contact_rows(*(np.ascontiguousarray(a[:1]) for a in args[:6]),
                                          *args[6:])

    # -- state ------------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the initial grasp, at rest, time 0, object gravity off, no wrench."""
        mujoco.mj_resetDataKeyframe(self.model, self.data, 0)
        self.set_object_gravity(False)
        self.data.xfrc_applied[:] = 0.0
        mujoco.mj_forward(self.model, self.data)
        self._prepared = False

    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def q(self) -> NDArray[np.float64]:
        return self._q

    @property
    def qd(self) -> NDArray[np.float64]:
        return self._qd

    @property
    def applied_torque(self) -> NDArray[np.float64]:
        """Actuator torques of the last step (after the ctrlrange clamp)."""
        return self.data.actuator_force

    @property
    def object_pos(self) -> NDArray[np.float64]:
        return self._obj_pos

    @property
    def object_quat(self) -> NDArray[np.float64]:
        return self._obj_quat

    @property
    def object_gravity(self) -> bool:
        return self._gravcomp.item(self.object_body) == 0.0

    def set_object_gravity(self, on: bool) -> None:
        """Switch gravity on the object (the hand's links always feel gravity)."""
        self._gravcomp[self.object_body] = 0.0 if on else 1.0
        self._prepared = False  # gravity compensation is a passive force: mj_step1's part

    def set_external_wrench(self, force: NDArray[np.float64], torque: NDArray[np.float64]
                            ) -> None:
        """External force [N] and torque [N m] on the object's centre of mass, palm frame."""
        row = self._xfrc_object
        row[:3] = force
        row[3:] = torque

    def get_state(self) -> NDArray[np.float64]:
        """Full physics state (for checkpoints, e.g. a divergence fallback)."""
        spec = mujoco.mjtState.mjSTATE_PHYSICS
        state = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, state, spec)
        return state

    def set_state(self, state: NDArray[np.float64]) -> None:
        mujoco.mj_setState(self.model, self.data, state, mujoco.mjtState.mjSTATE_PHYSICS)
        mujoco.mj_forward(self.model, self.data)
        self._prepared = False

    def is_finite(self) -> bool:
        """Every component of qpos and qvel is finite (two dot products with zeros: one
        numpy call per array)."""
        return math.isfinite(self._qpos_all.dot(self._zero_qpos)
                             + self._qvel_all.dot(self._zero_qvel))

    def bad_state(self) -> int:
        """The simulation loop's check after a step: -1 when a component of qpos or qvel is
        not finite, else the number of MuJoCo's bad-state warnings so far (a non-finite or
        huge qpos, qvel or qacc, after which MuJoCo resets the data itself); one compiled
        call when ``state_kernel`` is loaded, else :meth:`bad_state_reference`."""
        kern = self._state_kernel
        if kern is not None:
            bad: int = kern.bad_state(self._qpos_all, self._qvel_all, self._warning_number)
            if bad >= -1:
                return bad
        return self.bad_state_reference()

    def bad_state_reference(self) -> int:
        """:meth:`bad_state` in numpy (the specification of the compiled check)."""
        if not self.is_finite():
            return -1
        warning = self.data.warning
        return sum(int(warning[k].number) for k in BAD_STATE_WARNINGS)

    # -- stepping ---------------------------------------------------------------------------
    def prepare_step(self) -> None:
        """Run the part of the next step that does not depend on the controls now
        (``mj_step1``: kinematics, collision, inertia, bias and passive forces), so that
        :meth:`step` only runs ``mj_step2`` (actuation, constraint solver, integration).

        hand_sim calls this after publishing a state, while the controller computes its
        command, which takes half of the physics off the lockstep critical path. The
        result is bit-identical to ``mj_step`` (``tests/unit/test_simulation_split.py``):
        the controls and ``xfrc_applied`` are only read by ``mj_step2``; changing the object
        gravity, the state or resetting drops the prepared part. Call it only after the
        current step's contacts were read: ``mj_step1`` rebuilds ``data.contact`` and the
        constraint arrays for the new positions.
        """
        mujoco.mj_step1(self.model, self.data)
        self._prepared = True

    def step(self, tau: NDArray[np.float64]) -> None:
        """Apply joint torques ``tau`` (n_joints,) [N m] for one time step."""
        self._ctrl[:] = tau
        if self._prepared:
            self._prepared = False
            mujoco.mj_step2(self.model, self.data)
        else:
            mujoco.mj_step(self.model, self.data)

    @property
    def contact_friction(self) -> float:
        """The sliding friction coefficient MuJoCo gives the fingertip/object contacts: per
        finger geom and the object's, the higher-priority geom's, at equal priority the
        larger of the two (MuJoCo's rule); the smallest over the fingertips' geoms."""
        m, obj = self.model, self.object_geom
        mus = []
        for g in np.flatnonzero(self._geom_finger >= 0):
            pg, po = int(m.geom_priority[g]), int(m.geom_priority[obj])
            fg, fo = float(m.geom_friction[g, 0]), float(m.geom_friction[obj, 0])
            mus.append(fg if pg > po else fo if po > pg else max(fg, fo))
        return min(mus) if mus else float(m.geom_friction[obj, 0])

    def kinetic_energy(self) -> float:
        """Kinetic energy of hand and object."""
        mv = np.empty(self.model.nv)
        mujoco.mj_mulM(self.model, self.data, mv, self.data.qvel)
        return 0.5 * float(self.data.qvel @ mv)

    # -- contacts ---------------------------------------------------------------------------
    def contact_arrays(self) -> tuple[Any, ...] | None:
        """The arguments of ``contact_kernels.contact_rows`` at the current state (MuJoCo's
        contact arrays, the object geom, the hand and finger tables of the geoms), or None
        when the kernel does not apply (not loaded, a pyramidal cone, no contact)."""
        d = self.data
        if self._kernel is None or not d.ncon or self._opt.cone != _ELLIPTIC:
            return None
        con = d.contact
        return (con.geom, con.pos, con.frame, con.efc_address, con.dim, d.efc_force,
                self.object_geom, self._hand_geoms, self._geom_finger)

    def contacts(self) -> Contacts:
        """Contacts between the object and the hand at the current state."""
        args = self.contact_arrays()
        if args is not None:
            return contacts_from_rows(self._kernel.contact_rows(*args))  # type: ignore[union-attr]
        return self.contacts_reference()

    def contact_rows(self) -> NDArray[np.float64]:
        """:meth:`contacts` as (K, CONTACT_WIDTH) float64 rows in the
        ``cloud_layout.CONTACT_FIELDS`` order: the array ``cloud_layout.contact_rows``
        makes, what hand_sim publishes and ``NormalExtractor.from_rows`` takes (one
        compiled call when the kernel applies)."""
        args = self.contact_arrays()
        if args is not None:
            return self._kernel.contact_rows(*args)  # type: ignore[union-attr]
        return contact_rows(self.contacts())

    def contacts_reference(self) -> Contacts:
        """:meth:`contacts` by one ``mj_contactForce`` per contact (any friction cone; the
        reference the compiled path is tested against)."""
        d = self.data
        ncon = d.ncon
        if ncon == 0:
            return Contacts.empty()
        con = d.contact
        obj = self.object_geom
        hand = self._hand_list
        gf = self._finger_list
        sel: list[int] = []
        signs: list[float] = []
        fingers: list[int] = []
        for i, (g1, g2) in enumerate(con.geom[:ncon].tolist()):
            # MuJoCo's normal points geom1 -> geom2
            if g1 == obj and hand[g2]:
                sel.append(i)
                signs.append(1.0)
                fingers.append(gf[g2])
            elif g2 == obj and hand[g1]:
                sel.append(i)
                signs.append(-1.0)
                fingers.append(gf[g1])
        k = len(sel)
        # Common case: every contact is object-hand with the object as geom1. Slices then
        # replace the (slower) fancy indexing and the sign products (x * 1.0 == x exactly).
        flipped = -1.0 in signs
        if k == ncon:
            points = con.pos[:ncon].copy()
            normals = con.frame[:ncon, :3].copy()
        else:
            points = con.pos[:ncon][sel]
            normals = con.frame[:ncon][sel, :3]
        forces = np.empty((k, 6))
        m = self.model
        for row, idx in enumerate(sel):
            mujoco.mj_contactForce(m, d, idx, forces[row])
        if flipped:
            sign = np.array(signs)
            normals *= sign[:, None]
            t1, t2 = forces[:, 1] * sign, forces[:, 2] * sign
        else:
            t1, t2 = forces[:, 1].copy(), forces[:, 2].copy()
        return Contacts(points=points, normals=normals, force_normal=forces[:, 0].copy(),
                        force_t1=t1, force_t2=t2, finger=np.array(fingers, dtype=np.int64))
