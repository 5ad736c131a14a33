"""Hand files: a YAML description of any hand over its MuJoCo model (``docs/hands.md``).

A hand file names a model (MJCF or URDF, relative to the hand file) and says which of its
joints, sites and bodies are the fingers::

    model: tripod.xml              # MJCF or URDF, relative to this file
    palm: palm                     # body whose frame is the controller's world frame
    fingers:                       # in order: the joint order of every topic
      - name: f1
        joints: [f1_yaw, f1_pitch, f1_distal]   # >= 3, root to tip
        tip: {site: f1_tip, radius: 0.008}       # or {body: f1_distal, offset: [..], radius}
    frame_pairs: [[f1, f2], [f1, f3]]           # the virtual frame's two finger pairs
    effort_limits: 0.5             # one value, a list in joint order, or {joint: value}
    couplings:                     # optional: joint follows ratio * follows
      - {joint: f1_distal, follows: f1_pitch, ratio: 1.0}   # mechanical: true = a constraint
    object: {shape: sphere, size: [0.02], mass: 0.05}   # optional default object
    units: {length: 1.0, name: m}  # optional: metres per model length unit, its label

:func:`load_hand_file` validates everything against the model and raises
:class:`~ipc_core.errors.ConfigError` naming the key and the reason. The model's joints
must be exactly the fingers' joints, in the fingers' order (the order MuJoCo numbers them
in, i.e. the model's tree order); the palm must be fixed to the world.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import yaml
from numpy.typing import NDArray

from ..errors import ConfigError, ModelError
from ..validation import fail
from .hand_description import MIN_FINGER_JOINTS, Coupling, HandDescription, ModelFinger
from .mjcf import model_file_text
from .objects import SHAPES, ObjectSpec

TOP_KEYS = {"name", "model", "palm", "fingers", "frame_pairs", "effort_limits", "couplings",
            "object", "units"}
REQUIRED_KEYS = ("model", "fingers", "frame_pairs", "effort_limits")
FINGER_KEYS = {"name", "joints", "tip"}
TIP_KEYS = {"site", "body", "offset", "radius"}
COUPLING_KEYS = {"joint", "follows", "ratio", "mechanical"}
OBJECT_KEYS = {"shape", "size", "mass", "friction", "position"}
UNITS_KEYS = {"length", "name"}
_ONE_DOF = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))


class _Checker:
    """Error messages of one hand file: ``hand file <path>.<key> = <value>: must be ...``."""

    def __init__(self, path: Path) -> None:
        self.owner = f"hand file {path}"

    def fail(self, key: str, value: object, rule: str) -> ConfigError:
        return fail(self.owner, key, value, rule)

    def mapping(self, key: str, value: object, allowed: set[str],
                required: tuple[str, ...] = ()) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(key, value, "a mapping")
        unknown = sorted(str(k) for k in value if k not in allowed)
        if unknown:
            raise self.fail(key, unknown, f"known keys only ({sorted(allowed)})")
        for k in required:
            if k not in value:
                raise self.fail(f"{key}.{k}" if key else k, None, "given (a required key)")
        return value

    def string(self, key: str, value: object) -> str:
        if not isinstance(value, str) or not value.strip():
            raise self.fail(key, value, "a non-empty string")
        return value

    def number(self, key: str, value: object, *, positive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(key, value, "a number")
        v = float(value)
        if not math.isfinite(v) or (positive and v <= 0.0):
            raise self.fail(key, value, "a finite number > 0" if positive else "finite")
        return v

    def vector(self, key: str, value: object, size: int | None = None) -> tuple[float, ...]:
        if not isinstance(value, list | tuple):
            raise self.fail(key, value, "a list of numbers")
        out = tuple(self.number(f"{key}[{k}]", v) for k, v in enumerate(value))
        if size is not None and len(out) != size:
            raise self.fail(key, value, f"{size} numbers")
        return out


def _read_yaml(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise ConfigError(f"hand file {path}: not found")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"hand file {path}: not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"hand file {path}: must be a YAML mapping of the keys "
                          f"{sorted(TOP_KEYS)}")
    return data


def _name_id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    return int(mujoco.mj_name2id(model, kind, name))


def _is_ancestor(model: mujoco.MjModel, ancestor: int, body: int) -> bool:
    """``ancestor`` is ``body`` or one of its ancestors."""
    while True:
        if body == ancestor:
            return True
        if body == 0:
            return False
        body = int(model.body_parentid[body])


def _palm_transform(model: mujoco.MjModel, data: mujoco.MjData, palm: int
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(position, rotation) of the palm body in the model's world frame."""
    return data.xpos[palm].copy(), data.xmat[palm].reshape(3, 3).copy()


def load_hand_file(path: str | Path) -> HandDescription:
    """Read, validate and describe the hand of a hand file (see the module docstring).

    Raises:
        ConfigError: a key is missing, unknown, of the wrong type, or names something the
            model does not have (the message names the key and the reason).
    """
    path = Path(path).expanduser().resolve()
    data = _read_yaml(path)
    ck = _Checker(path)
    ck.mapping("", data, TOP_KEYS, REQUIRED_KEYS)
    model_path = (path.parent / ck.string("model", data["model"])).resolve()
    try:
        text = model_file_text(model_path)
        model = mujoco.MjModel.from_xml_string(text)
    except (ModelError, ValueError) as exc:
        raise ck.fail("model", data["model"], f"a MuJoCo model file that loads ({exc})") from exc
    mdata = mujoco.MjData(model)
    mujoco.mj_kinematics(model, mdata)

    palm_name = ck.string("palm", data.get("palm", "world"))
    palm = _name_id(model, mujoco.mjtObj.mjOBJ_BODY, palm_name)
    if palm < 0:
        raise ck.fail("palm", palm_name, "a body of the model")
    b = palm
    while b != 0:
        if model.body_jntnum[b] > 0:
            raise ck.fail("palm", palm_name, "a body fixed to the world (no joint above it)")
        b = int(model.body_parentid[b])
    palm_pos, palm_rot = _palm_transform(model, mdata, palm)

    def in_palm(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return palm_rot.T @ (np.asarray(x, dtype=float) - palm_pos)

    fingers_raw = data["fingers"]
    if not isinstance(fingers_raw, list):
        raise ck.fail("fingers", fingers_raw, "a list of fingers")
    if len(fingers_raw) < 3:
        raise ck.fail("fingers", len(fingers_raw),
                      "at least 3 fingers (a 6D object frame needs 3 fingertips)")
    fingers: list[ModelFinger] = []
    for k, fr in enumerate(fingers_raw):
        fk = f"fingers[{k}]"
        fr = ck.mapping(fk, fr, FINGER_KEYS, ("name", "joints", "tip"))
        name = ck.string(f"{fk}.name", fr["name"])
        fk = f"fingers[{name}]"
        joints = fr["joints"]
        if not isinstance(joints, list) or not all(isinstance(j, str) for j in joints):
            raise ck.fail(f"{fk}.joints", joints, "a list of joint names")
        if len(joints) < MIN_FINGER_JOINTS:
            raise ck.fail(f"{fk}.joints", joints,
                          f"at least {MIN_FINGER_JOINTS} joints (a 3D fingertip force)")
        limits: list[tuple[float, float]] = []
        anchors: list[NDArray[np.float64]] = []
        last_body = -1
        for j in joints:
            jid = _name_id(model, mujoco.mjtObj.mjOBJ_JOINT, j)
            if jid < 0:
                raise ck.fail(f"{fk}.joints", j, "a joint of the model (unknown joint)")
            if int(model.jnt_type[jid]) not in _ONE_DOF:
                raise ck.fail(f"{fk}.joints", j, "a hinge or slide joint (one DOF)")
            body = int(model.jnt_bodyid[jid])
            if last_body >= 0 and not _is_ancestor(model, last_body, body):
                raise ck.fail(f"{fk}.joints", joints,
                              f"one chain root to tip ({j!r} is not below the joint before)")
            last_body = body
            lo, hi = (model.jnt_range[jid].tolist() if model.jnt_limited[jid]
                      else (-math.inf, math.inf))
            limits.append((float(lo), float(hi)))
            anchors.append(in_palm(mdata.xanchor[jid]))
        tip = ck.mapping(f"{fk}.tip", fr["tip"], TIP_KEYS, ("radius",))
        radius = ck.number(f"{fk}.tip.radius", tip["radius"], positive=True)
        has_site, has_body = "site" in tip, "body" in tip
        if has_site == has_body:
            raise ck.fail(f"{fk}.tip", sorted(tip), "a 'site', or a 'body' with an 'offset'")
        tip_body: str | None = None
        offset = (0.0, 0.0, 0.0)
        if has_site:
            if "offset" in tip:
                raise ck.fail(f"{fk}.tip.offset", tip["offset"], "given with a 'body' only")
            site_name = ck.string(f"{fk}.tip.site", tip["site"])
            sid = _name_id(model, mujoco.mjtObj.mjOBJ_SITE, site_name)
            if sid < 0:
                raise ck.fail(f"{fk}.tip.site", site_name, "a site of the model (not found)")
            tip_bid = int(model.site_bodyid[sid])
            tip_pos = in_palm(mdata.site_xpos[sid])
        else:
            tip_body = ck.string(f"{fk}.tip.body", tip["body"])
            tip_bid = _name_id(model, mujoco.mjtObj.mjOBJ_BODY, tip_body)
            if tip_bid < 0:
                raise ck.fail(f"{fk}.tip.body", tip_body, "a body of the model (not found)")
            if "offset" not in tip:
                raise ck.fail(f"{fk}.tip.offset", None, "given with a 'body' (3 numbers)")
            offset = ck.vector(f"{fk}.tip.offset", tip["offset"], 3)  # type: ignore[assignment]
            site_name = f"{name}_tip"
            if _name_id(model, mujoco.mjtObj.mjOBJ_SITE, site_name) >= 0:
                raise ck.fail(f"{fk}.tip", site_name,
                              "a body tip whose generated site name is not taken; give it "
                              "as 'site'")
            rot = mdata.xmat[tip_bid].reshape(3, 3)
            tip_pos = in_palm(mdata.xpos[tip_bid] + rot @ np.asarray(offset))
        if not _is_ancestor(model, last_body, tip_bid):
            raise ck.fail(f"{fk}.tip", tip, "on the finger's last joint's body or below it")
        points = [*anchors, tip_pos]
        reach = float(sum(np.linalg.norm(b - a)
                          for a, b in zip(points[:-1], points[1:], strict=True)))
        try:
            fingers.append(ModelFinger(
                name=name, joints=tuple(joints), tip_site=site_name, tip_radius=radius,
                joint_limits=tuple(limits), base_pos=tuple(anchors[0].tolist()),  # type: ignore[arg-type]
                reach=reach, tip_body=tip_body, tip_offset=offset))
        except ConfigError as exc:
            raise ck.fail(fk, name, str(exc)) from exc
    names = [f.name for f in fingers]
    if len(set(names)) != len(names):
        raise ck.fail("fingers", names, "uniquely named")
    listed = [j for f in fingers for j in f.joints]
    model_joints = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
                    for j in range(model.njnt)]
    if len(set(listed)) != len(listed):
        raise ck.fail("fingers", sorted({j for j in listed if listed.count(j) > 1}),
                      "joints that belong to one finger only")
    if model_joints != listed:
        extra = [j for j in model_joints if j not in listed]
        raise ck.fail("fingers", listed,
                      f"the model's joints in the model's order {model_joints}"
                      + (f" (not in any finger: {extra})" if extra else ""))

    pairs = _frame_pairs(ck, data["frame_pairs"], names)
    effort = _effort_limits(ck, data["effort_limits"], listed)
    couplings = _couplings(ck, data.get("couplings", []), fingers)
    obj, obj_pos = _object(ck, data.get("object"))
    length_unit, unit_name = 1.0, "m"
    if "units" in data:
        units = ck.mapping("units", data["units"], UNITS_KEYS)
        if "length" in units:
            length_unit = ck.number("units.length", units["length"], positive=True)
        if "name" in units:
            unit_name = ck.string("units.name", units["name"])
    gravity = palm_rot.T @ model.opt.gravity
    name = ck.string("name", data.get("name", path.stem))
    try:
        return HandDescription(
            name=name, fingers=tuple(fingers), frame_pairs=pairs,
            timestep=float(model.opt.timestep), torque_limit=float(max(effort)),
            gravity=tuple(float(v) for v in gravity), length_unit=length_unit,  # type: ignore[arg-type]
            length_unit_name=unit_name, model_file=str(model_path), palm=palm_name,
            couplings=couplings, effort_limits=effort, default_object=obj,
            object_pos=obj_pos, source=str(path))
    except ConfigError as exc:
        raise ConfigError(f"hand file {path}: {exc}") from exc


def _finger_index(ck: _Checker, key: str, value: object, names: list[str]) -> int:
    if isinstance(value, str) and value in names:
        return names.index(value)
    if isinstance(value, int) and not isinstance(value, bool) and 0 <= value < len(names):
        return value
    raise ck.fail(key, value, f"a finger name ({names}) or index in [0, {len(names) - 1}]")


def _frame_pairs(ck: _Checker, value: object, names: list[str]
                 ) -> tuple[tuple[int, int], tuple[int, int]]:
    rule = "two pairs of two different fingers, e.g. [[f1, f3], [f2, f4]]"
    if not (isinstance(value, list) and len(value) == 2
            and all(isinstance(p, list) and len(p) == 2 for p in value)):
        raise ck.fail("frame_pairs", value, rule)
    pairs = tuple(tuple(_finger_index(ck, "frame_pairs", v, names) for v in p) for p in value)
    if any(a == b for a, b in pairs) or set(pairs[0]) == set(pairs[1]):
        raise ck.fail("frame_pairs", value, rule + " (the two pairs different)")
    return pairs  # type: ignore[return-value]


def _effort_limits(ck: _Checker, value: object, joints: list[str]) -> tuple[float, ...]:
    if isinstance(value, dict):
        unknown = [j for j in value if j not in joints]
        if unknown:
            raise ck.fail("effort_limits", unknown, "joints of the fingers (unknown joint)")
        missing = [j for j in joints if j not in value]
        if missing:
            raise ck.fail("effort_limits", missing, "given for every joint (missing)")
        return tuple(ck.number(f"effort_limits.{j}", value[j], positive=True) for j in joints)
    if isinstance(value, list):
        if len(value) != len(joints):
            raise ck.fail("effort_limits", value, f"one value per joint ({len(joints)})")
        return tuple(ck.number(f"effort_limits[{k}]", v, positive=True)
                     for k, v in enumerate(value))
    return (ck.number("effort_limits", value, positive=True),) * len(joints)


def _couplings(ck: _Checker, value: object, fingers: list[ModelFinger]
               ) -> tuple[Coupling, ...]:
    if not isinstance(value, list):
        raise ck.fail("couplings", value, "a list of {joint, follows, ratio}")
    finger_of = {j: f.name for f in fingers for j in f.joints}
    out = []
    for k, c in enumerate(value):
        key = f"couplings[{k}]"
        c = ck.mapping(key, c, COUPLING_KEYS, ("joint", "follows"))
        joint = ck.string(f"{key}.joint", c["joint"])
        follows = ck.string(f"{key}.follows", c["follows"])
        for fld, j in (("joint", joint), ("follows", follows)):
            if j not in finger_of:
                raise ck.fail(f"{key}.{fld}", j, "a joint of the fingers (unknown joint)")
        if finger_of[joint] != finger_of[follows]:
            raise ck.fail(key, f"{joint} follows {follows}",
                          f"two joints of one finger ({joint!r} is on {finger_of[joint]}, "
                          f"{follows!r} on {finger_of[follows]})")
        ratio = ck.number(f"{key}.ratio", c.get("ratio", 1.0))
        mechanical = c.get("mechanical", False)
        if not isinstance(mechanical, bool):
            raise ck.fail(f"{key}.mechanical", mechanical, "true or false")
        try:
            out.append(Coupling(joint, follows, ratio, mechanical))
        except ConfigError as exc:
            raise ck.fail(key, c, str(exc)) from exc
    return tuple(out)


def _object(ck: _Checker, value: object
            ) -> tuple[ObjectSpec | None, tuple[float, float, float] | None]:
    if value is None:
        return None, None
    o = ck.mapping("object", value, OBJECT_KEYS, ("shape", "size", "mass"))
    shape = ck.string("object.shape", o["shape"])
    if shape not in SHAPES:
        raise ck.fail("object.shape", shape, f"one of {SHAPES}")
    size = ck.vector("object.size", o["size"])
    mass = ck.number("object.mass", o["mass"], positive=True)
    friction = ck.number("object.friction", o.get("friction", 1.0), positive=True)
    try:
        obj = ObjectSpec(shape, size, mass, friction)
    except ConfigError as exc:
        raise ck.fail("object", value, str(exc)) from exc
    pos = None
    if "position" in o:
        pos = ck.vector("object.position", o["position"], 3)
    return obj, pos  # type: ignore[return-value]
