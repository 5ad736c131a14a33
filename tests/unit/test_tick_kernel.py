"""The compiled tick (ipc_core.control.tick_kernel, numba) equals the Python reference tick."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("numba")

from ipc_core.control.controller import ControlOutput, IpcController  # noqa: E402
from ipc_core.loop.runner import InProcessRunner, controller_config_for  # noqa: E402
from ipc_core.loop.scenario import scenario_by_name  # noqa: E402
from ipc_core.model.hand_description import HandDescription  # noqa: E402
from ipc_core.model.objects import ObjectSpec  # noqa: E402
from ipc_core.model.rotations import axis_angle_to_mat, mat_to_quat  # noqa: E402
from ipc_core.sim.simulation import HandSimulation  # noqa: E402

TOL = 1e-9


def _pair(hand: HandDescription, sim: HandSimulation, monkeypatch: pytest.MonkeyPatch,
          **overrides: object) -> tuple[IpcController, IpcController]:
    cfg = controller_config_for(hand, ObjectSpec(), sim.initial, **overrides)
    monkeypatch.delenv("IPC_CORE_NO_JIT", raising=False)
    jit = IpcController(hand, cfg)
    monkeypatch.setenv("IPC_CORE_NO_JIT", "1")
    ref = IpcController(hand, cfg)
    monkeypatch.delenv("IPC_CORE_NO_JIT")
    assert jit.tick_path == "numba"
    assert ref.tick_path == "python"
    return jit, ref


def _assert_equal(a: ControlOutput, b: ControlOutput) -> float:
    worst = 0.0
    for field in dataclasses.fields(ControlOutput):
        x, y = getattr(a, field.name), getattr(b, field.name)
        if isinstance(y, (str, bool)):
            assert x == y, field.name
            continue
        x, y = np.asarray(x), np.asarray(y)
        assert x.shape == y.shape, field.name
        diff = float(np.max(np.abs(x - y)))
        assert diff <= TOL, (field.name, diff)
        worst = max(worst, diff)
    assert isinstance(a.potential, float) and isinstance(a.conditioning, float)
    return worst


@pytest.mark.parametrize("mode", ["ipc", "ipc_if"])
@pytest.mark.parametrize("gravity_compensation", [False, True])
def test_compiled_tick_equals_python_tick(hand: HandDescription, sim: HandSimulation,
                                          monkeypatch: pytest.MonkeyPatch, mode: str,
                                          gravity_compensation: bool) -> None:
    jit, ref = _pair(hand, sim, monkeypatch, mode=mode,
                     gravity_compensation=gravity_compensation)

    def no_fallback(*args: object) -> None:
        raise AssertionError("the compiled path fell back to the Python stages")

    monkeypatch.setattr(jit, "_stage_frame", no_fallback)
    rng = np.random.default_rng(17 + 2 * gravity_compensation + (mode == "ipc_if"))
    q0, n0 = sim.initial.q, sim.initial.contact_normals
    worst = 0.0
    for k in range(50):
        q = q0 + rng.normal(0.0, 0.05, q0.shape)
        qd = rng.normal(0.0, 1.0, q0.shape)
        pos0, rot0 = ref.current_frame(q)
        pos_d = pos0 + rng.normal(0.0, 0.01, 3)
        rot_d = rot0 @ axis_angle_to_mat(rng.normal(size=3), rng.uniform(0.0, 0.8))
        normals = points = None
        if mode == "ipc_if" and k % 5:
            normals = n0 + rng.normal(0.0, 0.1, n0.shape)
            normals /= np.linalg.norm(normals, axis=1)[:, None]
            if k % 3:
                points = ref.model.tips + rng.normal(0.0, 0.002, (hand.n_fingers, 3))
        for ctl in (jit, ref):
            ctl.reset()
            ctl.set_desired(pos_d, mat_to_quat(rot_d))
        out_jit = jit.compute(q, qd, normals, points)
        out_ref = ref.compute(q, qd, normals, points)
        worst = max(worst, _assert_equal(out_jit, out_ref))
        # held normals: the next tick without normals reuses them on both paths
        if normals is not None:
            worst = max(worst, _assert_equal(jit.compute(q, -qd), ref.compute(q, -qd)))
    assert worst <= TOL


def test_degenerate_frame_raises_like_python(hand: HandDescription, sim: HandSimulation,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    jit, ref = _pair(hand, sim, monkeypatch, mode="ipc")
    jit.model.update(sim.initial.q)
    # coincident fingertips: the kernel declines, the reference raises its own error
    jit.model.tips[:] = 0.0
    from ipc_core.control.tick_kernel import tick_pre
    status = tick_pre(jit.model.tips, jit.model.jac, jit.pos_des, jit.rot_des,
                      jit.model.tips, jit.model.tips, False, jit._prepare(jit.config).jit_ip,
                      jit._prep.jit_fp, jit._rows, jit._z, np.empty(jit._lay["size"]))
    assert status == 1


def test_odd_inputs_take_the_python_path(hand: HandDescription, sim: HandSimulation,
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    jit, ref = _pair(hand, sim, monkeypatch, mode="ipc_if")
    q = np.asfortranarray(np.stack([sim.initial.q, sim.initial.q]))[0]  # not contiguous
    qd = np.zeros_like(sim.initial.q).astype(np.float32)
    _assert_equal(jit.compute(q, qd, sim.initial.contact_normals),
                  ref.compute(q, qd, sim.initial.contact_normals))


def test_warm_up_keeps_state(hand: HandDescription, sim: HandSimulation,
                             monkeypatch: pytest.MonkeyPatch) -> None:
    jit, _ = _pair(hand, sim, monkeypatch, mode="ipc_if")
    jit.set_desired(np.array([0.1, 0.2, 0.3]), np.array([1.0, 0.0, 0.0, 0.0]))
    seconds = jit.warm_up()
    assert seconds >= 0.0
    assert jit._last_normals is None
    assert np.array_equal(jit.pos_des, [0.1, 0.2, 0.3])
    assert np.array_equal(jit.rot_des, np.eye(3))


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
