"""HandSimulation.prepare_step + step (mj_step1 / mj_step2) equals mj_step bit for bit."""

from __future__ import annotations

import numpy as np

from ipc_core.control.controller import IpcController
from ipc_core.loop.runner import controller_config_for
from ipc_core.model.grasp import solve_initial_grasp
from ipc_core.model.hand_description import thesis_hand
from ipc_core.model.objects import ObjectSpec
from ipc_core.sim.simulation import HandSimulation


def test_prepared_steps_equal_plain_steps_through_gravity_wrench_and_state_changes() -> None:
    hand, obj = thesis_hand(), ObjectSpec("sphere", (0.27,), 0.8)
    plain, split = HandSimulation(hand, obj), HandSimulation(hand, obj)
    ctl = IpcController(hand, controller_config_for(hand, obj, solve_initial_grasp(hand, obj),
                                                    mode="ipc"))
    checkpoint = None
    for k in range(1200):
        tau = ctl.compute(split.q.copy(), split.qd.copy(), None, None).tau
        if k == 300:  # changes between prepare and step, as hand_sim makes them
            for s in (plain, split):
                s.set_object_gravity(True)
        if k in (400, 401):
            for s in (plain, split):
                s.set_external_wrench(np.array([0.005 * k, 0, 0]), np.array([0, 0.1, 0]))
        if k == 600:
            checkpoint = plain.get_state()
        if k == 800:
            for s in (plain, split):
                s.set_state(checkpoint)
        plain.step(tau)
        split.step(tau)
        assert split.data.ncon == plain.data.ncon
        if k > 0:
            # what hand_sim publishes with the state, read before the next prepare
            assert np.array_equal(split.contacts().force_normal, plain.contacts().force_normal)
        split.prepare_step()
        if k % 7 == 0:
            split.prepare_step()  # a handshake re-publish prepares twice: idempotent
        assert np.array_equal(split.data.qpos, plain.data.qpos), k
        assert np.array_equal(split.data.qvel, plain.data.qvel), k
    assert plain.data.ncon > 0  # the grasp held: the constraint solver was exercised
