"""A hand's scales relative to the thesis hand, and its default object.

The thesis's gains, scenarios and object carry over to another hand by dimensional analysis
(``docs/units.md``): :class:`HandScales` holds the hand's length, mass and gravity relative
to the thesis hand and the factors of the derived units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import ConfigError
from ..validation import positive
from .hand_description import HandDescription
from .objects import ObjectSpec

#: the thesis hand's finger (Table 4.3), the reference of every scale: reach l1 + l2 + l3 and
#: link mass m1 + m2 + m3 (thesis units), under the thesis's gravity
REFERENCE_LINK_LENGTHS = (1.0, 0.53, 0.53)
REFERENCE_LINK_MASSES = (2.49, 1.25, 1.25)
REFERENCE_GRAVITY = 9.81


@dataclass(frozen=True)
class HandScales:
    """A hand's length, mass and gravity relative to the thesis hand, and the derived units.

    With lengths scaled by ``length`` (L), masses by ``mass`` (M) and gravity by ``gravity``
    (G), the dynamics stay similar when time scales by T = sqrt(L / G) (the pendulum time of
    a finger under gravity). Every other quantity follows from its dimension
    (``docs/units.md``): force M L / T^2 = M G, torque M L G, translational stiffness
    M / T^2 = M G / L, rotational stiffness M L G, their dampings M / T and M L^2 / T.
    The thesis hand has every scale exactly 1.0, so its gains are unchanged bit for bit.
    """

    length: float = 1.0
    mass: float = 1.0
    gravity: float = 1.0

    def __post_init__(self) -> None:
        for name in ("length", "mass", "gravity"):
            positive("HandScales", name, getattr(self, name))

    @property
    def time(self) -> float:
        """T = sqrt(L / G) [s per thesis second]."""
        return math.sqrt(self.length / self.gravity)

    @property
    def force(self) -> float:
        """M L T^-2 = M G."""
        return self.mass * self.gravity

    @property
    def torque(self) -> float:
        """M L^2 T^-2 = M L G (also a rotational stiffness [N m/rad])."""
        return self.mass * self.length * self.gravity

    @property
    def stiffness_translational(self) -> float:
        """M T^-2 = M G / L [N/m]."""
        return self.mass * self.gravity / self.length

    @property
    def damping_rotational(self) -> float:
        """M L^2 T^-1 [N m s/rad]."""
        return self.mass * self.length * self.length / self.time

    @property
    def inertia(self) -> float:
        """M L^2 [kg m^2]."""
        return self.mass * self.length * self.length


def hand_scales(hand: HandDescription) -> HandScales:
    """The scales of ``hand`` relative to the thesis hand.

    L: the mean over the fingers of reach / the thesis finger's reach; M: the mean of the
    fingers' link mass / the thesis finger's (:func:`finger_masses`); G: |gravity| / 9.81
    (1 for a hand with gravity off: the time scale then follows the lengths alone). Each
    finger's ratio is taken before the mean so that the thesis hand's scales are exactly 1.0.
    """
    ref_reach = float(sum(REFERENCE_LINK_LENGTHS))
    ref_mass = float(sum(REFERENCE_LINK_MASSES))
    n = len(hand.fingers)
    length = sum(f.reach / ref_reach for f in hand.fingers) / n
    mass = sum(m / ref_mass for m in finger_masses(hand)) / n
    g = math.sqrt(sum(float(c) * float(c) for c in hand.gravity))
    return HandScales(length=length, mass=mass,
                      gravity=g / REFERENCE_GRAVITY if g > 0.0 else 1.0)


def finger_masses(hand: HandDescription) -> list[float]:
    """Each finger's moving mass: a DH finger's link masses l1 + l2 + l3 (as the thesis
    hand's reference), a model file's finger the mass of the model's subtree below its first
    joint (the body that joint moves and everything it carries)."""
    if hand.is_dh:
        return [float(sum(f.link_masses)) for f in hand.fingers]  # type: ignore[union-attr]
    import mujoco

    from .mjcf import build_mjcf

    model = mujoco.MjModel.from_xml_string(build_mjcf(hand))
    out = []
    for f in hand.fingers:
        joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f.joint_names[0])
        out.append(float(model.body_subtreemass[model.jnt_bodyid[joint]]))
    return out


def default_object(hand: HandDescription) -> ObjectSpec:
    """The object ``hand`` grasps when none is given: its ``default_object``, else the
    thesis's sphere (diameter 0.54, mass 0.8) at the hand's length and mass scales."""
    if hand.default_object is not None:
        return hand.default_object
    scales = hand_scales(hand)
    ref = ObjectSpec()
    return ObjectSpec(ref.shape, tuple(scales.length * s for s in ref.size),
                      scales.mass * ref.mass, ref.friction)


def object_from_parameters(hand: HandDescription, shape: str = "",
                           size: tuple[float, ...] | list[float] = (), mass: float = 0.0,
                           friction: float = 0.0, owner: str = "object") -> ObjectSpec:
    """The object of a node's ``object_*`` parameters; what is not given is ``hand``'s
    default object's (:func:`default_object`).

    "Not given" is the parameters' default: ``shape`` empty, ``size`` empty or all zeros,
    ``mass`` and ``friction`` 0 (sizes, masses and frictions are > 0, so 0 is free for it).
    A node started with a hand and no object parameters thus grasps that hand's object, as
    :class:`~ipc_core.loop.runner.InProcessRunner` does.

    Args:
        hand: the hand whose default object fills in what is not given.
        shape: 'sphere', 'cylinder', 'box', or '' (the default object's).
        size: half sizes as :class:`ObjectSpec` takes them, or empty / zeros (the default
            object's; only with the default object's shape).
        mass: [kg], or 0 (the default object's).
        friction: sliding friction, or 0 (the default object's).
        owner: the name the errors give (the node), as ``<owner>.object_size``.

    Raises:
        ConfigError: a shape other than the default object's without a size, or a value
            :class:`ObjectSpec` refuses (the message names the parameter).
    """
    ref = default_object(hand)
    shape = str(shape).strip() or ref.shape
    sizes = tuple(float(v) for v in size)
    if not sizes or all(v == 0.0 for v in sizes):
        if shape != ref.shape:
            raise ConfigError(f"{owner}.object_size = {list(sizes)}: must be given for "
                              f"object_shape {shape!r} (the hand's default object, whose "
                              f"size it would take, is a {ref.shape})")
        sizes = ref.size
    try:
        return ObjectSpec(shape, sizes, float(mass) if float(mass) != 0.0 else ref.mass,
                          float(friction) if float(friction) != 0.0 else ref.friction)
    except ConfigError as exc:  # "ObjectSpec.size = ...": name the node's parameter
        raise ConfigError(str(exc).replace("ObjectSpec.", f"{owner}.object_", 1)) from None
