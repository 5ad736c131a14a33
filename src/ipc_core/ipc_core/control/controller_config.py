"""Validated configuration of the IPC / IPC-IF controller (gains of section 4.2 by default).

The thesis prints K_o,r = 700 and K_o,t = 200 but measures ~700 translational and ~200
rotational; the defaults take 700 as translational [N/m] and 200 as rotational [N m/rad].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ..validation import fail, finite_vector, in_range, positive, spd_matrix

MODES = ("ipc", "ipc_if")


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
        coupling: alpha of theta_3 = alpha theta_4, in [0, 1].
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
        grasp_rank_tol: IPC-IF grasp-matrix directions weaker than this times the strongest
            are kept as internal-force modes, above 10x it they are removed; (0, 0.1].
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
    contact_point_kinematics: bool = True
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

    def with_changes(self, **changes: Any) -> ControllerConfig:
        """A validated copy with some fields changed (raises ConfigError naming the field)."""
        unknown = set(changes) - {f.name for f in fields(self) if f.init}
        if unknown:
            raise ConfigError(f"ControllerConfig has no field(s) {sorted(unknown)}")
        return replace(self, **changes)
