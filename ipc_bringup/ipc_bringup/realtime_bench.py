"""The real-time benchmark of the whole graph: states on time, answered, as lockstep would.

Runs a scenario (default IPC-IF ``rotz``, 20 s, the thesis hand and its default object; the
hand and the object are arguments) once in lockstep (the reference), then in
real time at speed 1.0 on a quiet machine, then again in real time with one core kept busy
by a bounded CPU load the benchmark starts and ends itself. The JSON of
``scripts/bench.py --realtime`` carries the result under ``realtime``.

Every figure comes from hand_sim's own timestamps (its ``realtime`` stats, see
:mod:`ipc_core.loop.state_schedule`): the state rate, the states answered before the next
one went out, and the latency from a state's publication to the reception of its command.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ipc_bringup.graph import GraphOptions, run_graph

# the busy core: a Python loop spinning until its own deadline (so it ends even if the
# benchmark dies before it kills it by PID)
_SPIN = ("import time\nend = time.monotonic() + {seconds}\n"
         "while time.monotonic() < end:\n    pass\n")


def final_pose_errors(traj_a: np.ndarray, traj_b: np.ndarray) -> dict[str, float]:
    """Object position and orientation distance of the last row of two trajectories.

    Args:
        traj_a: (K, >=8) rows (t, x, y, z, qw, qx, qy, qz, ...) as hand_sim writes them.
        traj_b: the same for the other run.

    Returns:
        ``position_m`` (Euclidean distance), ``orientation_rad`` (the angle of the relative
        rotation), ``time_a_s`` and ``time_b_s`` (the sim times compared).
    """
    a, b = traj_a[-1], traj_b[-1]
    qa, qb = a[4:8] / np.linalg.norm(a[4:8]), b[4:8] / np.linalg.norm(b[4:8])
    # angle of qa^-1 qb, from its vector part and |w| (accurate for small angles)
    w = float(np.dot(qa, qb))
    v = qa[0] * qb[1:] - qb[0] * qa[1:] - np.cross(qa[1:], qb[1:])
    return {"position_m": float(np.linalg.norm(a[1:4] - b[1:4])),
            "orientation_rad": 2.0 * math.atan2(float(np.linalg.norm(v)), abs(w)),
            "time_a_s": float(a[0]), "time_b_s": float(b[0])}


def _run(opts: GraphOptions, env: Mapping[str, str] | None) -> tuple[dict[str, Any],
                                                                     np.ndarray]:
    res = run_graph(opts, env)
    if res["status"] != "done" or not res["stats"]:
        raise RuntimeError(f"benchmark run failed: {res.get('error') or res['status']} "
                           f"(node {res['failed_node']}, logs in {res['logs']})")
    traj = np.load(opts.trajectory_file)["traj"]
    return res, traj


def start_busy_core(seconds: float) -> subprocess.Popen[bytes]:
    """A process keeping one core busy for at most ``seconds`` (end it by its PID)."""
    return subprocess.Popen([sys.executable, "-c", _SPIN.format(seconds=float(seconds))])


def stop_busy_core(proc: subprocess.Popen[bytes]) -> None:
    """End the busy-core process by its PID."""
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)


def _figures(res: dict[str, Any], traj: np.ndarray, ref: np.ndarray) -> dict[str, Any]:
    st = res["stats"]
    rt = st.get("realtime") or {}
    err = final_pose_errors(traj, ref)
    return {"state_rate_hz": round(float(rt.get("state_rate_hz", math.nan)), 1),
            "answered_fraction": round(float(rt.get("answered_fraction", math.nan)), 5),
            "latency_us": rt.get("latency_us"),
            "final_position_error_vs_lockstep_m": err["position_m"],
            "final_orientation_error_vs_lockstep_rad": err["orientation_rad"],
            "final_sim_time_s": err["time_a_s"], "lockstep_final_sim_time_s": err["time_b_s"],
            "physics_rate_hz": round(st["rate_hz"], 1), "rtf": round(st["rtf"], 4),
            "state_rate_set_hz": rt.get("state_rate_set_hz"),
            "states": rt.get("states"), "late_states": rt.get("late_states"),
            "skipped_states": rt.get("skipped_states"),
            "interval_error_us": rt.get("interval_error_us"),
            "late_steps": st.get("late_steps"), "watchdog_trips": st.get("watchdog_trips"),
            "cpu_s": res.get("cpu_s"), "loadavg": [round(v, 2) for v in os.getloadavg()]}


def benchmark_realtime(sim_seconds: float = 20.0, scenario: str = "rotz",
                       mode: str = "ipc_if", state_rate: float = 0.0,
                       busy_core: bool = True, rt_priority: int = 0,
                       env: Mapping[str, str] | None = None, hand: str = "thesis",
                       obj: str | None = None) -> dict[str, Any]:
    """The real-time benchmark (see the module docstring).

    Args:
        sim_seconds: simulated seconds of each run.
        scenario: the built-in scenario.
        mode: the controller, 'ipc' or 'ipc_if'.
        state_rate: hand_sim's ``state_rate`` [Hz] (0: a state at every physics step).
        busy_core: also run with one core kept busy.
        rt_priority: SCHED_FIFO priority of hand_sim and the controller in the real-time
            runs (``GraphOptions.rt_priority``; 0: normal scheduling, the launcher's default).
        env: the node processes' environment (default: this process's).
        hand: the hand, a shipped hand's name or a hand file's path (``GraphOptions.hand``;
            the scenario is scaled to it).
        obj: the object as ``sphere:D:M | cylinder:D:H:M | box:X:Y:Z:M``
            (``GraphOptions.object``; None: the hand's default object).

    Returns:
        ``{"hand", "object", "state_rate_hz", "answered_fraction",
        "latency_us": {median, p99, max, n},
        "final_position_error_vs_lockstep_m", "final_orientation_error_vs_lockstep_rad",
        ..., "busy_core": {the same}, "lockstep": {...}, "loadavg_before"}``.
    """
    out: dict[str, Any] = {"hand": hand, "object": obj, "scenario": scenario, "mode": mode,
                           "sim_seconds": sim_seconds, "rt_priority": rt_priority,
                           "loadavg_before": [round(v, 2) for v in os.getloadavg()]}
    timeout = 120.0 + 20.0 * sim_seconds
    with tempfile.TemporaryDirectory(prefix="ipc_rtbench_") as tmp:
        def opts(name: str, sim_mode: str) -> GraphOptions:
            params = {"hand_sim": [f"state_rate:={float(state_rate)!r}"]} \
                if sim_mode == "realtime" else {}
            return GraphOptions(scenario=scenario, mode=mode, sim_mode=sim_mode,
                                speed_factor=1.0, duration=sim_seconds, hand=hand,
                                object=obj, quiet=True,
                                trajectory_file=str(Path(tmp) / f"{name}.npz"),
                                params=params, timeout=timeout,
                                rt_priority=rt_priority if sim_mode == "realtime" else 0)

        t0 = time.monotonic()
        lock_res, ref = _run(opts("lockstep", "lockstep"), env)
        out["lockstep"] = {"rtf": round(lock_res["stats"]["rtf"], 4),
                           "wall_s": round(time.monotonic() - t0, 1)}
        res, traj = _run(opts("realtime", "realtime"), env)
        out.update(_figures(res, traj, ref))
        if busy_core:
            spinner = start_busy_core(timeout)
            try:
                res, traj = _run(opts("busy", "realtime"), env)
            finally:
                stop_busy_core(spinner)
            out["busy_core"] = _figures(res, traj, ref)
    return out
