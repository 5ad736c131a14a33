"""The tripod (ipc_core/hands/tripod): a hand of another shape -- three fingers of three
joints, from its own hand file and MJCF -- in the in-process closed loop with the default
(thesis) gains: it holds its object for 10 s and a rotation step settles."""

from __future__ import annotations

import numpy as np
import pytest

from ipc_core.loop.runner import InProcessRunner
from ipc_core.loop.scenario import Scenario, scenario_by_name
from ipc_core.model.hand_description import hand_by_name
from ipc_core.model.rotations import quat_to_mat, rotation_angle

from .conftest import PoseErrors


@pytest.mark.parametrize("mode", ["ipc", "ipc_if"])
def test_tripod_holds_its_object_against_gravity_for_10_s(mode: str, pose_errors: PoseErrors
                                                          ) -> None:
    """Object gravity on from the start, compensated (3.4.2): every fingertip touches the
    object at every tick, the object stays, no joint saturates."""
    hand = hand_by_name("tripod")
    runner = InProcessRunner(hand, config_overrides={"mode": mode,
                                                     "gravity_compensation": True})
    assert runner.obj == hand.default_object
    rec = runner.run(Scenario("hold_gravity", 10.0, gravity_on_at=0.0, compensation_on_at=0.0))
    assert rec["t"][-1] >= 10.0 - 2 * hand.timestep and rec["object_gravity"].min() == 1.0
    counts = rec["contact_count"]
    moved = np.linalg.norm(rec["object_pos"] - rec["object_pos"][0], axis=1).max()
    pos_err, rot_err = pose_errors(rec)
    print(f"{mode}: per-finger minimum contact count {counts.min(0)}, object displacement "
          f"max {moved:.2e}, frame error {pos_err:.2e} / {rot_err:.2e} rad, min normal "
          f"force {rec['contact_force'].min():.1f} N")
    assert counts.min() >= 1, "a fingertip lost its contact"
    assert moved < 5e-3
    assert pos_err < 1e-3 and rot_err < 1e-3
    assert not rec["saturated"].any()


@pytest.mark.parametrize("mode", ["ipc", "ipc_if"])
def test_tripod_rotation_step_settles(mode: str, pose_errors: PoseErrors) -> None:
    """The thesis's rotz(0.6 rad) step: the frame reaches and holds the set-point, the
    object turns with it and every fingertip is on it at the end."""
    rec = InProcessRunner(hand_by_name("tripod"),
                          config_overrides={"mode": mode}).run(scenario_by_name("rotz"))
    pos_err, rot_err = pose_errors(rec)
    tail = rec["t"] > rec["t"][-1] - 0.5
    motion = np.ptp(rec["frame_pos"][tail], axis=0).max()
    turned = rotation_angle(quat_to_mat(rec["object_quat"][0]),
                            quat_to_mat(rec["object_quat"][-1]))
    lost = (rec["contact_count"] == 0).any(axis=1)
    last_second = rec["t"] > rec["t"][-1] - 1.0
    print(f"{mode} rotz: steady-state error {pos_err:.2e} / {rot_err:.2e} rad, last-0.5 s "
          f"motion {motion:.1e}, object turned {turned:.3f} rad, ticks with a fingertip off "
          f"the object {lost.sum()} (t = {rec['t'][lost].min() if lost.any() else 0:.3f}"
          f"..{rec['t'][lost].max() if lost.any() else 0:.3f} s)")
    assert pos_err < 5e-3 and rot_err < 5e-3
    assert motion < 1e-3, "still moving at the end"
    # the fingertips roll on the sphere, so the object turns by more than the frame
    assert 0.5 < turned < 0.9
    assert rec["contact_count"][last_second].min() >= 1
    assert not rec["saturated"].any()
