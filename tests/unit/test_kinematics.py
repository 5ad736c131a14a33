"""The controller's hand model and the closed-form DH chain against MuJoCo."""

from __future__ import annotations

import mujoco
import numpy as np

from ipc_core.model.dh_kinematics import hand_tips_and_jacobian
from ipc_core.model.hand_description import dlr_hand2, thesis_hand
from ipc_core.model.hand_model import HandModel
from ipc_core.sim.simulation import HandSimulation

from .conftest import random_configurations


def _mujoco_reference(sim: HandSimulation, q: np.ndarray) -> tuple[np.ndarray, ...]:
    """Tips, J_H (positional, hand columns), J_rot, M (hand block), g on the full sim model."""
    m, d = sim.model, sim.data
    d.qpos[: q.size] = q
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    nj = q.size
    tips = np.zeros((sim.hand.n_fingers, 3))
    jac = np.zeros((3 * sim.hand.n_fingers, nj))
    jac_rot = np.zeros_like(jac)
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for i, site in enumerate(sim.hand.tip_sites):
        sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site)
        mujoco.mj_jacSite(m, d, jp, jr, sid)
        tips[i] = d.site_xpos[sid]
        jac[3 * i:3 * i + 3] = jp[:, :nj]
        jac_rot[3 * i:3 * i + 3] = jr[:, :nj]
        # the hand's columns are all the site depends on
        assert np.all(jp[:, nj:] == 0.0)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    return tips, jac, jac_rot, full[:nj, :nj], d.qfrc_bias[:nj].copy()


def test_hand_model_equals_mujoco_on_100_configurations(sim, rng) -> None:
    model = HandModel(sim.hand)
    worst = {"tips": 0.0, "jac": 0.0, "jac_rot": 0.0, "mass": 0.0, "gravity": 0.0}
    for q in random_configurations(sim.hand, rng, 100):
        tips, jac, jac_rot, mass, grav = _mujoco_reference(sim, q)
        model.update(q, rotational=True)
        worst["tips"] = max(worst["tips"], np.abs(model.tips - tips).max())
        worst["jac"] = max(worst["jac"], np.abs(model.jac - jac).max())
        worst["jac_rot"] = max(worst["jac_rot"], np.abs(model.jac_rot - jac_rot).max())
        worst["mass"] = max(worst["mass"], np.abs(model.mass_matrix() - mass).max())
        worst["gravity"] = max(worst["gravity"], np.abs(model.gravity - grav).max())
        # M^-1 through MuJoCo's factorization equals the dense inverse
        rhs = rng.normal(size=(3, q.size))
        np.testing.assert_allclose(model.solve_mass(rhs), rhs @ np.linalg.inv(mass),
                                   rtol=1e-9, atol=1e-9)
    assert max(worst.values()) < 1e-9, worst


def test_dh_closed_form_equals_generated_mjcf(rng) -> None:
    """The generated MJCF is the DH chain of Table 3.1 (checked for both shipped hands)."""
    for hand in (thesis_hand(), dlr_hand2()):
        model = HandModel(hand)
        for q in random_configurations(hand, rng, 100):
            tips, jac = hand_tips_and_jacobian(hand.fingers, q)
            model.update(q)
            assert np.abs(model.tips - tips).max() < 1e-9
            assert np.abs(model.jac - jac).max() < 1e-9


def test_jacobian_is_block_diagonal(hand, rng) -> None:
    model = HandModel(hand)
    model.update(random_configurations(hand, rng, 1)[0])
    for i in range(hand.n_fingers):
        for j in range(hand.n_fingers):
            block = model.jac[3 * i:3 * i + 3, 4 * j:4 * j + 4]
            if i != j:
                assert np.all(block == 0.0)


def test_three_finger_variant_builds_and_runs_kinematics(rng) -> None:
    from ipc_core.control.controller import IpcController
    from ipc_core.control.controller_config import ControllerConfig
    from ipc_core.model.objects import ObjectSpec

    hand = thesis_hand(3)
    assert hand.n_joints == 12
    sim3 = HandSimulation(hand, ObjectSpec())
    model = HandModel(hand)
    q = random_configurations(hand, rng, 1)[0]
    model.update(q)
    tips, jac = hand_tips_and_jacobian(hand.fingers, q)
    assert model.jac.shape == (9, 12)
    assert np.abs(model.tips - tips).max() < 1e-9
    ctl = IpcController(hand, ControllerConfig(n_fingers=3, mode="ipc"))
    pos, rot = ctl.current_frame(sim3.q.copy())
    ctl.set_desired(pos, np.array([1.0, 0, 0, 0]))
    out = ctl.compute(sim3.q.copy(), np.zeros(12))
    assert out.tau.shape == (12,) and np.all(np.isfinite(out.tau))
