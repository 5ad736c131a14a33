"""URDF of a MuJoCo model's kinematic tree, for ``/robot_description`` and ROS tools.

RViz, robot_state_publisher and MoveIt read a robot as URDF. The hand is built (or loaded)
as a MuJoCo model, so the URDF is written from the compiled ``MjModel``: one link per body
(with its inertia and its geoms as visual and collision elements), one joint per MuJoCo
joint. This works for any model MuJoCo loads, MJCF or URDF, not only the generated hands.

Mapping:

* body -> link of the same name; the world body -> link ``world`` (the palm frame);
* hinge -> ``revolute`` (or ``continuous`` without a range), slide -> ``prismatic``, free ->
  ``floating``, a body without joints -> ``fixed``; ball joints have no URDF equivalent
  and are refused;
* a joint whose anchor is not at its body's origin, or several joints on one body, get
  intermediate links ``<body>__<joint>`` so that each URDF joint turns about its own
  anchor, as in MuJoCo;
* geoms: sphere, box, cylinder as such; a capsule as a cylinder and two spheres (URDF has
  no capsule); planes, ellipsoids, meshes, height fields are left out of the URDF (the
  scene markers show what the simulator collides with);
* joint limits from ``jnt_range``, the effort limit from the actuator driving the joint
  (``actuator_ctrlrange`` times the gear), else ``default_effort``.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Collection

import mujoco
import numpy as np
from numpy.typing import NDArray

from ..errors import ModelError

_JOINT_TYPES = {int(mujoco.mjtJoint.mjJNT_HINGE): "revolute",
                int(mujoco.mjtJoint.mjJNT_SLIDE): "prismatic",
                int(mujoco.mjtJoint.mjJNT_FREE): "floating"}


def quat_to_rpy(quat: NDArray[np.float64]) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw (fixed axes x, y, z: R = Rz(yaw) Ry(pitch) Rx(roll)) of a unit
    quaternion (w, x, y, z)."""
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=float))
    r = mat.reshape(3, 3)
    pitch = math.asin(max(-1.0, min(1.0, -r[2, 0])))
    if abs(r[2, 0]) < 1.0 - 1e-12:
        roll = math.atan2(r[2, 1], r[2, 2])
        yaw = math.atan2(r[1, 0], r[0, 0])
    else:  # gimbal lock: yaw absorbs the roll
        roll = 0.0
        yaw = math.atan2(-r[0, 1], r[1, 1])
    return roll, pitch, yaw


def _fmt(values: object) -> str:
    return " ".join(repr(float(v)) for v in np.atleast_1d(np.asarray(values, dtype=float)))


def _origin(parent: ET.Element, pos: NDArray[np.float64], quat: NDArray[np.float64]) -> None:
    ET.SubElement(parent, "origin", xyz=_fmt(pos), rpy=_fmt(quat_to_rpy(quat)))


_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def _geometry_elements(model: mujoco.MjModel, g: int
                       ) -> list[tuple[str, dict[str, str], NDArray[np.float64],
                                       NDArray[np.float64]]]:
    """(shape, attributes, pos, quat) in the body frame of the URDF primitives of geom g."""
    gtype, size = int(model.geom_type[g]), model.geom_size[g]
    pos, quat = model.geom_pos[g].copy(), model.geom_quat[g].copy()
    if gtype == mujoco.mjtGeom.mjGEOM_SPHERE:
        return [("sphere", {"radius": repr(float(size[0]))}, pos, quat)]
    if gtype == mujoco.mjtGeom.mjGEOM_BOX:
        return [("box", {"size": _fmt(2.0 * size)}, pos, quat)]
    if gtype == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return [("cylinder", {"radius": repr(float(size[0])),
                              "length": repr(float(2.0 * size[1]))}, pos, quat)]
    if gtype == mujoco.mjtGeom.mjGEOM_CAPSULE:
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, quat)
        axis = mat.reshape(3, 3)[:, 2] * size[1]
        sphere = {"radius": repr(float(size[0]))}
        return [("cylinder", {"radius": repr(float(size[0])),
                              "length": repr(float(2.0 * size[1]))}, pos, quat),
                ("sphere", sphere, pos + axis, _IDENTITY), ("sphere", sphere, pos - axis,
                                                             _IDENTITY)]
    return []


def _add_link(robot: ET.Element, model: mujoco.MjModel, name: str, body: int | None,
              offset: NDArray[np.float64]) -> None:
    """A link; with ``body`` its inertia and geoms, shifted by ``offset`` (body frame)."""
    link = ET.SubElement(robot, "link", name=name)
    if body is None:
        return
    if body > 0 and model.body_mass[body] > 0.0:
        inertial = ET.SubElement(link, "inertial")
        _origin(inertial, model.body_ipos[body] + offset, model.body_iquat[body])
        ET.SubElement(inertial, "mass", value=repr(float(model.body_mass[body])))
        ixx, iyy, izz = (float(v) for v in model.body_inertia[body])
        ET.SubElement(inertial, "inertia", ixx=repr(ixx), ixy="0.0", ixz="0.0",
                      iyy=repr(iyy), iyz="0.0", izz=repr(izz))
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != body:
            continue
        gname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        rgba = model.geom_rgba[g]
        for k, (shape, attrs, pos, quat) in enumerate(_geometry_elements(model, g)):
            for tag in ("visual", "collision"):
                el = ET.SubElement(link, tag, name=f"{gname}_{k}")
                _origin(el, pos + offset, quat)
                geometry = ET.SubElement(el, "geometry")
                ET.SubElement(geometry, shape, **attrs)
                if tag == "visual":
                    material = ET.SubElement(el, "material", name=f"{gname}_rgba")
                    ET.SubElement(material, "color", rgba=_fmt(rgba))


def _effort_limits(model: mujoco.MjModel, default_effort: float) -> dict[int, float]:
    limits: dict[int, float] = {}
    for a in range(model.nu):
        if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
            continue
        j = int(model.actuator_trnid[a, 0])
        lo, hi = model.actuator_ctrlrange[a]
        if model.actuator_ctrllimited[a]:
            limits[j] = float(max(abs(lo), abs(hi)) * abs(model.actuator_gear[a, 0]))
    return {j: limits.get(j, default_effort) for j in range(model.njnt)}


def urdf_from_model(model: mujoco.MjModel, name: str, *,
                    exclude_bodies: Collection[str] = ("object",),
                    default_effort: float = 1e3, default_velocity: float = 1e2) -> str:
    """The URDF text of ``model``'s kinematic tree.

    Args:
        model: a compiled MuJoCo model.
        name: the robot's name.
        exclude_bodies: bodies left out with their subtrees (the grasped object is not part
            of the robot).
        default_effort: effort limit of joints without a limited actuator.
        default_velocity: URDF needs a velocity limit; MuJoCo models have none.

    Raises:
        ModelError: a ball joint, which URDF cannot express.
    """
    robot = ET.Element("robot", name=name)
    efforts = _effort_limits(model, default_effort)
    excluded: set[int] = set()
    for b in range(1, model.nbody):
        bname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"
        if bname in exclude_bodies or int(model.body_parentid[b]) in excluded:
            excluded.add(b)
    _add_link(robot, model, "world", 0, np.zeros(3))
    for b in range(1, model.nbody):
        if b in excluded:
            continue
        bname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"
        parent = int(model.body_parentid[b])
        parent_name = ("world" if parent == 0 else
                       mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, parent)
                       or f"body{parent}")
        joints = range(int(model.body_jntadr[b]),
                       int(model.body_jntadr[b]) + int(model.body_jntnum[b]))
        # the chain parent -> [joint anchors] -> body: each URDF joint frame sits at its
        # MuJoCo anchor, the body link follows with the anchor offset taken back
        prev_name, prev_anchor = parent_name, None
        for k, j in enumerate(joints):
            jtype = int(model.jnt_type[j])
            if jtype not in _JOINT_TYPES:
                jname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
                raise ModelError(f"joint {jname!r} of body {bname!r}: a ball joint has no "
                                 "URDF equivalent")
            anchor = model.jnt_pos[j].copy() if jtype != mujoco.mjtJoint.mjJNT_FREE \
                else np.zeros(3)
            last = k == len(joints) - 1
            child = bname if (last and not anchor.any()) else f"{bname}__{k}"
            if child != bname:
                _add_link(robot, model, child, None, np.zeros(3))
            jname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
            urdf_type = _JOINT_TYPES[jtype]
            limited = bool(model.jnt_limited[j]) if jtype != mujoco.mjtJoint.mjJNT_FREE \
                else False
            if urdf_type == "revolute" and not limited:
                urdf_type = "continuous"
            joint = ET.SubElement(robot, "joint", name=jname, type=urdf_type)
            if prev_anchor is None:  # the body frame in its parent, then the anchor
                pos = model.body_pos[b] + _rotate(model.body_quat[b], anchor)
                _origin(joint, pos, model.body_quat[b])
            else:
                _origin(joint, anchor - prev_anchor, _IDENTITY)
            ET.SubElement(joint, "parent", link=prev_name)
            ET.SubElement(joint, "child", link=child)
            if urdf_type != "floating":
                ET.SubElement(joint, "axis", xyz=_fmt(model.jnt_axis[j]))
            if urdf_type in ("revolute", "prismatic"):
                lo, hi = (float(v) for v in model.jnt_range[j])
                ET.SubElement(joint, "limit", lower=repr(lo), upper=repr(hi),
                              effort=repr(efforts[j]), velocity=repr(default_velocity))
            elif urdf_type == "continuous":
                ET.SubElement(joint, "limit", effort=repr(efforts[j]),
                              velocity=repr(default_velocity))
            prev_name, prev_anchor = child, anchor
        if prev_anchor is None:  # no joint: welded to the parent
            joint = ET.SubElement(robot, "joint", name=f"{bname}_fixed", type="fixed")
            _origin(joint, model.body_pos[b], model.body_quat[b])
            ET.SubElement(joint, "parent", link=parent_name)
            ET.SubElement(joint, "child", link=bname)
            _add_link(robot, model, bname, b, np.zeros(3))
        elif prev_name != bname:  # the body after its last anchor
            joint = ET.SubElement(robot, "joint", name=f"{bname}_anchor", type="fixed")
            _origin(joint, -prev_anchor, _IDENTITY)
            ET.SubElement(joint, "parent", link=prev_name)
            ET.SubElement(joint, "child", link=bname)
            _add_link(robot, model, bname, b, np.zeros(3))
        else:
            _add_link(robot, model, bname, b, np.zeros(3))
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def _rotate(quat: NDArray[np.float64], vec: NDArray[np.float64]) -> NDArray[np.float64]:
    out = np.zeros(3)
    mujoco.mju_rotVecQuat(out, np.asarray(vec, dtype=float), np.asarray(quat, dtype=float))
    return out
