"""The URDF written from a MuJoCo model is the same kinematic tree: its forward kinematics
(evaluated here from the URDF text alone) puts every link where MuJoCo puts the body."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from ipc_core.errors import ModelError
from ipc_core.model.hand_description import dlr_hand2, thesis_hand
from ipc_core.model.mjcf import build_mjcf
from ipc_core.model.urdf import quat_to_rpy, urdf_from_model


def _rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch),
                              math.sin(pitch), math.cos(yaw), math.sin(yaw))
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def urdf_forward_kinematics(text: str, q: dict[str, float]
                            ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """World pose (pos, R) of every link from the URDF's joint origins and axes."""
    robot = ET.fromstring(text)
    joints = {j.find("child").get("link"): j for j in robot.iter("joint")}
    poses: dict[str, tuple[np.ndarray, np.ndarray]] = {"world": (np.zeros(3), np.eye(3))}

    def pose(link: str) -> tuple[np.ndarray, np.ndarray]:
        if link not in poses:
            j = joints[link]
            p_pos, p_rot = pose(j.find("parent").get("link"))
            origin = j.find("origin")
            xyz = np.array([float(v) for v in origin.get("xyz").split()])
            rot = _rpy_matrix(*(float(v) for v in origin.get("rpy").split()))
            pos, rot = p_pos + p_rot @ xyz, p_rot @ rot
            if j.get("type") in ("revolute", "continuous"):
                axis = np.array([float(v) for v in j.find("axis").get("xyz").split()])
                rot = rot @ _axis_angle(axis, q[j.get("name")])
            elif j.get("type") == "prismatic":
                axis = np.array([float(v) for v in j.find("axis").get("xyz").split()])
                pos = pos + rot @ axis * q[j.get("name")]
            poses[link] = (pos, rot)
        return poses[link]

    for link in robot.iter("link"):
        pose(link.get("name"))
    return poses


# A hand of another shape: three fingers, one with a joint anchored off its body origin,
# one body with two joints (a universal joint), a slide joint, a box and a cylinder geom.
ODD_HAND = """
<mujoco model="odd">
  <worldbody>
    <geom name="palm" type="box" size="0.04 0.04 0.01"/>
    <body name="a1" pos="0.03 0 0.01" quat="0.92388 0 0 0.38268">
      <joint name="a_yaw" type="hinge" axis="0 0 1" pos="0 0 0.005" range="-1 1"/>
      <joint name="a_pitch" type="hinge" axis="0 1 0" pos="0.002 0 0.005" range="-0.5 1.5"/>
      <geom type="capsule" fromto="0 0 0 0.05 0 0" size="0.008"/>
      <body name="a2" pos="0.05 0 0">
        <joint name="a_slide" type="slide" axis="1 0 0" range="0 0.01"/>
        <geom type="cylinder" fromto="0 0 0 0.03 0 0" size="0.007"/>
        <site name="a_tip" pos="0.03 0 0"/>
      </body>
    </body>
    <body name="b1" pos="-0.03 0.02 0.01" euler="0.3 0.2 2.5">
      <joint name="b1" type="hinge" axis="0 0 1" pos="0.01 0 0"/>
      <geom type="sphere" size="0.01" pos="0.02 0 0"/>
      <body name="b_fixed" pos="0.03 0 0">
        <geom type="box" size="0.01 0.005 0.005"/>
      </body>
    </body>
    <body name="object" pos="0 0 0.08">
      <freejoint/>
      <geom type="sphere" size="0.02"/>
    </body>
  </worldbody>
</mujoco>
"""


def _check_model(model: mujoco.MjModel, rng: np.random.Generator) -> None:
    text = urdf_from_model(model, "test")
    robot = ET.fromstring(text)
    movable = [j.get("name") for j in robot.iter("joint") if j.get("type") != "fixed"]
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(model.njnt)
             if model.jnt_bodyid[j] != mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY,
                                                         "object")]
    assert movable == names
    data = mujoco.MjData(model)
    for _ in range(20):
        q: dict[str, float] = {}
        for j in range(model.njnt):
            if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                continue
            lo, hi = model.jnt_range[j] if model.jnt_limited[j] else (-3.0, 3.0)
            value = rng.uniform(lo, hi)
            data.qpos[model.jnt_qposadr[j]] = value
            q[mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)] = value
        mujoco.mj_kinematics(model, data)
        poses = urdf_forward_kinematics(text, q)
        for b in range(1, model.nbody):
            bname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)
            if bname == "object":
                assert bname not in poses
                continue
            pos, rot = poses[bname]
            assert np.abs(pos - data.xpos[b]).max() < 1e-9, bname
            assert np.abs(rot - data.xmat[b].reshape(3, 3)).max() < 1e-9, bname


@pytest.mark.parametrize("make_hand", [thesis_hand, dlr_hand2], ids=["thesis", "dlr_hand2"])
def test_urdf_of_the_shipped_hands_has_mujocos_kinematics(make_hand) -> None:  # noqa: ANN001
    hand = make_hand()
    model = mujoco.MjModel.from_xml_string(build_mjcf(hand))
    _check_model(model, np.random.default_rng(3))
    robot = ET.fromstring(urdf_from_model(model, hand.name))
    movable = [j.get("name") for j in robot.iter("joint") if j.get("type") != "fixed"]
    assert movable == list(hand.joint_names)
    limits = [float(j.find("limit").get("effort")) for j in robot.iter("joint")
              if j.get("type") == "revolute"]
    assert limits == [hand.torque_limit] * hand.n_joints


def test_urdf_of_a_hand_of_another_shape() -> None:
    _check_model(mujoco.MjModel.from_xml_string(ODD_HAND), np.random.default_rng(5))


def test_capsules_become_a_cylinder_and_two_spheres() -> None:
    model = mujoco.MjModel.from_xml_string(build_mjcf(thesis_hand()))
    robot = ET.fromstring(urdf_from_model(model, "thesis"))
    link = next(lk for lk in robot.iter("link") if lk.get("name") == "finger1_link1")
    shapes = [v.find("geometry")[0].tag for v in link.iter("visual")]
    assert shapes == ["cylinder", "sphere", "sphere"]
    cyl = link.find("visual/geometry/cylinder")
    assert float(cyl.get("length")) == pytest.approx(1.0)  # Table 4.3's l1
    assert float(cyl.get("radius")) == pytest.approx(0.04)


def test_ball_joints_are_refused_by_name() -> None:
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body name="b"><joint name="shoulder" type="ball"/>'
        '<geom size="0.1"/></body></worldbody></mujoco>')
    with pytest.raises(ModelError, match="shoulder"):
        urdf_from_model(model, "x")


def test_rpy_round_trip() -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, quat)
        assert np.abs(_rpy_matrix(*quat_to_rpy(quat)) - mat.reshape(3, 3)).max() < 1e-12
