#!/usr/bin/env python3
"""Plain Python launcher of the node graph (no ros2 launch needed).

Starts hand_sim, surface_normals, disturbance and ipc_controller as separate processes from a
scenario and the packages' parameter files, with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``
unless set, ``use_sim_time`` for every node but the simulator, hand_sim started paused and
un-paused (``~/set_pause``) once the graph is connected, so nothing published is missed.
Stops everything on Ctrl-C, when the run's sim duration is reached (hand_sim exits 0), or when
a node dies (non-zero exit naming the node). ``--record DIR`` records every topic of the graph
into a rosbag2 bag (MCAP storage, metadata version 9) written with the rosbags library from
the raw CDR the recorder's subscriptions receive.

    scripts/launch.py --scenario rotz --mode ipc_if --duration 2 --record out/rotz_bag
    scripts/launch.py --scenario demo --sim-mode realtime --speed-factor 0.5

Library use (bench, tests): :func:`run_graph` and :func:`benchmark_lockstep`.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if __name__ not in sys.modules:  # loaded by spec_from_file_location + exec_module alone:
    import types  # dataclasses look the defining module up in sys.modules

    sys.modules[__name__] = types.ModuleType(__name__)
REPO = Path(__file__).resolve().parents[1]
PKG_DIRS = ["src/ipc_core", "hand_sim_pkg", "surface_normals_pkg", "disturbance_pkg",
            "ipc_controller_pkg"]
NODES = {  # name -> (python module, package)
    "hand_sim": ("hand_sim_pkg.hand_sim_node", "hand_sim_pkg"),
    "surface_normals": ("surface_normals_pkg.surface_normals_node", "surface_normals_pkg"),
    "disturbance": ("disturbance_pkg.disturbance_node", "disturbance_pkg"),
    "ipc_controller": ("ipc_controller_pkg.ipc_controller_node", "ipc_controller_pkg"),
}
# every topic of the graph (the interface table of shared/DESIGN.md)
TOPICS: dict[str, str] = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/clock": "rosgraph_msgs/msg/Clock",
    "/hand_sim/object_pose": "geometry_msgs/msg/PoseStamped",
    "/hand_sim/contacts": "sensor_msgs/msg/PointCloud2",
    "/surface_normals": "sensor_msgs/msg/PointCloud2",
    "/effort_controller/commands": "std_msgs/msg/Float64MultiArray",
    "/hand_sim/external_wrench": "geometry_msgs/msg/WrenchStamped",
    "/ipc_controller/desired_pose": "geometry_msgs/msg/PoseStamped",
    "/ipc_controller/virtual_frame": "geometry_msgs/msg/PoseStamped",
    "/ipc_controller/object_wrench": "geometry_msgs/msg/WrenchStamped",
    "/ipc_controller/internal_forces": "std_msgs/msg/Float64MultiArray",
    "/ipc_controller/markers": "visualization_msgs/msg/MarkerArray",
}
LOCKSTEP_NORMALS_TIMEOUT = 0.3  # [wall s] ipc_controller normals_timeout in lockstep runs
LOCKSTEP_CLOCK_EVERY = 25  # hand_sim clock_every in lockstep runs (1 with a wrench)
RT_PRIORITY = 0  # default GraphOptions.rt_priority (README "Real-time priority")
RT_NODES = ("hand_sim", "ipc_controller")  # at rt_priority; surface_normals at half of it
BENCH_RT_PRIORITY = 10  # the benchmark's real-time variant
# topics that must have a publisher before the run starts when recording
PUBLISHED = [t for t in TOPICS if t != "/ipc_controller/desired_pose"]


def _importable(folder: str) -> None:
    """Make a folder of the repository importable in this process (once)."""
    if folder not in sys.path:
        sys.path.insert(0, folder)


def graph_env(base: dict[str, str] | None = None) -> dict[str, str]:
    """Environment of the node processes: loopback discovery, repo packages importable."""
    env = dict(os.environ if base is None else base)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.pop("ROS_LOCALHOST_ONLY", None)
    paths = [str(REPO / d) for d in PKG_DIRS]
    if env.get("PYTHONPATH"):
        paths.append(env["PYTHONPATH"])
    env["PYTHONPATH"] = os.pathsep.join(paths)
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


@dataclass
class GraphOptions:
    scenario: str = "rotz"
    mode: str = "ipc_if"
    sim_mode: str = "lockstep"
    speed_factor: float = 1.0
    duration: float | None = None
    timestep: float = 0.0
    hand: str = "thesis"
    normals_source: str = "contacts"
    record: str | None = None
    params: dict[str, list[str]] = field(default_factory=dict)  # node -> extra -p k:=v
    params_files: dict[str, str] = field(default_factory=dict)  # node -> yaml
    trajectory_file: str | None = None
    stats_file: str | None = None
    nodes: tuple[str, ...] = ("hand_sim", "surface_normals", "disturbance", "ipc_controller")
    timeout: float = 600.0  # wall-time bound of the whole run [s]
    quiet: bool = False
    diagnostics_every: int | None = None  # controller diagnostics period [ticks]; None = yaml
    markers_every: int | None = None  # controller RViz markers period [ticks]; None = yaml
    scenario_obj: Any = None  # an ipc_core Scenario object instead of the built-in `scenario`
    # SCHED_FIFO priority of hand_sim and ipc_controller (the critical path; surface_normals
    # gets half of it) once they are up, where the OS permits it (else they warn and run
    # normally); 0 = normal scheduling
    rt_priority: int = RT_PRIORITY


def _scenario(opts: GraphOptions) -> Any:
    if opts.scenario_obj is not None:
        return opts.scenario_obj
    _importable(str(REPO / "src/ipc_core"))
    from ipc_core.loop.scenario import scenario_by_name
    from ipc_core.model.hand_description import hand_by_name
    return scenario_by_name(opts.scenario, hand_by_name(opts.hand).length_unit)


def _param_text(v: Any) -> str:
    """A parameter value as ``-p k:=<text>`` YAML; floats round-trip exactly (repr)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        text = repr(v)
        if "e" in text and "." not in text:  # YAML needs 1.0e-05, not 1e-05, for a float
            text = text.replace("e", ".0e")
        return text
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_param_text(x) for x in v) + "]"
    return str(v)


def node_commands(opts: GraphOptions) -> dict[str, list[str]]:
    """The command line of every node process."""
    scen = _scenario(opts)
    duration = scen.duration if opts.duration is None else opts.duration
    wrench = scen.wrench.kind != "none"
    common = {"hand": opts.hand}
    per: dict[str, dict[str, Any]] = {
        "hand_sim": {"mode": opts.sim_mode, "speed_factor": float(opts.speed_factor),
                     "timestep": float(opts.timestep), "scenario": opts.scenario,
                     "max_sim_time": float(duration), "start_paused": True,
                     "wrench_lockstep": bool(wrench and opts.sim_mode == "lockstep"
                                             and "disturbance" in opts.nodes)},
        "surface_normals": {"use_sim_time": True, "source": opts.normals_source},
        "disturbance": {"use_sim_time": True, "scenario": opts.scenario},
        "ipc_controller": {"use_sim_time": True, "scenario": opts.scenario,
                           "mode": opts.mode},
    }
    if opts.scenario_obj is not None:  # play the Scenario object through explicit parameters
        for name in ("hand_sim", "disturbance", "ipc_controller"):
            per[name]["scenario"] = ""
        if scen.gravity_on_at is not None:
            per["hand_sim"]["gravity_on_at"] = float(scen.gravity_on_at)
        flat = [float(v) for st in scen.pose_steps
                for v in (st.time, *st.translation, *st.rotation)]
        if flat:
            per["ipc_controller"]["pose_steps"] = flat
        if scen.compensation_on_at is not None:
            per["ipc_controller"]["compensation_on_at"] = float(scen.compensation_on_at)
        from dataclasses import fields as dc_fields
        for f in dc_fields(scen.wrench):
            value = getattr(scen.wrench, f.name)
            per["disturbance"][f.name] = ([float(v) for v in value]
                                          if isinstance(value, tuple) else value)
    if opts.sim_mode == "lockstep":
        # determinism: wait for the normals of the previous state even when the machine is
        # loaded (a 50 ms wall timeout fires under load and the fallback normals differ);
        # stays below hand_sim's command_timeout (0.5 s) so the watchdog does not trip first
        per["ipc_controller"]["normals_timeout"] = LOCKSTEP_NORMALS_TIMEOUT
        # nothing in the lockstep cycle needs /clock (stamps drive it; timers are wall-clock);
        # each /clock wakes three processes on the two CPUs and lengthens its cycle and the
        # next, so every 25th state (61 Hz of sim clock at RTF 1, still
        # above a display's rate; hand_sim forces 1 with wrench_lockstep: the disturbance
        # answers every /clock)
        per["hand_sim"]["clock_every"] = LOCKSTEP_CLOCK_EVERY
    if opts.rt_priority:
        for name in RT_NODES:
            per[name]["rt_priority"] = int(opts.rt_priority)
        # the normals must be ready one cycle later: above everything else on the machine,
        # below the two processes of the critical path
        per["surface_normals"]["rt_priority"] = max(1, int(opts.rt_priority) // 2)
    if opts.diagnostics_every is not None:
        per["ipc_controller"]["diagnostics_every"] = int(opts.diagnostics_every)
    if opts.markers_every is not None:
        per["ipc_controller"]["markers_every"] = int(opts.markers_every)
    if opts.trajectory_file:
        per["hand_sim"]["trajectory_file"] = opts.trajectory_file
    if opts.stats_file:
        per["hand_sim"]["stats_file"] = opts.stats_file
    cmds = {}
    for name in opts.nodes:
        module, pkg = NODES[name]
        cmd = [sys.executable, "-m", module, "--ros-args", "-r", f"__node:={name}"]
        pfile = opts.params_files.get(name, str(REPO / pkg / "config" / f"{name}.yaml"))
        cmd += ["--params-file", pfile]
        for k, v in {**common, **per[name]}.items():
            val = _param_text(v)
            cmd += ["-p", f"{k}:={val}" if val != "" else f"{k}:=''"]
        for kv in opts.params.get(name, []):
            cmd += ["-p", kv]
        cmds[name] = cmd
    return cmds


class Recorder:
    """Raw-CDR recorder of the graph's topics into a rosbag2 (MCAP, version 9) bag."""

    def __init__(self, node: Any, path: str) -> None:
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        def get_message(name: str) -> Any:
            import importlib
            pkg, _, cls = name.split("/")
            return getattr(importlib.import_module(f"{pkg}.msg"), cls)

        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        self.writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.path = path
        self.counts: dict[str, int] = {}
        self.conns = {}
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                         reliability=ReliabilityPolicy.RELIABLE)
        for topic, msgtype in TOPICS.items():
            self.conns[topic] = self.writer.add_connection(topic, msgtype,
                                                           typestore=self.typestore)
            self.counts[topic] = 0
            node.create_subscription(get_message(msgtype), topic, self._cb(topic), qos,
                                     raw=True)
        self.closed = False

    def _cb(self, topic: str) -> Any:
        conn = self.conns[topic]
        write = self.writer.write

        def cb(data: bytes) -> None:
            if not self.closed:
                write(conn, time.time_ns(), data)
                self.counts[topic] += 1
        return cb

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self.writer.close()


def _wait_graph(node: Any, executor: Any, opts: GraphOptions, procs: dict[str, Any],
                deadline: float) -> None:
    """Block until every node is connected (and the recorder sees every publisher)."""
    need_sub = {"/joint_states": 1 if "ipc_controller" in opts.nodes else 0,
                "/hand_sim/contacts": 1 if "surface_normals" in opts.nodes else 0,
                "/effort_controller/commands": 1 if "hand_sim" in opts.nodes else 0}
    need_pub = {"/effort_controller/commands": 1 if "ipc_controller" in opts.nodes else 0,
                "/surface_normals": 1 if "surface_normals" in opts.nodes else 0}
    if opts.record:
        for t in PUBLISHED:
            if t == "/hand_sim/external_wrench" and "disturbance" not in opts.nodes:
                continue
            need_pub[t] = max(need_pub.get(t, 0), 1)
        for t in need_sub:
            need_sub[t] += 1  # the recorder
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
        for name, p in procs.items():
            if p.poll() is not None:
                raise RuntimeError(f"node {name} exited with code {p.returncode} at start-up")
        ok = all(node.count_subscribers(t) >= n for t, n in need_sub.items()) and \
            all(node.count_publishers(t) >= n for t, n in need_pub.items())
        if ok:
            return
    raise TimeoutError("the graph did not connect in time")


def _call_pause(node: Any, executor: Any, paused: bool, deadline: float) -> None:
    from std_srvs.srv import SetBool
    cli = node.create_client(SetBool, "/hand_sim/set_pause")
    while not cli.wait_for_service(timeout_sec=0.1):
        if time.monotonic() > deadline:
            raise TimeoutError("/hand_sim/set_pause not available")
    fut = cli.call_async(SetBool.Request(data=paused))
    while not fut.done():
        executor.spin_once(timeout_sec=0.05)
        if time.monotonic() > deadline:
            raise TimeoutError("/hand_sim/set_pause did not answer")


_STOP = {"flag": False}


def _on_signal(_sig: int, _frm: Any) -> None:
    _STOP["flag"] = True


def _stop_all(procs: dict[str, subprocess.Popen[bytes]], grace: float = 15.0) -> None:
    # A node can still be importing rclpy/numpy when a short run ends (first run of a fresh
    # checkout, loaded machine); 5 s was seen to be too short for that once in CI-like runs.
    for p in procs.values():
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    end = time.monotonic() + grace
    for p in procs.values():
        try:
            p.wait(timeout=max(0.1, end - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def _cpu_of(procs: dict[str, subprocess.Popen[bytes]]) -> dict[str, float]:
    """CPU seconds so far of each node process still running (all its threads)."""
    _importable(str(REPO / "ipc_ros_common"))
    from ipc_ros_common.cycle_trace import process_cpu_seconds

    out = {"launcher": process_cpu_seconds()}
    for name, proc in procs.items():
        try:
            out[name] = process_cpu_seconds(proc.pid)
        except OSError:
            continue  # ended
    return out


def run_graph(opts: GraphOptions, env: dict[str, str] | None = None) -> dict[str, Any]:
    """Run the graph until the scenario's duration (or a failure / Ctrl-C).

    Returns a summary: ``status`` ('done', 'interrupted', 'failed'), ``failed_node``,
    ``exit_codes``, hand_sim ``stats`` (rtf, rate_hz, steps, ...), ``bag`` and per-topic
    ``recorded`` counts.
    """
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    env = graph_env(env)
    tmp = tempfile.mkdtemp(prefix="ipc_graph_")
    if opts.stats_file is None:
        opts.stats_file = os.path.join(tmp, "stats.json")
    cmds = node_commands(opts)
    old_int = signal.signal(signal.SIGINT, _on_signal)
    old_term = signal.signal(signal.SIGTERM, _on_signal)
    _STOP["flag"] = False
    # the launcher's own participant must live in the same domain / discovery range
    for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        if k in env:
            os.environ[k] = env[k]
    ctx = rclpy.Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    from rclpy.executors import SingleThreadedExecutor
    node = rclpy.create_node("graph_launcher", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    recorder = Recorder(node, opts.record) if opts.record else None
    procs: dict[str, subprocess.Popen[bytes]] = {}
    logs = {}
    summary: dict[str, Any] = {"status": "done", "failed_node": None, "exit_codes": {},
                               "bag": opts.record, "commands": cmds}
    t_start = time.monotonic()
    deadline = t_start + opts.timeout
    try:
        for name, cmd in cmds.items():
            out = None
            if opts.quiet:
                logs[name] = open(os.path.join(tmp, f"{name}.log"), "wb")  # noqa: SIM115
                out = logs[name]
            procs[name] = subprocess.Popen(cmd, env=env, stdout=out,
                                           stderr=subprocess.STDOUT if out else None)
        _wait_graph(node, executor, opts, procs, min(deadline, time.monotonic() + 60.0))
        if "hand_sim" in procs:
            time.sleep(0.3)  # endpoint matching lags the graph counts slightly
            _call_pause(node, executor, False, time.monotonic() + 30.0)
        t_run = time.monotonic()
        cpu0 = _cpu_of(procs)  # the other nodes' CPU per cycle (hand_sim counts its own)
        # the recorder's subscriptions need spinning; otherwise only the node processes are
        # watched, and a slower loop leaves the cores to the graph
        period = 0.02 if recorder is not None else 0.1
        while True:
            executor.spin_once(timeout_sec=period)
            if _STOP["flag"]:
                summary["status"] = "interrupted"
                break
            if time.monotonic() > deadline:
                summary["status"] = "timeout"
                break
            dead = [(n, p.returncode) for n, p in procs.items() if p.poll() is not None]
            bad = [(n, c) for n, c in dead if c != 0]
            if bad:
                summary["status"] = "failed"
                summary["failed_node"] = bad[0][0]
                break
            if any(n == "hand_sim" for n, _ in dead):
                cpu1 = _cpu_of(procs)
                summary["cpu_s"] = {n: round(cpu1[n] - cpu0[n], 6) for n in cpu1 if n in cpu0}
                break  # the run reached its duration
        summary["run_wall_time"] = time.monotonic() - t_run
        if recorder is not None:  # drain what is still in flight
            end = time.monotonic() + 0.5
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.02)
    except (RuntimeError, TimeoutError) as exc:
        summary["status"] = "failed"
        summary["error"] = str(exc)
    finally:
        _stop_all(procs)
        if recorder is not None:
            end = time.monotonic() + 0.3
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.02)
            recorder.close()
            summary["recorded"] = dict(recorder.counts)
        summary["exit_codes"] = {n: p.returncode for n, p in procs.items()}
        for fh in logs.values():
            fh.close()
        summary["logs"] = tmp if opts.quiet else None
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        signal.signal(signal.SIGINT, old_int)
        signal.signal(signal.SIGTERM, old_term)
    if summary["status"] == "done":
        bad = {n: c for n, c in summary["exit_codes"].items()
               if c not in (0, -signal.SIGINT)}
        if bad:
            summary["status"] = "failed"
            summary["failed_node"] = next(iter(bad))
    try:
        with open(opts.stats_file, encoding="utf-8") as fh:
            summary["stats"] = json.load(fh)
    except (OSError, ValueError):
        summary["stats"] = None
    return summary


def cpu_per_cycle(res: dict[str, Any], stats: dict[str, Any]) -> dict[str, float]:
    """CPU [us] each process used per lockstep cycle of a finished run, their total, and
    ``cpu_bound_rtf``: the RTF the machine's cores could carry at that CPU per cycle if it
    were spread over all of them with nothing else running (an upper bound of the RTF).

    hand_sim's CPU counts from its first command (the window of its rtf), the other
    processes' from the launcher's un-pause to hand_sim's end."""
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
                   env: dict[str, str] | None, repeats: int, rt_priority: int
                   ) -> dict[str, Any]:
    _importable(str(REPO / "ipc_ros_common"))
    from ipc_ros_common.cycle_trace import cycle_budget

    runs = []
    for _ in range(max(1, repeats)):
        with tempfile.TemporaryDirectory(prefix="ipc_trace_") as trace:
            run_env = dict(os.environ if env is None else env)
            run_env["IPC_TRACE_DIR"] = trace
            opts = GraphOptions(scenario="hold", mode=mode, duration=sim_seconds,
                                timestep=timestep, quiet=True, rt_priority=rt_priority,
                                timeout=60.0 + 200.0 * sim_seconds)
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
                       timestep: float = 0.0, env: dict[str, str] | None = None,
                       repeats: int = 3) -> dict[str, Any]:
    """Run the whole graph in lockstep (scenario 'hold') ``repeats`` times for
    ``sim_seconds`` each as the launcher runs it by default (normal scheduling), then again
    with ``rt_priority=BENCH_RT_PRIORITY`` (SCHED_FIFO, where permitted); the figures of
    each are those of its median-RTF run.

    Returns ``{"lockstep_rtf", "lockstep_rate_hz", "steps", "timestep",
    "controller_tick_us", "scheduling", "runs_rtf", "cycle_budget_us",
    "cpu_us_per_cycle", "rt_priority", "dds_round_trip_us", "loadavg"}``; the RTF counts
    from the first command (start-up excluded). ``scheduling`` is what the nodes logged
    (whether SCHED_FIFO was granted); ``rt_priority`` holds the same figures for the
    real-time variant;
    ``cycle_budget_us`` splits one cycle into its four segments
    (``ipc_ros_common.cycle_trace``, timestamps taken in hand_sim and the controller);
    ``cpu_us_per_cycle`` is the CPU every process spent per cycle (:func:`cpu_per_cycle`);
    ``dds_round_trip_us`` is the same two hops with no work (``scripts/dds_round_trip.py``).
    """
    out = _lockstep_runs(sim_seconds, mode, timestep, env, repeats, RT_PRIORITY)
    rt = _lockstep_runs(sim_seconds, mode, timestep, env, repeats, BENCH_RT_PRIORITY)
    out["rt_priority"] = {"priority": BENCH_RT_PRIORITY,
                          **{k: rt[k] for k in ("lockstep_rtf", "lockstep_rate_hz", "runs_rtf",
                                                "scheduling", "cycle_budget_us",
                                                "cpu_us_per_cycle")}}
    # the floor: the two hops of a cycle with no work (scripts/dds_round_trip.py)
    _importable(str(Path(__file__).resolve().parent))
    from dds_round_trip import round_trip
    try:
        out["dds_round_trip_us"] = round_trip(3000, graph_env(env))
    except (RuntimeError, OSError, ValueError, subprocess.SubprocessError) as exc:
        out["dds_round_trip_us"] = {"error": f"{type(exc).__name__}: {exc}"}
    out["loadavg"] = [round(v, 2) for v in os.getloadavg()]
    return out


def _config_param(value: Any) -> Any:
    """A ControllerConfig override as an ipc_controller parameter value."""
    import numpy as np
    if isinstance(value, (bool, str)):
        return value
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return float(arr)
    if arr.ndim == 2:  # a diagonal stiffness given as a matrix
        arr = np.diag(arr)
    return [float(v) for v in arr.reshape(-1)]


def read_bag_arrays(bag: str | Path, scenario: Any, timestep: float,
                    n_fingers: int = 4) -> dict[str, Any]:
    """Read a lockstep run's bag back into the arrays of ``runner.Recording.arrays``.

    Row k is the controller tick at state k (k < round(duration / timestep)), as the
    in-process runner records: the state the controller saw (t, object pose, q, qd), what it
    computed and commanded (frame pose, impedance force/torque, internal forces, tau), the
    desired pose (initial virtual frame + the scenario's offset at t, as the controller
    sets it), the external wrench applied in the step from state k, object gravity /
    compensation flags, and the contacts after the step (published with state k+1):
    ``contact_force`` (sum of normal forces) and ``contact_count`` per finger.
    ``potential``, ``kinetic``, ``quat_error`` and ``saturated`` are not on any topic.
    """
    import numpy as np
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    _importable(str(REPO / "src/ipc_core"))
    from ipc_core.io.cloud_layout import unpack_normals
    from ipc_core.loop.scenario import desired_pose
    from ipc_core.model.rotations import mat_to_quat, quat_to_mat

    ts = get_typestore(Stores.ROS2_JAZZY)
    steps = int(round(scenario.duration / timestep))

    def ns_of(stamp: Any) -> int:
        return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)

    js: dict[int, tuple[Any, Any]] = {}
    pose: dict[int, tuple[list[float], list[float]]] = {}
    cmd: dict[int, Any] = {}
    vf: list[tuple[int, list[float], list[float]]] = []
    wrench_obj: dict[int, list[float]] = {}
    internal: list[Any] = []
    ext: dict[int, list[float]] = {}
    contacts: dict[int, tuple[Any, Any]] = {}
    normals_at: dict[int, tuple[Any, Any, Any]] = {}
    want = {"/joint_states", "/hand_sim/object_pose", "/effort_controller/commands",
            "/ipc_controller/virtual_frame", "/ipc_controller/object_wrench",
            "/ipc_controller/internal_forces", "/hand_sim/external_wrench",
            "/hand_sim/contacts", "/surface_normals"}
    with Reader(Path(bag)) as reader:
        conns = [c for c in reader.connections if c.topic in want]
        for conn, _t, raw in reader.messages(connections=conns):
            msg = ts.deserialize_cdr(raw, conn.msgtype)
            topic = conn.topic
            if topic == "/joint_states":
                js.setdefault(ns_of(msg.header.stamp),
                              (np.array(msg.position), np.array(msg.velocity)))
            elif topic == "/hand_sim/object_pose":
                p, o = msg.pose.position, msg.pose.orientation
                pose.setdefault(ns_of(msg.header.stamp),
                                ([p.x, p.y, p.z], [o.w, o.x, o.y, o.z]))
            elif topic == "/effort_controller/commands":
                label = msg.layout.dim[0].label if len(msg.layout.dim) else ""
                if label.startswith("joints@"):
                    cmd.setdefault(int(label[len("joints@"):]), np.array(msg.data))
            elif topic == "/ipc_controller/virtual_frame":
                p, o = msg.pose.position, msg.pose.orientation
                vf.append((ns_of(msg.header.stamp), [p.x, p.y, p.z], [o.w, o.x, o.y, o.z]))
            elif topic == "/ipc_controller/object_wrench":
                f, m = msg.wrench.force, msg.wrench.torque
                wrench_obj.setdefault(ns_of(msg.header.stamp), [f.x, f.y, f.z, m.x, m.y, m.z])
            elif topic == "/ipc_controller/internal_forces":
                internal.append(np.array(msg.data))
            elif topic == "/hand_sim/external_wrench":
                f, m = msg.wrench.force, msg.wrench.torque
                ext[ns_of(msg.header.stamp)] = [f.x, f.y, f.z, m.x, m.y, m.z]
            elif topic == "/hand_sim/contacts":
                npts = msg.width * msg.height
                arr = np.frombuffer(bytes(msg.data), dtype="<f8").reshape(npts, -1)
                contacts.setdefault(ns_of(msg.header.stamp), (arr[:, 9], arr[:, 6]))
            elif topic == "/surface_normals":
                normals_at.setdefault(ns_of(msg.header.stamp), unpack_normals(
                    bytes(msg.data), msg.width * msg.height))
    stamps = sorted(js)
    if len(stamps) < steps + 1:
        raise RuntimeError(f"bag {bag}: {len(stamps)} joint states, need {steps + 1}")
    stamps, after = stamps[:steps], stamps[1:steps + 1]
    # internal_forces has no header: its i-th message belongs to the i-th virtual_frame one
    internal_at = {vf[i][0]: internal[i] for i in range(min(len(vf), len(internal)))}
    vf_at = {ns: (p, q) for ns, p, q in reversed(vf)}
    missing = [ns for ns in stamps if ns not in vf_at or ns not in cmd]
    if missing:
        raise RuntimeError(f"bag {bag}: no controller output for {len(missing)} states (first "
                           f"t={missing[0] * 1e-9:.6f}s); record with diagnostics_every 1")
    rec: dict[str, Any] = {"t": np.array(stamps, dtype=float) * 1e-9}
    rec["object_pos"] = np.array([pose[ns][0] for ns in stamps])
    rec["object_quat"] = np.array([pose[ns][1] for ns in stamps])
    rec["q"] = np.array([js[ns][0] for ns in stamps])
    rec["qd"] = np.array([js[ns][1] for ns in stamps])
    rec["frame_pos"] = np.array([vf_at[ns][0] for ns in stamps])
    rec["frame_quat"] = np.array([vf_at[ns][1] for ns in stamps])
    w = np.array([wrench_obj[ns] for ns in stamps])
    rec["force"], rec["torque"] = w[:, :3], w[:, 3:]
    rec["internal"] = np.array([internal_at[ns] for ns in stamps])
    rec["tau"] = np.array([cmd[ns] for ns in stamps])
    # the normals the controller used at state k: those stamped t_(k-1) (t_0 at k = 0)
    if all(ns in normals_at for ns in stamps[:-1]):
        used = [normals_at[stamps[max(k - 1, 0)]] for k in range(len(stamps))]
        rec["points"] = np.array([u[0] for u in used])
        rec["normals"] = np.array([u[1] for u in used])
        rec["normals_valid"] = np.array([float(u[2].all()) for u in used])
    # the desired pose: offsets from the initial virtual frame, as the controller plays them
    pos0, rot0 = rec["frame_pos"][0], quat_to_mat(rec["frame_quat"][0])
    des_p, des_q, cache = [], [], {}
    for t in rec["t"]:
        off = scenario.pose_offset(float(t))
        key = (*off[0], *off[1])
        if key not in cache:
            pd, rd = desired_pose(pos0, rot0, off[0], off[1])
            cache[key] = (np.asarray(pd, dtype=float), mat_to_quat(rd))
        des_p.append(cache[key][0])
        des_q.append(cache[key][1])
    rec["desired_pos"], rec["desired_quat"] = np.array(des_p), np.array(des_q)
    ext_times = sorted(ext)
    cur, j, ew = [0.0] * 6, 0, []
    for ns in stamps:  # the latest wrench stamped at or before the state
        while j < len(ext_times) and ext_times[j] <= ns:
            cur = ext[ext_times[j]]
            j += 1
        ew.append(cur)
    rec["external_wrench"] = np.array(ew, dtype=float)
    t = rec["t"]
    g_on, c_on = scenario.gravity_on_at, scenario.compensation_on_at
    rec["object_gravity"] = (t >= g_on - 1e-12).astype(float) if g_on is not None \
        else np.zeros(len(t))
    rec["compensation"] = (t >= c_on - 1e-12).astype(float) if c_on is not None \
        else np.zeros(len(t))
    cf = np.zeros((len(after), n_fingers))
    cc = np.zeros((len(after), n_fingers))
    for k, ns in enumerate(after):
        if ns in contacts:
            finger, fn = contacts[ns]
            for f, v in zip(finger.astype(int).tolist(), fn.tolist(), strict=True):
                if 0 <= f < n_fingers:
                    cf[k, f] += v
                    cc[k, f] += 1.0
    rec["contact_force"], rec["contact_count"] = cf, cc
    return rec


def run_scenario_ros(scenario: Any, mode: str, out_dir: str | Path,
                     config_overrides: dict[str, Any] | None = None, *, hand: str = "thesis",
                     env: dict[str, str] | None = None, timeout: float | None = None
                     ) -> dict[str, Any]:
    """Run an ipc_core ``Scenario`` through the ROS graph in lockstep and read it back.

    Pose steps and compensation_on_at go to ipc_controller (``pose_steps``,
    ``compensation_on_at``), gravity_on_at to hand_sim, the wrench profile to the
    disturbance node (with ``wrench_lockstep``); ``config_overrides`` (ControllerConfig
    fields that are ipc_controller parameters) become ``-p`` parameters. Diagnostics are
    published every tick; the bag is written to ``out_dir/bag`` (replaced if present) and
    the arrays to ``out_dir/recording.npz``.

    Returns the arrays of :func:`read_bag_arrays` (the keys and sampling of
    ``runner.Recording.arrays`` where a topic carries them, plus ``qd``).
    """
    import shutil

    import numpy as np

    _importable(str(REPO / "src/ipc_core"))
    from ipc_core.model.hand_description import hand_by_name

    ctl_params = [f"mode:={mode}"]
    for key, value in (config_overrides or {}).items():
        if key == "mode":
            continue
        ctl_params.append(f"{key}:={_param_text(_config_param(value))}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    bag = out / "bag"
    if bag.exists():
        shutil.rmtree(bag)
    hand_desc = hand_by_name(hand)
    opts = GraphOptions(scenario=scenario.name, mode=mode, duration=scenario.duration,
                        hand=hand, record=str(bag), params={"ipc_controller": ctl_params},
                        quiet=True, diagnostics_every=1, markers_every=0,
                        scenario_obj=scenario,
                        timeout=timeout or 120.0 + 100.0 * scenario.duration)
    res = run_graph(opts, env)
    if res["status"] != "done":
        why = res.get("error") or res["status"]
        raise RuntimeError(f"graph run of {scenario.name} failed: {why} "
                           f"(node {res['failed_node']}, logs in {res['logs']})")
    rec = read_bag_arrays(bag, scenario, hand_desc.timestep, hand_desc.n_fingers)
    np.savez_compressed(out / "recording.npz", **rec)
    return rec

def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="rotz")
    ap.add_argument("--mode", default="ipc_if", choices=["ipc", "ipc_if"])
    ap.add_argument("--gravity-compensation", action="store_true")
    ap.add_argument("--sim-mode", default="lockstep", choices=["lockstep", "realtime"])
    ap.add_argument("--speed-factor", type=float, default=1.0)
    ap.add_argument("--duration", type=float, default=None, help="sim seconds (default: "
                    "the scenario's)")
    ap.add_argument("--timestep", type=float, default=0.0)
    ap.add_argument("--hand", default="thesis")
    ap.add_argument("--normals-source", default="contacts", choices=["contacts", "geometry"])
    ap.add_argument("--record", default=None, metavar="DIR", help="record a bag into DIR")
    ap.add_argument("--params-file", action="append", default=[], metavar="NODE=YAML")
    ap.add_argument("-p", "--param", action="append", default=[], metavar="NODE:KEY:=VALUE")
    ap.add_argument("--trajectory", default=None, help="hand_sim trajectory npz")
    ap.add_argument("--timeout", type=float, default=3600.0)
    ap.add_argument("--quiet", action="store_true", help="node output to log files")
    ap.add_argument("--diagnostics-every", type=int, default=None, metavar="N",
                    help="controller virtual_frame/object_wrench/internal_forces every N "
                         "ticks (1 for analysis runs; default: the yaml's)")
    ap.add_argument("--markers-every", type=int, default=None, metavar="N",
                    help="controller RViz markers every N ticks (0 = never)")
    ap.add_argument("--rt-priority", type=int, default=RT_PRIORITY, metavar="N",
                    help=f"SCHED_FIFO priority of {' and '.join(RT_NODES)} once started "
                         "(surface_normals: half of it), where permitted (default "
                         f"{RT_PRIORITY} = normal scheduling)")
    a = ap.parse_args(argv)
    params: dict[str, list[str]] = {}
    for item in a.param:
        nodename, _, kv = item.partition(":")
        params.setdefault(nodename, []).append(kv)
    if a.gravity_compensation:
        params.setdefault("ipc_controller", []).append("gravity_compensation:=true")
    files = dict(item.split("=", 1) for item in a.params_file)
    opts = GraphOptions(scenario=a.scenario, mode=a.mode, sim_mode=a.sim_mode,
                        speed_factor=a.speed_factor, duration=a.duration, timestep=a.timestep,
                        hand=a.hand, normals_source=a.normals_source, record=a.record,
                        params=params, params_files=files, trajectory_file=a.trajectory,
                        timeout=a.timeout, quiet=a.quiet,
                        diagnostics_every=a.diagnostics_every, markers_every=a.markers_every,
                        rt_priority=a.rt_priority)
    res = run_graph(opts)
    st = res.get("stats") or {}
    print("==== graph summary ====")
    print(f"status: {res['status']}" + (f" (node {res['failed_node']} died)"
                                        if res["failed_node"] else ""))
    if res.get("error"):
        print(f"error: {res['error']}")
    if st:
        print(f"sim time {st['sim_time']:.4f} s in {st['steps']} steps, mode {st['mode']}, "
              f"rtf {st['rtf']:.3f}, rate {st['rate_hz']:.1f} Hz, late steps "
              f"{st['late_steps']}, watchdog trips {st['watchdog_trips']}, handshake "
              f"re-publishes {st.get('handshake_republished', 0)}")
    print(f"exit codes: {res['exit_codes']}")
    if res.get("bag"):
        print(f"bag: {res['bag']} (mcap, version 9)")
        for t, n in res.get("recorded", {}).items():
            print(f"  {t}: {n}")
    return 0 if res["status"] in ("done", "interrupted") else 1


if __name__ == "__main__":
    sys.exit(main())
