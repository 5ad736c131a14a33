"""The controller's model of the hand alone (no object): x_i, J_H, M(theta), g(theta).

It evaluates the hand-only MuJoCo model built from the same :class:`HandDescription` as the
simulator, through MuJoCo's own kinematics, composite-rigid-body and RNE routines, which is
both exact and faster than numpy loops. The same class can serve a real hand: only the
description has to match the hardware.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from ..errors import ModelError
from .hand_description import HandDescription
from .mjcf import build_mjcf


class HandModel:
    """Kinematic and dynamic terms of the hand at a joint configuration.

    Call :meth:`update` with the joint angles, then read the attributes:

    Attributes:
        tips: fingertip positions, palm frame, shape (N, 3).
        jac: positional hand Jacobian J_H, shape (3N, n_joints) (block diagonal over the
            fingers' joint ranges, ``hand.finger_joints``).
        jac_rot: rotational Jacobian of the fingertip frames, shape (3N, n_joints).
        gravity: joint torques g(theta) that hold the hand against gravity, (n_joints,).
        couplings: the hand's couplings as joint indices (joint, follows, ratio), each (C,)
            (``HandDescription.coupling_indices``).
        effort_limits: per-joint effort limits [N m], (n_joints,).
    """

    def __init__(self, hand: HandDescription) -> None:
        self.hand = hand
        self.model = mujoco.MjModel.from_xml_string(build_mjcf(hand))
        self.data = mujoco.MjData(self.model)
        self.n = hand.n_fingers
        self.nv = self.model.nv
        m = self.model
        names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(m.njnt)]
        if m.nq != m.nv or tuple(names) != hand.joint_names:
            raise ModelError(f"hand {hand.name!r}: the model's joints {names} must be the "
                             f"fingers' joints {list(hand.joint_names)}, one DOF each, in order")
        self.couplings = hand.coupling_indices
        self.effort_limits = hand.effort_limit_array
        self._site_ids = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, s)
                          for s in hand.tip_sites]
        if min(self._site_ids) < 0:
            raise ModelError(f"hand {hand.name!r}: tip sites {list(hand.tip_sites)} not all "
                             "in the model")
        self.tips = np.zeros((self.n, 3))
        self.jac = np.zeros((3 * self.n, self.nv))
        self.jac_rot = np.zeros((3 * self.n, self.nv))
        self.gravity = np.zeros(self.nv)
        self._jp = np.zeros((3, self.nv))
        self._jr = np.zeros((3, self.nv))
        # cached views of MjData (each attribute access of the bindings builds a new array)
        self._qpos = self.data.qpos
        self._qvel = self.data.qvel
        self._site_xpos = self.data.site_xpos
        self._site_idx = np.asarray(self._site_ids, dtype=np.intp)
        self._site_body = [int(self.model.site_bodyid[s]) for s in self._site_ids]
        self._views_of: tuple[object, object] = (None, None)
        self._jac_rows: list[NDArray[np.float64]] = []
        self._jac_rot_rows: list[NDArray[np.float64]] = []
        self._skew = np.zeros((3, 3))

    def update(self, q: NDArray[np.float64], *, rotational: bool = False,
               offsets: NDArray[np.float64] | None = None) -> None:
        """Evaluate every term at joint angles ``q`` (4N,) [rad].

        Args:
            q: joint angles.
            rotational: also fill ``jac_rot``.
            offsets: optional (N, 3) palm-frame vectors from each fingertip site to a point
                fixed on the distal link (e.g. the contact point on the fingertip's surface);
                ``tips`` and ``jac`` then describe those points (J_p = J_site - [o x] J_rot).
        """
        if offsets is not None:
            if self._update_at_points(q, offsets):
                return
            # fallback (jac / jac_rot replaced by arrays MuJoCo cannot write into)
            self._update(q, rotational=True)
            self.tips += offsets
            for i in range(self.n):
                o0, o1, o2 = offsets[i].tolist()
                self._skew[:] = ((0.0, -o2, o1), (o2, 0.0, -o0), (-o1, o0, 0.0))
                blk = self.jac[3 * i:3 * i + 3]
                blk -= self._skew @ self.jac_rot[3 * i:3 * i + 3]
            return
        self._update(q, rotational=rotational)

    def _model_terms(self, q: NDArray[np.float64]) -> None:
        """Kinematics, M(q) (factorized) and g(q) of the hand at ``q``, and the tips."""
        m, d = self.model, self.data
        self._qpos[:] = q
        self._qvel[:] = 0.0
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_crb(m, d)
        mujoco.mj_factorM(m, d)
        mujoco.mj_rne(m, d, 0, self.gravity)  # with qvel = 0 the bias is gravity alone
        np.take(self._site_xpos, self._site_idx, axis=0, out=self.tips)

    def _update(self, q: NDArray[np.float64], *, rotational: bool) -> None:
        m, d = self.model, self.data
        self._model_terms(q)
        if self._views_of[0] is not self.jac or self._views_of[1] is not self.jac_rot:
            self._make_row_views()
        jp_rows, jr_rows = self._jac_rows, self._jac_rot_rows
        if jp_rows and (jr_rows or not rotational):
            # MuJoCo writes straight into the (contiguous) 3-row blocks of J_H
            for i, sid in enumerate(self._site_ids):
                mujoco.mj_jacSite(m, d, jp_rows[i], jr_rows[i] if rotational else None, sid)
            return
        for i, sid in enumerate(self._site_ids):
            mujoco.mj_jacSite(m, d, self._jp, self._jr if rotational else None, sid)
            self.jac[3 * i:3 * i + 3] = self._jp
            if rotational:
                self.jac_rot[3 * i:3 * i + 3] = self._jr

    def _update_at_points(self, q: NDArray[np.float64], offsets: NDArray[np.float64]) -> bool:
        """update() with offsets: MuJoCo's mj_jac evaluated directly at the offset points.

        mj_jac gives the Jacobian of a point fixed on a body, i.e. J_site - [o x] J_rot
        (to rounding), and the rotational rows in the same call; this saves the per-finger
        skew products. Returns False (having done nothing) when the row views are unusable.
        """
        if self._views_of[0] is not self.jac or self._views_of[1] is not self.jac_rot:
            self._make_row_views()
        jp_rows, jr_rows = self._jac_rows, self._jac_rot_rows
        if not (jp_rows and jr_rows):
            return False
        m, d = self.model, self.data
        self._model_terms(q)
        tips = self.tips
        tips += offsets
        for i, body in enumerate(self._site_body):
            mujoco.mj_jac(m, d, jp_rows[i], jr_rows[i], tips[i], body)
        return True

    def _make_row_views(self) -> None:
        """Views of the 3-row blocks of jac / jac_rot; empty when they cannot be written to."""
        def rows(mat: NDArray[np.float64]) -> list[NDArray[np.float64]]:
            out = [mat[3 * i:3 * i + 3] for i in range(self.n)]
            ok = all(isinstance(r, np.ndarray) and r.flags.c_contiguous and r.flags.writeable
                     and r.dtype == np.float64 and r.shape == (3, self.nv) for r in out)
            return out if ok else []
        self._jac_rows = rows(self.jac)
        self._jac_rot_rows = rows(self.jac_rot)
        self._views_of = (self.jac, self.jac_rot)

    def solve_mass(self, rhs: NDArray[np.float64]) -> NDArray[np.float64]:
        """M(theta)^-1 applied to the rows of ``rhs`` (k, 4N); returns (k, 4N).

        Uses MuJoCo's sparse L^T D L factorization computed in :meth:`update`.
        """
        rhs = np.ascontiguousarray(rhs, dtype=float)
        out = np.empty_like(rhs)
        mujoco.mj_solveM(self.model, self.data, out, rhs)
        return out

    def mass_matrix(self) -> NDArray[np.float64]:
        """Dense M(theta), shape (4N, 4N)."""
        full = np.zeros((self.nv, self.nv))
        mujoco.mj_fullM(self.model, self.data, full)
        return full
