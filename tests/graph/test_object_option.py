"""``--object``: a lockstep graph run with another object (a cylinder, set on every node
that places or models it through GraphOptions.object, as ``scripts/launch.py --object``
does) equals the in-process runner given the same specification, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from ipc_bringup.cli import options, parser
from ipc_bringup.graph import run_graph

pytestmark = pytest.mark.graph

DURATION = 0.4
SPEC = "cylinder:0.5:0.6:0.6"


def test_lockstep_graph_with_an_object_spec_equals_the_runner(ros_env: dict[str, str],
                                                              tmp_path) -> None:
    from ipc_core.loop.runner import InProcessRunner
    from ipc_core.loop.scenario import Scenario, scenario_by_name

    traj = tmp_path / "traj.npz"
    opts = options(parser().parse_args([
        "--scenario", "rotz", "--duration", str(DURATION), "--object", SPEC,
        "--trajectory", str(traj), "--quiet", "--timeout", "200"]))
    res = run_graph(opts, ros_env)
    assert res["status"] == "done", res
    got = np.load(traj)["traj"]

    runner = InProcessRunner(obj=SPEC)
    rec = runner.run(Scenario("rotz", DURATION, scenario_by_name("rotz").pose_steps))
    k = len(rec["t"])
    nj = runner.hand.n_joints
    assert got.shape[0] >= k, f"graph produced {got.shape[0]} states, runner {k}"
    diffs = {
        "t": np.abs(got[:k, 0] - rec["t"]).max(),
        "object_pos": np.abs(got[:k, 1:4] - rec["object_pos"]).max(),
        "object_quat": np.abs(got[:k, 4:8] - rec["object_quat"]).max(),
        "q": np.abs(got[:k, 8:8 + nj] - rec["q"]).max(),
    }
    print("max abs differences graph vs runner (cylinder):", diffs)
    # the cylinder, not the default sphere: its initial grasp differs from the sphere's
    sphere = InProcessRunner()
    assert np.abs(sphere.sim.q - runner.sim.q).max() > 1e-3
    assert abs(rec["object_quat"][-1][3]) > 0.1  # it turned
    for name, d in diffs.items():
        assert d == 0.0, f"{name}: max abs difference {d:.3g}"
