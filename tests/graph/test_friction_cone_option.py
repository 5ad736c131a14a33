"""The IPC-IF friction-cone squeeze through the node graph: ``ipc_controller``'s
``internal_force_mode`` parameter reaches the core, and a lockstep run with it equals the
in-process runner given the same option, bit for bit (rotz: the option scales the squeeze
there, so a parameter that did not arrive would show)."""

from __future__ import annotations

import numpy as np
import pytest

from ipc_bringup.cli import options, parser
from ipc_bringup.graph import run_graph

pytestmark = pytest.mark.graph

DURATION = 0.4


def test_lockstep_graph_with_the_friction_cone_mode_equals_the_runner(
        ros_env: dict[str, str], tmp_path) -> None:
    from ipc_core.loop.runner import InProcessRunner
    from ipc_core.loop.scenario import Scenario, scenario_by_name

    traj = tmp_path / "traj.npz"
    opts = options(parser().parse_args([
        "--scenario", "rotz", "--mode", "ipc_if", "--duration", str(DURATION),
        "-p", "ipc_controller:internal_force_mode:=friction_cone",
        "--trajectory", str(traj), "--quiet", "--timeout", "200"]))
    res = run_graph(opts, ros_env)
    assert res["status"] == "done", res
    got = np.load(traj)["traj"]

    scenario = Scenario("rotz", DURATION, scenario_by_name("rotz").pose_steps)
    cone = InProcessRunner(config_overrides={"mode": "ipc_if",
                                             "internal_force_mode": "friction_cone"})
    rec = cone.run(scenario)
    fixed = InProcessRunner(config_overrides={"mode": "ipc_if"}).run(scenario)
    k = len(rec["t"])
    nj = cone.hand.n_joints
    assert got.shape[0] >= k, f"graph produced {got.shape[0]} states, runner {k}"
    # the option acts in this run: the fixed squeeze gives other joint angles
    assert np.abs(fixed["q"] - rec["q"]).max() > 1e-6
    diffs = {
        "object_pos": np.abs(got[:k, 1:4] - rec["object_pos"]).max(),
        "q": np.abs(got[:k, 8:8 + nj] - rec["q"]).max(),
    }
    print("max abs differences graph vs runner (friction_cone):", diffs)
    for name, d in diffs.items():
        assert d == 0.0, f"{name}: max abs difference {d:.3g}"
