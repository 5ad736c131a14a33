"""grasp_reachability: the fingertip IK of the initial grasp on a rigidly moved object,
checked against MuJoCo's kinematics and a closed-form capsule-sphere distance."""

from __future__ import annotations

import numpy as np
import pytest

from ipc_core.control.virtual_frame import virtual_frame
from ipc_core.errors import ModelError
from ipc_core.model.dh_kinematics import finger_frames
from ipc_core.model.grasp import InitialGrasp, grasp_reachability, solve_initial_grasp
from ipc_core.model.hand_description import HandDescription, thesis_hand
from ipc_core.model.hand_model import HandModel
from ipc_core.model.objects import ObjectSpec
from ipc_core.model.rotations import axis_angle_to_mat


@pytest.fixture(scope="module")
def grasp() -> tuple[HandDescription, ObjectSpec, InitialGrasp]:
    hand, obj = thesis_hand(), ObjectSpec()
    return hand, obj, solve_initial_grasp(hand, obj)


def _combined_motion(hand: HandDescription, initial: InitialGrasp
                     ) -> tuple[np.ndarray, np.ndarray]:
    """rotz(0.6) about the IPC-IF virtual frame's origin (the contact points'), then 0.40
    along x: the combined motion's goal."""
    points = initial.tip_targets - np.asarray(hand.tip_radius)[:, None] * initial.contact_normals
    origin = virtual_frame(points, hand.frame_pairs).pos
    rot = axis_angle_to_mat(np.array([0.0, 0.0, 1.0]), 0.6)
    return rot, origin + np.array([0.40, 0.0, 0.0]) - rot @ origin


def _segment_distance(c: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    s = float(np.clip((c - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0))
    return float(np.linalg.norm(c - (a + s * (b - a))))


def test_unmoved_object_is_the_initial_grasp(grasp: tuple[HandDescription, ObjectSpec,
                                                          InitialGrasp]) -> None:
    hand, obj, initial = grasp
    rows = grasp_reachability(hand, obj, initial, np.eye(3), np.zeros(3))
    assert [r.kind for r in rows] == ["material"] * 4 + ["surface"] * 4
    for k, r in enumerate(rows):
        i = k % hand.n_fingers
        a, b = hand.finger_joints[i]
        assert r.reachable and r.residual < 1e-9 and r.penetration < 1e-9, r
        assert r.rolling == 0.0
        np.testing.assert_allclose(r.q, initial.q[a:b], atol=1e-9)
        assert r.limit_margin > 0.0


def test_results_against_mujoco_and_closed_form(grasp: tuple[HandDescription, ObjectSpec,
                                                             InitialGrasp]) -> None:
    """At the combined goal: each finger's residual is the distance of MuJoCo's fingertip
    site from the moved target, sigma_min the SVD of MuJoCo's Jacobian, the penetration the
    capsules' closed-form distances to the sphere beyond the fingertip's; the goal makes at
    least one finger's links reach into the object (else the last check could not fail)."""
    hand, obj, initial = grasp
    rot, trans = _combined_motion(hand, initial)
    centre = rot @ initial.object_pos + trans
    rows = grasp_reachability(hand, obj, initial, rot, trans, surface=False)
    model = HandModel(hand)
    q = initial.q.copy()
    for i, r in enumerate(rows):
        a, b = hand.finger_joints[i]
        q[a:b] = r.q
    model.update(q)
    deepest = 0.0
    for i, r in enumerate(rows):
        f = hand.fingers[i]
        a, b = hand.finger_joints[i]
        target = rot @ initial.tip_targets[i] + trans
        assert r.residual == pytest.approx(np.linalg.norm(model.tips[i] - target), abs=1e-9)
        sv = np.linalg.svd(model.jac[3 * i:3 * i + 3, a:b], compute_uv=False)
        assert r.sigma_min == pytest.approx(sv[-1], rel=1e-9)
        lim = np.array(f.joint_limits)
        assert r.limit_margin == pytest.approx(
            np.min(np.minimum(r.q - lim[:, 0], lim[:, 1] - r.q)), abs=1e-12)
        _, origins, tip, _ = finger_frames(f, r.q)
        ends = [origins[1], origins[2], origins[3], tip]
        gap = min(_segment_distance(centre, ends[k], ends[k + 1]) - f.link_radii[k]
                  for k in range(3)) - obj.size[0]
        tip_gap = np.linalg.norm(tip - centre) - obj.size[0] - f.tip_radius
        expected = max(0.0, tip_gap - gap)
        assert r.penetration == pytest.approx(expected, abs=1e-9), (f.name, r)
        assert r.reachable == (r.residual <= 1e-6 * f.reach and expected <= 1e-6 * f.reach)
        deepest = max(deepest, expected)
    assert deepest > 1e-3


def test_surface_contact_rolls_onto_the_offset_sphere(
        grasp: tuple[HandDescription, ObjectSpec, InitialGrasp]) -> None:
    """Where the material contact is not a fingertip contact, the surface one is: the site
    on the sphere of the initial target's distance about the moved centre, nothing inside
    the object, its normal rolled by the reported angle from the moved material normal."""
    hand, obj, initial = grasp
    rot, trans = _combined_motion(hand, initial)
    centre = rot @ initial.object_pos + trans
    rows = grasp_reachability(hand, obj, initial, rot, trans)
    material, surface = rows[:hand.n_fingers], rows[hand.n_fingers:]
    rolled = [i for i, m in enumerate(material) if not m.reachable]
    assert rolled
    model = HandModel(hand)
    for i in rolled:
        s = surface[i]
        # on the first ring where a fingertip contact exists, its links may graze the
        # object within the tolerance reachable allows
        assert s.reachable and s.residual < 1e-9, s
        assert s.penetration <= 1e-6 * hand.fingers[i].reach, s
        q = initial.q.copy()
        a, b = hand.finger_joints[i]
        q[a:b] = s.q
        model.update(q)
        offset = model.tips[i] - centre
        radius = np.linalg.norm(initial.tip_targets[i] - initial.object_pos)
        assert np.linalg.norm(offset) == pytest.approx(radius, abs=1e-9)
        normal = rot @ initial.contact_normals[i]
        angle = np.arccos(np.clip(offset @ normal / np.linalg.norm(offset), -1.0, 1.0))
        assert s.rolling == pytest.approx(angle, abs=1e-8)
        assert s.rolling > 0.0


def test_object_out_of_reach_is_unreachable(grasp: tuple[HandDescription, ObjectSpec,
                                                         InitialGrasp]) -> None:
    """The object 3 lengths above its grasp: no fingertip gets there; every residual is at
    least the target's distance from the finger's base minus the finger's reach."""
    hand, obj, initial = grasp
    trans = np.array([0.0, 0.0, 3.0])
    rows = grasp_reachability(hand, obj, initial, np.eye(3), trans,
                              rolling_step=np.pi / 2)
    centre = initial.object_pos + trans
    for k, r in enumerate(rows):
        f = hand.fingers[k % hand.n_fingers]
        base = np.asarray(f.base_pos)
        if r.kind == "material":
            bound = np.linalg.norm(initial.tip_targets[k] + trans - base) - f.reach
        else:  # nearest point of the target sphere
            radius = np.linalg.norm(initial.tip_targets[k % 4] - initial.object_pos)
            bound = np.linalg.norm(centre - base) - radius - f.reach
        assert bound > 0.5
        assert not r.reachable and r.residual >= bound - 1e-9, (f.name, r.kind, r.residual)


def test_rejects_other_shapes_and_bad_motions(
        grasp: tuple[HandDescription, ObjectSpec, InitialGrasp]) -> None:
    hand, obj, initial = grasp
    with pytest.raises(ModelError, match="box"):
        grasp_reachability(hand, ObjectSpec("box", (0.2, 0.2, 0.2)), initial, np.eye(3),
                           np.zeros(3))
    with pytest.raises(ModelError, match="rot"):
        grasp_reachability(hand, obj, initial, 2.0 * np.eye(3), np.zeros(3))
    with pytest.raises(Exception, match="rolling_step"):
        grasp_reachability(hand, obj, initial, np.eye(3), np.zeros(3), rolling_step=0.0)
