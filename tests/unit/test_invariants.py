"""Structural invariants of the control law (tested black-box on the controller's output)."""

from __future__ import annotations

import numpy as np
import pytest

from ipc_core.control.controller import IpcController
from ipc_core.control.controller_config import ControllerConfig
from ipc_core.control.internal_forces import grasp_matrix, internal_forces
from ipc_core.model.objects import ObjectSpec
from ipc_core.model.rotations import mat_to_quat
from ipc_core.sim.simulation import HandSimulation


def _configs(sim, rng, count: int = 10) -> list[np.ndarray]:
    return [sim.initial.q + rng.normal(scale=0.1, size=sim.initial.q.size)
            for _ in range(count)]


def test_nullspace_torque_is_dynamically_consistent(hand, sim, rng) -> None:
    """J M^-1 N tau_0 = 0: the coupling task does not accelerate the fingertips."""
    cfg = ControllerConfig(mode="ipc_if", internal_force=0.0, null_stiffness=50.0,
                           null_damping=3.0)
    ctl = IpcController(hand, cfg)
    worst = 0.0
    for q in _configs(sim, rng):
        pos, rot = ctl.current_frame(q, sim.initial.contact_normals)
        ctl.set_desired(pos, mat_to_quat(rot))  # no object-level error: tau = g + N tau_0
        qd = np.zeros(hand.n_joints)
        out = ctl.compute(q, qd, sim.initial.contact_normals)
        tau_null = out.tau_unsaturated - ctl.model.gravity
        assert np.linalg.norm(tau_null) > 1.0  # the test has something to project
        jm = ctl.model.solve_mass(ctl.model.jac)  # rows of J M^-1
        worst = max(worst, np.abs(jm @ tau_null).max())
    assert worst < 1e-9


@pytest.mark.parametrize("mode", ["ipc", "ipc_if"])
def test_designed_damping_is_symmetric_positive_semidefinite(hand, sim, rng, mode) -> None:
    """tau is affine in theta_dot: tau(qd) - tau(0) = -D(theta) qd with D = D^T >= 0."""
    cfg = ControllerConfig(mode=mode, null_stiffness=0.0, null_damping=0.0)
    ctl = IpcController(hand, cfg)
    nj = hand.n_joints
    for q in _configs(sim, rng, 4):
        pos, rot = ctl.current_frame(q, sim.initial.contact_normals)
        ctl.set_desired(pos, mat_to_quat(rot))
        base = ctl.compute(q, np.zeros(nj), sim.initial.contact_normals).tau_unsaturated
        damping = np.zeros((nj, nj))
        for k in range(nj):
            qd = np.zeros(nj)
            qd[k] = 1.0
            damping[:, k] = -(ctl.compute(q, qd, sim.initial.contact_normals).tau_unsaturated
                              - base)
        assert np.abs(damping - damping.T).max() < 1e-9 * np.abs(damping).max()
        assert np.linalg.eigvalsh(0.5 * (damping + damping.T)).min() > -1e-9
        assert np.abs(damping).max() > 0.0


@pytest.mark.parametrize("obj", [ObjectSpec(), ObjectSpec("box", (0.25, 0.25, 0.3)),
                                 ObjectSpec("cylinder", (0.27, 0.4))])
def test_internal_forces_have_no_resultant(hand, obj) -> None:
    """G f = 0 for the projected IPC-IF forces on the geometric contact normals."""
    grasp_sim = HandSimulation(hand, obj)
    init = grasp_sim.initial
    normals_in = -init.contact_normals
    points = init.tip_targets - np.array(hand.tip_radius)[:, None] * init.contact_normals
    origin = init.tip_targets.mean(axis=0)
    desired = np.array([100.0, 120.0, 80.0, 150.0])
    magnitudes, forces = internal_forces(normals_in, points, origin, desired)
    assert np.abs(grasp_matrix(normals_in, points, origin) @ magnitudes).max() < 1e-9
    assert np.abs(forces.sum(axis=0)).max() < 1e-9
    assert np.abs(np.cross(points - origin, forces).sum(axis=0)).max() < 1e-9
    assert magnitudes.min() > 0.0  # every finger still squeezes


def test_internal_forces_in_closed_loop_have_no_resultant(hand) -> None:
    """In closed loop the internal forces balance on the measured normals to 1e-4 of |f|.

    The measured normals of a rolling contact leave G with weak directions (here the vertical
    force: the contact normals tilt by ~1e-5 rad) that the soft rank decision of
    :func:`null_projector` keeps as internal-force modes instead of switching whole modes off;
    the resultant that costs is bounded by the weak singular value times |f|.
    """
    from ipc_core.loop.runner import InProcessRunner
    from ipc_core.loop.scenario import Scenario

    runner = InProcessRunner(hand, config_overrides={"mode": "ipc_if"})
    sim, ctl = runner.sim, runner.controller
    rec = runner.run(Scenario("short", 0.2))
    res = runner.extractor.from_contacts(sim.contacts(), sim.time)
    out = ctl.compute(sim.q, sim.qd, res.normals, res.points)
    grasp = grasp_matrix(-res.normals, res.points, out.frame_pos)
    residual = grasp @ out.internal
    assert np.linalg.norm(residual) < 1e-4 * np.linalg.norm(out.internal)
    assert rec["internal"].min() > 0.0
