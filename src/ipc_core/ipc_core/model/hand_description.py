"""The hand as data: fingers, their DH kinematics, inertia, limits and the virtual-frame pairing.

Nothing downstream hard-codes the number of fingers or joints: the controller, the simulator
and the nodes read them from a :class:`HandDescription`. Two hands ship with the project:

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
from dataclasses import dataclass, field

from ..validation import fail, finite_vector, positive
from .objects import ObjectSpec

JOINTS_PER_FINGER = 4


@dataclass(frozen=True)
class JointCoupling:
    """A mechanical coupling ``q[joint] = ratio * q[follows]`` (a hand file's
    ``couplings`` entry ``{joint, follows, ratio}``), e.g. the DLR Hand II's belt between
    the medial and distal joints. The simulated model enforces it (a MuJoCo joint equality).
    """

    joint: str
    follows: str
    ratio: float = 1.0

    def __post_init__(self) -> None:
        owner = f"JointCoupling[{self.joint}]"
        if self.joint == self.follows:
            raise fail(owner, "follows", self.follows, "another joint than 'joint'")
        if not (math.isfinite(self.ratio) and self.ratio != 0.0):
            raise fail(owner, "ratio", self.ratio, "finite and non-zero")


@dataclass(frozen=True)
class FingerSpec:
    """One 4-DOF finger (DH chain of Table 3.1).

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
        if len(self.joint_limits) != JOINTS_PER_FINGER:
            raise fail(owner, "joint_limits", self.joint_limits,
                       f"{JOINTS_PER_FINGER} (lower, upper) pairs")
        for lo, hi in self.joint_limits:
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise fail(owner, "joint_limits", self.joint_limits, "finite with lower < upper")
        positive(owner, "base_mass", self.base_mass)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(f"{self.name}_joint{k + 1}" for k in range(JOINTS_PER_FINGER))

    @property
    def tip_site(self) -> str:
        return f"{self.name}_tip"

    @property
    def reach(self) -> float:
        return float(sum(self.link_lengths))


@dataclass(frozen=True)
class HandDescription:
    """A whole hand: its fingers and how the virtual object frame is built from them.

    Attributes:
        name: model name.
        fingers: the fingers, in hand order (this is the joint order of every topic).
        frame_pairs: two finger index pairs ``((a, b), (c, d))``; the virtual frame's x axis
            bisects ``x_a - x_b`` and ``x_c - x_d`` and its z axis is their cross product
            (eqs. 3.43-3.45, with the thesis's pairing (1, 3), (2, 4) -> ((0, 2), (1, 3))).
        timestep: physics time step [s] (Table 4.2: 656.25 us).
        torque_limit: actuator torque limit per joint [N m].
        gravity: world gravity [m/s^2].
        joint_damping: passive viscous damping of each joint [N m s/rad] (0: none, as thesis).
        armature: reflected rotor inertia added to each joint.
        length_unit: the model's length relative to the thesis hand's, as the examples'
            scenarios (``builtin_scenarios``) and parameter ranges scale with it; the gains
            and :func:`~ipc_core.loop.scenario.scenarios_for_hand` use the scales measured
            on the fingers (:func:`~ipc_core.model.scales.hand_scales`).
        length_unit_name: what a model length is called in labels (plot axes, reports):
            ``m`` for SI models; forces are in N and torques in N times this unit.
        couplings: mechanical joint couplings (both joints of the same finger).
        tip_force_limit: the fingertip force the hand can exert [N] (the controller's
            internal-force and the loop's fingertip-force limits); None: the thesis's
            defaults carried over by the hand's scales.
        default_object: the object the hand grasps when none is given; None: the thesis's
            sphere at the hand's scales.
    """

    name: str
    fingers: tuple[FingerSpec, ...]
    frame_pairs: tuple[tuple[int, int], tuple[int, int]]
    timestep: float = 656.25e-6
    torque_limit: float = 500.0
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    joint_damping: float = 0.0
    armature: float = 0.0
    length_unit: float = 1.0
    extra: dict[str, float] = field(default_factory=dict, compare=False)
    length_unit_name: str = "m"
    couplings: tuple[JointCoupling, ...] = ()
    tip_force_limit: float | None = None
    default_object: ObjectSpec | None = None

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
        finger_of = {j: f.name for f in self.fingers for j in f.joint_names}
        for c in self.couplings:
            for key in ("joint", "follows"):
                if getattr(c, key) not in finger_of:
                    raise fail(owner, f"couplings.{key}", getattr(c, key),
                               f"a joint of the hand ({sorted(finger_of)[:4]}, ...)")
            if finger_of[c.joint] != finger_of[c.follows]:
                raise fail(owner, "couplings", (c.joint, c.follows),
                           "two joints of the same finger")
        if len({c.joint for c in self.couplings}) != len(self.couplings):
            raise fail(owner, "couplings", [c.joint for c in self.couplings],
                       "at most one coupling per joint")
        if self.tip_force_limit is not None:
            positive(owner, "tip_force_limit", self.tip_force_limit)
        if self.default_object is not None and not isinstance(self.default_object, ObjectSpec):
            raise fail(owner, "default_object", self.default_object, "an ObjectSpec or None")

    @property
    def n_fingers(self) -> int:
        return len(self.fingers)

    @property
    def n_joints(self) -> int:
        return JOINTS_PER_FINGER * len(self.fingers)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j for f in self.fingers for j in f.joint_names)

    @property
    def tip_sites(self) -> tuple[str, ...]:
        return tuple(f.tip_site for f in self.fingers)

    @property
    def tip_radius(self) -> tuple[float, ...]:
        return tuple(f.link_radii[2] for f in self.fingers)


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
                           length_unit_name="thesis length unit")


def dlr_hand2() -> HandDescription:
    """DLR Hand II in SI units (Table 4.1): links 75/40/40 mm, 187/94/94 g.

    As the real hand (4.1.1): four joints per finger, the distal one coupled 1:1 to the
    medial one (the belt; a joint equality in the simulated model), 30 N of fingertip force
    (the torque limit: 30 N over the 155 mm finger), the joint loop closed at 1 kHz (the
    time step). Joint ranges DLR Hand II-like (the thesis gives none): abduction +-30 deg,
    flexion -10..90 deg at the base and -10..110 deg at the medial (and, coupled, the distal)
    joint. Finger bases and capsule radii are the thesis's, scaled by 75 mm per thesis unit;
    the object is the thesis's sphere at that scale (diameter 40.5 mm, 60 g).
    """
    scale = 0.075
    lengths, masses = (0.075, 0.040, 0.040), (0.187, 0.094, 0.094)
    radii = (0.04 * scale, 0.04 * scale, 0.02 * scale)
    deg = math.pi / 180.0
    limits = ((-30 * deg, 30 * deg), (-10 * deg, 90 * deg), (-10 * deg, 110 * deg),
              (-10 * deg, 110 * deg))
    fingers = tuple(
        FingerSpec(name=f"finger{k + 1}", base_pos=base, base_yaw=_yaw_outward(base),
                   link_lengths=lengths, link_masses=masses, link_radii=radii,
                   joint_limits=limits, base_mass=0.005)
        for k in range(4)
        for base in [(scale * THESIS_BASES[k][0], scale * THESIS_BASES[k][1],
                      scale * THESIS_BASES[k][2])])
    couplings = tuple(JointCoupling(joint=f.joint_names[3], follows=f.joint_names[2],
                                    ratio=1.0) for f in fingers)
    sphere = ObjectSpec("sphere", (0.27 * scale,), 0.060)
    return HandDescription(name="dlr_hand2", fingers=fingers, frame_pairs=((0, 2), (1, 3)),
                           timestep=1.0e-3, torque_limit=30.0 * 0.155, length_unit=scale,
                           couplings=couplings, tip_force_limit=30.0,
                           default_object=sphere)


HANDS = {"thesis": thesis_hand, "dlr_hand2": dlr_hand2}


def hand_names() -> list[str]:
    """The names :func:`hand_by_name` accepts, sorted."""
    return sorted([*HANDS, "thesis3"])


def hand_by_name(name: str) -> HandDescription:
    """Look up a shipped hand by name (one of :func:`hand_names`)."""
    if name == "thesis3":
        return thesis_hand(3)
    if name not in HANDS:
        raise fail("hand", "name", name, f"one of {hand_names()}")
    return HANDS[name]()
