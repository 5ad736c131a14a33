"""run_scenario_ros: a Scenario object through the graph (lockstep, bag) equals the runner."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ipc_bringup.experiments import run_scenario_ros

pytestmark = pytest.mark.graph

DURATION = 0.3
BOUND = 1e-9


def test_run_scenario_ros_equals_in_process_runner(ros_env: dict[str, str],
                                                   tmp_path: Path) -> None:
    from ipc_core.loop.runner import InProcessRunner
    from ipc_core.loop.scenario import PoseStep, Scenario

    # rotz, with its step early enough to act within the short run
    scen = Scenario("rotz_short", DURATION, (PoseStep(0.05, rotation=(0.0, 0.0, 0.6)),))
    got = run_scenario_ros(scen, "ipc_if", tmp_path, env=ros_env)
    assert (tmp_path / "bag" / "metadata.yaml").exists()
    assert (tmp_path / "recording.npz").exists()
    rec = InProcessRunner(config_overrides={"mode": "ipc_if"}).run(scen).arrays
    k = len(rec["t"])
    for key in ("t", "object_pos", "object_quat", "frame_pos", "frame_quat", "desired_pos",
                "desired_quat", "force", "torque", "internal", "tau", "q",
                "external_wrench", "object_gravity", "compensation", "contact_count",
                "contact_force"):
        assert got[key].shape == rec[key].shape, (key, got[key].shape, rec[key].shape)
    diffs = {key: float(np.abs(got[key] - rec[key]).max())
             for key in ("t", "object_pos", "object_quat", "frame_pos", "frame_quat", "q",
                         "force", "torque", "internal", "tau", "contact_count",
                         "contact_force", "external_wrench")}
    print("max abs differences run_scenario_ros vs runner:", diffs, "rows", k)
    assert np.abs(got["desired_pos"] - rec["desired_pos"]).max() < 1e-12
    assert np.abs(got["desired_quat"] - rec["desired_quat"]).max() < 1e-12
    # the frame really turned towards the step
    assert abs(rec["frame_quat"][-1][3]) > 0.01
    for key, d in diffs.items():
        assert d <= BOUND, f"{key}: max abs difference {d:.3g} > {BOUND}"
