"""The compiled tick (ipc_core.control.tick_kernel) equals the specification
(ipc_core.control.tick_spec.control_tick) on random configurations and random gains.

Tolerance: every array of the ControlOutput within 1e-9 relative to the largest magnitude
of the specification's value (the torques: max |tau_kernel - tau_spec| <= 1e-9 max |tau_spec|;
the projected normal forces relative to the largest desired force f_s they are projected
from, since a projection can cancel them to rounding noise); the flags (saturated,
fallback) equal. The kernel differs from the specification only by
the order of its float operations, its SVD (one-sided Jacobi against LAPACK) and its LU
solve, so the observed differences are of the order of 1e-13.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from ipc_core.control.controller import ControlOutput, IpcController
from ipc_core.control.tick_spec import TickParams, control_tick
from ipc_core.jit import load_kernel
from ipc_core.loop.runner import InProcessRunner, controller_config_for
from ipc_core.loop.scenario import scenario_by_name
from ipc_core.model.hand_description import HandDescription, thesis_hand
from ipc_core.model.hand_model import HandModel
from ipc_core.model.objects import ObjectSpec
from ipc_core.model.rotations import axis_angle_to_mat, mat_to_quat
from ipc_core.sim.simulation import HandSimulation

tick_kernel = load_kernel("control.tick_kernel")
requires_kernel = pytest.mark.skipif(tick_kernel is None, reason="no compiled tick (numba, "
                                     "MuJoCo's library or IPC_CORE_NO_JIT)")

REL_TOL = 1e-9


def _assert_close(kernel: ControlOutput, spec: ControlOutput,
                  internal_scale: float = 0.0) -> float:
    """Every field of ``kernel`` equals ``spec`` within REL_TOL (relative to the largest
    magnitude of the field, for ``internal`` at least ``internal_scale``); returns the
    worst ratio."""
    worst = 0.0
    for field in dataclasses.fields(ControlOutput):
        x, y = getattr(kernel, field.name), getattr(spec, field.name)
        if isinstance(y, (str, bool)):
            assert type(x) is type(y) and x == y, (field.name, x, y)
            continue
        assert isinstance(x, np.ndarray) or type(x) is float, field.name
        x, y = np.asarray(x), np.asarray(y)
        assert x.shape == y.shape, field.name
        scale = float(np.max(np.abs(y)))
        if field.name == "internal":
            scale = max(scale, internal_scale)
        diff = float(np.max(np.abs(x - y)))
        assert diff <= REL_TOL * scale, (field.name, diff, scale)
        worst = max(worst, diff / scale if scale > 0.0 else 0.0)
    return worst


def _random_spd(rng: np.random.Generator, low: float, high: float) -> np.ndarray:
    rot = axis_angle_to_mat(rng.normal(size=3), rng.uniform(0.0, np.pi))
    return rot @ np.diag(rng.uniform(low, high, 3)) @ rot.T


def _random_config(hand: HandDescription, sim: HandSimulation, rng: np.random.Generator,
                   **fixed: object) -> object:
    n = hand.n_fingers
    gains = {
        "stiffness_translational": _random_spd(rng, 100.0, 2000.0),
        "stiffness_rotational": (rng.uniform(20.0, 400.0, 3) if rng.uniform() < 0.5
                                 else _random_spd(rng, 20.0, 400.0)),
        "damping_ratio": tuple(rng.uniform(0.0, 1.0, 3)),
        "connection_stiffness": tuple(rng.uniform(100.0, 2000.0, n)),
        "rest_length": tuple(rng.uniform(0.0, 0.3, n)),
        "internal_force": tuple(rng.uniform(0.0, 300.0, n)),
        "null_stiffness": rng.uniform(0.0, 100.0),
        "null_damping": rng.uniform(0.0, 2.0),
        "coupling": rng.uniform(0.0, 1.0),
        "object_mass": rng.uniform(0.1, 2.0),
        "object_inertia": rng.uniform(0.0, 0.05),
        "object_com_virtual": tuple(rng.normal(0.0, 0.02, 3)),
        # a low torque limit in about half of the draws (then most ticks saturate)
        "torque_limit": float(rng.choice([500.0, rng.uniform(5.0, 60.0)])),
        "tip_force_limit": float(rng.choice([1.0e6, rng.uniform(10.0, 200.0)])),
        "grasp_rank_tol": rng.uniform(0.001, 0.1),
    }
    return controller_config_for(hand, ObjectSpec(), sim.initial, **{**gains, **fixed})


def _compare_on_random_states(hand: HandDescription, sim: HandSimulation,
                              rng: np.random.Generator, configs: int, ticks: int,
                              scales: list[float] | None = None,
                              **fixed: object) -> tuple[float, int]:
    """Kernel against specification for ``configs`` random gain sets, ``ticks`` random
    states each (IPC-IF: with normals and points, normals only, none); returns the worst
    relative difference and the number of saturated ticks (and appends each tick's
    internal_scale and cone_held to ``scales``)."""
    q0, n0 = sim.initial.q, sim.initial.contact_normals
    spec_model = HandModel(hand)
    worst, saturated = 0.0, 0
    for _ in range(configs):
        cfg = _random_config(hand, sim, rng, **fixed)
        ctl = IpcController(hand, cfg)
        assert ctl.tick_path == "numba"
        params = TickParams.from_config(cfg, hand.tip_radius, hand.frame_pairs)
        for k in range(ticks):
            q = q0 + rng.normal(0.0, 0.05, q0.shape)
            qd = rng.normal(0.0, 1.0, q0.shape)
            pos0, rot0 = ctl.current_frame(q)
            pos_d = pos0 + rng.normal(0.0, 0.01, 3)
            rot_d = rot0 @ axis_angle_to_mat(rng.normal(size=3), rng.uniform(0.0, 0.8))
            ctl.set_desired(pos_d, mat_to_quat(rot_d))
            normals = points = None
            if k % 5:
                normals = n0 + rng.normal(0.0, 0.1, n0.shape)
                normals /= np.linalg.norm(normals, axis=1)[:, None]
                if k % 3:
                    points = pos0 + 0.9 * (ctl.model.tips - pos0) + rng.normal(
                        0.0, 0.002, (hand.n_fingers, 3))
            status, out = ctl._kernel.run(q, qd, ctl.pos_des, ctl.rot_des, normals, points)
            assert status == tick_kernel.TickStatus.OK, status
            use = cfg.mode == "ipc_if" and normals is not None
            ref = control_tick(spec_model, params, q, qd, ctl.pos_des, ctl.rot_des,
                               normals if use else None, points if use else None)
            worst = max(worst, _assert_close(out, ref, float(np.max(cfg.f_internal))))
            if scales is not None:
                scales.append((out.internal_scale, out.cone_held))
            # the hand model is left at the state of the tick, as by the specification
            for name in ("tips", "jac", "gravity"):
                np.testing.assert_allclose(getattr(ctl.model, name),
                                           getattr(spec_model, name), rtol=0, atol=1e-12)
            saturated += out.saturated
    return worst, saturated


@requires_kernel
@pytest.mark.parametrize("mode", ["ipc", "ipc_if"])
@pytest.mark.parametrize("gravity_compensation", [False, True])
@pytest.mark.parametrize("contact_point_kinematics", [False, True])
def test_kernel_equals_specification(hand: HandDescription, sim: HandSimulation, mode: str,
                                     gravity_compensation: bool,
                                     contact_point_kinematics: bool) -> None:
    """Random states (q, qd, set-point, normals, contact points) and random gains; IPC-IF
    ticks with normals and points, with normals only, and without (held normals / springs)."""
    rng = np.random.default_rng(31 + 4 * (mode == "ipc_if") + 2 * gravity_compensation
                                + contact_point_kinematics)
    configs, ticks = 8, 30
    worst, saturated = _compare_on_random_states(
        hand, sim, rng, configs, ticks, mode=mode, gravity_compensation=gravity_compensation,
        contact_point_kinematics=contact_point_kinematics)
    print(f"{mode} gc={gravity_compensation} cpk={contact_point_kinematics}: worst relative "
          f"difference {worst:.2e} over {configs * ticks} ticks ({saturated} saturated)")
    assert 0 < saturated < configs * ticks  # both branches of the clamp
    assert worst <= REL_TOL


@requires_kernel
@pytest.mark.parametrize("contact_point_kinematics", [False, True])
def test_kernel_equals_specification_friction_cone(hand: HandDescription, sim: HandSimulation,
                                                   contact_point_kinematics: bool) -> None:
    """The 'friction_cone' internal-force mode: random friction, margin and scale cap on
    top of the random gains; ticks of lambda = 1, lambda > 1 and a capped lambda occur."""
    rng = np.random.default_rng(41 + contact_point_kinematics)
    scales: list[float] = []
    worst = 0.0
    for _ in range(4):
        w, _ = _compare_on_random_states(
            hand, sim, rng, 2, 30, scales, mode="ipc_if", internal_force_mode="friction_cone",
            friction_coefficient=rng.uniform(0.2, 1.5), friction_cone_margin=rng.uniform(0.5, 1.0),
            internal_force_max_scale=rng.uniform(1.5, 10.0),
            contact_point_kinematics=contact_point_kinematics, gravity_compensation=True)
        worst = max(worst, w)
    lam = np.array([x for x, _ in scales])
    held = np.array([h for _, h in scales])
    print(f"friction cone cpk={contact_point_kinematics}: worst {worst:.2e}; lambda = 1 in "
          f"{np.sum(lam == 1.0)}, > 1 in {np.sum(lam > 1.0)}, cones held in {held.sum()} of "
          f"{lam.size}")
    assert np.sum(lam == 1.0) > 0 and np.sum(lam > 1.0) > 10
    assert 0 < held.sum() < held.size
    assert worst <= REL_TOL


def test_kernel_cone_tolerance_is_the_specifications() -> None:
    """The kernel writes internal_forces.CONE_TOLERANCE out (numba's cache sees its own
    file only): the two must agree."""
    from ipc_core.control.internal_forces import CONE_TOLERANCE

    if tick_kernel is None:
        pytest.skip("no compiled tick")
    assert tick_kernel._CONE_TOLERANCE == CONE_TOLERANCE


@requires_kernel
@pytest.mark.parametrize("mode", ["ipc", "ipc_if"])
def test_kernel_equals_specification_three_fingers(mode: str) -> None:
    """The kernel is written for any number of fingers: the thesis hand with three."""
    hand = thesis_hand(3)
    sim = HandSimulation(hand, ObjectSpec())
    worst, _ = _compare_on_random_states(hand, sim, np.random.default_rng(7), 3, 20,
                                         mode=mode, gravity_compensation=True)
    assert worst <= REL_TOL


@requires_kernel
def test_controller_holds_normals_like_the_specification(hand: HandDescription,
                                                         sim: HandSimulation,
                                                         monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    """compute() on the kernel and with IPC_CORE_NO_JIT=1 (the specification every tick):
    the same outputs, including the ticks after normals (held) and before any (springs)."""
    cfg = controller_config_for(hand, ObjectSpec(), sim.initial, mode="ipc_if")
    monkeypatch.delenv("IPC_CORE_NO_JIT", raising=False)
    fast = IpcController(hand, cfg)
    monkeypatch.setenv("IPC_CORE_NO_JIT", "1")
    slow = IpcController(hand, cfg)
    assert (fast.tick_path, slow.tick_path) == ("numba", "python")
    rng = np.random.default_rng(3)
    q, n0 = sim.initial.q, sim.initial.contact_normals
    for ctl in (fast, slow):
        pos, rot = ctl.current_frame(q)
        ctl.set_desired(pos + 0.003, mat_to_quat(rot @ axis_angle_to_mat(np.ones(3), 0.3)))
    qd = rng.normal(0.0, 0.5, q.shape)
    for normals in (None, n0, None, None):
        a, b = fast.compute(q, qd, normals), slow.compute(q, qd, normals)
        _assert_close(a, b)
        assert a.fallback == ("ipc" if normals is None and fast._last_normals is None else "")


@requires_kernel
def test_degenerate_frame_is_the_specifications_error(hand: HandDescription,
                                                      sim: HandSimulation) -> None:
    """Parallel pairs: the kernel returns FRAME_UNDEFINED, the specification raises."""
    cfg = controller_config_for(hand, ObjectSpec(), sim.initial, mode="ipc")
    good = TickParams.from_config(cfg, hand.tip_radius, hand.frame_pairs)
    bad = dataclasses.replace(good, pairs=((0, 1), (1, 0)))  # v = -u
    model = HandModel(hand)
    compiled = tick_kernel.CompiledTick(model, bad)
    q, qd = sim.initial.q, np.zeros(hand.n_joints)
    status, out = compiled.run(q, qd, np.zeros(3), np.eye(3), None, None)
    assert status == tick_kernel.TickStatus.FRAME_UNDEFINED and out is None
    with pytest.raises(FloatingPointError, match="virtual frame undefined"):
        control_tick(model, bad, q, qd, np.zeros(3), np.eye(3))
    # through compute(): the kernel declines, the specification raises its error
    ctl = IpcController(hand, cfg)
    ctl._params = bad
    ctl._kernel.set_params(bad)
    with pytest.raises(FloatingPointError, match="virtual frame undefined"):
        ctl.compute(q, qd)


@requires_kernel
def test_non_finite_normals_raise_the_specifications_error(hand: HandDescription,
                                                           sim: HandSimulation) -> None:
    """NaN normals: the kernel declines (GRASP_NOT_FINITE), compute() raises exactly what
    the specification raises."""
    cfg = controller_config_for(hand, ObjectSpec(), sim.initial, mode="ipc_if")
    ctl = IpcController(hand, cfg)
    params = TickParams.from_config(cfg, hand.tip_radius, hand.frame_pairs)
    q, qd = sim.initial.q, np.zeros(hand.n_joints)
    normals = np.full((hand.n_fingers, 3), np.nan)
    status, _ = ctl._kernel.run(q, qd, ctl.pos_des, ctl.rot_des, normals, None)
    assert status == tick_kernel.TickStatus.GRASP_NOT_FINITE
    errors = []
    for run in (lambda: ctl.compute(q, qd, normals),
                lambda: control_tick(HandModel(hand), params, q, qd, ctl.pos_des,
                                     ctl.rot_des, normals)):
        with pytest.raises(Exception) as info:  # noqa: PT011 - compared below
            run()
        errors.append((type(info.value), str(info.value)))
    assert errors[0] == errors[1]


@requires_kernel
def test_odd_inputs(hand: HandDescription, sim: HandSimulation) -> None:
    """Non-contiguous, float32 and read-only arrays run on the kernel (converted, as the
    specification converts them); lists run the specification."""
    cfg = controller_config_for(hand, ObjectSpec(), sim.initial, mode="ipc_if")
    ctl = IpcController(hand, cfg)
    params = TickParams.from_config(cfg, hand.tip_radius, hand.frame_pairs)
    q = np.asfortranarray(np.stack([sim.initial.q, sim.initial.q]))[0]  # not contiguous
    qd = np.linspace(-1.0, 1.0, hand.n_joints).astype(np.float32)
    normals = sim.initial.contact_normals.copy()
    normals.flags.writeable = False
    status, out = ctl._kernel.run(q, qd, ctl.pos_des, ctl.rot_des, normals, None)
    assert status == tick_kernel.TickStatus.OK
    ref = control_tick(HandModel(hand), params, q, qd, ctl.pos_des, ctl.rot_des, normals)
    _assert_close(out, ref)
    _assert_close(ctl.compute(q, qd, normals), ref)
    status, _ = ctl._kernel.run(q.tolist(), qd, ctl.pos_des, ctl.rot_des, normals, None)
    assert status == tick_kernel.TickStatus.NOT_RUN
    _assert_close(ctl.compute(q.tolist(), qd.tolist(), normals.tolist()), ref)


def test_outputs_are_not_overwritten_by_the_next_tick(hand: HandDescription,
                                                      sim: HandSimulation) -> None:
    cfg = controller_config_for(hand, ObjectSpec(), sim.initial, mode="ipc")
    ctl = IpcController(hand, cfg)
    q = sim.initial.q
    first = ctl.compute(q, np.zeros(hand.n_joints))
    kept = first.tau.copy(), first.frame_pos.copy()
    ctl.compute(q + 0.05, np.ones(hand.n_joints))
    assert np.array_equal(first.tau, kept[0]) and np.array_equal(first.frame_pos, kept[1])


def test_warm_up_keeps_state(hand: HandDescription, sim: HandSimulation) -> None:
    ctl = IpcController(hand, controller_config_for(hand, ObjectSpec(), sim.initial,
                                                    mode="ipc_if"))
    ctl.set_desired(np.array([0.1, 0.2, 0.3]), np.array([1.0, 0.0, 0.0, 0.0]))
    seconds = ctl.warm_up()
    assert seconds >= 0.0
    assert ctl._last_normals is None
    assert np.array_equal(ctl.pos_des, [0.1, 0.2, 0.3])
    assert np.array_equal(ctl.rot_des, np.eye(3))


@requires_kernel
def test_closed_loop_with_and_without_jit(monkeypatch: pytest.MonkeyPatch) -> None:
    scenario = dataclasses.replace(scenario_by_name("rotz"), duration=0.5)
    trajectories = {}
    for path in ("numba", "python"):
        if path == "python":
            monkeypatch.setenv("IPC_CORE_NO_JIT", "1")
        else:
            monkeypatch.delenv("IPC_CORE_NO_JIT", raising=False)
        runner = InProcessRunner(config_overrides={"mode": "ipc_if"})
        assert runner.controller.tick_path == path
        trajectories[path] = runner.run(scenario)["object_pos"]
    diff = float(np.max(np.abs(trajectories["numba"] - trajectories["python"])))
    print(f"closed loop rotz 0.5 s: max |object_pos numba - python| = {diff:.3e} m")
    assert diff < 1e-6


def test_without_numba_the_specification_runs() -> None:
    """numba not importable: the controller runs the specification (a fresh interpreter)."""
    code = textwrap.dedent("""
        import sys
        sys.modules["numba"] = None  # import numba raises ImportError
        import numpy as np
        from ipc_core.loop.runner import InProcessRunner
        r = InProcessRunner(config_overrides={"mode": "ipc_if"})
        ctl = r.controller
        out = ctl.compute(r.sim.q, r.sim.qd, r.sim.initial.contact_normals)
        print(ctl.tick_path, bool(np.all(np.isfinite(out.tau))), out.fallback == "")
    """)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=False)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["python", "True", "True"]
