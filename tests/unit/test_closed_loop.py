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


def _tangential_push(internal_force_mode: str, mu: float, force: float
                     ) -> tuple[dict[str, np.ndarray], InProcessRunner]:
    """Hold the sphere with contacts of friction ``mu`` while a step force ``force`` along
    the palm's z (tangential at every fingertip) pushes it from 0.2 s, for 1 s. Per tick
    with normals: the commanded cone ratio |f_t| / (mu f_n) of each tip_force, lambda and
    cone_held; per step: the largest measured ratio of the simulation's contact forces."""
    from ipc_core.control.safety import friction_margin
    from ipc_core.sim.disturbance import WrenchProfile

    runner = InProcessRunner(config_overrides={
        "mode": "ipc_if", "internal_force_mode": internal_force_mode,
        "friction_coefficient": mu})
    runner.sim.model.geom_friction[:, 0] = mu  # (MuJoCo takes the larger of a pair's two)
    assert runner.sim.contact_friction == mu
    ctl, n = runner.controller, runner.hand.n_fingers
    commanded: list[np.ndarray] = []
    scale: list[float] = []
    held: list[bool] = []
    compute = ctl.compute

    def observed(*args: object) -> object:
        out = compute(*args)
        if out.fallback == "" and ctl._last_normals is not None:
            inward = -ctl._last_normals
            fn = np.einsum("ij,ij->i", out.tip_force, inward)
            ft = np.linalg.norm(out.tip_force - fn[:, None] * inward, axis=1)
            commanded.append(np.where(fn > 0.0, ft / (mu * np.abs(fn) + 1e-300), np.inf))
            scale.append(out.internal_scale)
            held.append(out.cone_held)
        return out

    ctl.compute = observed  # type: ignore[method-assign]
    measured: list[float] = []

    def progress(k: int, steps: int) -> None:
        c = runner.sim.contacts()
        fm = friction_margin(c.force_normal, c.force_t1, c.force_t2, c.finger, n, mu)
        measured.append(float(fm.ratio.max()))

    push = Scenario("push", 1.0, wrench=WrenchProfile(kind="step", start=0.2,
                                                       wrench=(0.0, 0.0, force, 0.0, 0.0, 0.0)))
    rec = runner.run(push, progress)
    drift = rec["object_pos"] - rec["frame_pos"]
    return {"commanded": np.array(commanded), "scale": np.array(scale),
            "held": np.array(held), "measured": np.array(measured),
            "drift": np.linalg.norm(drift - drift[0], axis=1),
            "contacts": rec["contact_count"]}, runner


def test_friction_cone_mode_keeps_the_commanded_forces_in_the_cones() -> None:
    """A tangential push the plain IPC-IF's squeeze cannot hold at mu = 0.3: its commanded
    fingertip forces leave their cones, the contacts slide (measured ratio 1) and the
    object is lost. The 'friction_cone' mode squeezes harder exactly where needed: every
    commanded force stays within margin * mu, no contact slides, the object is held, and
    lambda moves smoothly (no chatter)."""
    mu, force = 0.3, 100.0
    plain, _ = _tangential_push("fixed", mu, force)
    cone, runner = _tangential_push("friction_cone", mu, force)
    margin = runner.config.friction_cone_margin
    lam = cone["scale"]
    steps = np.abs(np.diff(lam))
    reversals = int(np.sum(np.diff(np.sign(np.diff(lam))[steps > 1e-9]) != 0))
    for name, res in (("fixed", plain), ("friction_cone", cone)):
        ratio = res["commanded"]
        print(f"{name}: commanded ratio max {np.max(ratio):.3g}, ticks over {margin} "
              f"{int(np.sum(np.any(ratio > margin * (1 + 1e-9), axis=1)))}, over 1 "
              f"{int(np.sum(np.any(ratio > 1.0, axis=1)))} of {len(ratio)}; measured max "
              f"{res['measured'].max():.3f}, sliding steps {int(np.sum(res['measured'] > 0.999))}"
              f"; object-to-frame drift {res['drift'].max() * 1e3:.1f} mm; fewest contacts "
              f"{int(res['contacts'].min())}")
    print(f"friction_cone: lambda max {lam.max():.3f}, largest change per tick "
          f"{steps.max():.4f}, reversals {reversals}")
    # the plain squeeze: out of the cones, sliding, the object lost
    assert np.any(plain["commanded"] > 1.0)
    assert np.sum(plain["measured"] > 0.999) > 10
    assert plain["contacts"].min() == 0 and plain["drift"].max() > 0.5
    # the option: every tick within margin * mu, nothing slides, the object stays
    assert cone["held"].all()
    assert np.all(cone["commanded"] <= margin * (1 + 1e-9))
    assert np.all(cone["measured"] < 0.999)
    assert cone["contacts"].min() >= 1 and cone["drift"].max() < 0.02
    assert lam.max() > 1.2 and steps.max() < 0.05 and reversals < 20
