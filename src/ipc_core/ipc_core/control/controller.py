"""The passivity-based object-level impedance controller: IPC and IPC-IF (sections 3.3-3.4).

One call of :meth:`IpcController.compute` is a full control tick::

    tau = -D(theta) theta_dot - dV/dtheta + g(theta) + N(theta) tau_N   (3.47, 3.73)
          [+ J_H^T n (I - G^+ G) f_s  for IPC-IF, replacing the connection springs]
          [+ J_xo^T f_g + J_o,r^T m_g for gravity compensation]

with the damping designed from the generalized inertia (3.87-3.99) and the null-space coupling
projected by the dynamically consistent N = I - J^T Lambda J M^-1 (3.81-3.83).

The staged Python code below (``_stage_frame`` ... ``_stage_output``) is the reference
implementation. When numba imports, :meth:`IpcController.compute` runs the same arithmetic
compiled (:mod:`ipc_core.control.tick_kernel`, equal to rounding, <= 1e-9 on the torques) and falls
back to the reference for every degenerate case; ``IPC_CORE_NO_JIT=1`` in the environment
(read when a controller is constructed) forces the reference path. The hand-model update and
both kernels normally run as one compiled call (``tick_kernel.tick_full``, MuJoCo's C API
called from numba: the same calls as through the bindings, bit-identical), which saves the
per-call overhead of ~15 Python-level calls per tick.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ..model.hand_description import HandDescription
from ..model.hand_model import HandModel
from ..model.rotations import mat_to_quat, quat_to_mat
from .controller_config import ControllerConfig
from .internal_forces import _grasp_flat, _project_f, null_projector
from .potentials import _connection_f, _rotational_f, _translational_f
from .virtual_frame import _frame_floats, virtual_frame


@dataclass
class ControlOutput:
    """Everything one tick produced (palm frame).

    Attributes:
        tau: saturated joint torques (4N,) [N m].
        tau_unsaturated: before saturation (4N,).
        saturated: whether any joint hit the torque limit.
        frame_pos: virtual frame position x_o (3,).
        frame_rot: virtual frame rotation R_o (3, 3).
        force: impedance force f_o on the object (3,) [N] (without gravity compensation).
        torque: impedance torque m_o (3,) [N m].
        internal: connection spring forces (IPC, positive = squeezing) or projected normal
            forces (IPC-IF), shape (N,) [N].
        quat_error: vector part of quat(R_o^T R_des) (3,).
        potential: designed potential V_o,t + V_o,r + V_conn + V_N.
        fallback: '' normally; 'ipc' when IPC-IF had no normals and used the springs.
        conditioning: virtual-frame conditioning in (0, 1].
    """

    tau: NDArray[np.float64]
    tau_unsaturated: NDArray[np.float64]
    saturated: bool
    frame_pos: NDArray[np.float64]
    frame_rot: NDArray[np.float64]
    force: NDArray[np.float64]
    torque: NDArray[np.float64]
    internal: NDArray[np.float64]
    quat_error: NDArray[np.float64]
    potential: float
    fallback: str
    conditioning: float


class IpcController:
    """IPC / IPC-IF for a hand described by a :class:`HandDescription`.

    Args:
        hand: the hand; its number of fingers must equal ``config.n_fingers``.
        config: gains and switches.
    """

    def __init__(self, hand: HandDescription, config: ControllerConfig) -> None:
        if config.n_fingers != hand.n_fingers:
            raise ConfigError(f"ControllerConfig.n_fingers = {config.n_fingers}: must be "
                              f"{hand.n_fingers}, the number of fingers of hand {hand.name!r}")
        self.hand = hand
        self.model = HandModel(hand)
        self.n = hand.n_fingers
        self.pairs = hand.frame_pairs
        self.config = config
        self.pos_des = np.zeros(3)
        self.rot_des = np.eye(3)
        self._last_normals: NDArray[np.float64] | None = None
        self._last_points: NDArray[np.float64] | None = None
        # preallocated work arrays of compute() (never handed out)
        n, nv = self.n, self.model.nv
        self._rows = np.zeros((6 + 4 * n, nv))
        self._rows_top, self._rows_jac = self._rows[:6 + n], self._rows[6 + n:]
        self._minv = np.zeros((6 + 4 * n, nv))
        self._minv_top, self._minv_jac = self._minv[:6 + n], self._minv[6 + n:]
        self._z = np.zeros(6 + 4 * n)
        self._z_top, self._z_tail = self._z[:6 + n], self._z[6 + n:]
        self._tf = np.zeros((n, 3))
        self._tf_flat = self._tf.reshape(-1)
        self._tau0 = np.zeros(nv)
        self._pos_coef = [1.0 / n if k % 3 == r else 0.0 for r in range(3)
                          for k in range(3 * n)]
        self._distinct_pairs = len(set(self.pairs[0]) | set(self.pairs[1])) == 4
        self._prep_cfg: ControllerConfig | None = None
        self._prep: _Prepared | None = None
        # the compiled fast path (None: the Python reference path); see tick_kernel.py
        self._kernel = None if os.environ.get("IPC_CORE_NO_JIT", "") not in ("", "0") \
            else _load_kernel()
        self._lay = None if self._kernel is None else self._kernel.out_layout(n, nv)
        # the one-call tick (MuJoCo's C API from numba), None: the two-kernel path above
        self._fused = (self._kernel if self._kernel is not None
                       and self._kernel.tick_full is not None else None)
        self._no_points = np.zeros((0, 3))  # "no normals / points given" for tick_full
        self._offsets = np.zeros((n, 3))  # tick_full's contact-point offsets (scratch)
        self._site_body = np.asarray(self.model._site_body, dtype=np.int32)
        self._mj_addresses: tuple[object, object, int, int] = (None, None, 0, 0)

    @property
    def tick_path(self) -> str:
        """'numba' when compute() runs the compiled kernels, 'python' otherwise."""
        return "python" if self._kernel is None else "numba"

    def warm_up(self, q: NDArray[np.float64] | None = None) -> float:
        """Run ticks on an initial configuration so that the compiled kernels are loaded
        (or compiled, the first time on a machine) before the first real state.

        Args:
            q: joint angles (4N,); default the initial grasp of the default object
                (:func:`ipc_core.model.grasp.solve_initial_grasp`), or q = 0 if that fails.

        Runs the spring tick, and for IPC-IF also the tick with normals; the controller's
        held normals and set-point are restored afterwards. Returns the wall time [s].
        """
        import time
        t0 = time.perf_counter()
        saved = (self._last_normals, self._last_points, self.pos_des, self.rot_des)
        try:
            if q is None:
                try:
                    from ..model.grasp import solve_initial_grasp
                    from ..model.objects import ObjectSpec
                    q = solve_initial_grasp(self.hand, ObjectSpec()).q
                except Exception:  # noqa: BLE001 - any configuration compiles the kernels
                    q = np.zeros(self.model.nv)
            q = np.array(q, dtype=float).reshape(-1)
            qd = np.zeros(self.model.nv)
            try:
                self.model.update(q)
                tips = self.model.tips.copy()
                pos, rot = self.current_frame(q)
                self.pos_des, self.rot_des = pos, rot
                normals = tips - pos
                normals /= np.maximum(np.linalg.norm(normals, axis=1), 1e-12)[:, None]
                self.reset()
                self.compute(q, qd)  # springs (IPC or IPC-IF without normals)
                if self.config.mode == "ipc_if":
                    self.compute(q, qd, normals, tips)
            except (FloatingPointError, ValueError, ZeroDivisionError,
                    np.linalg.LinAlgError):
                pass  # a degenerate initial configuration: the kernels are compiled anyway
        finally:
            self._last_normals, self._last_points, self.pos_des, self.rot_des = saved
        return time.perf_counter() - t0

    # -- set-points and gains ---------------------------------------------------------------
    def set_config(self, config: ControllerConfig) -> None:
        """Swap gains at run time (already validated by construction)."""
        if config.n_fingers != self.n:
            raise ConfigError(f"ControllerConfig.n_fingers = {config.n_fingers}: must be "
                              f"{self.n}")
        self.config = config

    def set_desired(self, pos: NDArray[np.float64], quat: NDArray[np.float64]) -> None:
        """Desired virtual-frame pose: position (3,) and quaternion (w, x, y, z)."""
        self.pos_des = np.asarray(pos, dtype=float).copy()
        self.rot_des = quat_to_mat(quat)

    def current_frame(self, q: NDArray[np.float64],
                      normals_out: NDArray[np.float64] | None = None
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Virtual frame (x_o, R_o) at joint angles q, e.g. to hold the current pose.

        Pass the contact normals that :meth:`compute` will get, so that with contact-point
        kinematics (IPC-IF) the frame is built from the same points as in the control law.
        """
        cfg = self.config
        offsets = None
        if (cfg.mode == "ipc_if" and cfg.contact_point_kinematics
                and normals_out is not None):
            offsets = (np.asarray(normals_out, dtype=float)
                       * -np.asarray(self.hand.tip_radius)[:, None])
        self.model.update(q, offsets=offsets)
        vf = virtual_frame(self.model.tips, self.pairs)
        return vf.pos.copy(), vf.rot.copy()

    def reset(self) -> None:
        """Forget the held normals (after a simulator reset or a re-grasp)."""
        self._last_normals = None
        self._last_points = None

    # -- the control law --------------------------------------------------------------------
    def compute(self, q: NDArray[np.float64], qd: NDArray[np.float64],
                normals_out: NDArray[np.float64] | None = None,
                contact_points: NDArray[np.float64] | None = None) -> ControlOutput:
        """One control tick.

        Args:
            q: joint angles (4N,) [rad].
            qd: joint velocities (4N,) [rad/s].
            normals_out: outward surface normals at the contacts (N, 3), or None.
            contact_points: contact positions (N, 3) for the IPC-IF lever arms, or None to
                use the fingertips.

        Returns:
            The :class:`ControlOutput` of this tick.
        """
        cfg = self.config
        prep = self._prep if self._prep_cfg is cfg else self._prepare(cfg)
        fallback = ""
        if prep.if_mode:
            if normals_out is not None:
                self._last_normals = np.asarray(normals_out, dtype=float)
                self._last_points = (None if contact_points is None
                                     else np.asarray(contact_points, dtype=float))
            if self._last_normals is None:
                fallback = "ipc"
        status = 3
        if self._fused is not None:
            # hand model + both kernels + mj_solveM in one compiled call (tick_full)
            out, status = self._compute_fused(prep, q, qd, fallback)
            if out is not None:
                return out
        if status == 3:  # tick_full did not run: the hand model through the bindings
            offsets = None
            if prep.if_mode and self._last_normals is not None and prep.contact_points:
                offsets = self._last_normals * prep.neg_tip_radius
            self.model.update(q, offsets=offsets)
            if self._kernel is not None:
                out = self._compute_compiled(prep, q, qd, fallback)
                if out is not None:
                    return out
        # (status 1 or 2: tick_full updated the hand model and left the tick to Python)
        frame = self._stage_frame(prep)
        pot = self._stage_potentials(prep, frame)
        internal = self._stage_internal(prep, frame, pot)
        self._stage_damping(prep, frame, pot, qd)
        v_n = self._stage_nullspace(prep, q, qd)
        return self._stage_output(prep, frame, pot, internal, v_n, fallback)

    def _compute_fused(self, prep: _Prepared, q: NDArray[np.float64],
                       qd: NDArray[np.float64], fallback: str
                       ) -> tuple[ControlOutput | None, int]:
        """The tick by tick_kernel.tick_full: (output, 0), or (None, status) to finish it
        on the Python reference path (1, 2: the hand model is updated) or to run the
        Python-level sequence instead (3: nothing was done; the inputs are not the plain
        float64 arrays of the expected shapes the kernels take, what _compute_compiled's
        _plain checks: tick_full's explicit signatures refuse other array types, and it
        checks the shapes itself)."""
        hm = self.model
        mj_model, mj_data, m_addr, d_addr = self._mj_addresses
        if hm.model is not mj_model or hm.data is not mj_data:  # (the bindings' _address
            # property costs ~1 us a call: read once per MjModel / MjData object)
            mj_model, mj_data = hm.model, hm.data
            m_addr, d_addr = mj_model._address, mj_data._address
            self._mj_addresses = (mj_model, mj_data, m_addr, d_addr)
        last_n, last_p = self._last_normals, self._last_points
        use_if = prep.if_mode and last_n is not None
        lay = self._lay
        out = np.empty(lay["size"])
        try:
            status = self._fused.tick_full(
                m_addr, d_addr, q, qd, prep.neg_tip_radius_flat,
                use_if and prep.contact_points, hm._qpos, hm._qvel, hm._site_xpos,
                hm._site_idx, self._site_body, hm.tips, hm.jac, hm.jac_rot, hm.gravity,
                self.pos_des, self.rot_des, last_n if use_if else self._no_points,
                last_p if (use_if and last_p is not None) else self._no_points, use_if,
                use_if and last_p is not None, prep.jit_ip, prep.jit_fp, self._rows,
                self._minv, self._z, self._tau0, out, self._offsets)
        except TypeError:  # no compiled signature for these argument types
            return None, 3
        if status:
            return None, status
        return self._output(out, fallback), 0

    def _compute_compiled(self, prep: _Prepared, q: NDArray[np.float64],
                          qd: NDArray[np.float64], fallback: str) -> ControlOutput | None:
        """The tick by the compiled kernels, or None to run the Python reference instead
        (unusual inputs, or a case the reference handles by raising or by numpy fallbacks)."""
        hm = self.model
        n, nv = self.n, hm.nv
        tips, jac = hm.tips, hm.jac
        use_if = prep.if_mode and self._last_normals is not None
        normals = self._last_normals if use_if else tips
        points = self._last_points if (use_if and self._last_points is not None) else tips
        if not (_plain(q, (nv,)) and _plain(qd, (nv,)) and _plain(tips, (n, 3))
                and _plain(jac, (3 * n, nv)) and _plain(normals, (n, 3))
                and _plain(points, (n, 3)) and _plain(self.pos_des, (3,))
                and _plain(self.rot_des, (3, 3)) and _plain(hm.gravity, (nv,))
                and _plain(self._tau0, (nv,))):
            return None
        kern, lay = self._kernel, self._lay
        out = np.empty(lay["size"])
        if kern.tick_pre(tips, jac, self.pos_des, self.rot_des, normals, points, use_if,
                         prep.jit_ip, prep.jit_fp, self._rows, self._z, out):
            return None
        mujoco.mj_solveM(hm.model, hm.data, self._minv, self._rows)
        if kern.tick_post(self._rows, self._minv, jac, q, qd, hm.gravity, use_if,
                          prep.jit_ip, prep.jit_fp, self._z, self._tau0, out):
            return None
        return self._output(out, fallback)

    def _output(self, out: NDArray[np.float64], fallback: str) -> ControlOutput:
        """The ControlOutput of a compiled tick's output buffer (views, no copies)."""
        nv, n = self.model.nv, self.n
        o_t, o_s = self._lay["tau"], self._lay["scalars"]
        _, _, cond, potential, sat = out[o_s:o_s + 5].tolist()
        return ControlOutput(
            tau=out[o_t + nv:o_t + 2 * nv], tau_unsaturated=out[o_t:o_t + nv],
            saturated=sat != 0.0, frame_pos=out[0:3], frame_rot=out[3:12].reshape(3, 3),
            force=out[12:15], torque=out[15:18], internal=out[22:22 + n],
            quat_error=out[19:22], potential=potential, fallback=fallback,
            conditioning=cond)

    # The tick in stages (what compute() runs; scripts/bench.py times them one by one).
    # Notation: rows = [J_xo; J_o,r; J_conn; J_H] (6 + 4N, 4N), z the matching generalized
    # wrench, so that tau = rows^T z + tau0 + g with the null-space terms folded into z.
    def _prepare(self, cfg: ControllerConfig) -> _Prepared:
        self._prep = _Prepared(cfg, self.n, self.hand.tip_radius, self.pairs)
        self._prep_cfg = cfg
        return self._prep

    def _stage_frame(self, prep: _Prepared) -> tuple[list[float], list[float], NDArray[np.float64],
                                    NDArray[np.float64], float, list[list[float]],
                                    list[list[float]]]:
        """Virtual frame and the rows J_xo, J_o,r, J_conn; also the connection terms."""
        n = self.n
        tips_l = self.model.tips.tolist()
        pos_l, rot_l, du, dv, cond = _frame_floats(tips_l, self.pairs)
        flat = np.array(pos_l + rot_l)
        # connection springs (always needed: J_conn enters the damping design)
        v_c, grad_tips, lengths, units = _connection_f(tips_l, prep.k_conn, prep.l_rest)
        # selection rows: J_xo = mean of the blocks, J_o,r = du (B_a - B_b) + dv (B_c - B_d),
        # J_conn,i = u_i^T (B_i - J_xo)
        (a, b), (c, d) = self.pairs
        nn = 3 * n
        inv_n = 1.0 / n
        coef = self._pos_coef[:]  # flat (6 + N) x 3N, row-major
        if self._distinct_pairs:
            for r in range(0, 9, 3):
                row = [0.0] * nn
                du0, du1, du2 = du[r], du[r + 1], du[r + 2]
                dv0, dv1, dv2 = dv[r], dv[r + 1], dv[r + 2]
                row[3 * a:3 * a + 3] = (du0, du1, du2)
                row[3 * b:3 * b + 3] = (-du0, -du1, -du2)
                row[3 * c:3 * c + 3] = (dv0, dv1, dv2)
                row[3 * d:3 * d + 3] = (-dv0, -dv1, -dv2)
                coef += row
        else:
            for r in range(0, 9, 3):
                row = [0.0] * nn
                for blk, mat, sgn in ((a, du, 1.0), (b, du, -1.0), (c, dv, 1.0), (d, dv, -1.0)):
                    o = 3 * blk
                    row[o] += sgn * mat[r]
                    row[o + 1] += sgn * mat[r + 1]
                    row[o + 2] += sgn * mat[r + 2]
                coef += row
        for i, (ux, uy, uz) in enumerate(units):
            mx, my, mz = -ux * inv_n, -uy * inv_n, -uz * inv_n
            row = [mx, my, mz] * n
            o = 3 * i
            row[o:o + 3] = (ux + mx, uy + my, uz + mz)
            coef += row
        np.matmul(np.array(coef).reshape(6 + n, nn), self.model.jac, out=self._rows_top)
        self._rows_jac[:] = self.model.jac
        return (pos_l, rot_l, flat[0:3], flat[3:12].reshape(3, 3), cond, tips_l,
                [v_c, grad_tips, lengths])

    def _stage_potentials(self, prep: _Prepared, frame: tuple) -> tuple:
        """Object-level potentials and the commanded wrench (with gravity compensation)."""
        pos_l, rot_l, _, rot = frame[0], frame[1], frame[2], frame[3]
        v_t, g_pos, g_om_t = _translational_f(pos_l, rot_l, self.pos_des.tolist(), prep.kt)
        quat = mat_to_quat(rot.T @ self.rot_des)
        v_r, g_om_r = _rotational_f(quat.tolist(), rot_l, prep.kr)
        force = [-g_pos[0], -g_pos[1], -g_pos[2]]
        torque = [-(g_om_t[0] + g_om_r[0]), -(g_om_t[1] + g_om_r[1]),
                  -(g_om_t[2] + g_om_r[2])]
        wf, wm = force, torque
        if prep.gravity_compensation:
            wx, wy, wz = prep.weight
            cx, cy, cz = prep.com
            r = rot_l
            lx = r[0] * cx + r[1] * cy + r[2] * cz
            ly = r[3] * cx + r[4] * cy + r[5] * cz
            lz = r[6] * cx + r[7] * cy + r[8] * cz
            wf = [force[0] + wx, force[1] + wy, force[2] + wz]
            wm = [torque[0] + (ly * wz - lz * wy), torque[1] + (lz * wx - lx * wz),
                  torque[2] + (lx * wy - ly * wx)]
        return v_t + v_r, force, torque, wf + wm, quat

    def _stage_internal(self, prep: _Prepared, frame: tuple, pot: tuple
                        ) -> NDArray[np.float64]:
        """Internal forces: springs (IPC) or projected normal forces (IPC-IF).

        Writes the fingertip forces into the J_H part of z; returns the 'internal' output.
        """
        v_c, grad_tips, lengths = frame[6]
        normals = self._last_normals
        tail = self._z_tail
        if not prep.if_mode or normals is None:
            tail[:] = [-x for g in grad_tips for x in g]
            return np.array([k * (ln - l0) for k, ln, l0 in
                             zip(prep.k_conn, lengths, prep.l_rest, strict=True)])
        pts = self._last_points
        points = frame[5] if pts is None else pts.tolist()
        nrm = normals.tolist()
        n = self.n
        g_flat = _grasp_flat([[-x, -y, -z] for x, y, z in nrm], points, frame[0])
        grasp = np.array(g_flat).reshape(6, n)
        projected = _project_f(grasp, prep.rank_tol, prep.f_internal_l)
        wrench = pot[3]
        if projected is None:  # SVD not known finite: numpy's own path (and its errors)
            internal = null_projector(grasp, prep.rank_tol) @ prep.f_internal
            internal = np.minimum(np.maximum(internal, 0.0), prep.tip_force_limit)
            residual = (grasp @ internal).tolist()
            for k in range(6):
                wrench[k] -= residual[k]
            np.multiply(normals, internal[:, None], out=self._tf)
            np.negative(self._tf_flat, out=tail)
            return internal
        # clamp to [0, limit] (max/min keep a nan like np.maximum/np.minimum do)
        limit = prep.tip_force_limit
        f_l = [min(max(f, 0.0), limit) for f in projected]
        # What the soft rank decision (and the clamp) leaves as a resultant on the object is
        # taken back through the virtual frame, whose wrench reaches the fingertips without
        # an internal component: the squeeze then has no resultant at all.
        for k in range(6):
            row = g_flat[k * n:(k + 1) * n]
            acc = 0.0
            for g, f in zip(row, f_l, strict=True):
                acc += g * f
            wrench[k] -= acc
        # fingertip forces -n_i f_i into the J_H part of z
        tail[:] = [-(c * f) for n_i, f in zip(nrm, f_l, strict=True) for c in n_i]
        return np.array(f_l)

    def _stage_damping(self, prep: _Prepared, frame: tuple, pot: tuple,
                       qd: NDArray[np.float64]) -> None:
        """Damping from the diagonal generalized inertia (3.87-3.99) into z[:6+N]."""
        hm = self.model
        mujoco.mj_solveM(hm.model, hm.data, self._minv, self._rows)
        top = self._rows_top
        inv_mass = np.einsum("ij,ij->i", top, self._minv_top).tolist()
        vel = (top @ qd).tolist()
        r = frame[1]
        k_x = _diag_rkrt(r, prep.kt, prep.kt_diag) + _diag_rkrt(r, prep.kr, prep.kr_diag)
        # z_k = w_k - 2 zeta_k sqrt(m_k k_k) v_k on floats: the same IEEE operations in the
        # same order as the elementwise numpy form (bit-identical), without ~8 array calls
        self._z_top[:] = [
            w - (two_zeta * math.sqrt((1.0 / im + add) * k)) * v
            for w, two_zeta, im, add, k, v in zip(
                pot[3] + prep.zeros_n, prep.two_ratios_l, inv_mass, prep.mass_add_l,
                k_x + prep.k_conn, vel, strict=True)]

    def _stage_nullspace(self, prep: _Prepared, q: NDArray[np.float64],
                         qd: NDArray[np.float64]) -> float:
        """Null-space coupling, dynamically consistent projection; returns V_N."""
        n = self.n
        ql, qdl = q.tolist(), qd.tolist()
        k_n, c3, damp, alpha = prep.null_k, prep.null_c3, prep.null_d, prep.alpha
        tau0 = []
        ssq = 0.0
        for i in range(n):
            o = 4 * i
            res = ql[o + 2] - alpha * ql[o + 3]
            ssq += res * res
            tau0 += [-0.0 - damp * qdl[o], -0.0 - damp * qdl[o + 1],
                     -(k_n * res) - damp * qdl[o + 2], -(c3 * res) - damp * qdl[o + 3]]
        tau0 = np.array(tau0)
        self._tau0 = tau0
        minv_jac = self._minv_jac
        lam = _solve(minv_jac @ self.model.jac.T, minv_jac @ tau0)
        self._z_tail -= lam
        return 0.5 * k_n * ssq

    def _stage_output(self, prep: _Prepared, frame: tuple, pot: tuple,
                      internal: NDArray[np.float64], v_n: float, fallback: str
                      ) -> ControlOutput:
        tau = self._rows.T @ self._z
        tau += self._tau0
        tau += self.model.gravity
        limit = prep.torque_limit
        tau_sat = np.minimum(np.maximum(tau, -limit), limit)
        potential = pot[0] if (prep.if_mode and self._last_normals is not None) \
            else pot[0] + frame[6][0]
        quat = pot[4]
        return ControlOutput(
            tau=tau_sat, tau_unsaturated=tau, saturated=bool((tau_sat != tau).any()),
            frame_pos=frame[2], frame_rot=frame[3], force=np.array(pot[1]),
            torque=np.array(pot[2]), internal=internal, quat_error=quat[1:],
            potential=potential + v_n, fallback=fallback, conditioning=frame[4])


def _load_kernel():  # type: ignore[no-untyped-def]
    """ipc_core.control.tick_kernel if numba imports, else None."""
    try:
        from . import tick_kernel
    except ImportError:
        return None
    return tick_kernel


def _plain(x: object, shape: tuple[int, ...]) -> bool:
    """x is a writeable C-contiguous float64 ndarray of this shape (what the kernels take)."""
    if type(x) is not np.ndarray or x.shape != shape or x.dtype != np.float64:
        return False
    flags = x.flags
    return flags.c_contiguous and flags.writeable


def _diag_rkrt(r: list[float], k: list[float], diagonal: bool) -> list[float]:
    """diag(R K R^T) for R, K row-major (9)."""
    if diagonal:
        k0, k1, k2 = k[0], k[4], k[8]
        return [r[0] * k0 * r[0] + r[1] * k1 * r[1] + r[2] * k2 * r[2],
                r[3] * k0 * r[3] + r[4] * k1 * r[4] + r[5] * k2 * r[5],
                r[6] * k0 * r[6] + r[7] * k1 * r[7] + r[8] * k2 * r[8]]
    out = []
    for i in (0, 3, 6):
        a, b, c = r[i], r[i + 1], r[i + 2]
        out.append((a * k[0] + b * k[3] + c * k[6]) * a + (a * k[1] + b * k[4] + c * k[7]) * b
                   + (a * k[2] + b * k[5] + c * k[8]) * c)
    return out


try:  # the gufunc behind np.linalg.solve (private; the public call is the fallback)
    from numpy.linalg import _umath_linalg as _ul
    _SOLVE1 = _ul.solve1
except (ImportError, AttributeError):  # pragma: no cover - depends on the numpy build
    _SOLVE1 = None


def _solve(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """np.linalg.solve(a, b) for float64 (k, k), (k,): the same LAPACK gufunc, less overhead.

    A non-finite result (singular matrix, inf/nan input) is recomputed by np.linalg.solve,
    so its result or LinAlgError is exactly numpy's.
    """
    if _SOLVE1 is not None:
        with np.errstate(all="ignore"):
            x = _SOLVE1(a, b, signature="dd->d")
        if math.isfinite(float(x @ x)):
            return x
    return np.linalg.solve(a, b)


class _Prepared:
    """Per-configuration constants of the tick (rebuilt whenever ``config`` is replaced)."""

    def __init__(self, cfg: ControllerConfig, n: int, tip_radius: tuple[float, ...],
                 pairs: tuple[tuple[int, int], tuple[int, int]] = ((0, 1), (2, 3))) -> None:
        self.if_mode = cfg.mode == "ipc_if"
        self.contact_points = bool(cfg.contact_point_kinematics)
        self.neg_tip_radius = -np.asarray(tip_radius, dtype=float)[:, None]
        self.neg_tip_radius_flat = np.ascontiguousarray(self.neg_tip_radius[:, 0])
        self.kt = np.asarray(cfg.k_trans, dtype=float).ravel().tolist()
        self.kr = np.asarray(cfg.k_rot, dtype=float).ravel().tolist()
        self.kt_diag = _is_diagonal(self.kt)
        self.kr_diag = _is_diagonal(self.kr)
        self.k_conn = np.asarray(cfg.k_conn, dtype=float).tolist()
        self.l_rest = np.asarray(cfg.l_rest, dtype=float).tolist()
        self.f_internal = np.asarray(cfg.f_internal, dtype=float)
        self.f_internal_l = self.f_internal.tolist()
        self.rank_tol = cfg.grasp_rank_tol
        self.tip_force_limit = cfg.tip_force_limit
        self.torque_limit = cfg.torque_limit
        self.gravity_compensation = bool(cfg.gravity_compensation)
        self.weight = (-cfg.object_mass * np.asarray(cfg.gravity)).tolist()
        self.com = np.asarray(cfg.object_com_virtual, dtype=float).tolist()
        self.two_ratios = 2.0 * np.repeat(np.asarray(cfg.damping_ratio), (3, 3, n))
        mass_add = np.zeros(6 + n)
        mass_add[:3] += cfg.object_mass
        mass_add[3:6] += cfg.object_inertia
        self.mass_add = mass_add
        self.mass_add_l = mass_add.tolist()
        self.two_ratios_l = self.two_ratios.tolist()
        self.zeros_n = [0.0] * n
        self.null_k = cfg.null_stiffness
        self.null_c3 = -cfg.coupling * cfg.null_stiffness
        self.null_d = cfg.null_damping
        self.alpha = cfg.coupling
        # the same constants packed for the compiled kernels (layout: tick_kernel.py)
        self.jit_ip = np.array([n, 4 * n, *pairs[0], *pairs[1], int(self.if_mode),
                                int(self.kt_diag), int(self.kr_diag),
                                int(self.gravity_compensation)], dtype=np.int64)
        self.jit_fp = np.array(
            self.kt + self.kr + self.k_conn + self.l_rest + self.f_internal_l
            + [float(self.rank_tol), float(self.tip_force_limit), float(self.torque_limit)]
            + list(self.weight) + list(self.com) + self.two_ratios_l + self.mass_add_l
            + [float(self.null_k), float(self.null_c3), float(self.null_d),
               float(self.alpha)], dtype=np.float64)


def _is_diagonal(k: list[float]) -> bool:
    return all(k[i] == 0.0 for i in (1, 2, 3, 5, 6, 7))
