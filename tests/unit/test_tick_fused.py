"""The one-call tick (tick_kernel.tick_full: MuJoCo's C API from numba) equals, bit for bit,
the Python-level sequence it replaces (HandModel.update through the mujoco bindings, then
tick_kernel.tick_pre, mj_solveM, tick_post), and so does a whole closed-loop run."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("numba")

from ipc_core.control.controller import ControlOutput, IpcController  # noqa: E402
from ipc_core.loop.runner import InProcessRunner, controller_config_for  # noqa: E402
from ipc_core.loop.scenario import PoseStep, Scenario  # noqa: E402
from ipc_core.model.hand_description import HandDescription  # noqa: E402
from ipc_core.model.objects import ObjectSpec  # noqa: E402
from ipc_core.model.rotations import mat_to_quat  # noqa: E402
from ipc_core.sim.disturbance import WrenchProfile  # noqa: E402
from ipc_core.sim.simulation import HandSimulation  # noqa: E402


def _same(a: object, b: object) -> bool:
    if isinstance(b, (str, bool, float)):
        return type(a) is type(b) and (a == b or (a != a and b != b))
    x, y = np.asarray(a), np.asarray(b)
    return x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()


def _assert_outputs_same(a: ControlOutput, b: ControlOutput) -> None:
    for field in dataclasses.fields(ControlOutput):
        assert _same(getattr(a, field.name), getattr(b, field.name)), field.name


def _assert_models_same(a: IpcController, b: IpcController) -> None:
    for name in ("tips", "jac", "jac_rot", "gravity"):
        assert _same(getattr(a.model, name), getattr(b.model, name)), name


def _states(hand: HandDescription) -> list[tuple]:
    """(q, qd, normals, points) of a disturbed closed-loop IPC-IF run."""
    runner = InProcessRunner(hand, config_overrides={"mode": "ipc_if"})
    states: list[tuple] = []
    ctl = runner.controller
    orig = ctl.compute

    def spy(q, qd, normals=None, points=None):  # type: ignore[no-untyped-def]
        states.append((q.copy(), qd.copy(), None if normals is None else normals.copy(),
                       None if points is None else points.copy()))
        return orig(q, qd, normals, points)

    ctl.compute = spy  # type: ignore[method-assign]
    push = WrenchProfile(kind="impulse", wrench=(2.0, 0.0, -3.0, 0.0, 0.1, 0.0),
                         start=0.04, duration=0.04)
    runner.run(Scenario("s", 0.12, (PoseStep(0.01, rotation=(0.0, 0.0, 0.6)),),
                        wrench=push))
    return states


@pytest.mark.parametrize("mode", ["ipc", "ipc_if"])
@pytest.mark.parametrize("gravity_compensation", [False, True])
@pytest.mark.parametrize("contact_point_kinematics", [False, True])
def test_fused_tick_equals_two_kernel_tick(hand: HandDescription, sim: HandSimulation,
                                           mode: str, gravity_compensation: bool,
                                           contact_point_kinematics: bool) -> None:
    cfg = controller_config_for(hand, ObjectSpec(), sim.initial, mode=mode,
                                gravity_compensation=gravity_compensation,
                                contact_point_kinematics=contact_point_kinematics)
    fused, split = IpcController(hand, cfg), IpcController(hand, cfg)
    assert fused._fused is not None
    split._fused = None  # the Python-level sequence
    calls = {"n": 0}
    orig = fused._compute_fused

    def counted(*args: object) -> tuple[ControlOutput | None, int]:
        res = orig(*args)  # type: ignore[arg-type]
        calls["n"] += res[0] is not None
        return res

    fused._compute_fused = counted  # type: ignore[method-assign]
    for ctl in (fused, split):
        pos, rot = ctl.current_frame(sim.initial.q)
        ctl.set_desired(pos + np.array([0.004, 0.0, -0.002]),
                        mat_to_quat(rot @ np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0],
                                                    [0.0, 0.0, 1.0]]) * 1.0))
    states = _states(hand)
    assert len(states) > 150
    for k, (q, qd, nrm, pts) in enumerate(states):
        # every few ticks without normals or without points (the held ones / springs)
        if k % 7 == 3:
            nrm, pts = None, None
        elif k % 11 == 5:
            pts = None
        a, b = fused.compute(q, qd, nrm, pts), split.compute(q, qd, nrm, pts)
        _assert_outputs_same(a, b)
        _assert_models_same(fused, split)
    assert calls["n"] == len(states)  # every tick ran fused, none fell back


def test_fused_tick_handles_model_arrays_replaced(hand: HandDescription,
                                                  sim: HandSimulation) -> None:
    """Unusual hand-model arrays (here read-only) are noticed: the Python path runs."""
    cfg = controller_config_for(hand, ObjectSpec(), sim.initial, mode="ipc_if")
    fused, split = IpcController(hand, cfg), IpcController(hand, cfg)
    split._fused = None
    q, qd = sim.initial.q.copy(), np.zeros(hand.n_joints)
    _assert_outputs_same(fused.compute(q, qd), split.compute(q, qd))
    for ctl in (fused, split):
        ctl.model.gravity = ctl.model.gravity.copy()
        ctl.model.gravity.flags.writeable = False
    errors = []
    for ctl in (split, fused):  # the bindings refuse to write into a read-only array
        with pytest.raises(Exception) as info:  # noqa: PT011 - compared below
            ctl.compute(q, qd)
        # the message up to the arguments (they name each object's address)
        errors.append((type(info.value), str(info.value).split("Invoked with")[0]))
    assert errors[0] == errors[1]


@pytest.mark.parametrize("mode", ["ipc", "ipc_if"])
def test_closed_loop_run_is_bit_identical_with_and_without_fused_tick(
        hand: HandDescription, mode: str) -> None:
    push = WrenchProfile(kind="impulse", wrench=(0.0, 3.0, 0.0, 0.1, 0.0, 0.0), start=0.05,
                         duration=0.05)
    scenario = Scenario("s", 0.2, (PoseStep(0.02, translation=(0.003, 0.0, 0.0)),),
                        wrench=push, compensation_on_at=0.1)
    fused = InProcessRunner(hand, config_overrides={"mode": mode})
    split = InProcessRunner(hand, config_overrides={"mode": mode})
    assert fused.controller._fused is not None
    split.controller._fused = None
    a, b = fused.run(scenario), split.run(scenario)
    assert a.arrays.keys() == b.arrays.keys()
    for key in a.arrays:
        assert _same(a[key], b[key]), key
