"""InProcessRunner.run's compiled paths (recording row, one-call contacts -> normals, cached
wrench and gravity) record exactly what its Python paths record."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

pytest.importorskip("numba")

from ipc_core.loop import runner as runner_mod  # noqa: E402
from ipc_core.loop.runner import InProcessRunner, Recording  # noqa: E402
from ipc_core.loop.scenario import PoseStep, Scenario  # noqa: E402
from ipc_core.model.hand_description import HandDescription  # noqa: E402
from ipc_core.model.objects import ObjectSpec  # noqa: E402
from ipc_core.model.rotations import mat_to_quat  # noqa: E402
from ipc_core.sim.disturbance import WrenchProfile  # noqa: E402
from ipc_core.sim.normals import NormalsConfig  # noqa: E402


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _assert_recordings_same(a: Recording, b: Recording) -> None:
    assert a.arrays.keys() == b.arrays.keys()
    for key in a.arrays:
        assert _same(a[key], b[key]), key
    assert a.meta == b.meta


def _python_paths(runner: InProcessRunner, monkeypatch: pytest.MonkeyPatch) -> None:
    """The run's Python recording and contact paths (the controller keeps its path, so the
    two runs see the same torques)."""
    monkeypatch.setattr(runner_mod, "load_kernel", lambda name: None)
    runner.sim._kernel = None
    runner.extractor._kernel = None


SCENARIOS = {
    "wrench_steps": Scenario(
        "w", 0.25, (PoseStep(0.02, rotation=(0.0, 0.0, 0.4)),
                    PoseStep(0.1, translation=(0.002, 0.0, -0.001))),
        wrench=WrenchProfile(kind="staircase", start=0.03, step_time=0.02, rest_time=0.01,
                             steps_per_axis=1, force_step=2.0, torque_step=0.05)),
    "gravity": Scenario("g", 0.25, gravity_on_at=0.05, compensation_on_at=0.12),
    "sine": Scenario("s", 0.15, wrench=WrenchProfile(kind="sine", frequency=20.0,
                                                      wrench=(1.0, -1.0, 0.5, 0.0, 0.02,
                                                              -0.02))),
}


@pytest.mark.parametrize("mode", ["ipc", "ipc_if"])
@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_run_records_the_same_as_the_python_paths(hand: HandDescription,
                                                  monkeypatch: pytest.MonkeyPatch, mode: str,
                                                  name: str) -> None:
    fast = InProcessRunner(hand, config_overrides={"mode": mode}, record_energy=True)
    rec_fast = fast.run(SCENARIOS[name])
    slow = InProcessRunner(hand, config_overrides={"mode": mode}, record_energy=True)
    _python_paths(slow, monkeypatch)
    _assert_recordings_same(rec_fast, slow.run(SCENARIOS[name]))
    assert rec_fast["contact_count"].sum() > 0
    if name != "gravity":
        assert np.any(rec_fast["external_wrench"] != 0)
    else:
        assert rec_fast["object_gravity"][-1] == 1.0 and rec_fast["compensation"][-1] == 1.0
    # the extractors ended in the same state
    for attr in ("_normals", "_points", "_seen"):
        assert _same(getattr(fast.extractor, attr), getattr(slow.extractor, attr)), attr


@pytest.mark.parametrize("normals", [NormalsConfig(n_fingers=4, noise_std=0.05, seed=3),
                                     NormalsConfig(n_fingers=4, source="geometry")])
def test_run_with_noise_or_geometry_normals(hand: HandDescription,
                                            monkeypatch: pytest.MonkeyPatch,
                                            normals: NormalsConfig) -> None:
    """Noisy or geometric normals take the extractor's own path: still the same run."""
    sc = SCENARIOS["wrench_steps"]
    fast = InProcessRunner(hand, config_overrides={"mode": "ipc_if"}, normals=normals)
    rec_fast = fast.run(sc)
    slow = InProcessRunner(hand, config_overrides={"mode": "ipc_if"}, normals=normals)
    _python_paths(slow, monkeypatch)
    _assert_recordings_same(rec_fast, slow.run(sc))


def test_progress_callback_changing_the_simulation(hand: HandDescription,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """A callback that switches gravity and overwrites the applied wrench between steps:
    the cached values are re-read, as the Python path reads them every step."""
    sc = dataclasses.replace(SCENARIOS["wrench_steps"], duration=0.12)

    def make(python: bool) -> tuple[InProcessRunner, Any]:
        r = InProcessRunner(hand, config_overrides={"mode": "ipc_if"})
        if python:
            _python_paths(r, monkeypatch)

        def progress(k: int, steps: int) -> None:
            if k == 40:
                r.sim.set_object_gravity(True)
            if k % 25 == 10:
                r.sim.set_external_wrench(np.array([0.0, 0.0, 5.0]), np.zeros(3))
        return r, progress

    fast, p_fast = make(False)
    rec_fast = fast.run(sc, progress=p_fast)
    slow, p_slow = make(True)
    _assert_recordings_same(rec_fast, slow.run(sc, progress=p_slow))
    assert rec_fast["object_gravity"][-1] == 1.0 and rec_fast["object_gravity"][0] == 0.0


def test_record_row_equals_the_python_row(hand: HandDescription) -> None:
    """record_row on the outputs of the Python reference tick (fresh arrays, not views of
    one buffer), with a negative-w quaternion case for mat_to_quat's sign rule."""
    from ipc_core.loop import runner_kernel

    r = InProcessRunner(hand, obj=ObjectSpec(), config_overrides={"mode": "ipc_if"})
    sim, ctl = r.sim, r.controller
    ctl._kernel = None
    ctl._fused = None
    out = ctl.compute(sim.q.copy(), sim.qd.copy())
    nj, n = hand.n_joints, hand.n_fingers
    rot_pi = np.diag([1.0, -1.0, -1.0])  # a half turn: mju_mat2Quat's w is 0 or tiny
    for frame_rot in (out.frame_rot, rot_pi, -np.eye(3)):
        o = dataclasses.replace(out, frame_rot=frame_rot)
        dq = mat_to_quat(ctl.rot_des)
        wrench = np.array([0.5, -0.0, 1.0, 0.0, 2.0, -3.0])
        qpos = sim.data.qpos
        obj = sim._obj_qpos
        width = 42 + n + 2 * nj
        row = np.zeros(width)
        wrote = runner_kernel.record_row(
            row, 0.25, qpos, obj, nj, o.frame_pos, o.frame_rot, ctl.pos_des, dq, o.force,
            o.torque, o.quat_error, o.potential, 0.125, wrench, 1.0, 0.0,
            float(o.saturated), o.internal, o.tau)
        assert wrote == width
        ql = qpos.tolist()
        ref = np.array(
            [0.25] + ql[obj:obj + 7] + o.frame_pos.tolist()
            + mat_to_quat(o.frame_rot).tolist() + ctl.pos_des.tolist() + dq.tolist()
            + o.force.tolist() + o.torque.tolist() + o.quat_error.tolist()
            + [o.potential, 0.125] + wrench.tolist() + [1.0, 0.0, float(o.saturated)]
            + o.internal.tolist() + o.tau.tolist() + ql[:nj])
        assert _same(row, ref)
    # shapes that do not fit the row: nothing written, -1
    row = np.full(width, 7.0)
    assert runner_kernel.record_row(
        row, 0.25, sim.data.qpos, sim._obj_qpos, nj, out.frame_pos, out.frame_rot,
        ctl.pos_des, mat_to_quat(ctl.rot_des), out.force, out.torque, out.quat_error,
        out.potential, 0.0, np.zeros(5), 0.0, 0.0, 0.0, out.internal, out.tau) == -1
    assert np.all(row == 7.0)


def test_spied_methods_are_called(hand: HandDescription) -> None:
    """A spy on sim.contacts / extractor.from_contacts (as scripts/reproduce_thesis.py sets
    one) sees every step: the one-call path is only taken when they are the originals."""
    r = InProcessRunner(hand, config_overrides={"mode": "ipc_if"})
    calls = {"contacts": 0, "from_contacts": 0}
    orig_c, orig_n = r.sim.contacts, r.extractor.from_contacts

    def contacts() -> Any:
        calls["contacts"] += 1
        return orig_c()

    def from_contacts(c: Any, stamp: float) -> Any:
        calls["from_contacts"] += 1
        return orig_n(c, stamp)

    r.sim.contacts = contacts  # type: ignore[method-assign]
    r.extractor.from_contacts = from_contacts  # type: ignore[method-assign]
    rec = r.run(Scenario("s", 0.02))
    steps = rec["t"].size
    # one extraction before the loop, then one per step
    assert calls == {"contacts": steps + 1, "from_contacts": steps + 1}
