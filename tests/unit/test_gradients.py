"""Every analytic derivative of the control law against central finite differences.

The potentials are evaluated as functions of the joint angles through the controller's own
hand model, so the chain J_H -> virtual frame -> potential is checked as a whole:
dV/dtheta must equal J_xo^T grad_pos + J_o,r^T grad_omega (or J_H^T grad_tips).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from ipc_core.control.controller import IpcController
from ipc_core.control.controller_config import ControllerConfig
from ipc_core.control.potentials import connection, nullspace_coupling, rotational, translational
from ipc_core.control.virtual_frame import virtual_frame, virtual_frame_jacobians
from ipc_core.model.hand_model import HandModel
from ipc_core.model.rotations import axis_angle_to_mat, mat_to_quat

STEP = 1e-6
REL_TOL = 1e-6


def _central_difference(fun: Callable[[np.ndarray], float], q: np.ndarray) -> np.ndarray:
    grad = np.zeros_like(q)
    for k in range(q.size):
        dq = np.zeros_like(q)
        dq[k] = STEP
        grad[k] = (fun(q + dq) - fun(q - dq)) / (2 * STEP)
    return grad


def _rel_err(analytic: np.ndarray, numeric: np.ndarray) -> float:
    return float(np.linalg.norm(analytic - numeric) / max(np.linalg.norm(numeric), 1e-12))


def _configs(sim, rng, count: int = 5) -> list[np.ndarray]:
    """Configurations around the grasp, where the virtual frame is well defined."""
    q0 = sim.initial.q
    return [q0 + rng.normal(scale=0.15, size=q0.size) for _ in range(count)]


@pytest.fixture()
def model(hand) -> HandModel:
    return HandModel(hand)


def _tip_rotations(model: HandModel, q: np.ndarray) -> np.ndarray:
    """World rotations of the fingertip site frames, shape (N, 3, 3)."""
    import mujoco

    model.update(q)
    ids = [mujoco.mj_name2id(model.model, mujoco.mjtObj.mjOBJ_SITE, s)
           for s in model.hand.tip_sites]
    return model.data.site_xmat[ids].reshape(-1, 3, 3).copy()


def _frame(model: HandModel, q: np.ndarray):
    model.update(q)
    vf = virtual_frame(model.tips.copy(), model.hand.frame_pairs)
    return vf


def test_virtual_frame_jacobians_match_finite_differences(model, sim, rng) -> None:
    n, pairs = model.hand.n_fingers, model.hand.frame_pairs
    for q in _configs(sim, rng):
        vf = _frame(model, q)
        j_pos, j_rot = virtual_frame_jacobians(vf, model.jac.copy(), n, pairs)
        num_pos = np.zeros_like(j_pos)
        num_rot = np.zeros_like(j_rot)
        for k in range(q.size):
            dq = np.zeros_like(q)
            dq[k] = STEP
            plus, minus = _frame(model, q + dq), _frame(model, q - dq)
            num_pos[:, k] = (plus.pos - minus.pos) / (2 * STEP)
            # omega from R(q+h) R(q-h)^T = exp([2 h omega x])
            delta = plus.rot @ minus.rot.T
            num_rot[:, k] = 0.5 * np.array([delta[2, 1] - delta[1, 2], delta[0, 2] - delta[2, 0],
                                            delta[1, 0] - delta[0, 1]]) / (2 * STEP)
        assert _rel_err(j_pos, num_pos) < REL_TOL
        assert _rel_err(j_rot, num_rot) < REL_TOL
        assert np.allclose(vf.rot.T @ vf.rot, np.eye(3), atol=1e-12)
        assert np.isclose(np.linalg.det(vf.rot), 1.0)


def _desired(vf, rng):
    pos = vf.pos + rng.normal(scale=0.05, size=3)
    axis = rng.normal(size=3)
    rot = axis_angle_to_mat(axis / np.linalg.norm(axis), 0.7) @ vf.rot
    return pos, rot


def test_translational_gradient(model, sim, rng) -> None:
    n, pairs = model.hand.n_fingers, model.hand.frame_pairs
    stiffness = np.array([[700.0, 30.0, 0.0], [30.0, 500.0, 10.0], [0.0, 10.0, 900.0]])
    for q in _configs(sim, rng):
        vf = _frame(model, q)
        pos_des, _ = _desired(vf, rng)
        _, g_pos, g_om = translational(vf.pos, vf.rot, pos_des, stiffness)
        j_pos, j_rot = virtual_frame_jacobians(vf, model.jac.copy(), n, pairs)
        analytic = j_pos.T @ g_pos + j_rot.T @ g_om

        def potential(qq: np.ndarray, pos_des=pos_des) -> float:
            f = _frame(model, qq)
            return translational(f.pos, f.rot, pos_des, stiffness)[0]

        assert _rel_err(analytic, _central_difference(potential, q)) < REL_TOL


def test_rotational_gradient(model, sim, rng) -> None:
    n, pairs = model.hand.n_fingers, model.hand.frame_pairs
    stiffness = np.array([[200.0, 10.0, 0.0], [10.0, 150.0, 0.0], [0.0, 0.0, 250.0]])
    for q in _configs(sim, rng):
        vf = _frame(model, q)
        _, rot_des = _desired(vf, rng)
        _, g_om, _ = rotational(vf.rot, rot_des, stiffness)
        _, j_rot = virtual_frame_jacobians(vf, model.jac.copy(), n, pairs)

        def potential(qq: np.ndarray, rot_des=rot_des) -> float:
            return rotational(_frame(model, qq).rot, rot_des, stiffness)[0]

        assert _rel_err(j_rot.T @ g_om, _central_difference(potential, q)) < REL_TOL


def test_rotational_potential_small_angle_stiffness() -> None:
    """V_o,r = 2 eps^T K eps makes K the stiffness in [N m/rad] for small angles."""
    k = np.diag([200.0, 300.0, 400.0])
    for axis in np.eye(3):
        angle = 1e-4
        _, g_om, _ = rotational(np.eye(3), axis_angle_to_mat(axis, angle), k)
        torque = -g_om
        np.testing.assert_allclose(torque, k @ axis * angle, rtol=1e-6)


def test_connection_gradient(model, sim, rng) -> None:
    k = np.array([800.0, 700.0, 900.0, 600.0])
    rest = np.array([0.15, 0.2, 0.1, 0.12])
    for q in _configs(sim, rng):
        model.update(q)
        _, grad_tips, _, _ = connection(model.tips.copy(), k, rest)
        assert np.abs(grad_tips.sum(axis=0)).max() < 1e-9  # no resultant force
        analytic = model.jac.T @ grad_tips.reshape(-1)

        def potential(qq: np.ndarray) -> float:
            model.update(qq)
            return connection(model.tips.copy(), k, rest)[0]

        assert _rel_err(analytic, _central_difference(potential, q)) < REL_TOL


def test_nullspace_coupling_gradient(sim, rng) -> None:
    for q in _configs(sim, rng):
        _, grad = nullspace_coupling(q, 50.0, 0.7, 4)

        def potential(qq: np.ndarray) -> float:
            return nullspace_coupling(qq, 50.0, 0.7, 4)[0]

        assert _rel_err(grad, _central_difference(potential, q)) < REL_TOL


@pytest.mark.parametrize("mode", ["ipc", "ipc_if"])
def test_assembled_torque_is_minus_potential_gradient(hand, sim, rng, mode) -> None:
    """With theta_dot = 0 and no null-space task, tau - g(theta) = -dV/dtheta exactly."""
    cfg = ControllerConfig(mode=mode, null_stiffness=0.0, null_damping=0.0, internal_force=0.0,
                           stiffness_translational=(700.0, 650.0, 720.0),
                           stiffness_rotational=(200.0, 180.0, 220.0))
    ctl = IpcController(hand, cfg)
    probe = HandModel(hand)
    zeros = np.zeros(hand.n_joints)
    normals = sim.initial.contact_normals
    for q in _configs(sim, rng, 3):
        pos, rot = ctl.current_frame(q)
        pos_des, rot_des = pos + rng.normal(scale=0.03, size=3), axis_angle_to_mat(
            np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8]), 0.4) @ rot
        ctl.set_desired(pos_des, mat_to_quat(rot_des))
        out = ctl.compute(q, zeros, normals)
        analytic = -(out.tau_unsaturated - ctl.model.gravity)
        # IPC-IF controls the contact points, fixed on the distal links: carry the normals
        # (hence the tip-surface offsets) along with each fingertip's rotation
        rot0 = _tip_rotations(probe, q)

        def potential(qq: np.ndarray, rot0=rot0) -> float:
            turn = np.einsum("nij,nkj->nik", _tip_rotations(probe, qq), rot0)
            return ctl.compute(qq, zeros, np.einsum("nij,nj->ni", turn, normals)).potential

        assert _rel_err(analytic, _central_difference(potential, q)) < REL_TOL


def test_coordinate_map_matches_finite_differences(hand, rng) -> None:
    """coordinate_map: the rates of x_o, the frame rotation and the connection lengths per
    fingertip displacement, against central differences in the fingertip positions."""
    from ipc_core.control.virtual_frame import coordinate_map

    pairs, n = hand.frame_pairs, hand.n_fingers
    base = np.array([[0.3, 0.0, 0.1], [0.0, 0.3, 0.0], [-0.3, 0.05, 0.0], [0.0, -0.3, 0.1]])

    def coordinates(tips: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        vf = virtual_frame(tips, pairs)
        return vf.pos, vf.rot, np.linalg.norm(tips - vf.pos, axis=1)

    for _ in range(5):
        tips = base[:n] + rng.normal(scale=0.03, size=(n, 3))
        vf = virtual_frame(tips, pairs)
        units = tips - vf.pos
        units /= np.linalg.norm(units, axis=1)[:, None]
        cmap = coordinate_map(vf, units, pairs)
        numeric = np.zeros_like(cmap)
        for k in range(3 * n):
            dx = np.zeros(3 * n)
            dx[k] = STEP
            (p_plus, r_plus, l_plus) = coordinates(tips + dx.reshape(n, 3))
            (p_minus, r_minus, l_minus) = coordinates(tips - dx.reshape(n, 3))
            numeric[0:3, k] = (p_plus - p_minus) / (2 * STEP)
            delta = r_plus @ r_minus.T
            numeric[3:6, k] = 0.5 * np.array([delta[2, 1] - delta[1, 2],
                                              delta[0, 2] - delta[2, 0],
                                              delta[1, 0] - delta[0, 1]]) / (2 * STEP)
            numeric[6:, k] = (l_plus - l_minus) / (2 * STEP)
        assert _rel_err(cmap, numeric) < REL_TOL
