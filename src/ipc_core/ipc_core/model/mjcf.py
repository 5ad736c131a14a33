"""MJCF generated from a :class:`HandDescription` and an :class:`ObjectSpec`.

Two models come from the same code so that they cannot drift apart:

* the simulation model: hand + free object + contacts + motors (what ``hand_sim`` steps);
* the hand-only model: same bodies, joints and inertias, no object and no collisions (what the
  controller evaluates for x_i(theta), J_H, M(theta) and g(theta)).

Names: joints ``<finger>_joint<k>``, fingertip sites ``<finger>_tip``, actuators as the joints,
finger link geoms ``<finger>_link<k>``, object body/joint/geom ``object``.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..validation import fail
from .hand_description import FingerSpec, HandDescription
from .objects import ObjectSpec

OBJECT_BODY = "object"


@dataclass(frozen=True)
class ContactParams:
    """MuJoCo contact settings of the fingertip/object pairs.

    Attributes:
        solref: (timeconst [s], dampratio) of the contact constraint; the time constant must be
            at least two time steps. The default is stiff, close to the thesis's ERP 0.2 / CFM 0.
        solimp: MuJoCo impedance parameters.
        cone: 'elliptic' (true Coulomb cone) or 'pyramidal'.
        noslip_iterations: iterations of MuJoCo's no-slip post-processor. MuJoCo's friction
            is soft: under a constant tangential load (the object's weight) a held object
            creeps between the fingertips (measured 0.45 mm/s). The thesis's ODE solves
            friction as a hard LCP constraint; the no-slip pass makes static friction hard
            in the same way.
    """

    solref: tuple[float, float] = (0.004, 1.0)
    solimp: tuple[float, float, float] = (0.95, 0.99, 0.001)
    cone: str = "elliptic"
    noslip_iterations: int = 10

    def __post_init__(self) -> None:
        if self.cone not in ("elliptic", "pyramidal"):
            raise fail("ContactParams", "cone", self.cone, "'elliptic' or 'pyramidal'")
        if not isinstance(self.noslip_iterations, int) or self.noslip_iterations < 0:
            raise fail("ContactParams", "noslip_iterations", self.noslip_iterations,
                       "an integer >= 0")
        if len(self.solref) != 2 or len(self.solimp) != 3:
            raise fail("ContactParams", "solref/solimp", (self.solref, self.solimp),
                       "2 and 3 values")


def _fmt(values: object) -> str:
    arr = np.atleast_1d(np.asarray(values, dtype=float))
    return " ".join(repr(float(v)) for v in arr)


def _quat_yaw(yaw: float) -> str:
    return _fmt([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


# Rx(pi/2) as (w, x, y, z)
_QUAT_RX_HALF_PI = _fmt([math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0])


def _add_finger(parent: ET.Element, f: FingerSpec, hand: HandDescription,
                collide: bool) -> None:
    contype, conaff = ("2", "0") if collide else ("0", "0")
    base = ET.SubElement(parent, "body", name=f"{f.name}_base", pos=_fmt(f.base_pos),
                         quat=_quat_yaw(f.base_yaw))
    lims = f.joint_limits
    names = f.joint_names
    # joint 1 (abduction) about the base z axis; the body carries only a small inertia
    b1 = ET.SubElement(base, "body", name=f"{f.name}_abduction")
    ET.SubElement(b1, "joint", name=names[0], type="hinge", axis="0 0 1",
                  range=_fmt(lims[0]))
    r0 = f.link_radii[0]
    ET.SubElement(b1, "inertial", pos="0 0 0", mass=repr(f.base_mass),
                  diaginertia=_fmt([0.4 * f.base_mass * r0 * r0] * 3))
    parent_body = ET.SubElement(b1, "body", name=f"{f.name}_link1", quat=_QUAT_RX_HALF_PI)
    for k in range(3):
        length, radius, mass = f.link_lengths[k], f.link_radii[k], f.link_masses[k]
        body = parent_body
        ET.SubElement(body, "joint", name=names[k + 1], type="hinge", axis="0 0 1",
                      range=_fmt(lims[k + 1]))
        ET.SubElement(body, "geom", name=f"{f.name}_link{k + 1}", type="capsule",
                      fromto=_fmt([0, 0, 0, length, 0, 0]), size=repr(radius), mass=repr(mass),
                      contype=contype, conaffinity=conaff,
                      rgba="0.75 0.6 0.45 1" if k < 2 else "0.85 0.7 0.5 1")
        if k < 2:
            parent_body = ET.SubElement(body, "body", name=f"{f.name}_link{k + 2}",
                                        pos=_fmt([length, 0, 0]))
        else:
            ET.SubElement(body, "site", name=f.tip_site, pos=_fmt([length, 0, 0]),
                          size=repr(0.5 * radius), rgba="1 0.2 0.2 1")
    del hand


def _add_object(world: ET.Element, obj: ObjectSpec, pos: NDArray[np.float64],
                quat: NDArray[np.float64]) -> None:
    body = ET.SubElement(world, "body", name=OBJECT_BODY, pos=_fmt(pos), quat=_fmt(quat),
                         gravcomp="1")
    ET.SubElement(body, "freejoint", name=OBJECT_BODY)
    gtype = {"sphere": "sphere", "cylinder": "cylinder", "box": "box"}[obj.shape]
    ET.SubElement(body, "geom", name=OBJECT_BODY, type=gtype, size=_fmt(obj.size),
                  mass=repr(obj.mass), contype="1", conaffinity="2", condim="3",
                  friction=_fmt([obj.friction, 0.005, 0.0001]), rgba="0.3 0.5 0.8 0.9")
    ET.SubElement(body, "site", name="object_com", pos="0 0 0", size=repr(0.05 * obj.size[0]))


def _add_couplings(root: ET.Element, hand: HandDescription) -> None:
    """The hand's mechanical couplings as joint equalities ``q_joint = ratio q_follows``.

    A belt is stiff: the constraint's time constant is two time steps, the shortest MuJoCo
    integrates stably (with the contacts' impedance), instead of MuJoCo's soft 20 ms default.
    """
    if not hand.couplings:
        return
    equality = ET.SubElement(root, "equality")
    for c in hand.couplings:
        ET.SubElement(equality, "joint", name=f"{c.joint}_follows_{c.follows}",
                      joint1=c.joint, joint2=c.follows,
                      polycoef=_fmt([0.0, c.ratio, 0.0, 0.0, 0.0]),
                      solref=_fmt([2.0 * hand.timestep, 1.0]),
                      solimp=_fmt([0.95, 0.99, 0.001]))


def build_mjcf(hand: HandDescription, obj: ObjectSpec | None = None,
               object_pos: NDArray[np.float64] | None = None,
               object_quat: NDArray[np.float64] | None = None,
               qpos_hand: NDArray[np.float64] | None = None,
               contact: ContactParams | None = None) -> str:
    """Return the MJCF text of the simulation model (with ``obj``) or the hand-only model.

    Args:
        hand: the hand description.
        obj: the object, or None for the hand-only (controller) model.
        object_pos: initial object position in the world frame, shape (3,).
        object_quat: initial object orientation (w, x, y, z).
        qpos_hand: initial hand joint angles, stored as keyframe ``grasp``.
        contact: contact settings.
    """
    contact = contact or ContactParams()
    root = ET.Element("mujoco", model=hand.name + ("" if obj is None else "_" + obj.shape))
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(root, "option", timestep=repr(hand.timestep), gravity=_fmt(hand.gravity),
                  cone=contact.cone, integrator="implicitfast",
                  noslip_iterations=str(contact.noslip_iterations))
    size = 2.5 * max(f.reach for f in hand.fingers)
    visual = ET.SubElement(root, "visual")
    ET.SubElement(visual, "global", offwidth="1280", offheight="960")
    ET.SubElement(visual, "headlight", ambient="0.4 0.4 0.4", diffuse="0.6 0.6 0.6")
    default = ET.SubElement(root, "default")
    ET.SubElement(default, "joint", damping=repr(hand.joint_damping),
                  armature=repr(hand.armature))
    ET.SubElement(default, "geom", solref=_fmt(contact.solref), solimp=_fmt(contact.solimp))
    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "light", pos=_fmt([0, -size, 2 * size]), dir=_fmt([0, 1, -2]))
    ET.SubElement(world, "camera", name="front", pos=_fmt([0.0, -1.6 * size, 0.9 * size]),
                  xyaxes="1 0 0 0 0.5 1")
    ET.SubElement(world, "camera", name="top", pos=_fmt([0.0, 0.0, 1.8 * size]),
                  xyaxes="1 0 0 0 1 0")
    palm_r = max(np.hypot(*f.base_pos[:2]) for f in hand.fingers) * 1.15
    ET.SubElement(world, "geom", name="palm", type="cylinder",
                  size=_fmt([palm_r, 0.03 * hand.fingers[0].reach]),
                  pos=_fmt([0, 0, -0.05 * hand.fingers[0].reach]), contype="0",
                  conaffinity="0", rgba="0.4 0.4 0.45 1")
    for f in hand.fingers:
        _add_finger(world, f, hand, collide=obj is not None)
    if obj is not None:
        pos = np.zeros(3) if object_pos is None else np.asarray(object_pos, dtype=float)
        quat = np.array([1.0, 0, 0, 0]) if object_quat is None else np.asarray(object_quat)
        _add_object(world, obj, pos, quat)
    _add_couplings(root, hand)
    actuator = ET.SubElement(root, "actuator")
    for name in hand.joint_names:
        ET.SubElement(actuator, "motor", name=name, joint=name, gear="1",
                      ctrlrange=_fmt([-hand.torque_limit, hand.torque_limit]))
    if qpos_hand is not None:
        qpos = np.asarray(qpos_hand, dtype=float)
        if obj is not None:
            pos = np.zeros(3) if object_pos is None else np.asarray(object_pos, dtype=float)
            quat = np.array([1.0, 0, 0, 0]) if object_quat is None else np.asarray(object_quat)
            qpos = np.concatenate([qpos, pos, quat])
        keyframe = ET.SubElement(root, "keyframe")
        ET.SubElement(keyframe, "key", name="grasp", qpos=_fmt(qpos))
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")
