"""Namespaces: two whole graphs in one ROS domain run at once without cross-talk."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ipc_bringup.graph import (
    GLOBAL_TOPICS,
    TOPICS,
    GraphOptions,
    node_commands,
    normalize_namespace,
    run_graph,
    topic_name,
)

pytestmark = pytest.mark.graph

DURATION = 1.0
BOUND = 1e-9  # as tests/graph/test_equivalence.py: the same float64 operations in order
# two graphs that differ in scenario and control law, so a message of one reaching the
# other would change its trajectory
GRAPHS = {"left": ("rotz", "ipc_if"), "right": ("tranx", "ipc")}


def test_namespace_validation_names_the_field() -> None:
    assert normalize_namespace("left") == "/left"
    assert normalize_namespace("/a/b_2/") == "/a/b_2"
    assert normalize_namespace("") == ""
    for bad in ("2left", "a//b", "le-ft", "a b"):
        with pytest.raises(ValueError, match="GraphOptions.namespace"):
            GraphOptions(namespace=bad)


def test_node_commands_move_every_node_and_the_clock_into_the_namespace() -> None:
    cmds = node_commands(GraphOptions(namespace="left"))
    for name, cmd in cmds.items():
        args = cmd[cmd.index("--ros-args"):]
        remaps = [args[i + 1] for i, a in enumerate(args) if a == "-r"]
        assert "__ns:=/left" in remaps, name
        assert "/clock:=/left/clock" in remaps, name
    root = node_commands(GraphOptions())
    assert not any(a.startswith(("__ns:=", "/clock:=")) for cmd in root.values() for a in cmd)
    assert topic_name("/joint_states", "left") == "/left/joint_states"
    assert topic_name("/clock", "left") == "/left/clock"
    assert topic_name("/diagnostics", "left") == "/diagnostics"
    assert topic_name("/joint_states", "") == "/joint_states"


def _bag_topics(bag: Path) -> tuple[dict[str, int], dict[str, Any]]:
    """Message count per topic, and the diagnostic status names, of a bag (rosbags)."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    counts: dict[str, int] = {}
    names: set[str] = set()
    with Reader(bag) as reader:
        for conn in reader.connections:
            counts.setdefault(conn.topic, 0)
        for conn, _t, raw in reader.messages():
            counts[conn.topic] += 1
            if conn.topic == "/diagnostics":
                names.update(s.name for s in ts.deserialize_cdr(raw, conn.msgtype).status)
    return counts, {"status_names": names}


def test_two_namespaced_graphs_in_one_domain_run_together_and_equal_the_runner(
        ros_env: dict[str, str], tmp_path: Path) -> None:
    from ipc_core.loop.runner import InProcessRunner
    from ipc_core.loop.scenario import Scenario, scenario_by_name

    results: dict[str, dict[str, Any]] = {}
    start = threading.Barrier(len(GRAPHS))

    def run(ns: str, scenario: str, mode: str) -> None:
        opts = GraphOptions(scenario=scenario, mode=mode, duration=DURATION, namespace=ns,
                            trajectory_file=str(tmp_path / f"{ns}.npz"),
                            record=str(tmp_path / ns / "bag"), markers_every=0, quiet=True,
                            timeout=300.0)
        start.wait(timeout=60.0)  # both graphs start together, in the same domain
        try:
            results[ns] = run_graph(opts, ros_env)
        except Exception as exc:  # noqa: BLE001 - reported by the assertion below
            results[ns] = {"status": "raised", "error": repr(exc)}

    threads = [threading.Thread(target=run, args=(ns, *sg), daemon=True)
               for ns, sg in GRAPHS.items()]
    for th in threads:
        th.start()
    for th in threads:
        th.join(timeout=400.0)
    assert not any(th.is_alive() for th in threads), "a graph run did not end"
    for ns in GRAPHS:
        assert results[ns]["status"] == "done", (ns, results[ns])

    runner_traj = {}
    for ns, (scenario, mode) in GRAPHS.items():
        res = results[ns]
        # every node of this graph ran under /ns
        for cmd in res["commands"].values():
            assert f"__ns:=/{ns}" in cmd
        # the bag holds this graph's topics under /ns (the global ones as they are) and
        # nothing of the other graph; the state count is this simulator's alone
        counts, info = _bag_topics(tmp_path / ns / "bag")
        assert set(counts) == {topic_name(t, ns) for t in TOPICS}
        assert all(t.startswith(f"/{ns}/") for t in counts if t not in GLOBAL_TOPICS)
        published = res["stats"]["published"]
        for topic in ("/joint_states", "/clock", "/hand_sim/contacts"):
            assert counts[topic_name(topic, ns)] == published[topic], (ns, topic)
        assert counts[f"/{ns}/effort_controller/commands"] <= published["/joint_states"]
        # /diagnostics is one topic for both hands; the status names carry the namespace
        own = {n for n in info["status_names"] if n.startswith(f"{ns}/")}
        assert f"{ns}/hand_sim" in own, info["status_names"]
        assert all(n.split("/")[0] in GRAPHS for n in info["status_names"])

        got = np.load(tmp_path / f"{ns}.npz")["traj"]
        base = scenario_by_name(scenario)
        rec = InProcessRunner(config_overrides={"mode": mode}).run(
            Scenario(scenario, DURATION, base.pose_steps))
        k = len(rec["t"])
        assert got.shape[0] >= k, f"{ns}: graph produced {got.shape[0]} states, runner {k}"
        diffs = {
            "t": np.abs(got[:k, 0] - rec["t"]).max(),
            "object_pos": np.abs(got[:k, 1:4] - rec["object_pos"]).max(),
            "object_quat": np.abs(got[:k, 4:8] - rec["object_quat"]).max(),
            "q": np.abs(got[:k, 8:24] - rec["q"]).max(),
        }
        print(f"{ns}: max abs differences graph vs runner:", diffs)
        for name, d in diffs.items():
            assert d <= BOUND, f"{ns} {name}: max abs difference {d:.3g} > {BOUND}"
        runner_traj[ns] = rec
    # the two runs differ far beyond the bound, so equality with their own runner means
    # that neither took the other's messages
    left, right = runner_traj["left"], runner_traj["right"]
    assert np.abs(left["object_pos"] - right["object_pos"]).max() > 1e3 * BOUND
    assert np.abs(left["q"] - right["q"]).max() > 1e3 * BOUND
