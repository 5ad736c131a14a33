"""hand_sim in real time streams its states on a schedule: the recorded stamps prove it.

The properties checked are the schedule's, read from the bag of a run (not wall-clock
figures): with ``state_rate`` r every state is the first physics step at or past its
state time k / r, consecutive states are one state time apart unless a late wake-up
skipped some (and exactly as many as hand_sim counted), and every state counted as
answered had its tagged command come back.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ipc_bringup.graph import GraphOptions, run_graph

pytestmark = pytest.mark.graph


def _stamps(bag: Path, topic: str) -> np.ndarray:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    out = []
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, _t, raw in reader.messages(connections=conns):
            st = ts.deserialize_cdr(raw, conn.msgtype).header.stamp
            out.append(st.sec * 1_000_000_000 + st.nanosec)
    return np.array(out, dtype=np.int64)


@pytest.mark.parametrize("rate", [0.0, 1000.0], ids=["every_step", "1kHz"])
def test_realtime_states_on_the_schedule_skips_counted(ros_env: dict[str, str],
                                                        tmp_path: Path, rate: float) -> None:
    bag = tmp_path / "bag"
    sim_seconds = 0.3
    opts = GraphOptions(scenario="hold", sim_mode="realtime", speed_factor=0.25,
                        duration=sim_seconds, quiet=True, timeout=180.0, record=str(bag),
                        params={"hand_sim": [f"state_rate:={rate!r}"]})
    res = run_graph(opts, ros_env)
    assert res["status"] == "done", res
    st = res["stats"]
    rt = st["realtime"]
    dt = st["timestep"]
    print("realtime figures:", rt)
    stamps = _stamps(bag, "/joint_states")
    assert stamps.size == st["published"]["/joint_states"]
    # the paced states: after the initial state (re-published until the first command)
    # and before the final one (published when the run ends, wherever the schedule was)
    paced = stamps[stamps > stamps[0]][:-1]
    assert np.all(np.diff(paced) > 0), "stamps strictly increase"
    period = 1.0 / rate if rate > 0 else dt
    steps = np.rint(paced * 1e-9 / dt).astype(np.int64)  # every stamp is a step time
    np.testing.assert_allclose(paced * 1e-9, steps * dt, rtol=0, atol=1e-9)
    # each state is the first step at or past its state time k * period
    k = np.floor(paced * 1e-9 / period + 1e-6).astype(np.int64)
    past = paced * 1e-9 - k * period
    assert np.all(past >= -1e-9) and np.all(past < dt + 1e-9)
    if rate > 0:
        assert np.all((steps - 1) * dt < k * period - 1e-9), "not the first step past k/r"
    gaps = np.diff(np.concatenate([[0], k]))  # from state 0, the one the first command answered
    assert np.all(gaps >= 1)
    assert int(np.sum(gaps - 1)) == rt["skipped_states"]
    assert rt["states"] == paced.size
    assert st["steps"] == round(sim_seconds / dt)
    assert 0 <= rt["answered"] <= rt["states"]
    assert rt["answered_fraction"] == pytest.approx(rt["answered"] / rt["states"])
    assert rt["answered"] <= rt["latency_us"]["n"] <= rt["states"]  # late answers too
    assert math.isfinite(rt["interval_error_us"]["median"])
    assert rt["state_rate_set_hz"] == rate
