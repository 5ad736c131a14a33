"""The in-process closed loop: holding, step responses and passivity (thesis 4.2.1, 4.3.1)."""

from __future__ import annotations

import numpy as np
import pytest

from ipc_core.loop.runner import InProcessRunner
from ipc_core.loop.scenario import PoseStep, Scenario, scenario_by_name
from ipc_core.model.rotations import quat_to_mat, rotation_angle


@pytest.mark.parametrize("mode", ["ipc", "ipc_if"])
def test_holds_the_sphere_for_10_s_with_all_contacts(mode, pose_errors) -> None:
    rec = InProcessRunner(config_overrides={"mode": mode}).run(scenario_by_name("hold"))
    counts = rec["contact_count"]
    assert counts.min() >= 1, f"a fingertip lost contact: per-finger minimum {counts.min(0)}"
    drift = np.linalg.norm(rec["object_pos"][-1] - rec["object_pos"][0])
    pos_err, rot_err = pose_errors(rec)
    print(f"{mode}: hold 10 s, object drift {drift:.2e}, frame error {pos_err:.2e} / "
          f"{rot_err:.2e} rad, min normal force {rec['contact_force'].min():.1f} N")
    # the frame holds its pose; the object settles into the fingertips' contact springs
    assert pos_err < 1e-3 and rot_err < 1e-3
    assert drift < 5e-3
    assert not rec["saturated"].any()


@pytest.mark.parametrize("mode", ["ipc", "ipc_if"])
@pytest.mark.parametrize("name", ["rotz", "tranx"])
def test_step_responses_settle(mode, name, pose_errors) -> None:
    rec = InProcessRunner(config_overrides={"mode": mode}).run(scenario_by_name(name))
    pos_err, rot_err = pose_errors(rec)
    tail = rec["t"] > rec["t"][-1] - 0.5
    motion = np.ptp(rec["frame_pos"][tail], axis=0).max()
    force = np.linalg.norm(rec["force"][-1])
    print(f"{mode} {name}: steady-state error {pos_err * 1e3:.2f} mm, {rot_err * 1e3:.2f} mrad,"
          f" impedance force {force:.2f} N, last-0.5 s motion {motion:.1e}")
    assert motion < 1e-3, "still moving at the end"
    assert pos_err < 5e-3 and rot_err < 5e-3
    # the object went along: the virtual frame is tied to the fingertips, which roll on the
    # sphere, so the object's own motion differs from the frame's by the rolling (reported)
    moved = rec["object_pos"][-1] - rec["object_pos"][0]
    turned = rotation_angle(quat_to_mat(rec["object_quat"][0]), quat_to_mat(rec["object_quat"][-1]))
    print(f"  object moved {moved.round(4)}, turned {turned:.4f} rad")
    if name == "tranx":
        assert abs(moved[0] - 0.40) < 0.02
    else:
        assert turned == pytest.approx(0.6, abs=0.1)


@pytest.mark.parametrize("null_space", [False, True])
def test_storage_function_does_not_grow_without_input(null_space) -> None:
    """Kinetic + designed potential is non-increasing for the unforced, damped hand.

    Contacts are disabled so the closed loop is exactly the controlled hand of 3.1.4 (the
    soft contact model of a grasp stores energy in its own penetration springs, which are not
    part of the designed storage function). The springs start stretched (connection rest
    length shorter than the grasp, desired pose offset at t = 0) and nothing acts afterwards.
    """
    import mujoco

    overrides = {"mode": "ipc"} if null_space else {"mode": "ipc", "null_stiffness": 0.0,
                                                      "null_damping": 0.0}
    runner = InProcessRunner(config_overrides=overrides, record_energy=True)
    runner.sim.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    scenario = Scenario("offset", 1.0, (PoseStep(0.0, translation=(0.02, -0.01, 0.01),
                                                 rotation=(0.0, 0.05, 0.1)),))
    rec = runner.run(scenario)
    storage = rec["kinetic"] + rec["potential"]
    growth = np.diff(storage).max()
    print(f"null space {null_space}: storage {storage[0]:.4f} -> {storage[-1]:.4f}, "
          f"largest one-step growth {growth:.2e}")
    assert storage[0] > 1.0
    assert storage[-1] < 0.5 * storage[0]
    if not null_space:
        # passivity of 3.1.4: every step dissipates
        assert growth <= 1e-9 * storage[0]
    else:
        # N(theta) tau_N is not the gradient of a potential, so the theory promises no strict
        # decrease with the projected subtask; measured, its injections stay tiny.
        injected = np.clip(np.diff(storage), 0.0, None).sum()
        print(f"  energy injected by the projected subtask: {injected:.2e}")
        assert injected <= 1e-3 * storage[0]
