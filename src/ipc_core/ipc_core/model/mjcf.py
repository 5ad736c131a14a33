"""The MuJoCo models of a hand: its model file, assembled with the object and the motors.

Every hand has a model (MJCF or URDF): the file its hand file names, or, for a hand built
in code from DH fingers, the MJCF :func:`dh_hand_mjcf` generates (the shipped DH hands'
model files are that output, ``scripts/generate_hand_models.py``). :func:`build_mjcf`
assembles from it, by one code path for every hand, so that the two models cannot drift:

* the simulation model: the hand's bodies, joints and collision geometry, the free object,
  one motor per joint (replacing the model's own actuators), the contact settings and the
  initial grasp as keyframe ``grasp`` (what ``hand_sim`` steps);
* the hand-only model: the same without the object (what the controller evaluates for
  x_i(theta), J_H, M(theta) and g(theta)).

Names in the generated DH models: joints ``<finger>_joint<k>``, fingertip sites
``<finger>_tip``, finger link geoms ``<finger>_link<k>``; in every assembled model the
actuators are named as their joints and the object body/joint/geom is ``object``.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray

from ..errors import ModelError
from ..validation import fail
from .hand_description import FingerSpec, HandDescription, ModelFinger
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


def dh_hand_mjcf(hand: HandDescription) -> str:
    """The model file of a hand of DH fingers: bodies, joints, inertias, collision geoms
    (fingers contype 2, the object's conaffinity), fingertip sites, the physics options.

    The contact options are :class:`ContactParams`' defaults; :func:`build_mjcf` sets the
    ones a simulation asks for.
    """
    if not hand.is_dh:
        raise ModelError(f"hand {hand.name!r}: a model is generated for DH fingers only")
    contact = ContactParams()
    root = ET.Element("mujoco", model=hand.name)
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(root, "option", timestep=repr(hand.timestep), gravity=_fmt(hand.gravity),
                  cone=contact.cone, integrator="implicitfast",
                  noslip_iterations=str(contact.noslip_iterations))
    fingers = [f for f in hand.fingers if isinstance(f, FingerSpec)]
    size = 2.5 * max(f.reach for f in fingers)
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
    palm_r = max(np.hypot(*f.base_pos[:2]) for f in fingers) * 1.15
    ET.SubElement(world, "geom", name="palm", type="cylinder",
                  size=_fmt([palm_r, 0.03 * fingers[0].reach]),
                  pos=_fmt([0, 0, -0.05 * fingers[0].reach]), contype="0",
                  conaffinity="0", rgba="0.4 0.4 0.45 1")
    for f in fingers:
        _add_finger(world, f, hand, collide=True)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"


def _absolute_dirs(root: ET.Element, base: Path) -> None:
    """Asset directories relative to the model file, made absolute (the assembled model is
    compiled from a string); nothing changes in a model without asset files."""
    if not any(el.get("file") is not None for el in root.iter()):
        return
    compiler = root.find("compiler")
    if compiler is None:
        compiler = ET.Element("compiler")
        root.insert(0, compiler)
    for attr in ("meshdir", "texturedir", "assetdir"):
        value = compiler.get(attr)
        if value is not None and not Path(value).is_absolute():
            compiler.set(attr, str(base / value))
    if compiler.get("assetdir") is None:
        for attr in ("meshdir", "texturedir"):
            if compiler.get(attr) is None:
                compiler.set(attr, str(base))


def model_file_text(path: str | Path) -> str:
    """MJCF text of a model file: an MJCF file as it is (asset directories made absolute),
    a URDF file converted by MuJoCo (its ``<mujoco>`` extension tags apply)."""
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"model file {str(path)!r} not found")
    try:
        if path.suffix.lower() == ".urdf":
            text = mujoco.MjSpec.from_file(str(path)).to_xml()
        else:
            text = path.read_text()
        root = ET.fromstring(text)
    except (ValueError, ET.ParseError, OSError) as exc:
        raise ModelError(f"model file {str(path)!r} cannot be read: {exc}") from exc
    if root.tag != "mujoco":
        raise ModelError(f"model file {str(path)!r}: not MJCF (root <{root.tag}>) or URDF")
    if root.find(".//include") is not None:
        raise ModelError(f"model file {str(path)!r}: <include> is not supported; "
                         "give the hand file one flattened MJCF file")
    _absolute_dirs(root, path.resolve().parent)
    return ET.tostring(root, encoding="unicode")


def hand_model_text(hand: HandDescription) -> str:
    """The MJCF text of ``hand``'s model: its file, or generated from its DH fingers."""
    if hand.model_file is None:
        return dh_hand_mjcf(hand)
    return model_file_text(hand.model_file)


def _palm_pose(text: str, palm: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """World position and quaternion of body ``palm`` at the model's reference pose."""
    model = mujoco.MjModel.from_xml_string(text)
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, palm)
    if body < 0:
        raise ModelError(f"palm body {palm!r} not found in the model")
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    return data.xpos[body].copy(), data.xquat[body].copy()


def _to_palm_frame(root: ET.Element, text: str, palm: str) -> None:
    """Re-root the model so that body ``palm``'s frame is the world frame: everything in the
    world body moves into one body posed at the inverse palm pose, and gravity is turned
    into the palm frame."""
    pos, quat = _palm_pose(text, palm)
    if np.allclose(pos, 0.0, atol=0.0) and np.allclose(np.abs(quat[0]), 1.0, atol=0.0):
        return
    inv_q = np.array([quat[0], -quat[1], -quat[2], -quat[3]])
    inv_p = np.empty(3)
    mujoco.mju_rotVecQuat(inv_p, -pos, inv_q)
    world = root.find("worldbody")
    assert world is not None
    frame = ET.Element("body", name="palm_frame", pos=_fmt(inv_p), quat=_fmt(inv_q))
    for child in list(world):
        world.remove(child)
        frame.append(child)
    world.append(frame)
    option = root.find("option")
    if option is None:
        option = ET.Element("option")
        root.insert(1, option)
    gravity = np.array([float(v) for v in option.get("gravity", "0 0 -9.81").split()])
    g_palm = np.empty(3)
    mujoco.mju_rotVecQuat(g_palm, gravity, inv_q)
    option.set("gravity", _fmt(g_palm))


def _first(root: ET.Element, tag: str, after: tuple[str, ...]) -> ET.Element:
    """The first ``tag`` child of root, created after the last of ``after`` if absent."""
    el = root.find(tag)
    if el is None:
        el = ET.Element(tag)
        at = 0
        for k, child in enumerate(root):
            if child.tag in after:
                at = k + 1
        root.insert(at, el)
    return el


def _add_tip_sites(world: ET.Element, hand: HandDescription) -> None:
    """The fingertip sites a hand file gives as a body and an offset."""
    bodies = {b.get("name"): b for b in world.iter("body")}
    for f in hand.fingers:
        if isinstance(f, ModelFinger) and f.tip_body is not None:
            body = bodies.get(f.tip_body)
            if body is None:
                raise ModelError(f"tip body {f.tip_body!r} of finger {f.name!r} not found")
            ET.SubElement(body, "site", name=f.tip_site, pos=_fmt(f.tip_offset),
                          size=repr(0.5 * f.tip_radius), rgba="1 0.2 0.2 1")


def build_mjcf(hand: HandDescription, obj: ObjectSpec | None = None,
               object_pos: NDArray[np.float64] | None = None,
               object_quat: NDArray[np.float64] | None = None,
               qpos_hand: NDArray[np.float64] | None = None,
               contact: ContactParams | None = None) -> str:
    """Return the MJCF text of the simulation model (with ``obj``) or the hand-only model.

    From the hand's model (:func:`hand_model_text`): the palm frame made the world frame, the
    description's time step and gravity and the contact settings in the physics options and
    the default class, the hand-file tip sites,
    the object, a joint equality per mechanical coupling, one motor per joint (ctrlrange the
    joint's effort limit) instead of the model's actuators, and the initial grasp as
    keyframe ``grasp``.

    Args:
        hand: the hand description.
        obj: the object, or None for the hand-only (controller) model.
        object_pos: initial object position in the world frame, shape (3,).
        object_quat: initial object orientation (w, x, y, z).
        qpos_hand: initial hand joint angles, stored as keyframe ``grasp``.
        contact: contact settings.
    """
    contact = contact or ContactParams()
    text = hand_model_text(hand)
    root = ET.fromstring(text)
    root.set("model", hand.name + ("" if obj is None else "_" + obj.shape))
    if hand.palm != "world":
        _to_palm_frame(root, text, hand.palm)
    option = _first(root, "option", ("compiler",))
    # the description's time step and gravity (read from the model file, unless changed
    # since, e.g. a node's timestep parameter), gravity in the palm frame
    option.set("timestep", repr(float(hand.timestep)))
    option.set("gravity", _fmt(hand.gravity))
    option.set("cone", contact.cone)
    option.set("noslip_iterations", str(contact.noslip_iterations))
    default = _first(root, "default", ("compiler", "option", "size", "visual", "statistic"))
    geom_default = default.find("geom")
    if geom_default is None:
        geom_default = ET.SubElement(default, "geom")
    geom_default.set("solref", _fmt(contact.solref))
    geom_default.set("solimp", _fmt(contact.solimp))
    world = root.find("worldbody")
    if world is None:
        raise ModelError(f"hand {hand.name!r}: the model has no <worldbody>")
    _add_tip_sites(world, hand)
    if obj is not None:
        pos = np.zeros(3) if object_pos is None else np.asarray(object_pos, dtype=float)
        quat = np.array([1.0, 0, 0, 0]) if object_quat is None else np.asarray(object_quat)
        _add_object(world, obj, pos, quat)
    for tag in ("actuator", "keyframe"):
        for el in root.findall(tag):
            root.remove(el)
    mechanical = [c for c in hand.couplings if c.mechanical]
    if mechanical:  # joint1 = ratio * joint2 (MuJoCo's joint equality about qpos0). A belt
        # is stiff: the constraint's time constant is two time steps, the shortest MuJoCo
        # integrates stably (not the contacts' softer one: the fingertip force of a held
        # object would bend the coupled joints apart), with the contacts' impedance
        equality = ET.SubElement(root, "equality")
        for c in mechanical:
            ET.SubElement(equality, "joint", name=f"{c.joint}_follows_{c.follows}",
                          joint1=c.joint, joint2=c.follows,
                          polycoef=_fmt([0.0, c.ratio, 0.0, 0.0, 0.0]),
                          solref=_fmt([2.0 * float(hand.timestep), 1.0]),
                          solimp=_fmt(contact.solimp))
    for sensors in root.findall("sensor"):  # sensors of the removed actuators
        for el in list(sensors):
            if el.get("actuator") is not None:
                sensors.remove(el)
    actuator = ET.SubElement(root, "actuator")
    for name, limit in zip(hand.joint_names, hand.effort_limit_array.tolist(), strict=True):
        ET.SubElement(actuator, "motor", name=name, joint=name, gear="1",
                      ctrlrange=_fmt([-limit, limit]))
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
