"""Bags: every topic recorded, counts match, messages deserialize; SIGINT leaves a good bag."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

from ipc_bringup.graph import TOPICS, GraphOptions, run_graph

pytestmark = pytest.mark.graph
REPO = Path(__file__).resolve().parents[2]


def _read_bag(path: Path) -> tuple[dict[str, int], dict[str, str]]:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    counts: dict[str, int] = {}
    types: dict[str, str] = {}
    with Reader(path) as reader:
        for conn in reader.connections:
            counts.setdefault(conn.topic, 0)
            types[conn.topic] = conn.msgtype
        for conn, _t, raw in reader.messages():
            ts.deserialize_cdr(raw, conn.msgtype)  # raises if the CDR is not readable
            counts[conn.topic] += 1
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9
    assert meta["storage_identifier"] == "mcap"
    per_topic = {t["topic_metadata"]["name"]: t["message_count"]
                 for t in meta["topics_with_message_count"]}
    for topic, n in counts.items():
        assert per_topic[topic] == n, f"{topic}: metadata says {per_topic[topic]}, read {n}"
    return counts, types


def test_recorded_bag_is_complete(ros_env: dict[str, str], tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    opts = GraphOptions(scenario="rotz", duration=0.3, record=str(bag), quiet=True,
                        timeout=120.0)
    res = run_graph(opts, ros_env)
    assert res["status"] == "done", res
    counts, types = _read_bag(bag)
    assert set(counts) == set(TOPICS), "every topic of the graph is in the bag"
    assert types == TOPICS
    st = res["stats"]
    for topic, published in st["published"].items():
        assert counts[topic] == published, f"{topic}: bag {counts[topic]} != published {published}"
    states = st["published"]["/joint_states"]
    # states 0..steps, the final one too, plus state 0 again for every lockstep handshake
    # period that passed before the first command (a slow start on a loaded machine)
    assert states == st["steps"] + 1 + st["handshake_republished"]
    # one command per state (the final one is answered too; a re-published state 0 that
    # reached the controller is answered again with the same command), one tick's
    # diagnostics per distinct state, one normals cloud per contacts cloud
    assert st["steps"] + 1 <= counts["/effort_controller/commands"] <= states
    # the normals node answers every contacts cloud it receives, the re-published state 0 of
    # a slow start-up too, except those sent before its subscription had matched
    handshake = st["handshake_republished"]
    assert counts["/hand_sim/contacts"] - handshake <= counts["/surface_normals"] \
        <= counts["/hand_sim/contacts"]
    assert counts["/ipc_controller/virtual_frame"] == st["steps"] + 1
    # kind none: one zero wrench, answered again for every re-published state 0 (its clock)
    assert 1 <= counts["/hand_sim/external_wrench"] <= 1 + st["handshake_republished"]
    assert counts == res["recorded"]


STEPS = re.compile(r"\[hand_sim\]: t=[0-9.]+s steps=(\d+)")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_bag_stopped_by_signal_is_complete(ros_env: dict[str, str], tmp_path: Path,
                                           sig: signal.Signals) -> None:
    """A bag being recorded when the launcher gets SIGINT or SIGTERM is closed properly."""
    bag = tmp_path / "bag"
    proc = subprocess.Popen([sys.executable, str(REPO / "scripts" / "launch.py"),
                             "--scenario", "hold", "--duration", "100", "--record", str(bag)],
                            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
    reader.start()
    try:
        # signal once the lockstep loop is running (hand_sim's progress report says so),
        # however long the start-up took on a loaded machine
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and proc.poll() is None and not any(
                int(m.group(1)) >= 50 for m in map(STEPS.search, list(lines)) if m):
            time.sleep(0.2)
        time.sleep(0.5)
        proc.send_signal(sig)
        proc.wait(timeout=40)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(timeout=10)
    out = "".join(lines)
    assert proc.returncode == 0, out
    assert "status: interrupted" in out
    counts, _ = _read_bag(bag)  # every message deserializes, metadata counts match
    assert counts["/joint_states"] > 10, counts
    # complete up to the last message: every state recorded was answered (lockstep), but
    # for the last one or two in flight and the re-published state 0 of a slow start-up
    # (lockstep handshake) that reached the recorder before the controller was listening
    found = re.search(r"handshake re-publishes (\d+)", out)
    assert found is not None, out
    handshake = int(found.group(1))
    assert abs(counts["/effort_controller/commands"] - counts["/joint_states"]) \
        <= 2 + handshake, (counts, handshake)
