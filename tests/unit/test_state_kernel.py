"""state_kernel.bad_state (the simulation loop's check after each step, one compiled call)
equals HandSimulation.bad_state_reference exactly, on finite and non-finite states and with
MuJoCo's bad-state warnings counted."""

from __future__ import annotations

import numpy as np
import pytest

from ipc_core.jit import jit_disabled
from ipc_core.model.hand_description import HandDescription
from ipc_core.model.objects import ObjectSpec
from ipc_core.sim.simulation import BAD_STATE_WARNINGS, HandSimulation

state_kernel = pytest.importorskip("ipc_core.sim.state_kernel")


@pytest.mark.skipif(jit_disabled(), reason="IPC_CORE_NO_JIT: the reference runs")
def test_kernel_equals_the_reference(hand: HandDescription) -> None:
    sim = HandSimulation(hand, ObjectSpec())
    assert sim._state_kernel is not None
    d = sim.data
    rng = np.random.default_rng(21)
    checked = 0
    for _ in range(20):
        sim.step(rng.normal(scale=0.05, size=hand.n_joints))
        assert sim.bad_state() == sim.bad_state_reference() == 0
        checked += 1
    saved = (d.qpos.copy(), d.qvel.copy())
    for arr, size in ((d.qpos, d.qpos.size), (d.qvel, d.qvel.size)):
        for i in (0, size // 2, size - 1):
            for bad in (np.nan, np.inf, -np.inf):
                old = arr[i]
                arr[i] = bad
                assert sim.bad_state() == sim.bad_state_reference() == -1
                arr[i] = old
                checked += 1
    d.qpos[:], d.qvel[:] = saved
    for k, slot in enumerate(BAD_STATE_WARNINGS):
        d.warning[slot].number = k + 2
        assert sim.bad_state() == sim.bad_state_reference() == sum(range(2, k + 3))
    d.warning[0].number = 100  # not a bad-state warning: the count stays 2 + 3 + 4
    assert sim.bad_state() == sim.bad_state_reference() == 9
    assert checked > 30


def test_a_short_warning_table_takes_the_reference() -> None:
    q = np.zeros(3)
    assert state_kernel.bad_state(q, q, np.zeros(2, dtype=np.int32)) == -2
    q[1] = np.nan
    assert state_kernel.bad_state(q, np.zeros(2), np.zeros(8, dtype=np.int32)) == -1
