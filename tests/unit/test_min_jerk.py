"""Minimum-jerk pose steps (the thesis's object-level path planning) in the scenarios."""

from __future__ import annotations

import numpy as np
import pytest

from ipc_core.errors import ConfigError
from ipc_core.loop.scenario import (
    PoseStep,
    Scenario,
    blend_offset,
    builtin_scenarios,
    min_jerk,
    node_parameters,
)
from ipc_core.model.rotations import axis_angle_to_mat


def _rot(rv: np.ndarray) -> np.ndarray:
    a = float(np.linalg.norm(rv))
    return np.eye(3) if a == 0.0 else axis_angle_to_mat(rv / a, a)


def test_min_jerk_blend_ends_at_rest() -> None:
    h = 1e-4
    assert min_jerk(0.0) == 0.0 and min_jerk(1.0) == 1.0
    assert min_jerk(-1.0) == 0.0 and min_jerk(2.0) == 1.0
    assert min_jerk(0.5) == pytest.approx(0.5, abs=1e-15)
    for end in (h, 1.0 - h):  # velocity and acceleration vanish at both ends (central FD)
        vel = (min_jerk(end + h) - min_jerk(end - h)) / (2 * h)
        acc = (min_jerk(end + h) - 2 * min_jerk(end) + min_jerk(end - h)) / h ** 2
        assert abs(vel) < 1e-6 and abs(acc) < 1e-1, (end, vel, acc)
    # the closed form: s'(tau) = 30 tau^2 (1 - tau)^2, checked by central differences
    # (truncation error h^2 max abs(s''') / 6 = 1e-7)
    for tau in np.linspace(0.05, 0.95, 10):
        fd = (min_jerk(tau + h) - min_jerk(tau - h)) / (2 * h)
        assert fd == pytest.approx(30 * tau ** 2 * (1 - tau) ** 2, abs=1e-6)


def _angle(rot: np.ndarray) -> float:
    """The rotation angle of ``rot`` from both its trace and its skew part (atan2): well
    conditioned at every angle, where arccos of the trace turns a rounding of 1e-16 near
    the identity into 2e-8 rad."""
    skew = np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
    return float(np.arctan2(0.5 * np.linalg.norm(skew), 0.5 * (np.trace(rot) - 1.0)))


def test_blend_is_the_geodesic() -> None:
    r0, r1 = np.array([0.0, 0.0, 0.6]), np.array([0.3, -0.2, 0.1])
    t0, t1 = np.array([0.1, 0.0, 0.0]), np.array([0.0, 0.4, 0.0])
    for s in (0.0, 0.3, 1.0):
        tr, rv = blend_offset((t0, r0), (t1, r1), s)
        np.testing.assert_allclose(tr, t0 + s * (t1 - t0), atol=1e-15)
        # equal angles along the way: the relative rotation from the start is s times the
        # whole one, about a fixed axis
        whole = _rot(r1) @ _rot(r0).T
        part = _rot(rv) @ _rot(r0).T
        angle, angle_s = _angle(whole), _angle(part)
        assert angle_s == pytest.approx(s * angle, abs=1e-12)
    np.testing.assert_allclose(blend_offset((t0, r0), (t1, r1), 1.0)[1], r1, atol=1e-12)


def test_pose_offset_follows_the_profile() -> None:
    sc = Scenario("smooth", 3.0, (
        PoseStep(0.2, rotation=(0.0, 0.0, 0.6), profile="min_jerk", duration=1.0),
        PoseStep(1.5, translation=(0.4, 0.0, 0.0), rotation=(0.0, 0.0, 0.6),
                 profile="min_jerk", duration=1.0)))
    assert sc.smooth_pose
    np.testing.assert_array_equal(sc.pose_offset(0.1)[1], np.zeros(3))
    np.testing.assert_allclose(sc.pose_offset(0.7)[1], [0.0, 0.0, 0.3], atol=1e-12)
    np.testing.assert_allclose(sc.pose_offset(1.2)[1], [0.0, 0.0, 0.6], atol=1e-12)
    tr, rv = sc.pose_offset(2.0)
    np.testing.assert_allclose(tr, [0.2, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(rv, [0.0, 0.0, 0.6], atol=1e-12)
    np.testing.assert_array_equal(sc.pose_offset(2.5)[0], [0.4, 0.0, 0.0])
    # continuous: no jump anywhere
    ts = np.arange(0.0, 3.0, 1e-3)
    tr = np.array([sc.pose_offset(t)[0] for t in ts])
    rv = np.array([sc.pose_offset(t)[1] for t in ts])
    assert np.abs(np.diff(tr, axis=0)).max() < 1e-3 and np.abs(np.diff(rv, axis=0)).max() < 2e-3


def test_steps_are_unchanged() -> None:
    """The thesis's experiments keep their steps (the reproduction's results do not move)."""
    for sc in builtin_scenarios().values():
        assert not sc.smooth_pose
        before = (np.zeros(3), np.zeros(3))
        for s in sc.pose_steps:
            assert s.profile == "step"
            got = sc.pose_offset(s.time - 1e-9)
            np.testing.assert_array_equal(got[0], before[0])
            np.testing.assert_array_equal(got[1], before[1])
            before = sc.pose_offset(s.time)
            np.testing.assert_array_equal(before[0], s.translation)
            np.testing.assert_array_equal(before[1], s.rotation)


def test_validation() -> None:
    with pytest.raises(ConfigError, match="profile"):
        PoseStep(0.1, profile="cubic")
    with pytest.raises(ConfigError, match="duration"):
        PoseStep(0.1, profile="min_jerk")
    with pytest.raises(ConfigError, match="pose_steps.profile"):
        node_parameters(Scenario("s", 1.0, (PoseStep(0.1, profile="min_jerk", duration=0.5),)))


def test_the_loop_plays_the_profile_every_tick() -> None:
    from ipc_core.loop.runner import InProcessRunner

    step = PoseStep(0.05, translation=(0.02, 0.0, 0.0), profile="min_jerk", duration=0.1)
    rec = InProcessRunner(config_overrides={"mode": "ipc_if"}).run(
        Scenario("smooth", 0.2, (step,)))
    t = rec["t"]
    want = np.array([0.02 * min_jerk((tk - 0.05) / 0.1) if tk >= 0.05 else 0.0 for tk in t])
    got = rec["desired_pos"][:, 0] - rec["desired_pos"][0, 0]
    np.testing.assert_allclose(got, want, atol=1e-12)
