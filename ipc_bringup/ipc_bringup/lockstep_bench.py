"""The lockstep benchmark of the whole graph: RTF, cycle budget and CPU per cycle.

Runs the graph (scenario 'hold') as the launcher runs it by default and again at real-time
priority, each a few times, and reports the median-RTF run of each; the JSON of
``scripts/bench.py --graph`` carries the result. The hand and the object are the benchmark's
arguments (default: the thesis hand and its default object, the figures of
``docs/performance.md``).
"""

from __future__ import annotations

import os
import subprocess
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ipc_bringup.dds_round_trip import round_trip
from ipc_bringup.graph import RT_NODES, RT_PRIORITY, GraphOptions, graph_env, run_graph
from ipc_ros_common.cycle_trace import cycle_budget

BENCH_RT_PRIORITY = 10  # the benchmark's real-time variant


def cpu_per_cycle(res: dict[str, Any], stats: dict[str, Any]) -> dict[str, float]:
    """CPU [us] each process used per lockstep cycle of a finished run.

    hand_sim's CPU counts from its first command (the window of its rtf), the other
    processes' from the launcher's un-pause to hand_sim's end.

    Args:
        res: the summary of :func:`ipc_bringup.graph.run_graph` (its ``cpu_s``).
        stats: hand_sim's stats of that run (``run_steps``, ``cpu_s``, ``timestep``).

    Returns:
        Process -> us per cycle, their ``total``, and ``cpu_bound_rtf``: the RTF the
        machine's cores could carry at that CPU per cycle if it were spread over all of them
        with nothing else running (an upper bound of the RTF); empty without CPU figures.
    """
    steps = int(stats.get("run_steps") or 0)
    if steps <= 0 or "cpu_s" not in stats or not res.get("cpu_s"):
        return {}
    cpu = {"hand_sim": float(stats["cpu_s"]), **{n: v for n, v in res["cpu_s"].items()
                                                 if n != "hand_sim"}}
    out = {n: round(1e6 * v / steps, 1) for n, v in cpu.items()}
    total = sum(cpu.values()) / steps
    out["total"] = round(1e6 * total, 1)
    out["cpu_bound_rtf"] = round((os.cpu_count() or 1) * float(stats["timestep"]) / total, 3)
    return out


def _lockstep_runs(sim_seconds: float, mode: str, timestep: float,
                   env: Mapping[str, str] | None, repeats: int, rt_priority: int,
                   hand: str, obj: str | None) -> dict[str, Any]:
    runs = []
    for _ in range(max(1, repeats)):
        with tempfile.TemporaryDirectory(prefix="ipc_trace_") as trace:
            run_env = dict(os.environ if env is None else env)
            run_env["IPC_TRACE_DIR"] = trace
            opts = GraphOptions(scenario="hold", mode=mode, duration=sim_seconds,
                                timestep=timestep, hand=hand, object=obj, quiet=True,
                                rt_priority=rt_priority, timeout=60.0 + 200.0 * sim_seconds)
            res = run_graph(opts, run_env)
            if res["status"] != "done" or not res["stats"]:
                raise RuntimeError(f"benchmark run failed: {res.get('error') or res['status']}"
                                   f" (node {res['failed_node']}, logs in {res['logs']})")
            budget = cycle_budget(trace)
        st = res["stats"]
        tick_us = float("nan")
        scheduling: dict[str, str] = {}
        for node in (*RT_NODES, "surface_normals"):
            log = Path(res["logs"]) / f"{node}.log"
            text = log.read_text(errors="replace") if log.exists() else ""
            for line in text.splitlines():
                if "mean compute+publish" in line:
                    tick_us = float(line.split("mean compute+publish")[1].split()[0])
                if "SCHED_FIFO" in line or "normal scheduling" in line:
                    scheduling[node] = line.split("]: ", 1)[-1].strip()
        runs.append({"lockstep_rtf": st["rtf"], "lockstep_rate_hz": st["rate_hz"],
                     "steps": st["steps"], "timestep": st["timestep"],
                     "controller_tick_us": tick_us, "scheduling": scheduling,
                     "cycle_budget_us": budget,
                     "cpu_us_per_cycle": cpu_per_cycle(res, st)})
    runs.sort(key=lambda r: r["lockstep_rtf"])
    out = dict(runs[len(runs) // 2])
    out["runs_rtf"] = [round(r["lockstep_rtf"], 4) for r in runs]
    return out


def benchmark_lockstep(sim_seconds: float = 2.0, mode: str = "ipc_if",
                       timestep: float = 0.0, env: Mapping[str, str] | None = None,
                       repeats: int = 3, hand: str = "thesis",
                       obj: str | None = None) -> dict[str, Any]:
    """The lockstep benchmark: normal scheduling, then at real-time priority.

    Runs the whole graph in lockstep (scenario 'hold') ``repeats`` times for
    ``sim_seconds`` each as the launcher runs it by default (normal scheduling), then again
    with ``rt_priority=BENCH_RT_PRIORITY`` (SCHED_FIFO, where permitted); the figures of
    each are those of its median-RTF run.

    Args:
        sim_seconds: simulated seconds of each run.
        mode: the controller, 'ipc' or 'ipc_if'.
        timestep: the simulation timestep [s] (0: the hand's).
        env: the node processes' environment (default: this process's).
        repeats: runs per variant.
        hand: the hand, a shipped hand's name or a hand file's path (``GraphOptions.hand``).
        obj: the object as ``sphere:D:M | cylinder:D:H:M | box:X:Y:Z:M``
            (``GraphOptions.object``; None: the hand's default object).

    Returns:
        ``{"hand", "object", "lockstep_rtf", "lockstep_rate_hz", "steps", "timestep",
        "controller_tick_us", "scheduling", "runs_rtf", "cycle_budget_us",
        "cpu_us_per_cycle", "rt_priority", "dds_round_trip_us", "loadavg"}``; the RTF
        counts from the first command (start-up excluded). ``scheduling`` is what the
        nodes logged (whether SCHED_FIFO was granted); ``rt_priority`` holds the same
        figures for the real-time variant; ``cycle_budget_us`` splits one cycle into its
        four segments (``ipc_ros_common.cycle_trace``, timestamps taken in hand_sim and the
        controller); ``cpu_us_per_cycle`` is the CPU every process spent per cycle
        (:func:`cpu_per_cycle`); ``dds_round_trip_us`` is the same two hops with no work
        (:func:`ipc_bringup.dds_round_trip.round_trip`).
    """
    out: dict[str, Any] = {"hand": hand, "object": obj}
    out.update(_lockstep_runs(sim_seconds, mode, timestep, env, repeats, RT_PRIORITY, hand,
                              obj))
    rt = _lockstep_runs(sim_seconds, mode, timestep, env, repeats, BENCH_RT_PRIORITY, hand,
                        obj)
    out["rt_priority"] = {"priority": BENCH_RT_PRIORITY,
                          **{k: rt[k] for k in ("lockstep_rtf", "lockstep_rate_hz", "runs_rtf",
                                                "scheduling", "cycle_budget_us",
                                                "cpu_us_per_cycle")}}
    # the floor: the two hops of a cycle with no work
    try:
        out["dds_round_trip_us"] = round_trip(3000, graph_env(env))
    except (RuntimeError, OSError, ValueError, subprocess.SubprocessError) as exc:
        out["dds_round_trip_us"] = {"error": f"{type(exc).__name__}: {exc}"}
    out["loadavg"] = [round(v, 2) for v in os.getloadavg()]
    return out
