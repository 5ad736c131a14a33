"""CompiledTick.run's usual tick (the inputs handed to the kernel as they come, the set-point
remembered) gives exactly what its checked conversions give, for any typing of the inputs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ipc_core.control.controller import ControlOutput, IpcController
from ipc_core.jit import load_kernel
from ipc_core.loop.runner import controller_config_for
from ipc_core.model.hand_description import HandDescription
from ipc_core.model.objects import ObjectSpec
from ipc_core.sim.simulation import HandSimulation

tick_kernel = load_kernel("control.tick_kernel")
pytestmark = pytest.mark.skipif(tick_kernel is None, reason="no compiled tick")


def _same(a: ControlOutput, b: ControlOutput) -> None:
    for f in dataclasses.fields(ControlOutput):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()
        else:
            assert x == y or (x != x and y != y), f.name


@pytest.mark.parametrize("mode", ["ipc", "ipc_if"])
def test_odd_inputs_after_a_usual_tick_equal_their_contiguous_copies(
        hand: HandDescription, sim: HandSimulation, mode: str) -> None:
    cfg = controller_config_for(hand, ObjectSpec(), sim.initial, mode=mode)
    ctl = IpcController(hand, cfg)
    q0 = sim.initial.q.copy()
    qd0 = np.linspace(-0.5, 0.5, hand.n_joints)
    n0 = sim.initial.contact_normals.copy()
    p0 = None  # the contact points default to the fingertips
    run = ctl._kernel.run
    status, ref = run(q0, qd0, ctl.pos_des, ctl.rot_des, n0, p0)  # set-point remembered
    assert status == tick_kernel.TickStatus.OK
    assert ctl._kernel._desired_of[0] is ctl.pos_des
    # the usual tick takes the kernel directly: the checked conversions are not called
    converted = []
    orig = ctl._kernel._run_converted

    def spy(*args: object) -> object:
        converted.append(1)
        return orig(*args)

    ctl._kernel._run_converted = spy  # type: ignore[method-assign]
    _same(run(q0, qd0, ctl.pos_des, ctl.rot_des, n0, p0)[1], ref)
    assert not converted
    del ctl._kernel._run_converted
    read_only = n0.copy()
    read_only.flags.writeable = False
    odd = {
        "q strided": (np.stack([q0, q0], axis=1)[:, 0], qd0, n0),
        "qd float32": (q0, qd0.astype(np.float32), n0),
        "qd int": (q0, np.zeros(hand.n_joints, dtype=np.int64), n0),
        "normals read-only": (q0, qd0, read_only),
        "normals Fortran": (q0, qd0, np.asfortranarray(n0)),
    }
    for name, (q, qd, nrm) in odd.items():
        status, out = run(q, qd, ctl.pos_des, ctl.rot_des, nrm, None)
        assert status == tick_kernel.TickStatus.OK, name
        status, exp = run(np.ascontiguousarray(q, dtype=float),
                          np.ascontiguousarray(qd, dtype=float), ctl.pos_des, ctl.rot_des,
                          np.ascontiguousarray(nrm, dtype=float), None)
        _same(out, exp)
    _same(run(q0, qd0, ctl.pos_des, ctl.rot_des, n0, None)[1], ref)
    status, _ = run(q0.tolist(), qd0, ctl.pos_des, ctl.rot_des, n0, None)
    assert status == tick_kernel.TickStatus.NOT_RUN  # the specification decides
    status, _ = run(q0[:-1], qd0, ctl.pos_des, ctl.rot_des, n0, None)
    assert status == tick_kernel.TickStatus.SHAPE_MISMATCH
