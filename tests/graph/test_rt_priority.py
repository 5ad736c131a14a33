"""--rt-priority: the critical-path nodes switch every thread to SCHED_FIFO once started
(or say why not), and a lockstep run at real-time priority still equals the runner's."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.graph

PROBE = """
import os, threading, time
from ipc_ros_common.node_runtime import set_realtime_priority
threading.Thread(target=time.sleep, args=(2,), daemon=True).start()  # a second thread
text = set_realtime_priority(3)
policies = {int(t): os.sched_getscheduler(int(t)) for t in os.listdir('/proc/self/task')}
print(text)
print(sorted(set(policies.values())), len(policies))
"""


def test_set_realtime_priority_covers_every_thread_or_says_why_not() -> None:
    out = subprocess.run([sys.executable, "-c", PROBE],
                         capture_output=True, text=True, timeout=60, check=True).stdout
    text, policies = out.strip().splitlines()[-2:]
    if text.startswith("SCHED_FIFO"):
        assert policies.startswith(f"[{os.SCHED_FIFO}] "), out  # all threads, none left out
        n_threads = int(policies.split()[-1])
        assert n_threads >= 2 and f"on {n_threads} threads" in text, out
    else:
        assert "refused" in text and "rt_priority 0" in text, text  # the reason and the fix


def test_lockstep_at_rt_priority_equals_the_runner(ros_env, tmp_path: Path) -> None:  # noqa: ANN001
    from ipc_bringup.graph import GraphOptions, run_graph
    from ipc_core.loop.runner import InProcessRunner
    from ipc_core.loop.scenario import Scenario, scenario_by_name

    duration = 0.4
    traj = tmp_path / "traj.npz"
    res = run_graph(GraphOptions(
        scenario="rotz", mode="ipc_if", duration=duration, quiet=True, timeout=240.0,
        rt_priority=5, trajectory_file=str(traj)), ros_env)
    assert res["status"] == "done", res
    logs = {n: (Path(res["logs"]) / f"{n}.log").read_text(errors="replace")
            for n in ("hand_sim", "ipc_controller", "surface_normals")}
    for node, text in logs.items():
        # granted (priority 5; normals 2) or refused with the reason, never silent
        assert ("SCHED_FIFO priority" in text) or ("refused" in text), (node, text[-2000:])
    rec = InProcessRunner().run(Scenario("rotz", duration, scenario_by_name("rotz").pose_steps))
    got = np.load(traj)["traj"]
    k = rec["t"].shape[0]
    assert got.shape[0] >= k
    assert np.abs(got[:k, 1:4] - rec["object_pos"]).max() <= 1e-9
    assert np.abs(got[:k, 4:8] - rec["object_quat"]).max() <= 1e-9
