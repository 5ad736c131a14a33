"""The hand as data: fingers, their joints and tips, limits, couplings, the virtual-frame pairing.

Nothing downstream hard-codes the number of fingers or joints: the controller, the simulator
and the nodes read them from a :class:`HandDescription`. A hand is described by a hand file
(:mod:`ipc_core.model.hand_file`, ``docs/hands.md``): a MuJoCo model (MJCF or URDF) and the
fingers' joint and tip names in it. Its fingers are then :class:`ModelFinger` records.

The shipped hands (``ipc_core/hands/<name>/<name>.yaml``, :func:`hand_by_name`) are such
files. Two of them have models generated from a DH description, which this module also
holds (their :class:`FingerSpec` fingers, :func:`thesis_hand`, :func:`dlr_hand2`):

* :func:`thesis_hand` -- the simulated hand of the thesis (Table 3.1 DH chain, Table 4.3 links,
  finger bases of 4.1.3), in the thesis's relative units;
* :func:`dlr_hand2` -- the same kinematics in SI units from Table 4.1 (75/40/40 mm,
  187/94/94 g), bases scaled by 75 mm per thesis unit.

Each finger follows the DH chain of eq. (3.1)::

    T_i = A_i Rz(th1) Rx(pi/2) Rz(th2) Tx(l1) Rz(th3) Tx(l2) Rz(th4) Tx(l3)

where ``A_i`` places the finger base at ``base_pos`` rotated by ``base_yaw`` about the palm z
axis. With ``th2 = 0`` the finger lies along the base x axis; the base x axis points away from
the grasp centre so that positive flexion (th2, th3, th4) curls the finger inwards.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..validation import fail, finite_vector, positive
from .objects import ObjectSpec

#: joints of a finger of the DH chain of Table 3.1 (abduction, three flexions); hands from a
#: model file have any number >= MIN_FINGER_JOINTS per finger
DH_JOINTS = 4
#: a fingertip needs 3 joints for an arbitrary 3D force (the object frame takes 3D forces)
MIN_FINGER_JOINTS = 3
#: where the shipped hand files live (package data)
HANDS_DIR = Path(__file__).resolve().parents[1] / "hands"


@dataclass(frozen=True)
class FingerSpec:
    """One 4-DOF finger of the DH chain of Table 3.1 (the generator of a model file).

    Attributes:
        name: finger name, used as prefix of joint, body and site names.
        base_pos: finger base position in the palm frame [m or thesis units], shape (3,).
        base_yaw: rotation of the base frame about the palm z axis [rad].
        link_lengths: l1, l2, l3 (proximal, middle, distal).
        link_masses: masses of the three links.
        link_radii: capsule radii of the three links (the distal one is the fingertip).
        joint_limits: (lower, upper) [rad] for joints 1..4.
        base_mass: mass of the small abduction body between joints 1 and 2 (MuJoCo needs a
            non-zero inertia on every moving body; the thesis's chain has no link there).
    """

    name: str
    base_pos: tuple[float, float, float]
    base_yaw: float
    link_lengths: tuple[float, float, float]
    link_masses: tuple[float, float, float]
    link_radii: tuple[float, float, float]
    joint_limits: tuple[tuple[float, float], ...]
    base_mass: float = 0.01

    def __post_init__(self) -> None:
        owner = f"FingerSpec[{self.name}]"
        if not self.name or not self.name.isidentifier():
            raise fail(owner, "name", self.name, "a non-empty identifier")
        finite_vector(owner, "base_pos", self.base_pos, 3)
        if not math.isfinite(self.base_yaw):
            raise fail(owner, "base_yaw", self.base_yaw, "finite")
        for fld in ("link_lengths", "link_masses", "link_radii"):
            values = finite_vector(owner, fld, getattr(self, fld), 3)
            for v in values:
                positive(owner, fld, float(v))
        if len(self.joint_limits) != DH_JOINTS:
            raise fail(owner, "joint_limits", self.joint_limits,
                       f"{DH_JOINTS} (lower, upper) pairs")
        for lo, hi in self.joint_limits:
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise fail(owner, "joint_limits", self.joint_limits, "finite with lower < upper")
        positive(owner, "base_mass", self.base_mass)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(f"{self.name}_joint{k + 1}" for k in range(DH_JOINTS))

    @property
    def tip_site(self) -> str:
        return f"{self.name}_tip"

    @property
    def tip_radius(self) -> float:
        """Radius of the fingertip sphere (the distal capsule's)."""
        return float(self.link_radii[2])

    @property
    def reach(self) -> float:
        return float(sum(self.link_lengths))


@dataclass(frozen=True)
class ModelFinger:
    """A finger of a hand model file: its joints and fingertip in the model.

    Attributes:
        name: finger name.
        joints: the finger's joint names in the model, root to tip (>= 3).
        tip_site: the fingertip site (given in the hand file, or ``<name>_tip`` added to
            ``tip_body`` at ``tip_offset`` by the model assembly).
        tip_radius: radius of the fingertip sphere the contacts and normals refer to.
        joint_limits: (lower, upper) per joint, from the model (+-inf when unlimited).
        base_pos: the first joint's anchor in the palm frame at the model's reference pose.
        reach: length of the chain from the first joint's anchor through the other joints'
            anchors to the tip at the reference pose (an upper bound of the tip's distance).
        tip_body: the body a generated tip site is added to, or None for a given site.
        tip_offset: the generated site's position in ``tip_body``'s frame.
    """

    name: str
    joints: tuple[str, ...]
    tip_site: str
    tip_radius: float
    joint_limits: tuple[tuple[float, float], ...]
    base_pos: tuple[float, float, float]
    reach: float
    tip_body: str | None = None
    tip_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        owner = f"ModelFinger[{self.name}]"
        if len(self.joints) < MIN_FINGER_JOINTS:
            raise fail(owner, "joints", list(self.joints),
                       f"at least {MIN_FINGER_JOINTS} joints (a 3D fingertip force)")
        if len(set(self.joints)) != len(self.joints):
            raise fail(owner, "joints", list(self.joints), "distinct joint names")
        if len(self.joint_limits) != len(self.joints):
            raise fail(owner, "joint_limits", self.joint_limits, "one pair per joint")
        positive(owner, "tip_radius", self.tip_radius)
        positive(owner, "reach", self.reach)
        finite_vector(owner, "base_pos", self.base_pos, 3)
        finite_vector(owner, "tip_offset", self.tip_offset, 3)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.joints


Finger = FingerSpec | ModelFinger


@dataclass(frozen=True)
class Coupling:
    """``joint`` should follow ``ratio`` times ``follows`` (two joints of one finger).

    The controller's null-space subtask pulls every coupling towards it with the stiffness
    K_N (the thesis's theta_3 = alpha theta_4, eq. 3.83; a belt like the DLR Hand II's 1:1
    distal coupling), and the initial grasp satisfies it exactly. A ``mechanical`` coupling
    is also a constraint of the simulated hand (a MuJoCo joint equality).
    """

    joint: str
    follows: str
    ratio: float = 1.0
    mechanical: bool = False

    def __post_init__(self) -> None:
        if self.joint == self.follows:
            raise fail("Coupling", "follows", self.follows, f"a joint other than {self.joint!r}")
        if not math.isfinite(self.ratio):
            raise fail("Coupling", "ratio", self.ratio, "finite")
        if not isinstance(self.mechanical, bool):
            raise fail("Coupling", "mechanical", self.mechanical, "a bool")


@dataclass(frozen=True)
class HandDescription:
    """A whole hand: its fingers and how the virtual object frame is built from them.

    Attributes:
        name: model name.
        fingers: the fingers, in hand order (this is the joint order of every topic).
        frame_pairs: two finger index pairs ``((a, b), (c, d))``; the virtual frame's x axis
            bisects ``x_a - x_b`` and ``x_c - x_d`` and its z axis is their cross product
            (eqs. 3.43-3.45, with the thesis's pairing (1, 3), (2, 4) -> ((0, 2), (1, 3))).
        timestep: physics time step [s] (Table 4.2: 656.25 us); a hand file's is its model's.
        torque_limit: actuator torque limit of every joint [N m] (without effort_limits;
            with them, their largest).
        gravity: world gravity in the palm frame [m/s^2]; a hand file's is its model's.
        joint_damping: passive viscous damping of each joint [N m s/rad] (0: none, as thesis)
            of a generated DH model (a model file has its own).
        armature: reflected rotor inertia added to each joint of a generated DH model.
        length_unit: metres per model length unit (1.0 for SI models); used only to scale
            defaults such as the connection rest length in the examples.
        length_unit_name: what a model length is called in labels (plot axes, reports):
            ``m`` for SI models; forces are in N and torques in N times this unit.
        model_file: the hand's MuJoCo model (MJCF or URDF), or None: generated from the DH
            fingers (:func:`ipc_core.model.mjcf.dh_hand_mjcf`).
        palm: the model body whose frame is the controller's world frame ('world': the
            model's world frame).
        couplings: the joint couplings (:class:`Coupling`).
        effort_limits: per-joint actuator limits [N m] in joint order; empty: ``torque_limit``
            for every joint.
        default_object: the object grasped when none is given.
        object_pos: where the initial grasp holds the object (palm frame), or None: found
            from the fingers (:func:`ipc_core.model.grasp.default_object_pos`).
        source: the hand file this description was read from (None: built in code).
    """

    name: str
    fingers: tuple[Finger, ...]
    frame_pairs: tuple[tuple[int, int], tuple[int, int]]
    timestep: float = 656.25e-6
    torque_limit: float = 500.0
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    joint_damping: float = 0.0
    armature: float = 0.0
    length_unit: float = 1.0
    extra: dict[str, float] = field(default_factory=dict, compare=False)
    length_unit_name: str = "m"
    model_file: str | None = None
    palm: str = "world"
    couplings: tuple[Coupling, ...] = ()
    effort_limits: tuple[float, ...] = ()
    default_object: ObjectSpec | None = None
    object_pos: tuple[float, float, float] | None = None
    source: str | None = None

    def __post_init__(self) -> None:
        owner = f"HandDescription[{self.name}]"
        n = len(self.fingers)
        if n < 3:
            raise fail(owner, "fingers", n, "at least 3 fingers (a 6D object frame needs 3)")
        names = [f.name for f in self.fingers]
        if len(set(names)) != n:
            raise fail(owner, "fingers", names, "uniquely named")
        if len(self.frame_pairs) != 2:
            raise fail(owner, "frame_pairs", self.frame_pairs, "two (a, b) finger index pairs")
        for pair in self.frame_pairs:
            if len(pair) != 2 or pair[0] == pair[1] or not all(0 <= k < n for k in pair):
                raise fail(owner, "frame_pairs", self.frame_pairs,
                           f"pairs of two different finger indices in [0, {n - 1}]")
        if set(self.frame_pairs[0]) == set(self.frame_pairs[1]):
            raise fail(owner, "frame_pairs", self.frame_pairs, "two different pairs")
        positive(owner, "timestep", self.timestep)
        positive(owner, "torque_limit", self.torque_limit)
        finite_vector(owner, "gravity", self.gravity, 3)
        positive(owner, "joint_damping", self.joint_damping, allow_zero=True)
        positive(owner, "armature", self.armature, allow_zero=True)
        positive(owner, "length_unit", self.length_unit)
        if not isinstance(self.length_unit_name, str) or not self.length_unit_name.strip():
            raise fail(owner, "length_unit_name", self.length_unit_name,
                       "a non-empty name of the model's length unit (e.g. 'm')")
        joints = self.joint_names
        if len(set(joints)) != len(joints):
            dup = sorted({j for j in joints if joints.count(j) > 1})
            raise fail(owner, "fingers", dup, "joints that belong to one finger only")
        if self.effort_limits:
            if len(self.effort_limits) != len(joints):
                raise fail(owner, "effort_limits", self.effort_limits,
                           f"one value per joint ({len(joints)})")
            for v in self.effort_limits:
                positive(owner, "effort_limits", v)
        finger_of = {j: i for i, f in enumerate(self.fingers) for j in f.joint_names}
        coupled: set[str] = set()
        for c in self.couplings:
            for fld in ("joint", "follows"):
                if getattr(c, fld) not in finger_of:
                    raise fail(owner, f"couplings.{fld}", getattr(c, fld),
                               "a joint of one of the fingers")
            if finger_of[c.joint] != finger_of[c.follows]:
                raise fail(owner, "couplings", f"{c.joint} follows {c.follows}",
                           "two joints of the same finger")
            if c.joint in coupled:
                raise fail(owner, "couplings.joint", c.joint, "coupled once only")
            coupled.add(c.joint)
        followers = {c.joint for c in self.couplings}
        for c in self.couplings:
            if c.follows in followers:
                raise fail(owner, "couplings.follows", c.follows,
                           "a joint that does not itself follow another (no chains)")
        if self.object_pos is not None:
            finite_vector(owner, "object_pos", self.object_pos, 3)

    @property
    def n_fingers(self) -> int:
        return len(self.fingers)

    @property
    def n_joints(self) -> int:
        return sum(len(f.joint_names) for f in self.fingers)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j for f in self.fingers for j in f.joint_names)

    @property
    def finger_joints(self) -> tuple[tuple[int, int], ...]:
        """Each finger's joint index range [start, stop) in the hand's joint order."""
        out, start = [], 0
        for f in self.fingers:
            stop = start + len(f.joint_names)
            out.append((start, stop))
            start = stop
        return tuple(out)

    @property
    def tip_sites(self) -> tuple[str, ...]:
        return tuple(f.tip_site for f in self.fingers)

    @property
    def tip_radius(self) -> tuple[float, ...]:
        return tuple(f.tip_radius for f in self.fingers)

    @property
    def joint_limits(self) -> NDArray[np.float64]:
        """(lower, upper) of every joint, shape (n_joints, 2)."""
        return np.array([lim for f in self.fingers for lim in f.joint_limits], dtype=float)

    @property
    def effort_limit_array(self) -> NDArray[np.float64]:
        """Per-joint actuator limits [N m], shape (n_joints,)."""
        if self.effort_limits:
            return np.array(self.effort_limits, dtype=float)
        return np.full(self.n_joints, float(self.torque_limit))

    @property
    def coupling_indices(self) -> tuple[NDArray[np.int64], NDArray[np.int64],
                                        NDArray[np.float64]]:
        """The couplings as joint indices: (joint, follows, ratio), each shape (C,)."""
        index = {j: k for k, j in enumerate(self.joint_names)}
        return (np.array([index[c.joint] for c in self.couplings], dtype=np.int64),
                np.array([index[c.follows] for c in self.couplings], dtype=np.int64),
                np.array([c.ratio for c in self.couplings], dtype=float))

    @property
    def is_dh(self) -> bool:
        """All fingers are DH chains (the model can be generated, the closed-form
        kinematics of :mod:`ipc_core.model.dh_kinematics` apply)."""
        return all(isinstance(f, FingerSpec) for f in self.fingers)


def _yaw_outward(pos: tuple[float, float, float]) -> float:
    return math.atan2(pos[1], pos[0])


def _finger(name: str, pos: tuple[float, float, float], lengths: tuple[float, float, float],
            masses: tuple[float, float, float], radii: tuple[float, float, float],
            base_mass: float, abduction: float) -> FingerSpec:
    # The thesis gives no joint ranges; flexion ranges are wide enough for its 0.4 translation
    # and 0.6 rad rotation steps from the initial grasp.
    limits = ((-abduction, abduction), (0.0, 2.6), (-0.3, 1.8), (-0.3, 1.8))
    return FingerSpec(name=name, base_pos=pos, base_yaw=_yaw_outward(pos), link_lengths=lengths,
                      link_masses=masses, link_radii=radii, joint_limits=limits,
                      base_mass=base_mass)


THESIS_BASES: tuple[tuple[float, float, float], ...] = (
    (-0.7, 0.0, 0.0), (0.6, -0.4, 0.0), (0.7, 0.0, 0.0), (0.6, 0.4, 0.0))


def thesis_hand(n_fingers: int = 4) -> HandDescription:
    """The thesis's simulated hand (Tables 3.1, 4.3; bases of 4.1.3), thesis units.

    ``n_fingers=3`` drops finger 4 and pairs the virtual frame as ((0, 2), (1, 0)) so that the
    variant still builds and runs the kinematics.
    """
    lengths, masses, radii = (1.0, 0.53, 0.53), (2.49, 1.25, 1.25), (0.04, 0.04, 0.02)
    # the tranx(0.40) step swings fingers 2 and 4 by ~1.2 rad about their abduction axes
    fingers = tuple(_finger(f"finger{k + 1}", THESIS_BASES[k], lengths, masses, radii, 0.05,
                            abduction=1.6)
                    for k in range(n_fingers))
    pairs = ((0, 2), (1, 3)) if n_fingers >= 4 else ((0, 2), (1, 0))
    return HandDescription(name=f"thesis_hand{n_fingers}", fingers=fingers, frame_pairs=pairs,
                           torque_limit=500.0, length_unit=1.0,
                           length_unit_name="thesis length unit",
                           couplings=distal_couplings(fingers))


def dlr_hand2() -> HandDescription:
    """DLR Hand II kinematics in SI units (Table 4.1): links 75/40/40 mm, 187/94/94 g.

    Finger bases and capsule radii are the thesis's, scaled by 75 mm per thesis unit; the
    torque limit corresponds to the 30 N fingertip force over the 155 mm finger.
    """
    scale = 0.075
    lengths, masses = (0.075, 0.040, 0.040), (0.187, 0.094, 0.094)
    radii = (0.04 * scale, 0.04 * scale, 0.02 * scale)
    fingers = tuple(
        _finger(f"finger{k + 1}", tuple(scale * c for c in THESIS_BASES[k]),  # type: ignore[arg-type]
                lengths, masses, radii, 0.005, abduction=0.52)  # +-30 deg
        for k in range(4))
    return HandDescription(name="dlr_hand2", fingers=fingers, frame_pairs=((0, 2), (1, 3)),
                           torque_limit=30.0 * 0.155, length_unit=scale,
                           couplings=distal_couplings(fingers))


def distal_couplings(fingers: tuple[FingerSpec, ...], ratio: float = 1.0,
                     mechanical: bool = False) -> tuple[Coupling, ...]:
    """theta_3 = ratio theta_4 on every DH finger (the thesis's null-space coupling, 3.83;
    ``mechanical`` for a belt the simulated hand enforces, like the DLR Hand II's)."""
    return tuple(Coupling(f.joint_names[2], f.joint_names[3], ratio, mechanical)
                 for f in fingers)


#: the shipped hands whose model file was generated from a DH description (by
#: ``python -m ipc_core.model.dh_hand_files``; ``tests/unit/test_hand_file.py`` holds the
#: files to the generator): loading them puts the DH fingers back into the description, so that the
#: closed-form kinematics keep applying to them
DH_GENERATORS = {"thesis": thesis_hand, "thesis3": lambda: thesis_hand(3),
                 "dlr_hand2": dlr_hand2}


def hand_names() -> list[str]:
    """The shipped hands' names :func:`hand_by_name` accepts, sorted."""
    if not HANDS_DIR.is_dir():
        return []
    return sorted(p.name for p in HANDS_DIR.iterdir() if (p / f"{p.name}.yaml").is_file())


def shipped_hand_file(name: str) -> Path:
    """The hand file of the shipped hand ``name``."""
    return HANDS_DIR / name / f"{name}.yaml"


def _is_path(name: str) -> bool:
    return name.endswith((".yaml", ".yml")) or os.sep in name or "/" in name


def with_dh_fingers(loaded: HandDescription, generated: HandDescription) -> HandDescription:
    """``loaded`` (from a hand file) with the DH fingers of ``generated``, the description its
    model file was generated from; refused when the two disagree on anything the file says."""
    owner = f"hand file {loaded.source}"
    if loaded.frame_pairs != generated.frame_pairs:
        raise fail(owner, "frame_pairs", loaded.frame_pairs, f"{generated.frame_pairs}")
    if len(loaded.fingers) != len(generated.fingers):
        raise fail(owner, "fingers", len(loaded.fingers), f"{len(generated.fingers)} fingers")
    for lf, gf in zip(loaded.fingers, generated.fingers, strict=True):
        got = (lf.name, lf.joint_names, lf.tip_site, lf.tip_radius, tuple(lf.joint_limits))
        want = (gf.name, gf.joint_names, gf.tip_site, gf.tip_radius,
                tuple(tuple(float(v) for v in lim) for lim in gf.joint_limits))
        if got != want:
            raise fail(owner, f"fingers[{lf.name}]", got, f"as generated: {want}")
    uniform = all(v == generated.torque_limit for v in loaded.effort_limits)
    return replace(generated, model_file=loaded.model_file, palm=loaded.palm,
                   couplings=loaded.couplings,
                   effort_limits=() if uniform else loaded.effort_limits,
                   default_object=loaded.default_object, object_pos=loaded.object_pos,
                   source=loaded.source, timestep=loaded.timestep, gravity=loaded.gravity,
                   length_unit=loaded.length_unit, length_unit_name=loaded.length_unit_name)


def hand_by_name(name: str) -> HandDescription:
    """A shipped hand by name (one of :func:`hand_names`), or the hand file at a path
    (``*.yaml``; :func:`ipc_core.model.hand_file.load_hand_file`)."""
    from .hand_file import load_hand_file  # (it builds models: imported on use)

    if not isinstance(name, str) or not name:
        raise fail("hand", "name", name, f"one of {hand_names()} or a path to a .yaml file")
    if _is_path(name):
        return load_hand_file(name)
    if name not in hand_names():
        raise fail("hand", "name", name, f"one of {hand_names()} or a path to a .yaml file")
    loaded = load_hand_file(shipped_hand_file(name))
    generator = DH_GENERATORS.get(name)
    return loaded if generator is None else with_dh_fingers(loaded, generator())
