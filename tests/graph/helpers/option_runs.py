"""What the tests of a controller option through the node graph share
(tests/graph/test_friction_cone_option.py, test_object_feedback_option.py): a lockstep rotz
with one ``ipc_controller`` parameter set, and its comparison with the in-process runner
given the same option."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

DURATION = 0.4  # [sim s] of rotz: the object turns, so an option that acts shows


def lockstep_rotz(ros_env: dict[str, str], tmp_path: Path, param: str) -> np.ndarray:
    """The trajectory rows of a lockstep IPC-IF rotz through the graph with ``-p param``."""
    from ipc_bringup.cli import options, parser
    from ipc_bringup.graph import run_graph

    traj = tmp_path / "traj.npz"
    opts = options(parser().parse_args([
        "--scenario", "rotz", "--mode", "ipc_if", "--duration", str(DURATION),
        "-p", param, "--trajectory", str(traj), "--quiet", "--timeout", "200"]))
    res = run_graph(opts, ros_env)
    assert res["status"] == "done", res
    return np.asarray(np.load(traj)["traj"])


def rotz_scenario() -> Any:
    from ipc_core.loop.scenario import Scenario, scenario_by_name

    return Scenario("rotz", DURATION, scenario_by_name("rotz").pose_steps)


def assert_graph_equals_runner(got: np.ndarray, rec: Any, plain: Any, nj: int,
                               label: str) -> None:
    """The graph's rows equal the runner's recording ``rec`` bit for bit (object position,
    joint angles), and the option acts: the runner without it (``plain``) differs."""
    k = len(rec["t"])
    assert got.shape[0] >= k, f"graph produced {got.shape[0]} states, runner {k}"
    assert np.abs(plain["q"] - rec["q"]).max() > 1e-6
    diffs = {
        "object_pos": np.abs(got[:k, 1:4] - rec["object_pos"]).max(),
        "q": np.abs(got[:k, 8:8 + nj] - rec["q"]).max(),
    }
    print(f"max abs differences graph vs runner ({label}):", diffs)
    for name, d in diffs.items():
        assert d == 0.0, f"{name}: max abs difference {d:.3g}"
