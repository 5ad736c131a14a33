"""Runner == graph in lockstep, bit for bit, in a run where the controller's fallbacks fire.

The built-in scenario ``fallbacks`` drops finger 0's normal for 50 states (the normals
stage plays it: the runner's extractor step and the ``surface_normals`` node), with a
normals max age shorter than 50 steps, so IPC-IF first holds the last normals, then falls
back to the IPC springs, then resumes; then a pose step saturates the joint torques. Both
backends run the same ControllerLoop and SimulationLoop, so the trajectories must agree
exactly, and both must report the same fallbacks.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.graph

MAX_AGE = 0.02  # [sim s] 30 steps of the thesis hand: shorter than the 50-step dropout
BOUND = 0.0


def _controller_report(log: Path) -> tuple[dict[str, int], dict[str, int]]:
    """(fallback activations, events) from ipc_controller's exit line."""
    text = log.read_text(encoding="utf-8", errors="replace")
    m = re.search(r"fallback activations (\{.*?\}), events (\{.*?\})", text)
    assert m is not None, f"no exit report in the controller's log:\n{text[-2000:]}"
    return ast.literal_eval(m.group(1)), ast.literal_eval(m.group(2))


def test_lockstep_graph_equals_runner_with_fallbacks(ros_env: dict[str, str],
                                                     tmp_path: Path) -> None:
    from ipc_bringup.graph import GraphOptions, run_graph
    from ipc_core.loop.controller_loop import ControllerLoopConfig
    from ipc_core.loop.runner import InProcessRunner
    from ipc_core.loop.scenario import scenario_by_name
    from ipc_core.model.hand_description import thesis_hand

    scenario = scenario_by_name("fallbacks")
    traj = tmp_path / "traj.npz"
    opts = GraphOptions(
        scenario="fallbacks", mode="ipc_if", trajectory_file=str(traj), quiet=True,
        timeout=300.0,
        params={"ipc_controller": [f"normals_max_age:={MAX_AGE!r}"],
                "surface_normals": ["scenario:=fallbacks"]})
    res = run_graph(opts, ros_env)
    assert res["status"] == "done", res
    got = np.load(traj)["traj"]
    graph_fallbacks, graph_events = _controller_report(Path(res["logs"]) / "ipc_controller.log")

    runner = InProcessRunner(config_overrides={"mode": "ipc_if"}, loop_config=(
        ControllerLoopConfig.for_hand(thesis_hand(), normals_max_age=MAX_AGE)))
    rec = runner.run(scenario)

    # the fallbacks really fired in the runner: held normals, then the springs (the dropout
    # outlasts the max age), both ended; the pose step saturated the torques
    held, springs = np.flatnonzero(rec["normals_held"]), np.flatnonzero(rec["ipc_springs"])
    assert int(rec["contact_lost"].sum()) == 50, "the dropout covers 50 states"
    assert held.size > 0 and springs.size > 0, (held.size, springs.size)
    assert held[-1] < springs[0], "the springs follow the held normals"
    assert rec["ipc_springs"][-1] == 0.0 and rec["normals_held"][-1] == 0.0
    assert int(rec["saturated"].sum()) > 0
    fb, ev = rec.meta["fallback_activations"], rec.meta["events"]
    assert fb["normals_held"] == 1 and fb["ipc_springs"] == 1, fb
    assert ev["torque_saturated"] == int(rec["saturated"].sum())
    # ... and the same in the graph's controller
    for name in ("normals_held", "ipc_springs", "contact_lost"):
        assert graph_fallbacks.get(name) == fb[name], (name, graph_fallbacks, fb)
    assert graph_events.get("torque_saturated") == ev["torque_saturated"], (graph_events, ev)

    k = len(rec["t"])
    assert got.shape[0] >= k, f"graph produced {got.shape[0]} states, runner {k}"
    diffs = {
        "t": np.abs(got[:k, 0] - rec["t"]).max(),
        "object_pos": np.abs(got[:k, 1:4] - rec["object_pos"]).max(),
        "object_quat": np.abs(got[:k, 4:8] - rec["object_quat"]).max(),
        "q": np.abs(got[:k, 8:24] - rec["q"]).max(),
    }
    print("max abs differences graph vs runner:", diffs)
    # the same float64 operations in the same order on both sides, the fallbacks included
    for name, d in diffs.items():
        assert d <= BOUND, f"{name}: max abs difference {d:.3g} > {BOUND}"
