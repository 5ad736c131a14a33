"""The passivity-based object-level impedance controller: IPC and IPC-IF (sections 3.3-3.4).

One call of :meth:`IpcController.compute` is a full control tick::

    tau = -D(theta) theta_dot - dV/dtheta + g(theta) + N(theta) tau_N   (3.47, 3.73)
          [+ J_H^T n (I - G^+ G) f_s  for IPC-IF, replacing the connection springs]
          [+ J_xo^T f_g + J_o,r^T m_g for gravity compensation]

with the damping designed from the generalized inertia (3.87-3.99) and the null-space coupling
projected by the dynamically consistent N = I - J^T Lambda J M^-1 (3.81-3.83).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .controller_config import ControllerConfig
from .errors import ConfigError
from .hand_description import HandDescription
from .hand_model import HandModel
from .internal_forces import internal_forces
from .potentials import connection, nullspace_coupling, rotational, translational
from .rotations import quat_to_mat
from .virtual_frame import virtual_frame, virtual_frame_jacobians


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

    def current_frame(self, q: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                              NDArray[np.float64]]:
        """Virtual frame (x_o, R_o) at joint angles q, e.g. to hold the current pose."""
        self.model.update(q)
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
        n = self.n
        hm = self.model
        hm.update(q)
        jac = hm.jac
        tips = hm.tips
        vf = virtual_frame(tips, self.pairs)
        rot = vf.rot
        j_pos, j_rot = virtual_frame_jacobians(vf, jac, n, self.pairs)

        v_t, g_pos, g_om_t = translational(vf.pos, rot, self.pos_des, cfg.k_trans)
        v_r, g_om_r, eps = rotational(rot, self.rot_des, cfg.k_rot)
        force = -g_pos
        torque = -(g_om_t + g_om_r)
        wrench_f, wrench_m = force, torque
        if cfg.gravity_compensation:
            weight = -cfg.object_mass * np.asarray(cfg.gravity)  # what the hand must carry
            lever = rot @ np.asarray(cfg.object_com_virtual)
            wrench_f = force + weight
            wrench_m = torque + np.cross(lever, weight)

        # internal forces: connection springs (IPC) or projected normal forces (IPC-IF)
        v_c, grad_tips, lengths, units = connection(tips, cfg.k_conn, cfg.l_rest)
        fallback = ""
        if cfg.mode == "ipc_if":
            if normals_out is not None:
                self._last_normals = np.asarray(normals_out, dtype=float)
                self._last_points = (None if contact_points is None
                                     else np.asarray(contact_points, dtype=float))
            if self._last_normals is None:
                fallback = "ipc"
        normals = self._last_normals
        if cfg.mode == "ipc" or normals is None:
            tip_forces = -grad_tips
            internal = cfg.k_conn * (lengths - cfg.l_rest)
            potential = v_t + v_r + v_c
        else:
            points = tips if self._last_points is None else self._last_points
            internal, _ = internal_forces(-normals, points, vf.pos,
                                          cfg.f_internal, cfg.grasp_rank_tol)
            internal = np.clip(internal, 0.0, cfg.tip_force_limit)
            tip_forces = -normals * internal[:, None]
            potential = v_t + v_r

        tau = j_pos.T @ wrench_f + j_rot.T @ wrench_m + jac.T @ tip_forces.reshape(-1)

        # damping by the diagonal generalized inertia (3.87-3.99)
        blocks = jac.reshape(n, 3, -1)
        j_conn = np.einsum("ij,ijk->ik", units, blocks - j_pos[None])
        j_tot = np.vstack([j_pos, j_rot, j_conn])
        minv_rows = hm.solve_mass(np.vstack([j_tot, jac]))
        minv_tot, minv_jac = minv_rows[: 6 + n], minv_rows[6 + n:]
        inv_mass = np.einsum("ij,ij->i", j_tot, minv_tot)
        mass_x = 1.0 / inv_mass
        mass_x[:3] += cfg.object_mass
        mass_x[3:6] += cfg.object_inertia
        k_x = np.concatenate([np.einsum("ij,jk,ik->i", rot, cfg.k_trans, rot),
                              np.einsum("ij,jk,ik->i", rot, cfg.k_rot, rot), cfg.k_conn])
        ratios = np.repeat(np.asarray(cfg.damping_ratio), (3, 3, n))
        d_x = 2.0 * ratios * np.sqrt(mass_x * k_x)
        tau -= j_tot.T @ (d_x * (j_tot @ qd))

        # null-space coupling theta_3 = alpha theta_4, dynamically consistent projection
        v_n, grad_n = nullspace_coupling(q, cfg.null_stiffness, cfg.coupling, n)
        tau0 = -grad_n - cfg.null_damping * qd
        lam_rhs = np.linalg.solve(minv_jac @ jac.T, minv_jac @ tau0)
        tau += tau0 - jac.T @ lam_rhs

        tau += hm.gravity
        limit = cfg.torque_limit
        tau_sat = np.clip(tau, -limit, limit)
        return ControlOutput(
            tau=tau_sat, tau_unsaturated=tau, saturated=bool(np.any(tau_sat != tau)),
            frame_pos=vf.pos, frame_rot=rot, force=force, torque=torque, internal=internal,
            quat_error=eps, potential=potential + v_n, fallback=fallback,
            conditioning=vf.conditioning)
