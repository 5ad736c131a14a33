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

:func:`grasp_reachability` asks the same IK whether the grasp can follow the object moved
rigidly (the workspace of a desired pose): each fingertip at the moved material contact, or
rolled to another point of the surface, with MuJoCo's geom distances telling whether the
fingertip sphere is what touches or a link would be inside the object.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from itertools import product

import mujoco
import numpy as np
from numpy.typing import NDArray

from ..errors import ModelError
from ..validation import fail, finite_vector, in_range, positive
from .dh_kinematics import finger_tip_and_jacobian
from .hand_description import FingerSpec, HandDescription
from .hand_model import HandModel
from .mjcf import OBJECT_BODY, build_mjcf
from .objects import ObjectSpec
from .rotations import mat_to_quat, quat_to_mat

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
        tip, jp = self.tip_of_joints(self.select @ z)
        return tip, jp @ self.select

    def tip_of_joints(self, qf: NDArray[np.float64]
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Fingertip position (3,) and its positional Jacobian (3, finger joints) at the
        finger's joint angles ``qf``."""
        if isinstance(self.finger, FingerSpec):
            tip, jp, _ = finger_tip_and_jacobian(self.finger, qf)
            return tip, jp
        q = self.q
        q[self.cols] = qf
        self.model.update(q)
        i = self.i
        return self.model.tips[i].copy(), self.model.jac[3 * i:3 * i + 3, self.cols].copy()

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

    def solve(self, target: NDArray[np.float64],
              starts: tuple[NDArray[np.float64], ...] = ()) -> tuple[NDArray[np.float64], float]:
        """(joint angles of the finger, residual) of the best attempt; ``starts`` (finger
        joint angles) are tried before the generic guesses."""
        reach = max(1.0, self.finger.reach)
        lo, hi = self.limits[self.free, 0], self.limits[self.free, 1]
        best: tuple[NDArray[np.float64], float] = (np.zeros(len(self.cols)), np.inf)
        for z in [np.asarray(s, dtype=float)[self.free] for s in starts] + self.guesses():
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


# -- reachability of a moved object --------------------------------------------------------
@dataclass(frozen=True)
class FingerReach:
    """Whether one fingertip sphere can touch the moved object (:func:`grasp_reachability`).

    Attributes:
        finger: the finger's name.
        kind: 'material': at the same material point of the object as in the initial grasp,
            moved with it (no slip, no roll); 'surface': anywhere on the object's surface
            (rolling allowed), the contact nearest to the material one that is reachable.
        residual: distance of the fingertip site from its target at the best attempt
            [length].
        q: the finger's joint angles there (within the limits, every coupling exact).
        limit_margin: the smallest distance of a joint angle from its limits [rad].
        sigma_min: smallest singular value of the fingertip's positional Jacobian (3 x the
            finger's joints) at ``q``.
        penetration: how much deeper any link of the finger reaches into the object than the
            fingertip sphere itself [length]; 0 when the fingertip sphere is what touches,
            > 0 when the side of the distal link or another link would be inside the object.
        rolling: angle between the contact's normal and the moved material point's normal
            [rad] (0 for 'material').
        reachable: ``residual`` and ``penetration`` both within the tolerance.
        branches: distinct IK solutions within the limits found for a material contact
            whose first solution had a link inside the object (1 otherwise).
    """

    finger: str
    kind: str
    residual: float
    q: NDArray[np.float64]
    limit_margin: float
    sigma_min: float
    penetration: float
    rolling: float
    reachable: bool
    branches: int = 1


class _Clearance:
    """Signed distances of each finger's links to the object (MuJoCo's geometry on the
    simulation model), less the fingertip sphere's own."""

    def __init__(self, hand: HandDescription, obj: ObjectSpec, initial: InitialGrasp) -> None:
        m = mujoco.MjModel.from_xml_string(build_mjcf(hand, obj, initial.object_pos,
                                                      initial.object_quat, initial.q))
        self.m, self.d = m, mujoco.MjData(m)
        body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY)
        self.obj_geom = int(np.nonzero(m.geom_bodyid == body)[0][0])
        self.obj_qpos = int(m.jnt_qposadr[m.body_jntadr[body]])
        self.qpos = [np.array([m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)]
                               for j in f.joint_names]) for f in hand.fingers]
        joint_finger = {int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)): i
                        for i, f in enumerate(hand.fingers) for j in f.joint_names}
        og = self.obj_geom
        self.geoms: list[list[int]] = [[] for _ in hand.fingers]
        for g in range(m.ngeom):
            if not (m.geom_contype[g] & m.geom_conaffinity[og]
                    or m.geom_conaffinity[g] & m.geom_contype[og]):
                continue
            b, owner = int(m.geom_bodyid[g]), None
            while b > 0 and owner is None:
                for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
                    owner = joint_finger.get(j, owner)
                b = int(m.body_parentid[b])
            if owner is not None:
                self.geoms[owner].append(g)
        self.distmax = 10.0 * (max(f.reach for f in hand.fingers) + max(obj.size))
        self._fromto = np.zeros(6)

    def penetration(self, i: int, qf: NDArray[np.float64], centre: NDArray[np.float64],
                    quat: NDArray[np.float64], tip_gap: float) -> float:
        """Deepest reach of finger i's links into the object beyond ``tip_gap`` (the
        fingertip sphere's signed distance to the surface), at joint angles ``qf``."""
        d = self.d
        d.qpos[self.qpos[i]] = qf
        d.qpos[self.obj_qpos:self.obj_qpos + 3] = centre
        d.qpos[self.obj_qpos + 3:self.obj_qpos + 7] = quat
        mujoco.mj_kinematics(self.m, d)
        lowest = min(mujoco.mj_geomDistance(self.m, d, g, self.obj_geom, self.distmax,
                                            self._fromto) for g in self.geoms[i])
        return max(0.0, tip_gap - float(lowest))


def _rolled_directions(normal: NDArray[np.float64], step: float
                       ) -> list[tuple[float, list[NDArray[np.float64]]]]:
    """Unit vectors on rings at angles step, 2 step, ... <= pi about ``normal``, each ring
    spaced by about ``step`` along its circle: (angle, directions) per ring."""
    e1 = np.cross(normal, [1.0, 0.0, 0.0])
    if np.linalg.norm(e1) < 0.5:
        e1 = np.cross(normal, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    rings = []
    for k in range(1, int(np.floor(np.pi / step + 1e-9)) + 1):
        theta = k * step
        count = max(1, int(np.ceil(2.0 * np.pi * np.sin(theta) / step)))
        phis = 2.0 * np.pi * np.arange(count) / count
        rings.append((theta, [np.cos(theta) * normal + np.sin(theta)
                              * (np.cos(p) * e1 + np.sin(p) * e2) for p in phis]))
    return rings


def _other_branch(ik: _FingerIK, target: NDArray[np.float64], first: FingerReach,
                  evaluate: Callable[[NDArray[np.float64], float], FingerReach],
                  per_axis: int) -> FingerReach:
    """The IK from a grid of ``per_axis`` starts per free coordinate within the limits: the
    best-conditioned reachable solution, else ``first``; ``branches`` counts the distinct
    solutions within the limits."""
    lo, hi = ik.limits[ik.free, 0], ik.limits[ik.free, 1]
    axes = [np.linspace(a, b, per_axis) for a, b in zip(lo, hi, strict=True)]
    solutions = [first.q]
    best: FingerReach | None = None
    reach = max(1.0, ik.finger.reach)
    for z in product(*axes):
        qb, rb = ik.solve(target, (ik.select @ np.array(z),))
        if rb > 1e-9 * reach or any(np.allclose(qb, s, atol=1e-6) for s in solutions):
            continue
        solutions.append(qb)
        cand = evaluate(qb, rb)
        if cand.reachable and (best is None or cand.sigma_min > best.sigma_min):
            best = cand
    return replace(best if best is not None else first, branches=len(solutions))


def grasp_reachability(hand: HandDescription, obj: ObjectSpec, initial: InitialGrasp,
                       rot: NDArray[np.float64], trans: NDArray[np.float64], *,
                       coupling: float = 1.0, surface: bool = True,
                       rolling_step: float = np.radians(2.5), tol: float = 1e-6,
                       branch_starts: int = 5) -> list[FingerReach]:
    """Can each fingertip sphere still touch the object moved rigidly by x -> rot x + trans?

    Per finger, with the fingertip IK of the initial grasp (joint limits, every coupled joint
    ``coupling`` times its ratio), 'material': the fingertip site at the moved initial
    target (the same material contact point, the same preload); 'surface' (with
    ``surface``): the site anywhere at the initial target's distance from the moved centre
    (rolling allowed), searched over contact normals on rings of ``rolling_step`` about the
    moved material normal, from the material solution outwards; it is the material result
    when that is reachable, else the reachable contact of least rolling (on its ring, the
    best-conditioned one), else the attempt of least residual plus penetration. A contact
    counts as reachable when the site's residual and the links' penetration beyond the
    fingertip sphere (MuJoCo's geom distances on the simulation model) are both within
    ``tol`` times max(1, the finger's reach). A material contact whose site is reached but
    whose links are inside the object is searched again from ``branch_starts`` starts per
    free joint coordinate (another IK branch may touch with the fingertip). Sphere objects
    only (the surface search needs the offset surface of the fingertip's centre).

    Returns:
        the 'material' entry of every finger, then (with ``surface``) the 'surface' ones.

    Raises:
        ModelError: the object is not a sphere.
    """
    if obj.shape != "sphere":
        raise ModelError(f"grasp_reachability: object shape {obj.shape!r} is not supported "
                         "(a sphere only: the fingertip centre's offset surface)")
    in_range("grasp_reachability", "coupling", coupling, 0.0, 1.0)
    positive("grasp_reachability", "rolling_step", rolling_step)
    positive("grasp_reachability", "tol", tol)
    if not (isinstance(branch_starts, int) and branch_starts >= 2):
        raise fail("grasp_reachability", "branch_starts", branch_starts, "an int >= 2")
    rot = np.asarray(rot, dtype=float)
    trans = finite_vector("grasp_reachability", "trans", trans, 3)
    if rot.shape != (3, 3) or not np.allclose(rot.T @ rot, np.eye(3), atol=1e-9):
        raise ModelError(f"grasp_reachability: rot must be a 3 x 3 rotation matrix, got "
                         f"{rot.tolist()}")
    model = HandModel(hand)
    clearance = _Clearance(hand, obj, initial)
    centre = rot @ initial.object_pos + trans
    quat = mat_to_quat(rot @ quat_to_mat(initial.object_quat))
    r_obj = obj.size[0]

    def entry(i: int, ik: _FingerIK, kind: str, qf: NDArray[np.float64], res: float,
              rolling: float
              ) -> tuple[FingerReach, float]:
        tip, jp = ik.tip_of_joints(qf)
        f = hand.fingers[i]
        pen = clearance.penetration(i, qf, centre, quat,
                                    float(np.linalg.norm(tip - centre)) - r_obj - f.tip_radius)
        lim = ik.limits
        margin = float(np.min(np.minimum(qf - lim[:, 0], lim[:, 1] - qf)))
        scale = tol * max(1.0, f.reach)
        ok = res <= scale and pen <= scale
        return FingerReach(f.name, kind, float(res), qf.copy(), margin,
                           float(np.linalg.svd(jp, compute_uv=False)[-1]), pen, rolling,
                           bool(ok)), res + pen

    material: list[FingerReach] = []
    surfaces: list[FingerReach] = []
    for i in range(hand.n_fingers):
        ik = _FingerIK(model, hand, i, coupling)
        start = initial.q[ik.cols]
        target = rot @ initial.tip_targets[i] + trans
        qf, res = ik.solve(target, (start,))
        mat, _ = entry(i, ik, "material", qf, res, 0.0)
        if not mat.reachable and res <= tol * max(1.0, hand.fingers[i].reach):
            # the site reached but a link inside the object: another IK branch may touch
            # with the fingertip sphere
            mat = _other_branch(ik, target, mat, lambda qb, rb, i=i, ik=ik: entry(
                i, ik, "material", qb, rb, 0.0)[0], branch_starts)
        material.append(mat)
        if not surface:
            continue
        if mat.reachable:
            surfaces.append(replace(mat, kind="surface"))
            continue
        radius = float(np.linalg.norm(initial.tip_targets[i] - initial.object_pos))
        normal = rot @ initial.contact_normals[i]
        best, best_cost = mat, np.inf
        found: FingerReach | None = None
        for theta, directions in _rolled_directions(normal, rolling_step):
            for u in directions:
                tgt = centre + radius * u
                qd, rd = ik.solve(tgt, (qf,) if found is None else (qf, found.q))
                cand, cost = entry(i, ik, "surface", qd, rd, theta)
                if cand.reachable and (found is None or cand.sigma_min > found.sigma_min):
                    found = cand
                if cost < best_cost:
                    best, best_cost = cand, cost
            if found is not None:
                break
        surfaces.append(found if found is not None else replace(best, kind="surface"))
    return material + surfaces
