"""A lockstep run through the ROS graph equals the in-process runner (same loop order)."""

from __future__ import annotations

import numpy as np
import pytest

from ipc_bringup.graph import GraphOptions, run_graph

pytestmark = pytest.mark.graph

DURATION = 2.0
BOUND = 1e-9


def test_lockstep_graph_equals_in_process_runner(ros_env: dict[str, str], tmp_path) -> None:
    from ipc_core.loop.runner import InProcessRunner
    from ipc_core.loop.scenario import Scenario, scenario_by_name

    traj = tmp_path / "traj.npz"
    opts = GraphOptions(scenario="rotz", mode="ipc_if", duration=DURATION,
                        trajectory_file=str(traj), quiet=True, timeout=200.0)
    res = run_graph(opts, ros_env)
    assert res["status"] == "done", res
    got = np.load(traj)["traj"]

    rotz = scenario_by_name("rotz")
    rec = InProcessRunner().run(Scenario("rotz", DURATION, rotz.pose_steps))
    k = len(rec["t"])
    assert got.shape[0] >= k, f"graph produced {got.shape[0]} states, runner {k}"
    diffs = {
        "t": np.abs(got[:k, 0] - rec["t"]).max(),
        "object_pos": np.abs(got[:k, 1:4] - rec["object_pos"]).max(),
        "object_quat": np.abs(got[:k, 4:8] - rec["object_quat"]).max(),
        "q": np.abs(got[:k, 8:24] - rec["q"]).max(),
    }
    print("max abs differences graph vs runner:", diffs)
    # the object really moved (the run is not trivially equal)
    assert abs(rec["object_quat"][-1][3]) > 0.1
    # Both backends do the same float64 operations in the same order (q, qd, contacts and
    # normals cross DDS as float64 bit-exactly), so the difference is expected to be 0.0.
    # The only possible cause of a difference is a scenario event time within 1 ns of a
    # step time (the graph evaluates events at the ns-rounded stamp); none is here.
    for name, d in diffs.items():
        assert d <= BOUND, f"{name}: max abs difference {d:.3g} > {BOUND}"
