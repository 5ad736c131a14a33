"""Object-pose feedback through the node graph: ``ipc_controller``'s ``object_feedback``
parameter subscribes ``hand_sim/object_pose``, the poses pair with the states as the
normals do, and a lockstep run equals the in-process runner given the same option, bit for
bit (rotz: the fingertips roll while the object turns, so the correction acts and a pose
that did not arrive, or arrived for another state, would show)."""

from __future__ import annotations

import pytest
from helpers.option_runs import assert_graph_equals_runner, lockstep_rotz, rotz_scenario

from ipc_bringup.cli import options, parser
from ipc_bringup.graph import run_graph

pytestmark = pytest.mark.graph


def test_lockstep_graph_with_object_feedback_equals_the_runner(
        ros_env: dict[str, str], tmp_path) -> None:
    from ipc_core.loop.controller_loop import ControllerLoopConfig
    from ipc_core.loop.runner import InProcessRunner
    from ipc_core.model.hand_description import thesis_hand

    got = lockstep_rotz(ros_env, tmp_path, "ipc_controller:object_feedback:=true")
    scenario = rotz_scenario()
    hand = thesis_hand()
    runner = InProcessRunner(hand, config_overrides={"mode": "ipc_if"},
                             loop_config=ControllerLoopConfig.for_hand(
                                 hand, object_feedback=True))
    rec = runner.run(scenario)
    assert runner.controller_loop is not None
    assert runner.controller_loop.health.events.get("object_pose_stale", 0) == 0
    plain = InProcessRunner(config_overrides={"mode": "ipc_if"}).run(scenario)
    assert_graph_equals_runner(got, rec, plain, runner.hand.n_joints, "object_feedback")


def test_realtime_graph_pairs_the_object_poses_with_the_states(
        ros_env: dict[str, str]) -> None:
    """Real time at speed 1.0 (latest pairing, best-effort inputs, a real driver's set-up):
    the controller pairs hand_sim's object pose with nearly every state. A pose stream that
    did not reach it, or never paired, would count one object_pose_stale per tick (about 3000
    in this run); the start, before the first pose and frame, counts a few."""
    import ast
    import os
    import re

    opts = options(parser().parse_args([
        "--scenario", "rotz", "--mode", "ipc_if", "--sim-mode", "realtime",
        "--speed-factor", "1.0", "--duration", "2", "-p",
        "ipc_controller:object_feedback:=true", "--quiet", "--timeout", "120"]))
    res = run_graph(opts, ros_env)
    assert res["status"] == "done", res
    with open(os.path.join(res["logs"], "ipc_controller.log")) as fh:
        log = fh.read()
    m = re.search(r"\[ipc_controller\] (\d+) ticks, .* events (\{[^}]*\})", log)
    assert m is not None, log[-2000:]
    ticks, events = int(m.group(1)), ast.literal_eval(m.group(2))
    print("ticks", ticks, "events", events)
    assert ticks > 1000
    missed = events.get("object_pose_stale", 0) + events.get("object_feedback_skipped", 0)
    assert missed <= 0.01 * ticks, events
    assert events.get("object_feedback_clamped", 0) == 0, events
