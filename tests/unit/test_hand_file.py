"""Hand files (ipc_core.model.hand_file): the shipped hands are hand files, any hand file
loads into the same description, and every kind of mistake is refused naming the key and
the reason."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest
import yaml

from ipc_core.errors import ConfigError, ModelError
from ipc_core.model.dh_hand_files import dh_hand_files
from ipc_core.model.grasp import solve_initial_grasp
from ipc_core.model.hand_description import (
    DH_GENERATORS,
    HANDS_DIR,
    HandDescription,
    dlr_hand2,
    hand_by_name,
    hand_names,
    shipped_hand_file,
    thesis_hand,
)
from ipc_core.model.hand_file import load_hand_file
from ipc_core.model.hand_model import HandModel
from ipc_core.model.mjcf import build_mjcf
from ipc_core.model.objects import ObjectSpec
from ipc_core.sim.simulation import HandSimulation

TRIPOD = shipped_hand_file("tripod")
MIXED = Path(__file__).parent / "data" / "mixed_hand" / "mixed.yaml"


# -- the shipped hands ----------------------------------------------------------------------
def test_shipped_hands() -> None:
    assert {"thesis", "thesis3", "dlr_hand2", "tripod"} <= set(hand_names())
    for name in hand_names():
        hand = hand_by_name(name)
        assert hand.source == str(shipped_hand_file(name).resolve())
        assert Path(hand.model_file).is_file()  # type: ignore[arg-type]


@pytest.mark.parametrize("name", sorted(DH_GENERATORS))
def test_dh_hand_files_are_the_generators_output(name: str) -> None:
    """The committed files of the DH hands are what the generator writes from their DH
    descriptions (python -m ipc_core.model.dh_hand_files), to the byte."""
    for file, text in dh_hand_files(name).items():
        assert (HANDS_DIR / name / file).read_text() == text, f"{name}/{file} is stale"


@pytest.mark.parametrize("name", sorted(DH_GENERATORS))
def test_dh_hand_file_is_the_dh_description(name: str) -> None:
    """Loading the file gives the DH description (its fingers, limits, couplings, options)
    and the same models, to the character."""
    loaded, generated = hand_by_name(name), DH_GENERATORS[name]()
    for f in dataclasses.fields(HandDescription):
        if f.name not in ("model_file", "source", "default_object", "extra"):
            assert getattr(loaded, f.name) == getattr(generated, f.name), f.name
    obj = loaded.default_object
    assert obj is not None
    grasp = solve_initial_grasp(generated, obj)
    args = (obj, grasp.object_pos, grasp.object_quat, grasp.q)
    assert build_mjcf(loaded, *args) == build_mjcf(generated, *args)
    assert build_mjcf(loaded) == build_mjcf(generated)
    np.testing.assert_array_equal(solve_initial_grasp(loaded, obj).q, grasp.q)


def test_dlr_hand2_keeps_its_description() -> None:
    hand = hand_by_name("dlr_hand2")
    assert hand.torque_limit == dlr_hand2().torque_limit == pytest.approx(30.0 * 0.155)
    assert [c.ratio for c in hand.couplings] == [1.0] * 4
    assert hand.default_object == ObjectSpec("sphere", (0.02025,), 0.06)


def test_hand_by_name_takes_a_path_and_refuses_unknown_names() -> None:
    assert hand_by_name(str(TRIPOD)).joint_names == hand_by_name("tripod").joint_names
    with pytest.raises(ConfigError, match="hand.name = 'nope'.*one of"):
        hand_by_name("nope")
    with pytest.raises(ConfigError, match="not found"):
        hand_by_name("/no/such/hand.yaml")


# -- what a hand file describes ------------------------------------------------------------
def test_tripod_layout() -> None:
    hand = hand_by_name("tripod")
    assert hand.n_fingers == 3 and hand.n_joints == 9
    assert hand.finger_joints == ((0, 3), (3, 6), (6, 9))
    assert hand.palm == "palm" and hand.timestep == 0.00065625
    assert hand.effort_limit_array.tolist() == [300.0, 500.0, 400.0] * 3
    assert hand.torque_limit == 500.0 and not hand.is_dh


def test_palm_frame_and_body_tip() -> None:
    """The palm body's frame is the models' world frame, and a tip given as body + offset
    is where the model puts that point: checked on the raw model file, in its own frame."""
    hand = hand_by_name("tripod")
    raw = mujoco.MjModel.from_xml_path(str(hand.model_file))
    raw_data = mujoco.MjData(raw)
    mujoco.mj_kinematics(raw, raw_data)
    palm_pos = raw_data.body("palm").xpos.copy()
    assert palm_pos[2] == 0.5
    model = HandModel(hand)
    model.update(np.zeros(hand.n_joints))
    np.testing.assert_allclose(model.tips[0], raw_data.site("f1_tip").xpos - palm_pos,
                               atol=1e-12)
    distal = raw_data.body("f2_distal")
    want = distal.xpos + distal.xmat.reshape(3, 3) @ np.array([0.0, 0.0, 0.8]) - palm_pos
    np.testing.assert_allclose(model.tips[1], want, atol=1e-12)
    # the three fingers are 120 degrees apart: the generated tip of f2 is f1's turned
    turn = np.array([[-0.5, -math.sqrt(3) / 2, 0.0], [math.sqrt(3) / 2, -0.5, 0.0],
                     [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(model.tips[1], turn @ model.tips[0], atol=1e-6)


def test_rotated_palm_turns_gravity_and_kinematics(tmp_path: Path) -> None:
    """A palm mounted sideways: the controller's world frame is the palm's, gravity turns
    into it, and the fingertips are the raw model's expressed in the palm frame."""
    text = Path(TRIPOD.parent / "tripod.xml").read_text().replace(
        '<body name="palm" pos="0 0 0.5">', '<body name="palm" pos="0.1 0.2 0.5" '
        'quat="0.7071067811865476 0.7071067811865476 0 0">')
    (tmp_path / "tripod.xml").write_text(text)
    (tmp_path / "hand.yaml").write_text(TRIPOD.read_text())
    hand = load_hand_file(tmp_path / "hand.yaml")
    np.testing.assert_allclose(hand.gravity, [0.0, -9.81, 0.0], atol=1e-12)
    raw = mujoco.MjModel.from_xml_string(text)
    raw_data = mujoco.MjData(raw)
    mujoco.mj_kinematics(raw, raw_data)
    palm = raw_data.body("palm")
    rot = palm.xmat.reshape(3, 3)
    model = HandModel(hand)
    model.update(np.zeros(hand.n_joints))
    np.testing.assert_allclose(model.tips[2], rot.T @ (raw_data.site("f3_tip").xpos
                                                      - palm.xpos), atol=1e-12)
    # gravity torques: the same hand, the same physics, only the frame changed
    upright = HandModel(hand_by_name("tripod"))
    q = np.linspace(-0.3, 0.4, hand.n_joints)
    upright.update(q)
    model.update(q)
    assert np.abs(model.gravity - upright.gravity).max() > 1.0  # gravity acts sideways now
    mujoco.mj_resetData(raw, raw_data)
    raw_data.qpos[:] = q
    mujoco.mj_forward(raw, raw_data)
    np.testing.assert_allclose(model.gravity, raw_data.qfrc_bias, atol=1e-9)


def test_mixed_joint_counts_and_couplings() -> None:
    hand = load_hand_file(MIXED)
    assert hand.finger_joints == ((0, 3), (3, 7), (7, 12), (12, 16))
    joint, follows, ratio = hand.coupling_indices
    assert joint.tolist() == [6, 15] and follows.tolist() == [5, 14]
    assert ratio.tolist() == [0.8, 1.0]
    assert hand.effort_limit_array[8] == 50.0  # f3_pitch


def test_grasp_ik_touches_the_object_within_limits_and_couplings() -> None:
    """Every fingertip ends where the contact needs it (checked on the simulation model),
    the joints are within their limits, the couplings hold exactly."""
    hand = load_hand_file(MIXED)
    obj = ObjectSpec()
    sim = HandSimulation(hand, obj)
    init = sim.initial
    lim = hand.joint_limits
    assert np.all(init.q >= lim[:, 0]) and np.all(init.q <= lim[:, 1])
    joint, follows, ratio = hand.coupling_indices
    np.testing.assert_allclose(init.q[joint], ratio * init.q[follows], rtol=0, atol=1e-15)
    tips = np.array([sim.data.site(s).xpos for s in hand.tip_sites])
    np.testing.assert_allclose(tips, init.tip_targets, atol=1e-9)
    gap = np.linalg.norm(tips - init.object_pos, axis=1) - obj.size[0]
    np.testing.assert_allclose(gap, 0.95 * np.array(hand.tip_radius), atol=1e-9)
    assert sorted(set(sim.contacts().finger.tolist())) == [0, 1, 2, 3]


def test_no_grasp_is_a_clear_error() -> None:
    hand = hand_by_name("tripod")
    with pytest.raises(ModelError, match="no grasp found.*sphere"):
        solve_initial_grasp(hand, ObjectSpec("sphere", (3.0,), 1.0))


# -- mistakes -------------------------------------------------------------------------------
def _tripod() -> dict[str, Any]:
    data = yaml.safe_load(TRIPOD.read_text())
    data["model"] = str(TRIPOD.parent / "tripod.xml")
    return data


def _write(tmp_path: Path, data: dict[str, Any]) -> Path:
    path = tmp_path / "hand.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _set(data: dict[str, Any], key: str, value: Any) -> dict[str, Any]:
    """data with a dotted key (list indices as numbers) set; value None deletes."""
    *head, last = key.split(".")
    node: Any = data
    for part in head:
        node = node[int(part)] if isinstance(node, list) else node[part]
    index: Any = int(last) if isinstance(node, list) else last
    if value is None:
        del node[index]
    else:
        node[index] = value
    return data


MISTAKES = [
    ("joint unknown", "fingers.0.joints", ["f1_yaw", "f1_pitch", "f1_nope"],
     r"fingers\[f1\]\.joints = 'f1_nope': must be a joint of the model \(unknown joint\)"),
    ("site not found", "fingers.0.tip.site", "f1_nope",
     r"fingers\[f1\]\.tip\.site = 'f1_nope': must be a site of the model"),
    ("body not found", "fingers.1.tip.body", "f2_nope",
     r"fingers\[f2\]\.tip\.body = 'f2_nope': must be a body of the model"),
    ("body tip without offset", "fingers.1.tip.offset", None,
     r"fingers\[f2\]\.tip\.offset = None: must be given with a 'body'"),
    ("site and body", "fingers.0.tip.body", "f1_distal",
     r"fingers\[f1\]\.tip = .*: must be a 'site', or a 'body' with an 'offset'"),
    ("finger without a tip", "fingers.2.tip", None,
     r"fingers\[2\]\.tip = None: must be given"),
    ("tip without radius", "fingers.2.tip.radius", None,
     r"fingers\[f3\]\.tip\.radius = None: must be given"),
    ("negative radius", "fingers.2.tip.radius", -0.01,
     r"fingers\[f3\]\.tip\.radius = -0\.01: must be a finite number > 0"),
    ("radius not a number", "fingers.2.tip.radius", "big",
     r"fingers\[f3\]\.tip\.radius = 'big': must be a number"),
    ("fewer than 3 joints", "fingers.0.joints", ["f1_yaw", "f1_pitch"],
     r"fingers\[f1\]\.joints = .*: must be at least 3 joints"),
    ("joints not a list", "fingers.0.joints", "f1_yaw",
     r"fingers\[f1\]\.joints = 'f1_yaw': must be a list of joint names"),
    ("joints off the chain", "fingers.0.joints", ["f1_yaw", "f1_distal", "f1_pitch"],
     r"fingers\[f1\]\.joints = .*: must be one chain root to tip"),
    ("a joint in two fingers", "fingers.1", {"name": "f2", "joints": ["f1_yaw", "f1_pitch",
                                                                      "f1_distal"],
                                             "tip": {"site": "f1_tip", "radius": 0.04}},
     r"fingers = \['f1_distal', 'f1_pitch', 'f1_yaw'\]: must be joints that belong to one "
     r"finger only"),
    ("tip on another finger", "fingers.0.tip.site", "f3_tip",
     r"fingers\[f1\]\.tip = .*: must be on the finger's last joint's body or below it"),
    ("fewer than three fingers", "fingers.2", None,
     r"fingers = 2: must be at least 3 fingers"),
    ("unknown key", "grip", 1.0, r"= \['grip'\]: must be known keys only"),
    ("unknown finger key", "fingers.0.colour", "red",
     r"fingers\[0\] = \['colour'\]: must be known keys only"),
    ("missing key", "frame_pairs", None, r"frame_pairs = None: must be given"),
    ("frame pair of one finger", "frame_pairs", [["f1", "f1"], ["f1", "f3"]],
     r"frame_pairs = .*: must be two pairs of two different fingers"),
    ("frame pairs the same", "frame_pairs", [["f1", "f2"], ["f2", "f1"]],
     r"frame_pairs = .*: must be two pairs of two different fingers"),
    ("frame pair of an unknown finger", "frame_pairs", [["f1", "f9"], ["f1", "f3"]],
     r"frame_pairs = 'f9': must be a finger name"),
    ("frame pairs not pairs", "frame_pairs", [["f1", "f2", "f3"]],
     r"frame_pairs = .*: must be two pairs"),
    ("effort limit negative", "effort_limits", -1.0,
     r"effort_limits = -1\.0: must be a finite number > 0"),
    ("effort limits too short", "effort_limits", [1.0, 2.0],
     r"effort_limits = \[1\.0, 2\.0\]: must be one value per joint \(9\)"),
    ("effort limit of an unknown joint", "effort_limits.f9_yaw", 1.0,
     r"effort_limits = \['f9_yaw'\]: must be joints of the fingers"),
    ("effort limit missing", "effort_limits.f3_distal", None,
     r"effort_limits = \['f3_distal'\]: must be given for every joint"),
    ("coupling across fingers", "couplings", [{"joint": "f1_distal", "follows": "f2_pitch"}],
     r"couplings\[0\] = 'f1_distal follows f2_pitch': must be two joints of one finger"),
    ("coupling of an unknown joint", "couplings", [{"joint": "f1_x", "follows": "f1_pitch"}],
     r"couplings\[0\]\.joint = 'f1_x': must be a joint of the fingers"),
    ("coupling on itself", "couplings", [{"joint": "f1_pitch", "follows": "f1_pitch"}],
     r"Coupling\.follows = 'f1_pitch': must be a joint other than"),
    ("coupling chain", "couplings", [{"joint": "f1_distal", "follows": "f1_pitch"},
                                     {"joint": "f1_pitch", "follows": "f1_yaw"}],
     r"couplings\.follows = 'f1_pitch': must be a joint that does not itself follow"),
    ("coupling ratio not a number", "couplings",
     [{"joint": "f1_distal", "follows": "f1_pitch", "ratio": "one"}],
     r"couplings\[0\]\.ratio = 'one': must be a number"),
    ("object shape", "object.shape", "cone", r"object\.shape = 'cone': must be one of"),
    ("object size", "object.size", [0.1, 0.2], r"object = .*size.*must be 1 values"),
    ("object without mass", "object.mass", None, r"object\.mass = None: must be given"),
    ("palm not found", "palm", "hand", r"palm = 'hand': must be a body of the model"),
    ("palm on a joint", "palm", "f1_proximal",
     r"palm = 'f1_proximal': must be a body fixed to the world"),
    ("model not found", "model", "nope.xml", r"model = 'nope.xml': must be a MuJoCo model"),
    ("units not positive", "units.length", 0.0,
     r"units\.length = 0\.0: must be a finite number > 0"),
]


@pytest.mark.parametrize(("what", "key", "value", "message"), MISTAKES,
                         ids=[m[0] for m in MISTAKES])
def test_mistakes_name_the_key_and_the_reason(tmp_path: Path, what: str, key: str,
                                              value: Any, message: str) -> None:
    path = _write(tmp_path, _set(_tripod(), key, value))
    with pytest.raises(ConfigError, match=message):
        load_hand_file(path)


def test_model_joints_not_in_a_finger(tmp_path: Path) -> None:
    """The model's joints must be the fingers' joints, in the model's order."""
    data = _tripod()
    data["fingers"] = [data["fingers"][k] for k in (0, 2, 1)]
    with pytest.raises(ConfigError, match=r"fingers = .*: must be the model's joints in "
                                          r"the model's order"):
        load_hand_file(_write(tmp_path, data))
    text = (TRIPOD.parent / "tripod.xml").read_text().replace(
        '<joint name="f3_distal"', '<joint name="f3_extra" axis="1 0 0"/><joint '
        'name="f3_distal"')
    (tmp_path / "extra.xml").write_text(text)
    data = _tripod()
    data["model"] = "extra.xml"
    with pytest.raises(ConfigError, match=r"not in any finger: \['f3_extra'\]"):
        load_hand_file(_write(tmp_path, data))


def test_not_yaml_or_not_a_mapping(tmp_path: Path) -> None:
    path = tmp_path / "hand.yaml"
    path.write_text("fingers: [unclosed")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_hand_file(path)
    path.write_text("- a list\n")
    with pytest.raises(ConfigError, match="must be a YAML mapping"):
        load_hand_file(path)


def test_model_relative_to_the_hand_file(tmp_path: Path) -> None:
    """``model`` is found next to the hand file, wherever the caller runs from."""
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "tripod.xml").write_text((TRIPOD.parent / "tripod.xml").read_text())
    data = _tripod()
    data["model"] = "tripod.xml"
    path = tmp_path / "sub" / "hand.yaml"
    path.write_text(yaml.safe_dump(data))
    assert load_hand_file(path).model_file == str((tmp_path / "sub" / "tripod.xml").resolve())


def test_thesis_hand_built_in_code_still_validates() -> None:
    with pytest.raises(ConfigError, match="couplings"):
        dataclasses.replace(thesis_hand(), couplings=(
            dataclasses.replace(thesis_hand().couplings[0], follows="finger2_joint4"),))
    with pytest.raises(ConfigError, match="effort_limits"):
        dataclasses.replace(thesis_hand(), effort_limits=(1.0, 2.0))


@pytest.mark.parametrize("meshdir", [True, False])
def test_mesh_files_relative_to_the_model(tmp_path: Path, meshdir: bool) -> None:
    """A model's mesh files are found relative to the model file (through its meshdir, or
    without one), although the assembled model is compiled from a string."""
    models = tmp_path / "models"
    (models / "meshes").mkdir(parents=True)
    (models / "meshes" / "nail.obj").write_text(
        "v 0 0 0\nv 0.02 0 0\nv 0 0.02 0\nv 0 0 0.02\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    compiler = ('<compiler angle="radian" autolimits="true" meshdir="meshes"/>' if meshdir
                else '<compiler angle="radian" autolimits="true"/>')
    mesh = "nail.obj" if meshdir else "meshes/nail.obj"
    text = (TRIPOD.parent / "tripod.xml").read_text().replace(
        '<compiler angle="radian" autolimits="true"/>',
        compiler + f'\n  <asset><mesh name="nail" file="{mesh}"/></asset>').replace(
        '<site name="f1_tip"', '<geom name="f1_nail" type="mesh" mesh="nail" pos="0 0 0.6"/>'
        '\n            <site name="f1_tip"')
    (models / "hand.xml").write_text(text)
    data = _tripod()
    data["model"] = "models/hand.xml"
    hand = load_hand_file(_write(tmp_path, data))
    sim = HandSimulation(hand, hand.default_object)  # type: ignore[arg-type]
    assert sim.model.nmesh == 1 and sim.model.mesh_vertnum[0] == 4


def test_time_step_and_gravity_of_the_description_apply(tmp_path: Path) -> None:
    """The simulation steps at the description's time step (a node's ``timestep``
    parameter replaces it) with its gravity, for a hand from a file too."""
    hand = dataclasses.replace(hand_by_name("tripod"), timestep=0.0005, gravity=(0, 0, -1.0))
    sim = HandSimulation(hand, ObjectSpec())
    assert sim.model.opt.timestep == 0.0005
    assert sim.model.opt.gravity.tolist() == [0.0, 0.0, -1.0]
    assert HandModel(hand).model.opt.gravity.tolist() == [0.0, 0.0, -1.0]
