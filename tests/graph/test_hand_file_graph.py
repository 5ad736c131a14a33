"""The ROS graph with another hand than the thesis's: a lockstep run equals the in-process
runner, as tests/graph/test_equivalence.py shows for the thesis hand. The hand is given as
a hand file (a path: the tripod, three fingers of three joints, tests/unit/test_third_hand.py)
or as a shipped name (the SI DLR Hand II), with no object parameters: every node takes the
hand's default object (the runner's default) and the gains scaled to the hand."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from ipc_bringup.graph import GraphOptions, node_commands, run_graph

pytestmark = pytest.mark.graph

DURATION = 1.0
BOUND = 1e-9


def _graph_equals_runner(hand_arg: str, env: dict[str, str], tmp_path: Path) -> None:
    from ipc_core.loop.runner import InProcessRunner
    from ipc_core.loop.scenario import Scenario, scenario_by_name
    from ipc_core.model.hand_description import hand_by_name

    traj = tmp_path / "traj.npz"
    opts = GraphOptions(hand=hand_arg, scenario="rotz", mode="ipc_if", duration=DURATION,
                        trajectory_file=str(traj), quiet=True, timeout=200.0)
    # nothing but the hand is given: no node gets an object parameter
    for argv in node_commands(opts).values():
        assert not any(a.startswith("object_") for a in argv), argv
    res = run_graph(opts, env)
    assert res["status"] == "done", res
    got = np.load(traj)["traj"]

    hand = hand_by_name(hand_arg)
    nj = hand.n_joints
    rotz = scenario_by_name("rotz", hand.length_unit)  # as the nodes scale it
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
    print(f"{hand.name}: max abs differences graph vs runner:", diffs)
    assert abs(rec["object_quat"][-1][3]) > 0.1  # the object turned
    for name, d in diffs.items():
        assert d <= BOUND, f"{name}: max abs difference {d:.3g} > {BOUND}"


def test_lockstep_graph_with_a_hand_file_equals_in_process_runner(
        ros_env: dict[str, str], tmp_path: Path) -> None:
    from ipc_core.model.hand_description import shipped_hand_file

    # the hand file and its model copied elsewhere: every node finds the model from the file
    src = shipped_hand_file("tripod").parent
    for name in ("tripod.yaml", "tripod.xml"):
        shutil.copy(src / name, tmp_path / name)
    _graph_equals_runner(str(tmp_path / "tripod.yaml"), ros_env, tmp_path)


def test_lockstep_graph_with_dlr_hand2_equals_in_process_runner(
        ros_env: dict[str, str], tmp_path: Path) -> None:
    """The SI hand: its 40.5 mm / 60 g sphere, its scaled gains, 1 ms steps."""
    from ipc_core.model.hand_description import hand_by_name
    from ipc_core.model.scales import default_object

    obj = default_object(hand_by_name("dlr_hand2"))
    assert obj.size == (0.02025,) and obj.mass == 0.06  # not the thesis's sphere
    _graph_equals_runner("dlr_hand2", ros_env, tmp_path)
