"""The IPC-IF friction-cone squeeze through the node graph: ``ipc_controller``'s
``internal_force_mode`` parameter reaches the core, and a lockstep run with it equals the
in-process runner given the same option, bit for bit (rotz: the option scales the squeeze
there, so a parameter that did not arrive would show)."""

from __future__ import annotations

import pytest
from helpers.option_runs import assert_graph_equals_runner, lockstep_rotz, rotz_scenario

pytestmark = pytest.mark.graph


def test_lockstep_graph_with_the_friction_cone_mode_equals_the_runner(
        ros_env: dict[str, str], tmp_path) -> None:
    from ipc_core.loop.runner import InProcessRunner

    got = lockstep_rotz(ros_env, tmp_path, "ipc_controller:internal_force_mode:=friction_cone")
    scenario = rotz_scenario()
    cone = InProcessRunner(config_overrides={"mode": "ipc_if",
                                             "internal_force_mode": "friction_cone"})
    rec = cone.run(scenario)
    fixed = InProcessRunner(config_overrides={"mode": "ipc_if"}).run(scenario)
    assert_graph_equals_runner(got, rec, fixed, cone.hand.n_joints, "friction_cone")
