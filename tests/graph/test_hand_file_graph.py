"""The ROS graph with a hand given as a hand file (a path): a lockstep run of the tripod
(three fingers of three joints, tests/unit/test_third_hand.py) equals the in-process
runner, as tests/graph/test_equivalence.py shows for the thesis hand."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from ipc_bringup.graph import GraphOptions, run_graph

pytestmark = pytest.mark.graph

DURATION = 1.0
BOUND = 1e-9


def test_lockstep_graph_with_a_hand_file_equals_in_process_runner(
        ros_env: dict[str, str], tmp_path) -> None:
    from ipc_core.loop.runner import InProcessRunner
    from ipc_core.loop.scenario import Scenario, scenario_by_name
    from ipc_core.model.hand_description import hand_by_name, shipped_hand_file

    # the hand file and its model copied elsewhere: every node finds the model from the file
    src = shipped_hand_file("tripod").parent
    for name in ("tripod.yaml", "tripod.xml"):
        shutil.copy(src / name, tmp_path / name)
    path = str(tmp_path / "tripod.yaml")
    traj = tmp_path / "traj.npz"
    opts = GraphOptions(hand=path, scenario="rotz", mode="ipc_if", duration=DURATION,
                        trajectory_file=str(traj), quiet=True, timeout=200.0)
    res = run_graph(opts, ros_env)
    assert res["status"] == "done", res
    got = np.load(traj)["traj"]

    hand = hand_by_name(path)
    nj = hand.n_joints
    rotz = scenario_by_name("rotz")
    rec = InProcessRunner(hand).run(Scenario("rotz", DURATION, rotz.pose_steps))
    k = len(rec["t"])
    assert got.shape[0] >= k, f"graph produced {got.shape[0]} states, runner {k}"
    assert got.shape[1] == 8 + 2 * nj
    diffs = {
        "t": np.abs(got[:k, 0] - rec["t"]).max(),
        "object_pos": np.abs(got[:k, 1:4] - rec["object_pos"]).max(),
        "object_quat": np.abs(got[:k, 4:8] - rec["object_quat"]).max(),
        "q": np.abs(got[:k, 8:8 + nj] - rec["q"]).max(),
    }
    print("max abs differences graph vs runner:", diffs)
    assert abs(rec["object_quat"][-1][3]) > 0.1  # the object turned
    for name, d in diffs.items():
        assert d <= BOUND, f"{name}: max abs difference {d:.3g} > {BOUND}"
