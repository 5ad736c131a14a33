"""The generic joint layout through the core: fingers of 3, 4 and 5 joints, per-joint effort
limits and couplings as data (tests/unit/data/mixed_hand), and a URDF model.

* the coupling potential's gradient against central differences;
* the compiled tick against the numpy specification (<= 1e-9 relative on every output, as
  tests/unit/test_tick_spec.py holds the thesis hand) on random states and gains;
* the per-joint saturation at each joint's own limit;
* a URDF model through a hand file: the kinematics and dynamics of the MJCF it came from.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
import yaml

from ipc_core.control.controller import IpcController
from ipc_core.control.potentials import coupling_potential, nullspace_coupling
from ipc_core.control.tick_spec import TickParams, control_tick
from ipc_core.loop.runner import controller_config_for
from ipc_core.model.hand_description import HandDescription, thesis_hand
from ipc_core.model.hand_file import load_hand_file
from ipc_core.model.hand_model import HandModel
from ipc_core.model.mjcf import build_mjcf
from ipc_core.model.objects import ObjectSpec
from ipc_core.model.urdf import urdf_from_model
from ipc_core.sim.simulation import HandSimulation

from .test_gradients import REL_TOL as FD_TOL
from .test_gradients import _central_difference, _rel_err
from .test_tick_spec import REL_TOL, _compare_on_random_states, requires_kernel

MIXED = Path(__file__).parent / "data" / "mixed_hand" / "mixed.yaml"


@pytest.fixture(scope="module")
def mixed() -> HandDescription:
    return load_hand_file(MIXED)


@pytest.fixture(scope="module")
def mixed_sim(mixed: HandDescription) -> HandSimulation:
    return HandSimulation(mixed, ObjectSpec())


def test_coupling_gradient(mixed: HandDescription, mixed_sim: HandSimulation,
                           rng: np.random.Generator) -> None:
    joint, follows, ratio = mixed.coupling_indices
    for _ in range(5):
        q = mixed_sim.initial.q + rng.normal(0.0, 0.2, mixed.n_joints)
        value, grad = coupling_potential(q, 37.0, joint, follows, 0.6 * ratio)
        want = 0.5 * 37.0 * sum((q[a] - 0.6 * r * q[b]) ** 2
                                for a, b, r in zip(joint, follows, ratio, strict=True))
        assert value == pytest.approx(want, rel=1e-14)
        numeric = _central_difference(
            lambda qq: coupling_potential(qq, 37.0, joint, follows, 0.6 * ratio)[0], q)
        assert _rel_err(grad, numeric) < FD_TOL
        # only the coupled joints feel it
        free = np.setdiff1d(np.arange(mixed.n_joints), np.concatenate([joint, follows]))
        assert not grad[free].any()


def test_thesis_couplings_are_the_thesis_subtask() -> None:
    """The thesis hand's couplings are theta_3 = alpha theta_4 on every finger: V_N of eq.
    3.83 written out with the DH joint numbering."""
    q = np.random.default_rng(3).normal(size=16)
    value, grad = nullspace_coupling(q, 50.0, 0.7, thesis_hand())
    qf = q.reshape(4, 4)
    assert value == 0.5 * 50.0 * float(np.sum((qf[:, 2] - 0.7 * qf[:, 3]) ** 2))
    want = np.zeros((4, 4))
    want[:, 2] = 50.0 * (qf[:, 2] - 0.7 * qf[:, 3])
    want[:, 3] = -0.7 * 50.0 * (qf[:, 2] - 0.7 * qf[:, 3])
    np.testing.assert_allclose(grad, want.reshape(-1), rtol=1e-15, atol=0)


@requires_kernel
@pytest.mark.parametrize("mode", ["ipc", "ipc_if"])
@pytest.mark.parametrize("gravity_compensation", [False, True])
def test_kernel_equals_specification_mixed_hand(mixed: HandDescription,
                                                mixed_sim: HandSimulation, mode: str,
                                                gravity_compensation: bool) -> None:
    """Random states and gains on fingers of 3, 4, 5, 4 joints with two couplings."""
    rng = np.random.default_rng(11 + 2 * (mode == "ipc_if") + gravity_compensation)
    worst, saturated = _compare_on_random_states(
        mixed, mixed_sim, rng, 5, 20, mode=mode, gravity_compensation=gravity_compensation)
    print(f"{mode} gc={gravity_compensation}: worst relative difference {worst:.2e} "
          f"({saturated} saturated ticks)")
    assert saturated > 0  # the per-joint clamp is exercised
    assert worst <= REL_TOL


def test_each_joint_saturates_at_its_own_limit(mixed: HandDescription,
                                               mixed_sim: HandSimulation) -> None:
    """A large pose error: every joint's command is clamped to min(config, effort limit),
    in the specification, the controller and the simulation's actuators alike."""
    cfg = controller_config_for(mixed, ObjectSpec(), mixed_sim.initial, mode="ipc")
    ctl = IpcController(mixed, cfg)
    q = mixed_sim.initial.q
    pos, rot = ctl.current_frame(q)
    ctl.pos_des, ctl.rot_des = pos + np.array([3.0, 0.0, 0.0]), rot
    out = ctl.compute(q, np.zeros_like(q))
    limit = np.minimum(cfg.torque_limit, mixed.effort_limit_array)
    assert np.all(np.abs(out.tau) <= limit)
    assert np.any(np.abs(out.tau) == limit) and np.abs(out.tau_unsaturated[8]) > 50.0
    assert out.tau[8] == np.sign(out.tau_unsaturated[8]) * 50.0  # f3_pitch
    spec = control_tick(HandModel(mixed),
                        TickParams.from_config(cfg, mixed.tip_radius, mixed.frame_pairs),
                        q, np.zeros_like(q), ctl.pos_des, ctl.rot_des)
    np.testing.assert_allclose(out.tau, spec.tau, rtol=1e-9, atol=1e-9 * limit.max())
    m = mixed_sim.model
    np.testing.assert_array_equal(m.actuator_ctrlrange[:, 1], mixed.effort_limit_array)


def test_urdf_model_through_a_hand_file(tmp_path: Path) -> None:
    """The thesis hand written as URDF (model.urdf) and described by a hand file with body
    tips: the same fingertips, Jacobians, mass matrix and gravity as its MJCF (to the
    precision of the URDF's printed numbers)."""
    hand = thesis_hand()
    model = mujoco.MjModel.from_xml_string(build_mjcf(hand))
    (tmp_path / "thesis.urdf").write_text(urdf_from_model(model, "thesis"))
    data = yaml.safe_load((Path(str(hand_file_dir())) / "thesis.yaml").read_text())
    data["model"] = "thesis.urdf"
    for f in data["fingers"]:
        f["tip"] = {"body": f"{f['name']}_link3", "offset": [0.53, 0.0, 0.0], "radius": 0.02}
    (tmp_path / "hand.yaml").write_text(yaml.safe_dump(data))
    from_urdf = load_hand_file(tmp_path / "hand.yaml")
    a, b = HandModel(hand), HandModel(from_urdf)
    rng = np.random.default_rng(5)
    for _ in range(3):
        q = rng.uniform(-0.5, 0.8, hand.n_joints)
        a.update(q)
        b.update(q)
        np.testing.assert_allclose(b.tips, a.tips, atol=1e-6)
        np.testing.assert_allclose(b.jac, a.jac, atol=1e-6)
        np.testing.assert_allclose(b.gravity, a.gravity, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(b.mass_matrix(), a.mass_matrix(), atol=1e-6)


def hand_file_dir() -> Path:
    from ipc_core.model.hand_description import HANDS_DIR
    return HANDS_DIR / "thesis"


def test_mechanical_coupling_is_a_constraint_of_the_simulation(tmp_path: Path) -> None:
    """``mechanical: true`` makes the coupling a joint equality of the simulated hand: under
    random torques the coupled joints keep their ratio (within the constraint's softness,
    the contacts' solref), while without it they part by about a radian."""
    data = yaml.safe_load(MIXED.read_text())
    (tmp_path / "mixed.xml").write_text((MIXED.parent / "mixed.xml").read_text())
    worst = {}
    for mechanical in (False, True):
        for c in data["couplings"]:
            c["mechanical"] = mechanical
        (tmp_path / "hand.yaml").write_text(yaml.safe_dump(data))
        hand = load_hand_file(tmp_path / "hand.yaml")
        sim = HandSimulation(hand, ObjectSpec())
        assert sim.model.neq == (2 if mechanical else 0)
        joint, follows, ratio = hand.coupling_indices
        rng = np.random.default_rng(0)
        worst[mechanical] = 0.0
        for _ in range(1500):
            sim.step(rng.normal(0.0, 20.0, hand.n_joints))
            worst[mechanical] = max(worst[mechanical],
                                    float(np.abs(sim.q[joint] - ratio * sim.q[follows]).max()))
    print(f"coupling residual under random torques: {worst}")
    assert worst[True] < 2e-3 and worst[False] > 0.3
