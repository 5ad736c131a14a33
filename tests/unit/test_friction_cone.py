"""IPC-IF internal forces kept inside the friction cones (``internal_force_mode =
'friction_cone'``): the specification's building blocks and its tick.

The closed-loop demonstration (a tangential load that drives the plain IPC-IF's commanded
forces out of their cones) is ``test_closed_loop.py::test_friction_cone_mode_keeps_the_
commanded_forces_in_the_cones``.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from ipc_core.control.controller import IpcController
from ipc_core.control.internal_forces import (
    cone_entry,
    cone_held,
    friction_cone_scale,
    grasp_matrix,
    null_projector,
)
from ipc_core.control.tick_spec import TickParams, control_tick
from ipc_core.loop.runner import InProcessRunner, controller_config_for
from ipc_core.model.hand_description import HandDescription
from ipc_core.model.hand_model import HandModel
from ipc_core.model.objects import ObjectSpec
from ipc_core.model.rotations import axis_angle_to_mat
from ipc_core.sim.simulation import HandSimulation


def cone_ratio(forces: np.ndarray, normals_in: np.ndarray) -> np.ndarray:
    """|f_t| / f_n per contact about the unit inward normals (inf where f_n <= 0)."""
    unit = normals_in / np.linalg.norm(normals_in, axis=1)[:, None]
    fn = np.einsum("ij,ij->i", forces, unit)
    ft = np.linalg.norm(forces - fn[:, None] * unit, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(fn > 0.0, ft / np.where(fn > 0.0, fn, 1.0), np.inf)


def _random_grasp(rng: np.random.Generator, n: int, noise: float, elevation: float = 0.15
                  ) -> tuple[np.ndarray, np.ndarray]:
    """n contact points around a sphere of radius 0.1 (about a circle, jittered in angle and
    by up to ``elevation`` out of its plane, as fingers surround an object) and their inward
    normals, radial, tilted by ``noise`` (0: concurrent normals, G of rank 3)."""
    angle = 2.0 * np.pi * np.arange(n) / n + rng.uniform(-0.3, 0.3, n)
    elevation = rng.uniform(-elevation, elevation, n)
    points = np.stack([np.cos(angle) * np.cos(elevation), np.sin(angle) * np.cos(elevation),
                       np.sin(elevation)], axis=1)
    inward = -points + rng.normal(scale=noise, size=(n, 3))
    inward /= np.linalg.norm(inward, axis=1)[:, None]
    return 0.1 * points, inward


def test_cone_entry_is_the_smallest_scale_that_enters_the_cone() -> None:
    """cone_entry against a fine scan of s: inside the cone at the entry, outside just
    before it; inf exactly when no scanned s gets inside."""
    rng = np.random.default_rng(5)
    scan = np.linspace(0.0, 50.0, 50001)
    entered = never = 0
    for _ in range(400):
        normal = rng.normal(size=3)
        base, direction = rng.normal(size=3) * 10.0, rng.normal(size=3) * 3.0
        mu = rng.uniform(0.2, 1.5)
        s = cone_entry(base, direction, normal, mu)
        path = base + scan[:, None] * direction
        inside = cone_ratio(path, np.broadcast_to(normal, path.shape)) <= mu
        if math.isinf(s):
            never += 1
            assert not inside[1:].any()  # (the scan's first point is s = 0: outside too)
            continue
        assert s >= 0.0 and cone_held((base + s * direction)[None], normal[None], mu)
        if s > 0.0:
            entered += 1
            assert not cone_held((base + s * (1 - 1e-6) * direction)[None], normal[None], mu)
            assert not inside[scan < s * (1 - 1e-6)].any()
    print(f"entered at s > 0: {entered}, never: {never}")
    assert entered > 40 and never > 40  # both kinds of draw occurred


@pytest.mark.parametrize("n", [3, 4, 5])
def test_squeeze_keeps_every_contact_in_its_cone_on_random_grasps(n: int) -> None:
    """Random grasps (points around a sphere, tilted normals), random desired forces f_s
    and random impedance forces: where every contact gets some squeeze (P f_s > 0, so a
    large enough lambda always enters its cone) the scaled squeeze lambda P f_s puts every
    contact in its cone, with the least lambda; the plain squeeze (lambda = 1) misses on
    many of them. Where a contact gets none and its cone fails, lambda goes to its cap."""
    rng = np.random.default_rng(100 + n)
    mu, s_max = 0.5, 1.0e3
    plain_fails = solvable = 0
    for _ in range(200):
        points, inward = _random_grasp(rng, n, 0.1)
        grasp = grasp_matrix(inward, points, np.zeros(3))
        projected = null_projector(grasp, 0.01) @ rng.uniform(50.0, 150.0, n)
        squeeze = np.maximum(projected, 0.0)
        impedance = rng.normal(scale=15.0, size=(n, 3))
        base = impedance + inward * squeeze[:, None]
        s = friction_cone_scale(base, inward * squeeze[:, None], inward, mu, s_max)
        plain = cone_held(base, inward, mu)
        plain_fails += not plain
        assert (s == 0.0) == plain
        if squeeze.max() > 1.0 and np.all(squeeze > 0.05 * squeeze.max()):
            solvable += 1
            assert s < s_max
            forces = impedance + inward * ((1.0 + s) * squeeze)[:, None]
            assert np.all(cone_ratio(forces, inward) <= mu * (1 + 1e-9))
            assert cone_held(forces, inward, mu)
            if s > 0.0:  # the least squeeze: any less and a contact leaves its cone
                less = impedance + inward * ((1.0 + s * (1 - 1e-6)) * squeeze)[:, None]
                assert not cone_held(less, inward, mu)
        elif np.any(squeeze == 0.0) and not cone_held(base[squeeze == 0.0],
                                                       inward[squeeze == 0.0], mu):
            assert s == s_max
    print(f"N={n}: plain squeeze outside a cone in {plain_fails}/200, "
          f"every contact squeezed in {solvable}")
    assert plain_fails > 20 and solvable > 50


def test_scaled_squeeze_stays_in_the_null_space() -> None:
    """Concurrent normals (G of rank 3): G (lambda P f_s) = 0 for the scale found."""
    rng = np.random.default_rng(8)
    scaled = checked = 0
    for _ in range(120):
        points, inward = _random_grasp(rng, 4, 0.0, elevation=0.8)
        grasp = grasp_matrix(inward, points, np.zeros(3))
        singular = np.linalg.svd(grasp, compute_uv=False)
        ratios = singular / singular[0]
        if np.any((ratios > 1e-12) & (ratios < 0.2)):
            continue  # the soft rank decision blends a direction in: G P != 0 by design
        checked += 1
        f_s = rng.uniform(50.0, 150.0, 4)
        projected = null_projector(grasp, 0.01) @ f_s
        base = rng.normal(scale=40.0, size=(4, 3)) + inward * projected[:, None]
        s = friction_cone_scale(base, inward * projected[:, None], inward, 0.6, 10.0)
        scaled += s > 0.0
        assert np.abs(grasp @ ((1.0 + s) * projected)).max() <= 1e-12 * (1.0 + s) * f_s.max()
    assert checked > 50 and scaled > 10


# -- the tick ---------------------------------------------------------------------------------
def _params(hand: HandDescription, sim: HandSimulation, **changes: object) -> TickParams:
    cfg = controller_config_for(hand, ObjectSpec(), sim.initial, mode="ipc_if", **changes)
    return TickParams.from_config(cfg, hand.tip_radius, hand.frame_pairs)


def test_at_rest_the_tick_is_the_fixed_one_bit_for_bit(hand: HandDescription,
                                                       sim: HandSimulation) -> None:
    """No load (the set-point at the frame, at rest): lambda = 1 and every output equals
    the plain IPC-IF's exactly."""
    model = HandModel(hand)
    q, qd, normals = sim.initial.q, np.zeros(hand.n_joints), sim.initial.contact_normals
    fixed, cone = _params(hand, sim), _params(hand, sim, internal_force_mode="friction_cone")
    ctl = IpcController(hand, controller_config_for(hand, ObjectSpec(), sim.initial))
    pos, rot = ctl.current_frame(q, normals)
    a = control_tick(model, fixed, q, qd, pos, rot, normals)
    b = control_tick(model, cone, q, qd, pos, rot, normals)
    assert b.internal_scale == 1.0 and b.cone_held
    for field in dataclasses.fields(a):
        x, y = getattr(a, field.name), getattr(b, field.name)
        assert np.array_equal(x, y), field.name


def test_tip_force_is_what_the_torques_command(hand: HandDescription,
                                               sim: HandSimulation) -> None:
    """Without the null-space subtask, tau_unsaturated = J_H^T tip_force + g, in either
    mode (IPC too), so tip_force is the commanded fingertip force the cones are about."""
    rng = np.random.default_rng(12)
    model = HandModel(hand)
    ctl = IpcController(hand, controller_config_for(hand, ObjectSpec(), sim.initial))
    pos, rot = ctl.current_frame(sim.initial.q)
    for mode, internal_mode in (("ipc", "fixed"), ("ipc_if", "fixed"),
                                ("ipc_if", "friction_cone")):
        params = _params(hand, sim, null_stiffness=0.0, null_damping=0.0,
                         internal_force_mode=internal_mode, friction_coefficient=0.3)
        params = dataclasses.replace(params, if_mode=mode == "ipc_if")
        for _ in range(5):
            q = sim.initial.q + rng.normal(0.0, 0.03, hand.n_joints)
            qd = rng.normal(0.0, 0.5, hand.n_joints)
            normals = sim.initial.contact_normals + rng.normal(0.0, 0.05, (hand.n_fingers, 3))
            normals /= np.linalg.norm(normals, axis=1)[:, None]
            out = control_tick(model, params, q, qd, pos + rng.normal(0.0, 0.05, 3),
                               rot @ axis_angle_to_mat(rng.normal(size=3), 0.2), normals)
            rebuilt = model.jac.T @ out.tip_force.reshape(-1) + model.gravity
            scale = np.abs(out.tau_unsaturated).max()
            assert np.abs(rebuilt - out.tau_unsaturated).max() <= 1e-12 * scale


def test_random_ticks_keep_the_cones(hand: HandDescription, sim: HandSimulation) -> None:
    """Random states, set-points and normals. The plain tick with f_s scaled by lambda is
    the option's tick at lambda (the squeeze lambda P f_s, its resultant taken back through
    the frame wrench), so a scan of lambda over plain ticks is an independent oracle:
    wherever some scanned lambda puts every commanded fingertip force in its cone, the
    option finds one no larger and holds the cones there (ratio <= margin), and no scanned
    lambda below its own does; the plain tick leaves a cone on some of these states."""
    rng = np.random.default_rng(21)
    model = HandModel(hand)
    mu, margin, lam_max = 0.5, 0.8, 6.0
    changes = {"friction_coefficient": mu, "friction_cone_margin": margin,
               "internal_force_max_scale": lam_max}
    fixed = _params(hand, sim, **changes)
    cone = _params(hand, sim, internal_force_mode="friction_cone", **changes)
    ctl = IpcController(hand, controller_config_for(hand, ObjectSpec(), sim.initial))
    q0, n0 = sim.initial.q, sim.initial.contact_normals
    scan = np.linspace(1.0, lam_max, 101)
    plain_out = solvable = 0
    for _ in range(40):
        q = q0 + rng.normal(0.0, 0.01, q0.shape)
        qd = rng.normal(0.0, 0.1, q0.shape)
        normals = n0 + rng.normal(0.0, 0.03, n0.shape)
        normals /= np.linalg.norm(normals, axis=1)[:, None]
        pos, rot = ctl.current_frame(q, normals)
        pos_d = pos + rng.normal(0.0, 0.04, 3)
        rot_d = rot @ axis_angle_to_mat(rng.normal(size=3), rng.uniform(0.0, 0.15))

        def plain(lam: float, q=q, qd=qd, pos_d=pos_d, rot_d=rot_d, normals=normals):
            scaled = dataclasses.replace(fixed, f_internal=lam * fixed.f_internal)
            return control_tick(model, scaled, q, qd, pos_d, rot_d, normals)

        a = plain(1.0)
        b = control_tick(model, cone, q, qd, pos_d, rot_d, normals)
        assert a.cone_held == bool(np.all(cone_ratio(a.tip_force, -normals)
                                          <= margin * mu * (1 + 1e-9)))
        plain_out += not a.cone_held
        if a.cone_held:
            assert b.internal_scale == 1.0 and np.array_equal(a.tau, b.tau)
            continue
        lam = b.internal_scale
        assert 1.0 < lam <= lam_max
        same = plain(lam)  # the option's tick is the plain tick at its lambda
        for name in ("tau", "internal", "tip_force"):
            x, y = getattr(b, name), getattr(same, name)
            assert np.abs(x - y).max() <= 1e-9 * np.abs(y).max(), name
        held = [plain(x).cone_held for x in scan]
        if any(held):
            solvable += 1
            assert b.cone_held and lam <= scan[held.index(True)] * (1 + 1e-12)
            ratio = cone_ratio(b.tip_force, -normals)
            assert np.all(ratio <= margin * mu * (1 + 1e-9)), ratio
        if b.cone_held:
            assert not any(h for x, h in zip(scan, held, strict=True) if x < lam * (1 - 1e-9))
    print(f"plain outside a cone {plain_out}/40, a lambda <= {lam_max} holds them in "
          f"{solvable}")
    assert plain_out > 5 and solvable > plain_out // 2


def test_the_scale_is_capped_by_the_tip_force_limit(hand: HandDescription,
                                                    sim: HandSimulation) -> None:
    """A cone that needs more squeeze than tip_force_limit allows: lambda stops where the
    largest projected force reaches the limit, and the tick reports the cone not held."""
    model = HandModel(hand)
    q, qd, normals = sim.initial.q, np.zeros(hand.n_joints), sim.initial.contact_normals
    ctl = IpcController(hand, controller_config_for(hand, ObjectSpec(), sim.initial))
    pos, rot = ctl.current_frame(q, normals)
    load = pos + np.array([0.0, 0.0, 0.4])  # a large pull along z, tangential to the tips
    free = control_tick(model, _params(hand, sim, internal_force_mode="friction_cone",
                                       friction_coefficient=0.3,
                                       internal_force_max_scale=100.0),
                        q, qd, load, rot, normals)
    assert free.cone_held and free.internal_scale > 1.5
    limit = 1.2 * free.internal.max() / free.internal_scale  # room for lambda = 1.2 only
    capped = control_tick(model, _params(hand, sim, internal_force_mode="friction_cone",
                                         friction_coefficient=0.3,
                                         internal_force_max_scale=100.0,
                                         tip_force_limit=limit),
                          q, qd, load, rot, normals)
    assert capped.internal_scale == pytest.approx(1.2, rel=1e-12)
    assert capped.internal.max() == pytest.approx(limit, rel=1e-12)
    assert not capped.cone_held


def test_runner_takes_the_simulations_friction() -> None:
    """The controller's mu is the one MuJoCo gives the fingertip/object contacts (the
    larger of the two geoms' at equal priority), read from the built model."""
    for friction, expected in ((1.5, 1.5), (0.5, 1.0)):  # the fingertips' geoms have 1
        runner = InProcessRunner(obj=ObjectSpec(friction=friction),
                                 config_overrides={"mode": "ipc_if"})
        mujoco.mj_forward(runner.sim.model, runner.sim.data)
        contacts = runner.sim.data.contact
        assert runner.sim.data.ncon > 0
        assert np.all(contacts.friction[:, 0] == expected)
        assert runner.sim.contact_friction == expected
        assert runner.config.friction_coefficient == expected
