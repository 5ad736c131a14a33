"""The specification of one control tick of IPC / IPC-IF (sections 3.3-3.4), in numpy.

:func:`control_tick` composes the public building blocks, each proved on its own (central
finite differences in ``tests/unit/test_gradients.py``, MuJoCo in ``test_kinematics.py``):

* :func:`~ipc_core.control.virtual_frame.virtual_frame` and
  :func:`~ipc_core.control.virtual_frame.virtual_frame_jacobians` (3.42-3.46);
* :func:`~ipc_core.control.potentials.translational`,
  :func:`~ipc_core.control.potentials.rotational`,
  :func:`~ipc_core.control.potentials.connection` (3.49-3.51) and
  :func:`~ipc_core.control.potentials.coupling_potential` (the subtask of 3.83, on the
  hand's couplings);
* :func:`~ipc_core.control.internal_forces.grasp_matrix` and
  :func:`~ipc_core.control.internal_forces.null_projector` (3.4.1), and for the
  'friction_cone' internal-force mode
  :func:`~ipc_core.control.internal_forces.friction_cone_scale`;
* :func:`~ipc_core.control.virtual_frame.coordinate_map` (the fingertip forces the frame
  coordinates command);

then adds the damping designed from the diagonal generalized inertia (3.87-3.99), the
dynamically consistent null-space projection (3.81-3.83) and the torque assembly with
saturation. It is written to be read and extended, not for speed: the compiled kernel
(:mod:`ipc_core.control.tick_kernel`) evaluates the same law and is tested against this
function (``tests/unit/test_tick_spec.py``, <= 1e-9 relative on the torques). Where the
kernel meets a case it does not handle (undefined frame, a singular solve, a non-finite
grasp matrix ...), the controller runs this function, so that errors and fallbacks are
always the ones written here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..model.hand_model import HandModel
from .controller_config import ControllerConfig
from .internal_forces import cone_held, friction_cone_scale, grasp_matrix, null_projector
from .potentials import connection, coupling_potential, rotational, translational
from .virtual_frame import coordinate_map, skew, virtual_frame, virtual_frame_jacobians


@dataclass
class ControlOutput:
    """Everything one tick produced (palm frame).

    Attributes:
        tau: saturated joint torques (n_joints,) [N m].
        tau_unsaturated: before saturation (n_joints,).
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
        tip_force: the Cartesian force each controlled point commands (N, 3) [N]: the
            impedance share (the frame wrench and the damping of the frame coordinates,
            distributed by :func:`~ipc_core.control.virtual_frame.coordinate_map`) plus
            the internal forces, so that tau_unsaturated = J_H^T tip_force + N tau_N + g.
        internal_scale: lambda, the factor of the 'friction_cone' mode on the projected
            internal forces (1 otherwise).
        cone_held: IPC-IF with normals: every tip_force lies in its friction cone of
            coefficient friction_cone_margin * friction_coefficient (either internal-force
            mode); True without normals (nothing is checked).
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
    tip_force: NDArray[np.float64]
    internal_scale: float
    cone_held: bool


@dataclass(frozen=True)
class TickParams:
    """The constants of the tick, prepared once per :class:`ControllerConfig`.

    Attributes:
        n: number of fingers N.
        pairs: the virtual frame's finger pairs ((a, b), (c, d)).
        if_mode: IPC-IF (normal internal forces) rather than IPC (connection springs).
        contact_points: IPC-IF controls the contact points (fingertip site + normal offset).
        neg_tip_radius: -r_i per finger (N,): the offset to the contact point is n_i (-r_i).
        k_trans, k_rot: K_t, K_r in the virtual frame (3, 3).
        k_conn, l_rest: connection stiffness and rest length per finger (N,).
        f_internal: desired normal force magnitudes f_s (N,).
        rank_tol: soft rank tolerance of the grasp matrix.
        friction_cone: the 'friction_cone' internal-force mode.
        cone_mu: friction_cone_margin * friction_coefficient, the cone the tip forces are
            kept in (and checked against).
        max_scale: the largest factor lambda of the 'friction_cone' mode.
        tip_force_limit: clamp of the projected normal forces [N].
        torque_limit: saturation of every joint [N m]; a joint saturates at the lower of
            this and its effort limit in the hand description (:meth:`joint_torque_limits`).
        gravity_compensation: add the object's weight to the commanded wrench (3.4.2).
        weight: -m g, the force that holds the object (3,) [N].
        com: the object's centre of mass in the virtual frame (3,).
        damping_ratio: zeta of the (translational, rotational, connection) coordinates.
        object_mass, object_inertia: added to the generalized inertia of the frame
            coordinates in the damping design.
        null_stiffness, null_damping: K_N, D_N of the null-space subtask on the hand's
            couplings (``HandDescription.couplings``).
        coupling: alpha, the factor on every coupling's ratio (theta_3 = alpha theta_4 on
            the thesis hand, whose couplings have ratio 1).
    """

    n: int
    pairs: tuple[tuple[int, int], tuple[int, int]]
    if_mode: bool
    contact_points: bool
    neg_tip_radius: NDArray[np.float64]
    k_trans: NDArray[np.float64]
    k_rot: NDArray[np.float64]
    k_conn: NDArray[np.float64]
    l_rest: NDArray[np.float64]
    f_internal: NDArray[np.float64]
    rank_tol: float
    friction_cone: bool
    cone_mu: float
    max_scale: float
    tip_force_limit: float
    torque_limit: float
    gravity_compensation: bool
    weight: NDArray[np.float64]
    com: NDArray[np.float64]
    damping_ratio: NDArray[np.float64]
    object_mass: float
    object_inertia: float
    null_stiffness: float
    null_damping: float
    coupling: float

    def joint_torque_limits(self, effort_limits: NDArray[np.float64]) -> NDArray[np.float64]:
        """Per-joint saturation (n_joints,): ``torque_limit`` within the hand's effort
        limits (``HandModel.effort_limits``)."""
        return np.minimum(self.torque_limit, effort_limits)

    @classmethod
    def from_config(cls, cfg: ControllerConfig, tip_radius: tuple[float, ...],
                    pairs: tuple[tuple[int, int], tuple[int, int]]) -> TickParams:
        """The tick constants of ``cfg`` for a hand with these tip radii and frame pairs."""
        def vec(x: object) -> NDArray[np.float64]:
            return np.array(x, dtype=float)

        return cls(
            n=cfg.n_fingers, pairs=pairs, if_mode=cfg.mode == "ipc_if",
            contact_points=bool(cfg.contact_point_kinematics),
            neg_tip_radius=-vec(tip_radius), k_trans=vec(cfg.k_trans), k_rot=vec(cfg.k_rot),
            k_conn=vec(cfg.k_conn), l_rest=vec(cfg.l_rest), f_internal=vec(cfg.f_internal),
            rank_tol=float(cfg.grasp_rank_tol),
            friction_cone=cfg.internal_force_mode == "friction_cone",
            cone_mu=float(cfg.friction_cone_margin) * float(cfg.friction_coefficient),
            max_scale=float(cfg.internal_force_max_scale),
            tip_force_limit=float(cfg.tip_force_limit),
            torque_limit=float(cfg.torque_limit),
            gravity_compensation=bool(cfg.gravity_compensation),
            weight=-float(cfg.object_mass) * vec(cfg.gravity), com=vec(cfg.object_com_virtual),
            damping_ratio=vec(cfg.damping_ratio), object_mass=float(cfg.object_mass),
            object_inertia=float(cfg.object_inertia),
            null_stiffness=float(cfg.null_stiffness), null_damping=float(cfg.null_damping),
            coupling=float(cfg.coupling))


def contact_offsets(params: TickParams, normals: NDArray[np.float64] | None
                    ) -> NDArray[np.float64] | None:
    """The offsets from the fingertip sites to the contact points, n_i (-r_i) (N, 3), when
    the tick controls the contact points (IPC-IF with normals), else None."""
    if not (params.if_mode and params.contact_points and normals is not None):
        return None
    return normals * params.neg_tip_radius[:, None]


def control_tick(model: HandModel, params: TickParams, q: NDArray[np.float64],
                 qd: NDArray[np.float64], pos_des: NDArray[np.float64],
                 rot_des: NDArray[np.float64], normals: NDArray[np.float64] | None = None,
                 points: NDArray[np.float64] | None = None) -> ControlOutput:
    """One tick: the hand model at ``q``, then the control law.

    Args:
        model: the controller's hand model; updated at q (at the contact points when
            IPC-IF controls them).
        params: the prepared constants.
        q: joint angles (n_joints,) [rad].
        qd: joint velocities (n_joints,) [rad/s].
        pos_des: desired frame position (3,).
        rot_des: desired frame rotation (3, 3).
        normals: outward contact normals (N, 3) for IPC-IF, or None (then IPC-IF falls back
            to the connection springs).
        points: contact points (N, 3) for the IPC-IF lever arms, or None for the fingertips
            (the controlled points).

    Returns:
        The tick's :class:`ControlOutput`.

    Raises:
        FloatingPointError: the virtual frame is undefined (coincident or parallel tips).
        ZeroDivisionError: a fingertip at the frame origin (zero connection length), or a
            frame coordinate without inertia.
        ValueError: a negative damping radicand (an indefinite inertia or stiffness).
        numpy.linalg.LinAlgError: a singular null-space projection (J_H M^-1 J_H^T).
    """
    n, nv = params.n, model.nv
    use_normals = params.if_mode and normals is not None
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    if use_normals:
        normals = np.asarray(normals, dtype=float)
    model.update(q, offsets=contact_offsets(params, normals))
    tips, jac, gravity = model.tips, model.jac, model.gravity
    blocks = jac.reshape(n, 3, nv)  # J_i, the Jacobian of fingertip i

    # -- virtual frame and its Jacobians (3.42-3.46) -----------------------------------------
    frame = virtual_frame(tips, params.pairs)
    j_pos, j_rot = virtual_frame_jacobians(frame, jac, n, params.pairs)

    # -- object-level potentials and the commanded wrench (3.49, 3.50) ---------------------
    v_t, grad_pos, grad_om_t = translational(frame.pos, frame.rot, pos_des, params.k_trans)
    v_r, grad_om_r, quat_error = rotational(frame.rot, rot_des, params.k_rot)
    force = -grad_pos
    torque = -(grad_om_t + grad_om_r)
    wrench = np.concatenate([force, torque])
    if params.gravity_compensation:  # hold the object's weight at its COM (3.4.2)
        lever = frame.rot @ params.com
        wrench += np.concatenate([params.weight, skew(lever) @ params.weight])

    # -- connection springs (3.51): their coordinates are damped in every mode -------------
    v_conn, grad_tips, lengths, units = connection(tips, params.k_conn, params.l_rest)
    # J_conn,i = u_i^T (J_i - J_xo): the rate of |x_i - x_o|
    j_conn = np.einsum("ij,ijk->ik", units, blocks - j_pos)

    # -- internal forces: fingertip forces f_tip, with tau = J_H^T f_tip --------------------
    if use_normals:  # IPC-IF (3.4.1): normal forces in the null space of G
        pts = tips if points is None else np.asarray(points, dtype=float)
        grasp = grasp_matrix(-normals, pts, frame.pos)  # inward normals
        projected = null_projector(grasp, params.rank_tol) @ params.f_internal
        internal = np.clip(projected, 0.0, params.tip_force_limit)
        # what the soft rank decision and the clamp leave as a resultant on the object is
        # taken back through the frame wrench, so that the squeeze has no resultant at all
        wrench -= grasp @ internal
        tip_forces = -normals * internal[:, None]
        potential = v_t + v_r
    else:  # IPC: the connection springs (3.51)
        internal = params.k_conn * (lengths - params.l_rest)
        tip_forces = -grad_tips
        potential = v_t + v_r + v_conn

    # -- damping from the diagonal generalized inertia (3.87-3.99) --------------------------
    # coordinates y = rows theta_dot: x_o (3), omega_o (3), the connection lengths (N)
    rows = np.vstack([j_pos, j_rot, j_conn])
    minv_rows = model.solve_mass(rows)  # M^-1 rows^T, row by row
    inv_mass = np.einsum("ij,ij->i", rows, minv_rows)  # 1 / m_k = j_k M^-1 j_k^T
    if not np.all(inv_mass != 0.0):
        raise ZeroDivisionError("damping design: a frame coordinate without inertia")
    added = np.concatenate([np.full(3, params.object_mass), np.full(3, params.object_inertia),
                            np.zeros(n)])
    mass = 1.0 / inv_mass + added
    rkrt_t = np.einsum("ij,jk,ik->i", frame.rot, params.k_trans, frame.rot)  # diag(R K R^T)
    rkrt_r = np.einsum("ij,jk,ik->i", frame.rot, params.k_rot, frame.rot)
    stiffness = np.concatenate([rkrt_t, rkrt_r, params.k_conn])
    radicand = mass * stiffness
    if np.any(radicand < 0.0):
        raise ValueError("damping design: negative m k (indefinite inertia or stiffness)")
    zeta = np.repeat(params.damping_ratio, (3, 3, n))
    damping = 2.0 * zeta * np.sqrt(radicand)  # d_k = 2 zeta_k sqrt(m_k k_k)
    velocity = rows @ qd
    coord_forces = np.concatenate([wrench, np.zeros(n)]) - damping * velocity

    # -- the commanded fingertip forces, and the squeeze that keeps them in the cones -------
    cmap = coordinate_map(frame, units, params.pairs)
    tip_force = (cmap.T @ coord_forces).reshape(n, 3) + tip_forces
    scale, held = 1.0, True
    if use_normals:
        if params.friction_cone:
            scale = _cone_scale(params, cmap, grasp, normals, projected, tip_force)
        if scale != 1.0:  # (scale 1: the 'fixed' tick, bit for bit)
            squeeze = np.clip(scale * projected, 0.0, params.tip_force_limit)
            coord_forces[:6] -= grasp @ (squeeze - internal)  # its resultant, as above
            internal = squeeze
            tip_forces = -normals * internal[:, None]
            tip_force = (cmap.T @ coord_forces).reshape(n, 3) + tip_forces
        held = cone_held(tip_force, -normals, params.cone_mu)

    # -- null-space coupling, dynamically consistent projection (3.81-3.83) ----------------
    joint, follows, ratio = model.couplings
    v_null, grad_null = coupling_potential(q, params.null_stiffness, joint, follows,
                                           params.coupling * ratio)
    tau_null = -grad_null - params.null_damping * qd
    # N tau_null = tau_null - J_H^T Lambda J_H M^-1 tau_null, Lambda = (J_H M^-1 J_H^T)^-1
    minv_jac = model.solve_mass(jac)  # M^-1 J_H^T, row by row
    lam = np.linalg.solve(minv_jac @ jac.T, minv_jac @ tau_null)
    tau_null_projected = tau_null - jac.T @ lam

    # -- torques (3.47, 3.73) and saturation ------------------------------------------------
    tau = (rows.T @ coord_forces + jac.T @ tip_forces.reshape(-1) + tau_null_projected
           + gravity)
    limit = params.joint_torque_limits(model.effort_limits)
    tau_sat = np.clip(tau, -limit, limit)
    return ControlOutput(
        tau=tau_sat, tau_unsaturated=tau, saturated=bool(np.any(tau_sat != tau)),
        frame_pos=frame.pos, frame_rot=frame.rot, force=force, torque=torque,
        internal=internal, quat_error=np.asarray(quat_error), potential=float(potential + v_null),
        fallback="ipc" if params.if_mode and normals is None else "",
        conditioning=float(frame.conditioning), tip_force=tip_force,
        internal_scale=float(scale), cone_held=held)


def _cone_scale(params: TickParams, cmap: NDArray[np.float64], grasp: NDArray[np.float64],
                normals: NDArray[np.float64], projected: NDArray[np.float64],
                tip_force: NDArray[np.float64]) -> float:
    """lambda of the 'friction_cone' mode: the smallest >= 1 whose squeeze lambda P f_s keeps
    every commanded fingertip force in its cone (``friction_cone_scale``), at most
    ``max_scale`` and with lambda P f_s at most ``tip_force_limit``.

    Below that bound the squeeze is lambda p+ (p+ = max(P f_s, 0), the clamp at 0 fixed), so
    each fingertip force is affine in lambda: f_i = tip_force_i + (lambda - 1) d_i with d_i
    the squeeze p+_i along the inward normal minus the share of its resultant G p+ (the soft
    rank decision, the clamp) that the frame wrench takes back.
    """
    positive = np.maximum(projected, 0.0)
    top = float(positive.max())
    if not top > 0.0:
        return 1.0
    lam_max = min(params.max_scale, params.tip_force_limit / top)
    if not lam_max > 1.0:
        return 1.0
    n = positive.shape[0]
    direction = (-normals * positive[:, None]
                 - (cmap[:6].T @ (grasp @ positive)).reshape(n, 3))
    return 1.0 + friction_cone_scale(tip_force, direction, -normals, params.cone_mu,
                                     lam_max - 1.0)
