"""The thesis's set-ups (report.thesis_setups): the wrench at a frame, and a recording
expressed in that frame, checked against direct computation."""

from __future__ import annotations

import numpy as np
import pytest

from ipc_core.errors import ConfigError
from ipc_core.loop.scenario import builtin_scenarios
from ipc_core.model.rotations import axis_angle_to_mat, mat_to_quat, quat_to_mat
from ipc_core.report.analysis import rotvecs_relative
from ipc_core.report.thesis_setups import FrameWrenchProfile, in_frame, staircase_at_frame

ROT = axis_angle_to_mat(np.array([0.0, 0.0, 1.0]), np.radians(225.0))
POS, COM = np.array([0.11, 0.0, 1.3]), np.array([0.03, 0.08, 1.3])


def _profile() -> FrameWrenchProfile:
    prof = staircase_at_frame(builtin_scenarios()["staircase"], POS, ROT, COM).wrench
    assert isinstance(prof, FrameWrenchProfile)
    return prof


def test_wrench_at_the_com_is_the_frame_wrench_carried_over() -> None:
    prof = _profile()
    for t in (0.1, 0.5, 3.0, 9.0, 12.0, 15.0):
        local = prof.local(t)
        w = prof(t)
        np.testing.assert_allclose(w[:3], ROT @ local[:3], atol=1e-12)
        # the moment about the frame's origin is the frame's torque: M - (p - c) x F = R m
        np.testing.assert_allclose(w[3:] - np.cross(POS - COM, w[:3]), ROT @ local[3:],
                                   atol=1e-12)
    assert np.count_nonzero(prof.local(0.5)) == 1  # one H_o axis at a time


def test_frame_profile_validation() -> None:
    base = builtin_scenarios()["staircase"].wrench
    fields = {f: getattr(base, f) for f in base.__dataclass_fields__}
    with pytest.raises(ConfigError, match="rotation"):
        FrameWrenchProfile(**fields, rotation=(1.0,) * 9)
    with pytest.raises(ConfigError, match="lever"):
        FrameWrenchProfile(**fields, lever=(0.0, float("nan"), 0.0))


def test_in_frame_expresses_a_known_motion() -> None:
    """The object translates by d and turns by Rot(w) about its COM; in H_o's axes the point
    at H_o moves by R^T (d + (Rot(w) - I)(p - c)) and the rotation vector is R^T w."""
    prof = _profile()
    d, w = np.array([1e-3, -2e-3, 5e-4]), np.array([2e-3, 1e-3, -3e-3])
    q0 = mat_to_quat(axis_angle_to_mat(np.array([1.0, 0.0, 0.0]), 0.3))
    turn = axis_angle_to_mat(w / np.linalg.norm(w), float(np.linalg.norm(w)))
    q1 = mat_to_quat(turn @ quat_to_mat(q0))
    rec = {"t": np.array([0.0, 1.0]), "object_pos": np.array([COM, COM + d]),
           "object_quat": np.array([q0, q1]), "frame_pos": np.array([POS, POS + d]),
           "frame_quat": np.array([q0, q1])}
    out = in_frame(rec, prof)
    moved = out["object_pos"][1] - out["object_pos"][0]
    np.testing.assert_allclose(moved, ROT.T @ (d + (turn - np.eye(3)) @ (POS - COM)),
                               atol=1e-15)
    rv = rotvecs_relative(out["object_quat"], out["object_quat"][0])[1]
    np.testing.assert_allclose(rv, ROT.T @ w, atol=1e-12)
    np.testing.assert_allclose(out["frame_pos"][1] - out["frame_pos"][0], ROT.T @ d,
                               atol=1e-15)
    for k in range(2):  # the quaternions are those of R^T R_k
        np.testing.assert_allclose(quat_to_mat(out["frame_quat"][k]),
                                   ROT.T @ quat_to_mat(rec["frame_quat"][k]), atol=1e-15)
    np.testing.assert_array_equal(out["external_wrench"][1], prof.local(1.0))
