"""Validated configuration of the IPC / IPC-IF controller (gains of section 4.2 by default).

The thesis prints K_o,r = 700 and K_o,t = 200 but measures ~700 translational and ~200
rotational; the defaults take 700 as translational [N/m] and 200 as rotational [N m/rad].

Any other hand gets the thesis's gains carried over by dimensional analysis
(:class:`HandScales`, :meth:`ControllerConfig.for_hand`), and a configuration that knows its
control period refuses gains whose sampled loop would be unstable
(:func:`sampled_loop_report`). The law and both derivations are in ``docs/units.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ..model.scales import HandScales, hand_scales
from ..validation import fail, finite_vector, in_range, positive, spd_matrix

if TYPE_CHECKING:
    from ..model.hand_description import HandDescription

__all__ = ["INTERNAL_FORCE_MODES", "MODES", "THESIS_GAINS", "SAMPLED_LOOP_MARGIN",
           "ControllerConfig", "HandScales", "LoopCheck", "check_coupling",
           "finger_loop_inertia", "hand_scales", "mechanical_alpha", "sampled_loop_report",
           "scaled_gains", "stability_limit"]

MODES = ("ipc", "ipc_if")

#: how IPC-IF chooses the magnitude of its internal forces (``internal_force_mode``)
INTERNAL_FORCE_MODES = ("fixed", "friction_cone")

# -- gains by units ----------------------------------------------------------------------------
#: the gains of section 4.2 on the thesis hand (the ControllerConfig defaults); each is
#: carried to another hand by the factor of its unit (:func:`scaled_gains`)
THESIS_GAINS: dict[str, Any] = {
    "stiffness_translational": (700.0, 700.0, 700.0),
    "stiffness_rotational": (200.0, 200.0, 200.0),
    "connection_stiffness": 800.0,
    "rest_length": 0.15,
    "internal_force": 150.0,
    "null_stiffness": 50.0,
    "null_damping": 0.13 * math.sqrt(50.0),
}


def scaled_gains(scales: HandScales) -> dict[str, Any]:
    """The thesis's gains in the units of a hand with ``scales`` (damping ratios and the
    coupling alpha are dimensionless and stay)."""
    kt, kr = scales.stiffness_translational, scales.torque
    g = THESIS_GAINS
    return {
        "stiffness_translational": tuple(kt * v for v in g["stiffness_translational"]),
        "stiffness_rotational": tuple(kr * v for v in g["stiffness_rotational"]),
        "connection_stiffness": kt * g["connection_stiffness"],
        "rest_length": scales.length * g["rest_length"],
        "internal_force": scales.force * g["internal_force"],
        "null_stiffness": kr * g["null_stiffness"],
        "null_damping": scales.damping_rotational * g["null_damping"],
    }


# -- the sampled-loop check ------------------------------------------------------------------
#: refuse a loop beyond this fraction of its stability limit: omega ~ m^-1/2, so 1/2 keeps
#: the loop stable down to a quarter of the inertia it was checked with (other postures)
SAMPLED_LOOP_MARGIN = 0.5


def stability_limit(zeta: float) -> float:
    """The largest stable omega*dt of a mass-spring-damper whose force is sampled and held
    over each step of the semi-implicit Euler integrator (MuJoCo's), at damping ratio zeta:
    2 (sqrt(1 + zeta^2) - zeta) (Jury's test, ``docs/units.md``): 2 undamped, 0.89 at 0.9."""
    return 2.0 * (math.sqrt(1.0 + zeta * zeta) - zeta)


class LoopCheck(NamedTuple):
    """One loop of the sampled-loop check.

    Attributes:
        gain: the configuration key of the loop's stiffness.
        stiffness: the largest stiffness of the loop.
        inertia: the smallest inertia it acts on (object and, when known, the fingers).
        zeta: its damping ratio.
        omega_dt: sqrt(stiffness / inertia) * control_period.
        bound: SAMPLED_LOOP_MARGIN * stability_limit(zeta).
    """

    gain: str
    stiffness: float
    inertia: float
    zeta: float
    omega_dt: float
    bound: float

    @property
    def margin(self) -> float:
        """bound / omega_dt (> 1: accepted)."""
        return self.bound / self.omega_dt if self.omega_dt > 0 else math.inf


def sampled_loop_report(cfg: ControllerConfig) -> list[LoopCheck]:
    """The loops of ``cfg`` at its control period (empty without one).

    The frame's translation and rotation act on the object's mass and inertia plus the
    fingers' (``loop_inertia``; without it the object's alone, a lower bound: the fingers
    only add inertia). The connection springs (IPC) and the null-space spring act on the
    fingers alone and are checked when ``loop_inertia`` is known.
    """
    h = cfg.control_period
    if h is None:
        return []
    fingers = cfg.loop_inertia
    rows: list[tuple[str, float, float, float]] = [
        ("stiffness_translational", float(np.linalg.eigvalsh(cfg.k_trans)[-1]),
         cfg.object_mass + (fingers[0] if fingers else 0.0), float(cfg.damping_ratio[0])),
        ("stiffness_rotational", float(np.linalg.eigvalsh(cfg.k_rot)[-1]),
         cfg.object_inertia + (fingers[1] if fingers else 0.0), float(cfg.damping_ratio[1])),
    ]
    if fingers:
        if cfg.mode == "ipc":
            rows.append(("connection_stiffness", float(cfg.k_conn.max()), fingers[2],
                         float(cfg.damping_ratio[2])))
        k_n, d_n, m_n = cfg.null_stiffness, cfg.null_damping, fingers[3]
        zeta_n = d_n / (2.0 * math.sqrt(k_n * m_n)) if k_n > 0 else math.inf
        rows.append(("null_stiffness", k_n, m_n, zeta_n))
    out = []
    for gain, k, m, zeta in rows:
        if gain == "null_stiffness" and not math.isfinite(zeta):
            # damping alone: v' = (1 - d h / m) v is stable for d h / m < 2; reported as
            # an equivalent omega*dt = d h / m against the bound 2 (times the margin)
            w = cfg.null_damping * h / m if m > 0 else math.inf
            out.append(LoopCheck("null_damping", 0.0, m, zeta, w, 2.0 * SAMPLED_LOOP_MARGIN))
            continue
        w = math.sqrt(k / m) * h if m > 0 else math.inf
        out.append(LoopCheck(gain, k, m, zeta, w, SAMPLED_LOOP_MARGIN * stability_limit(zeta)))
    return out


def _per_finger(owner: str, name: str, value: float | tuple[float, ...] | list[float],
                n: int, *, allow_zero: bool) -> NDArray[np.float64]:
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.size == 1:
        arr = np.full(n, float(arr[0]))
    if arr.size != n:
        raise fail(owner, name, value, f"a scalar or {n} values (one per finger)")
    for v in arr:
        positive(owner, name, float(v), allow_zero=allow_zero)
    return arr


@dataclass(frozen=True)
class ControllerConfig:
    """All gains and switches of the controller.

    Attributes:
        n_fingers: number of fingers the gains are given for; must match the hand.
        mode: 'ipc' (connection springs) or 'ipc_if' (normal internal forces).
        stiffness_translational: K_o,t in the virtual frame [N/m]: 3 values or 3x3 SPD.
        stiffness_rotational: K_o,r in the virtual frame [N m/rad]: 3 values or 3x3 SPD.
        damping_ratio: xi for the (translational, rotational, internal) coordinates, in [0, 1].
        connection_stiffness: K_conn,i [N/m], scalar or per finger, > 0.
        rest_length: l_i,des, scalar or per finger, >= 0.
        internal_force: desired normal force f_s,i of IPC-IF [N], scalar or per finger, >= 0.
        null_stiffness: K_N of the coupling subtask [N m/rad], >= 0.
        null_damping: D_N [N m s/rad], >= 0.
        coupling: alpha, the factor on every coupling's ratio in the null-space subtask
            (theta_3 = alpha theta_4 on the thesis hand), in [0, 1]; 1 on a hand with
            mechanical couplings (:func:`check_coupling`).
        gravity_compensation: add the object's weight to f_o, m_o (3.4.2).
        object_mass: mass the compensation and the damping design assume [kg], > 0.
        object_inertia: scalar moment of inertia the damping design assumes, >= 0.
        object_com_virtual: centre of mass in the virtual frame, shape (3,).
        gravity: gravity vector in the palm frame [m/s^2].
        torque_limit: per-joint saturation [N m], > 0.
        tip_force_limit: saturation of the Cartesian fingertip force the internal forces ask
            for [N], > 0 (the DLR Hand II exerts up to 30 N).
        contact_point_kinematics: IPC-IF only: control the contact points on the fingertip
            surfaces (tip site minus tip radius along the measured normal, with their
            link-fixed Jacobian) instead of the tip sites, so a tangential fingertip force acts
            with the lever arm the object really sees. IPC has no normals and always uses
            the tip sites, as in the thesis.
        internal_force_mode: IPC-IF only: 'fixed' (the thesis, 3.104: the projected f_s) or
            'friction_cone': the projected f_s scaled by the smallest lambda >= 1 such that
            every contact's commanded fingertip force (the impedance share plus the squeeze)
            lies in its friction cone of coefficient friction_cone_margin *
            friction_coefficient (the first step of Buss and Schlegl's grasping-force
            optimisation, thesis 2.3.6; ``internal_forces.friction_cone_scale``), lambda at
            most internal_force_max_scale and lambda f at most tip_force_limit. Where the
            nominal squeeze already satisfies every cone, lambda = 1 and the tick is the
            'fixed' one bit for bit. Both the specification and the compiled kernel run it.
        friction_coefficient: the Coulomb coefficient mu of the fingertip/object contacts,
            > 0; the in-process runner takes the simulation's
            (``HandSimulation.contact_friction``).
        friction_cone_margin: the cone the 'friction_cone' mode keeps every commanded
            fingertip force in is margin * mu, in (0, 1]; also the cone
            ``ControlOutput.cone_held`` reports on in either mode.
        internal_force_max_scale: the largest lambda of the 'friction_cone' mode, >= 1.
        grasp_rank_tol: IPC-IF grasp-matrix directions weaker than this times the strongest
            are kept as internal-force modes, above 10x it they are removed; (0, 0.1].
        control_period: the period the law is sampled at [s] (the hand's control rate);
            when given, gains whose sampled loop would be unstable are refused
            (:func:`sampled_loop_report`); None: not checked.
        loop_inertia: the fingers' own smallest inertias seen by the frame translation [kg],
            the frame rotation [kg m^2], a connection spring [kg] and the null-space
            coordinate theta_3 - alpha theta_4 [kg m^2] (the hand model at the grasp,
            :meth:`for_hand`); None: the check uses the object's mass and inertia alone.
    """

    n_fingers: int = 4
    mode: str = "ipc_if"
    stiffness_translational: Any = (700.0, 700.0, 700.0)
    stiffness_rotational: Any = (200.0, 200.0, 200.0)
    damping_ratio: tuple[float, float, float] = (0.9, 0.9, 0.9)
    connection_stiffness: Any = 800.0
    rest_length: Any = 0.15
    internal_force: Any = 150.0
    null_stiffness: float = 50.0
    null_damping: float = 0.13 * math.sqrt(50.0)
    coupling: float = 1.0
    gravity_compensation: bool = False
    object_mass: float = 0.8
    object_inertia: float = 0.0233
    object_com_virtual: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    torque_limit: float = 500.0
    tip_force_limit: float = 1.0e6
    grasp_rank_tol: float = 0.01
    internal_force_mode: str = "fixed"
    friction_coefficient: float = 1.0
    friction_cone_margin: float = 0.8
    internal_force_max_scale: float = 4.0
    contact_point_kinematics: bool = True
    control_period: float | None = None
    loop_inertia: tuple[float, float, float, float] | None = None
    # derived, filled in __post_init__
    k_trans: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    k_rot: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    k_conn: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    l_rest: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    f_internal: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        owner = "ControllerConfig"
        if not isinstance(self.n_fingers, int) or self.n_fingers < 3:
            raise fail(owner, "n_fingers", self.n_fingers, "an integer >= 3")
        if self.mode not in MODES:
            raise fail(owner, "mode", self.mode, f"one of {MODES}")
        n = self.n_fingers
        set_ = object.__setattr__
        set_(self, "k_trans", spd_matrix(owner, "stiffness_translational",
                                         self.stiffness_translational, 3))
        set_(self, "k_rot", spd_matrix(owner, "stiffness_rotational",
                                       self.stiffness_rotational, 3))
        ratios = finite_vector(owner, "damping_ratio", self.damping_ratio, 3)
        for r in ratios:
            in_range(owner, "damping_ratio", float(r), 0.0, 1.0)
        set_(self, "k_conn", _per_finger(owner, "connection_stiffness",
                                         self.connection_stiffness, n, allow_zero=False))
        set_(self, "l_rest", _per_finger(owner, "rest_length", self.rest_length, n,
                                         allow_zero=True))
        set_(self, "f_internal", _per_finger(owner, "internal_force", self.internal_force, n,
                                             allow_zero=True))
        positive(owner, "null_stiffness", self.null_stiffness, allow_zero=True)
        positive(owner, "null_damping", self.null_damping, allow_zero=True)
        in_range(owner, "coupling", self.coupling, 0.0, 1.0)
        if not isinstance(self.gravity_compensation, bool | np.bool_):
            raise fail(owner, "gravity_compensation", self.gravity_compensation, "a bool")
        positive(owner, "object_mass", self.object_mass)
        positive(owner, "object_inertia", self.object_inertia, allow_zero=True)
        finite_vector(owner, "object_com_virtual", self.object_com_virtual, 3)
        finite_vector(owner, "gravity", self.gravity, 3)
        positive(owner, "torque_limit", self.torque_limit)
        positive(owner, "tip_force_limit", self.tip_force_limit)
        if not isinstance(self.contact_point_kinematics, bool | np.bool_):
            raise fail(owner, "contact_point_kinematics", self.contact_point_kinematics,
                       "a bool")
        if not 0.0 < float(self.grasp_rank_tol) <= 0.1:
            raise fail(owner, "grasp_rank_tol", self.grasp_rank_tol, "in (0, 0.1]")
        if self.internal_force_mode not in INTERNAL_FORCE_MODES:
            raise fail(owner, "internal_force_mode", self.internal_force_mode,
                       f"one of {INTERNAL_FORCE_MODES}")
        positive(owner, "friction_coefficient", self.friction_coefficient)
        if not 0.0 < float(self.friction_cone_margin) <= 1.0:
            raise fail(owner, "friction_cone_margin", self.friction_cone_margin, "in (0, 1]")
        if not (math.isfinite(float(self.internal_force_max_scale))
                and float(self.internal_force_max_scale) >= 1.0):
            raise fail(owner, "internal_force_max_scale", self.internal_force_max_scale,
                       "finite and >= 1")
        if self.control_period is not None:
            positive(owner, "control_period", self.control_period)
        if self.loop_inertia is not None:
            for v in finite_vector(owner, "loop_inertia", self.loop_inertia, 4):
                positive(owner, "loop_inertia", float(v))
        for loop in sampled_loop_report(self):
            if not loop.omega_dt <= loop.bound:
                raise fail(owner, loop.gain, getattr(self, loop.gain),
                           f"lower: its sampled loop at control_period "
                           f"{self.control_period:g} s has omega*dt = {loop.omega_dt:.3g} "
                           f"(stiffness {loop.stiffness:.4g} on inertia {loop.inertia:.3g}), "
                           f"above the bound {loop.bound:.3g} ({SAMPLED_LOOP_MARGIN:g} x the "
                           f"stability limit {loop.bound / SAMPLED_LOOP_MARGIN:.3g} of the "
                           f"semi-implicit Euler step at damping ratio {loop.zeta:.3g}; "
                           f"docs/units.md)")

    @classmethod
    def for_hand(cls, hand: HandDescription, q: NDArray[np.float64] | None = None,
                 **overrides: Any) -> ControllerConfig:
        """The defaults for ``hand``: the thesis's gains carried over by its scales
        (:func:`scaled_gains`), its gravity, torque limit and fingertip force limit, its
        time step as the control period; ``overrides`` last.

        Args:
            hand: the hand.
            q: a grasp posture (4N,): the fingers' inertias at it enter the sampled-loop
                check (``loop_inertia``); None: the check uses the object alone.
            overrides: ControllerConfig fields (the object's mass, inertia and COM, ...).
        """
        base: dict[str, Any] = {
            "n_fingers": hand.n_fingers,
            **scaled_gains(hand_scales(hand)),
            "gravity": hand.gravity,
            "torque_limit": hand.torque_limit,
            "control_period": hand.timestep,
        }
        tip = getattr(hand, "tip_force_limit", None)
        if tip is not None:
            base["tip_force_limit"] = tip
        belt = mechanical_alpha(hand)
        if belt is not None:
            check_coupling(hand, overrides.get("coupling", belt))
            base["coupling"] = belt
        if q is not None and "loop_inertia" not in overrides:
            alpha = overrides.get("coupling", base.get("coupling", cls.coupling))
            base["loop_inertia"] = finger_loop_inertia(hand, q, float(alpha))
        base.update(overrides)
        return cls(**base)

    def with_changes(self, **changes: Any) -> ControllerConfig:
        """A validated copy with some fields changed (raises ConfigError naming the field)."""
        unknown = set(changes) - {f.name for f in fields(self) if f.init}
        if unknown:
            raise ConfigError(f"ControllerConfig has no field(s) {sorted(unknown)}")
        return replace(self, **changes)


def mechanical_alpha(hand: HandDescription) -> float | None:
    """The alpha the hand's mechanical couplings leave the null-space subtask: 1.0 when the
    hand has one, else None (alpha free).

    The subtask pulls every coupling towards q[joint] = alpha ratio q[follows]
    (:class:`~ipc_core.model.hand_description.Coupling`), the mechanism holds
    q[joint] = ratio q[follows]: only alpha = 1 pulls along the mechanism.
    """
    return 1.0 if any(c.mechanical for c in hand.couplings) else None


def check_coupling(hand: HandDescription, alpha: float) -> None:
    """Refuse a null-space coupling ``alpha`` that pulls against ``hand``'s mechanical
    couplings (:func:`mechanical_alpha`); raises ConfigError naming ``coupling``."""
    belt = mechanical_alpha(hand)
    if belt is not None and alpha != belt:
        joints = [f"{c.joint} = {c.ratio:g} {c.follows}" for c in hand.couplings
                  if c.mechanical]
        raise fail("ControllerConfig", "coupling", alpha,
                   f"{belt:g} for hand {hand.name!r}: its mechanical couplings "
                   f"({', '.join(joints[:2])}{', ...' if len(joints) > 2 else ''}) hold, "
                   f"and another alpha pulls against them")


def finger_loop_inertia(hand: HandDescription, q: NDArray[np.float64], alpha: float
                        ) -> tuple[float, float, float, float]:
    """The fingers' smallest inertias at ``q`` seen by the loops of the control law.

    As the damping design of the law (``tick_spec``, eqs. 3.87-3.99): a coordinate
    y = j theta_dot has the inertia 1 / (j M^-1 j^T). Returned: the smallest over the frame
    translation axes, over the frame rotation axes, over the connection lengths (IPC) and
    over the null-space coordinates q[joint] - alpha ratio q[follows] of the hand's couplings
    (a hand without couplings: over its single joints, the null-space spring then acting on
    none).
    """
    from ..model.hand_model import HandModel
    from .virtual_frame import virtual_frame, virtual_frame_jacobians

    model = HandModel(hand)
    q = np.asarray(q, dtype=float)
    model.update(q)
    n, nv = hand.n_fingers, model.nv
    frame = virtual_frame(model.tips, hand.frame_pairs)
    j_pos, j_rot = virtual_frame_jacobians(frame, model.jac, n, hand.frame_pairs)
    units = model.tips - frame.pos
    units /= np.linalg.norm(units, axis=1)[:, None]
    blocks = model.jac.reshape(n, 3, nv)
    # J_conn,i = u_i^T (J_i - J_xo), the rate of the connection length |x_i - x_o|
    rows = [j_pos, j_rot, np.einsum("ij,ijk->ik", units, blocks - j_pos)]
    joint, follows, ratio = hand.coupling_indices
    if joint.size:
        null = np.zeros((joint.size, nv))
        rows_c = np.arange(joint.size)
        null[rows_c, joint] = 1.0
        null[rows_c, follows] -= alpha * ratio
    else:
        null = np.eye(nv)
    rows.append(null)

    def smallest(r: NDArray[np.float64]) -> float:
        inv = np.einsum("ij,ij->i", r, model.solve_mass(r))
        return float(1.0 / inv.max())

    out = [smallest(r) for r in rows]
    return out[0], out[1], out[2], out[3]
