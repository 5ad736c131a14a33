"""Initial grasp: object placement and the joint angles that put every fingertip on it.

Each fingertip is placed where the horizontal ray from the object's centre towards the finger's
base leaves the surface (raised by ``contact_elevation``), offset outwards by the fingertip's
radius minus a small preload depth. The joint angles solve that position by Newton steps
on the fingertip Jacobians, within the joint limits, with every coupled joint following its
joint exactly (:class:`Coupling`, the ratio times ``GraspSpec.coupling``), so that the
controller's null-space spring starts relaxed. The Jacobians are MuJoCo's (the controller's
hand model); a DH finger's are its closed form (:mod:`ipc_core.model.dh_kinematics`, equal
to MuJoCo's to rounding, ``tests/unit/test_kinematics.py``), from the pose the thesis
hand's grasp was always solved from, so that its initial grasp stays the same to the bit.

The object goes where the hand description says (``object_pos``), 1.3 first-link lengths
above the palm for the DH hands, else at the first height above the fingers' bases (a
fraction of their reach) at which every fingertip reaches its contact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import ModelError
from ..validation import finite_vector, in_range
from .dh_kinematics import finger_tip_and_jacobian
from .hand_description import FingerSpec, HandDescription
from .hand_model import HandModel
from .objects import ObjectSpec

#: heights of the object's centre above the fingers' mean base, as fractions of their mean
#: reach, tried in this order when the hand gives no object position
SEARCH_HEIGHTS = (0.5, 0.4, 0.6, 0.3, 0.7, 0.2, 0.8, 0.1, 0.9)


@dataclass(frozen=True)
class GraspSpec:
    """Where the object is held and how the fingertips touch it.

    Attributes:
        object_pos: object centre in the palm frame; None = the hand's
            (:func:`default_object_pos`).
        contact_elevation: elevation of the contact rays above the horizontal [rad].
        coupling: alpha scaling every coupling's ratio (the thesis's theta_3 = alpha
            theta_4), in [0, 1].
        preload_fraction: how far the fingertip capsule starts inside the surface, as a
            fraction of its radius, so that every contact exists from the first step.
    """

    object_pos: tuple[float, float, float] | None = None
    contact_elevation: float = 0.0
    coupling: float = 1.0
    preload_fraction: float = 0.05

    def __post_init__(self) -> None:
        if self.object_pos is not None:
            finite_vector("GraspSpec", "object_pos", self.object_pos, 3)
        in_range("GraspSpec", "contact_elevation", self.contact_elevation, -1.2, 1.2)
        in_range("GraspSpec", "coupling", self.coupling, 0.0, 1.0)
        in_range("GraspSpec", "preload_fraction", self.preload_fraction, 0.0, 0.5)


@dataclass(frozen=True)
class InitialGrasp:
    """Result of :func:`solve_initial_grasp` (palm/world frame).

    Attributes:
        q: hand joint angles (n_joints,).
        object_pos: object centre (3,).
        object_quat: object orientation (w, x, y, z).
        tip_targets: fingertip site positions (N, 3).
        contact_normals: outward surface normals at the contacts (N, 3).
    """

    q: NDArray[np.float64]
    object_pos: NDArray[np.float64]
    object_quat: NDArray[np.float64]
    tip_targets: NDArray[np.float64]
    contact_normals: NDArray[np.float64]


def default_object_pos(hand: HandDescription) -> NDArray[np.float64] | None:
    """The object centre the hand gives (palm frame), or None: to be searched."""
    if hand.object_pos is not None:
        return np.asarray(hand.object_pos, dtype=float)
    first = hand.fingers[0]
    if isinstance(first, FingerSpec) and hand.is_dh:
        return np.array([0.0, 0.0, 1.3 * first.link_lengths[0]])
    return None


class _FingerIK:
    """Fingertip IK of one finger on the hand model, in the coordinates the couplings leave
    free (a coupled joint is ``ratio`` times its joint)."""

    def __init__(self, model: HandModel, hand: HandDescription, i: int, alpha: float) -> None:
        self.model, self.i = model, i
        start, stop = hand.finger_joints[i]
        self.cols = np.arange(start, stop)
        self.finger = hand.fingers[i]
        names = self.finger.joint_names
        follow = {c.joint: (names.index(c.follows), alpha * c.ratio)
                  for c in hand.couplings if c.joint in names}
        free = [k for k, j in enumerate(names) if j not in follow]
        self.select = np.zeros((len(names), len(free)))
        for col, k in enumerate(free):
            self.select[k, col] = 1.0
        for j, (k_follows, ratio) in follow.items():
            self.select[names.index(j), free.index(k_follows)] = ratio
        self.limits = np.array(self.finger.joint_limits, dtype=float)
        self.free = free
        self.q = np.zeros(model.nv)

    def tip(self, z: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Fingertip position (3,) and its Jacobian in the free coordinates (3, free)."""
        if isinstance(self.finger, FingerSpec):
            tip, jp, _ = finger_tip_and_jacobian(self.finger, self.select @ z)
            return tip, jp @ self.select
        q = self.q
        q[self.cols] = self.select @ z
        self.model.update(q)
        i = self.i
        return self.model.tips[i].copy(), self.model.jac[3 * i:3 * i + 3, self.cols] @ self.select

    def guesses(self) -> list[NDArray[np.float64]]:
        lo, hi = self.limits[self.free, 0], self.limits[self.free, 1]
        finite = np.isfinite(lo) & np.isfinite(hi)
        out = []
        if isinstance(self.finger, FingerSpec) and len(self.free) == 3:
            # the DH finger's pose (abduction 0, flexions 1.2 and 0.6 (coupled)): its first
            # try, then the generic ones
            out.append(np.array([0.0, 1.2, 0.6]))
        for frac in (0.5, 0.3, 0.7):
            out.append(np.where(finite, lo + frac * (hi - lo), 0.0))
        return out

    def solve(self, target: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
        """(joint angles of the finger, residual) of the best attempt."""
        reach = max(1.0, self.finger.reach)
        lo, hi = self.limits[self.free, 0], self.limits[self.free, 1]
        best: tuple[NDArray[np.float64], float] = (np.zeros(len(self.cols)), np.inf)
        for z in self.guesses():
            for _ in range(100):
                tip, jac = self.tip(z)
                err = target - tip
                if np.linalg.norm(err) < 1e-13 * reach:
                    break
                step = np.linalg.lstsq(jac, err, rcond=None)[0]
                z = z + np.clip(step, -0.3, 0.3)
                if np.any((z < lo) | (z > hi)):
                    z = np.clip(z, lo, hi)
            tip, _ = self.tip(z)
            q = self.select @ z
            res = float(np.linalg.norm(target - tip))
            within = bool(np.all((q >= self.limits[:, 0]) & (q <= self.limits[:, 1])))
            if within and res < best[1]:
                best = (q, res)
            if within and res <= 1e-9 * reach:
                break
        return best


def _targets(hand: HandDescription, obj: ObjectSpec, centre: NDArray[np.float64],
             spec: GraspSpec) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    n = hand.n_fingers
    tips, normals = np.zeros((n, 3)), np.zeros((n, 3))
    ce, se = np.cos(spec.contact_elevation), np.sin(spec.contact_elevation)
    for i, f in enumerate(hand.fingers):
        radial = np.asarray(f.base_pos[:2], dtype=float) - centre[:2]
        norm = np.linalg.norm(radial)
        if norm == 0.0:
            raise ModelError(f"initial grasp: the base of finger {f.name} is straight below "
                             "the object centre (no direction to touch it from)")
        radial /= norm
        direction = np.array([ce * radial[0], ce * radial[1], se])
        point, normal = obj.surface_point(direction)
        tips[i] = centre + point + (1.0 - spec.preload_fraction) * f.tip_radius * normal
        normals[i] = normal
    return tips, normals


def _solve_at(model: HandModel, hand: HandDescription, obj: ObjectSpec,
              centre: NDArray[np.float64], spec: GraspSpec) -> InitialGrasp:
    targets, normals = _targets(hand, obj, centre, spec)
    q = np.zeros(hand.n_joints)
    for i, f in enumerate(hand.fingers):
        ik = _FingerIK(model, hand, i, spec.coupling)
        qf, res = ik.solve(targets[i])
        if not res <= 1e-9 * max(1.0, f.reach):
            raise ModelError(f"initial grasp: finger {f.name} cannot reach "
                             f"{targets[i].tolist()} within its joint limits "
                             f"(residual {res:.3g})")
        q[ik.cols] = qf
    return InitialGrasp(q=q, object_pos=centre, object_quat=np.array([1.0, 0, 0, 0]),
                        tip_targets=targets, contact_normals=normals)


def solve_initial_grasp(hand: HandDescription, obj: ObjectSpec,
                        spec: GraspSpec | None = None) -> InitialGrasp:
    """Place the object and solve the joint angles of an N-fingertip grasp.

    Raises:
        ModelError: no placement tried lets every fingertip touch the object within the
            joint limits and couplings (the message names the finger and the residual).
    """
    spec = spec or GraspSpec()
    model = HandModel(hand)
    centre = (default_object_pos(hand) if spec.object_pos is None
              else np.asarray(spec.object_pos, dtype=float))
    if centre is not None:
        return _solve_at(model, hand, obj, centre, spec)
    bases = np.array([f.base_pos for f in hand.fingers], dtype=float)
    reach = float(np.mean([f.reach for f in hand.fingers]))
    failures = []
    for frac in SEARCH_HEIGHTS:
        centre = bases.mean(axis=0) + np.array([0.0, 0.0, frac * reach])
        try:
            return _solve_at(model, hand, obj, centre, spec)
        except ModelError as exc:
            failures.append(f"{frac:.1f} reach: {exc}")
    raise ModelError(f"initial grasp of hand {hand.name!r}: no grasp found for the "
                     f"{obj.shape} of size {list(obj.size)} above the fingers' bases at "
                     f"heights {list(SEARCH_HEIGHTS)} x their reach {reach:.4g}; set the "
                     f"hand file's object.position or a smaller object ("
                     + "; ".join(failures[:3]) + ")")
