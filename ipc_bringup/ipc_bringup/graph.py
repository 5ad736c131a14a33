"""The node graph: options, node command lines, start, lockstep handshake and stop.

:func:`run_graph` starts hand_sim, surface_normals, disturbance and ipc_controller as
separate processes (``python -m <module>``) from a scenario and the packages' parameter
files, with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless set, ``use_sim_time`` for
every node but the simulator, hand_sim started paused and un-paused (``~/set_pause``) once
the graph is connected, so nothing published is missed. It stops everything when the run's
sim duration is reached (hand_sim exits 0), when a node dies, at the wall-time bound, or
when the caller's ``stop`` event is set. ``GraphOptions.record`` records every topic of
:data:`TOPICS` into a rosbag2 bag (:class:`ipc_bringup.recorder.Recorder`).
``GraphOptions.namespace`` runs the whole graph under a ROS namespace (:func:`topic_name`
gives each topic's name there), so that several graphs share one ROS domain.

Used as a library it leaves the process's global state alone: the node processes get an
explicit environment, the launcher's own ROS participant gets its domain id explicitly,
and no signal handler is installed (:mod:`ipc_bringup.cli` maps SIGINT/SIGTERM to
``stop``; in a library, Ctrl-C raises KeyboardInterrupt after the nodes are stopped).
"""

from __future__ import annotations

import contextlib
import importlib.util
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ipc_bringup.recorder import Recorder
from ipc_core.control.controller_config import MODES as MODES  # the controller's laws
from ipc_core.io.cli_specs import parse_object_spec
from ipc_core.model.objects import ObjectSpec

NODES = {  # name -> (python module, package)
    "hand_sim": ("hand_sim_pkg.hand_sim_node", "hand_sim_pkg"),
    "surface_normals": ("surface_normals_pkg.surface_normals_node", "surface_normals_pkg"),
    "disturbance": ("disturbance_pkg.disturbance_node", "disturbance_pkg"),
    "ipc_controller": ("ipc_controller_pkg.ipc_controller_node", "ipc_controller_pkg"),
}
# every topic of the graph: name -> message type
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
    "/surface_normals/friction_margin": "std_msgs/msg/Float64MultiArray",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}
# stays in the root namespace under --namespace: diagnostic_updater publishes the absolute
# /diagnostics, one topic an aggregator reads for every hand (the status names carry the
# namespace); /clock instead moves into the namespace (remapped, see node_commands): two
# simulators in one domain cannot share one sim clock
GLOBAL_TOPICS = ("/diagnostics",)
# the node that publishes each topic (a topic of a node not started needs no publisher)
_PUBLISHER = {"/hand_sim/external_wrench": "disturbance",
              "/surface_normals/friction_margin": "surface_normals",
              "/surface_normals": "surface_normals"}
_NS_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
SIM_MODES = ("lockstep", "realtime")  # hand_sim's pacing
NORMALS_SOURCES = ("contacts", "geometry")  # surface_normals' input
LOCKSTEP_NORMALS_TIMEOUT = 0.3  # [wall s] ipc_controller normals_timeout in lockstep runs
LOCKSTEP_CLOCK_EVERY = 25  # hand_sim clock_every in lockstep runs (1 with a wrench)
RT_PRIORITY = 0  # default GraphOptions.rt_priority (normal scheduling)
RT_NODES = ("hand_sim", "ipc_controller")  # at rt_priority; surface_normals at half of it
DISTURBANCE_MATCH_WAIT = 2.5  # [wall s] > disturbance_node.MATCH_WAIT (its deferral bound)
# topics that must have a publisher before the run starts when recording
PUBLISHED = [t for t in TOPICS if t != "/ipc_controller/desired_pose"]
# variables of the node environment the launcher's own participant must share (read by
# rcl_init: a participant in another domain or discovery range would not see the nodes)
_PARTICIPANT_VARS = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS",
                     "FASTRTPS_DEFAULT_PROFILES_FILE")
#: Fast DDS reads its default participant profile from this variable (Fast DDS 2.x, Jazzy)
DDS_PROFILES_VAR = "FASTRTPS_DEFAULT_PROFILES_FILE"


def normalize_namespace(namespace: str) -> str:
    """``namespace`` as a fully qualified ROS namespace (``left`` -> ``/left``; ``""`` -> ``""``).

    Raises:
        ValueError: not a valid ROS namespace (tokens of letters, digits and underscores
            that do not start with a digit, separated by single slashes).
    """
    text = namespace.strip("/")
    if not text:
        return ""
    if not all(_NS_TOKEN.fullmatch(tok) for tok in text.split("/")):
        raise ValueError(f"GraphOptions.namespace = {namespace!r}: must be ROS name tokens "
                         "([A-Za-z_][A-Za-z0-9_]*) separated by '/'")
    return "/" + text


def topic_name(topic: str, namespace: str) -> str:
    """The fully qualified name of a graph topic (a :data:`TOPICS` key) under ``namespace``.

    Every topic but :data:`GLOBAL_TOPICS` moves into the namespace, /clock included.
    """
    ns = normalize_namespace(namespace)
    return topic if topic in GLOBAL_TOPICS or not ns else ns + topic


def graph_env(base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment of the node processes.

    Args:
        base: the environment to start from (default: this process's).

    Returns:
        A new dict: ``base`` with loopback discovery unless set, no ``ROS_LOCALHOST_ONLY``
        (superseded by the discovery range), unbuffered output and the launcher's Fast DDS
        discovery profile (:func:`discovery_profile`) unless a profile file is set;
        ``os.environ`` is not changed.
    """
    env = dict(os.environ if base is None else base)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.setdefault("PYTHONUNBUFFERED", "1")
    profile = discovery_profile()
    if profile is not None:
        env.setdefault(DDS_PROFILES_VAR, profile)
    return env


def discovery_profile() -> str | None:
    """The launcher's Fast DDS discovery profile, ``config/fastdds_discovery.xml`` of
    ipc_bringup (source tree or share directory), or None if neither has it: start-up
    announcements every 50 ms, then every 0.25 s instead of 3 s, so that two node
    processes that missed each other's first announcements still meet before a short run
    is over (see the file)."""
    path = Path(__file__).resolve().parents[1] / "config" / "fastdds_discovery.xml"
    if path.is_file():
        return str(path)
    try:
        from ament_index_python.packages import get_package_share_directory
        share = Path(get_package_share_directory("ipc_bringup"))
    except Exception:  # noqa: BLE001 - not indexed, or no AMENT_PREFIX_PATH
        return None
    path = share / "config" / "fastdds_discovery.xml"
    return str(path) if path.is_file() else None


def node_config(name: str) -> str:
    """The default parameter file of a node: ``config/<name>.yaml`` of its package.

    From the source tree when the package is imported from there (editable install), else
    from the package's share directory in the ament index (a colcon install).
    """
    module, pkg = NODES[name]
    # the node module, not its package: from a checkout's root the package's outer folder
    # (same name, no __init__) is a namespace package, while the module resolves to the file
    # the node process runs
    spec = importlib.util.find_spec(module)
    if spec is not None and spec.origin:
        path = Path(spec.origin).parents[1] / "config" / f"{name}.yaml"
        if path.is_file():
            return str(path)
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    try:
        share = get_package_share_directory(pkg)
    except (PackageNotFoundError, OSError) as exc:  # not indexed, or no AMENT_PREFIX_PATH
        raise RuntimeError(f"no parameter file of {name}: {pkg} is neither a source checkout "
                           "nor in the ament index (source install/setup.bash)") from exc
    return str(Path(share) / "config" / f"{name}.yaml")


@dataclass
class GraphOptions:
    """What :func:`run_graph` starts and how (the launcher's command line, as fields)."""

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
    # the ROS namespace of every node, topic and service of the graph ("" = root; see
    # GLOBAL_TOPICS), so that several graphs share one ROS domain
    namespace: str = ""
    # the grasped object as ``sphere:D:M | cylinder:D:H:M | box:X:Y:Z:M``
    # (ipc_core.io.cli_specs) for every node that places or models it; None = the hand's
    # default object (the nodes' default without object parameters, as the in-process
    # runner's) unless a parameter file or ``params`` sets one
    object: str | None = None

    def __post_init__(self) -> None:
        normalize_namespace(self.namespace)  # raises ValueError naming the field
        if self.object is not None:
            parse_object_spec(self.object)  # raises ConfigError (a ValueError) naming it


def _scenario(opts: GraphOptions) -> Any:
    if opts.scenario_obj is not None:
        return opts.scenario_obj
    from ipc_core.loop.scenario import scenario_by_name
    from ipc_core.model.hand_description import hand_by_name
    return scenario_by_name(opts.scenario, hand_by_name(opts.hand).length_unit)


def param_text(v: Any) -> str:
    """A parameter value as ``-p k:=<text>`` YAML; floats round-trip exactly (repr)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        text = repr(v)
        if "e" in text and "." not in text:  # YAML needs 1.0e-05, not 1e-05, for a float
            text = text.replace("e", ".0e")
        return text
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(param_text(x) for x in v) + "]"
    return str(v)


def object_parameters(obj: ObjectSpec) -> dict[str, dict[str, Any]]:
    """The parameters of each node that needs the object: hand_sim places and simulates it,
    ipc_controller solves the same initial grasp and takes its mass, surface_normals'
    geometry source needs its shape."""
    shape, size = obj.shape, [float(v) for v in obj.size]
    return {"hand_sim": {"object_shape": shape, "object_size": size,
                         "object_mass": float(obj.mass)},
            "surface_normals": {"object_shape": shape, "object_size": size},
            "ipc_controller": {"object_shape": shape, "object_size": size,
                               "object_model_mass": float(obj.mass)}}


def node_commands(opts: GraphOptions) -> dict[str, list[str]]:
    """The command line of every node process of ``opts.nodes``.

    Args:
        opts: the graph's options; the scenario (built-in name or ``scenario_obj``)
            becomes node parameters, ``params`` are appended last (they win).

    Returns:
        Node name -> argv (``python -m <module> --ros-args ...``).
    """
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
        "surface_normals": {"use_sim_time": True, "source": opts.normals_source,
                            "scenario": opts.scenario},
        "disturbance": {"use_sim_time": True, "scenario": opts.scenario},
        "ipc_controller": {"use_sim_time": True, "scenario": opts.scenario,
                           "mode": opts.mode},
    }
    if opts.scenario_obj is not None:  # play the Scenario object through explicit parameters
        from ipc_core.loop.scenario import node_parameters

        for name, values in node_parameters(scen).items():
            per[name]["scenario"] = ""
            per[name].update(values)
    if opts.sim_mode == "lockstep":
        # determinism: wait for the normals of the previous state even when the machine is
        # loaded (a 50 ms wall timeout fires under load and the fallback normals differ);
        # stays below hand_sim's command_timeout (0.5 s) so the watchdog does not trip first
        per["ipc_controller"]["normals_timeout"] = LOCKSTEP_NORMALS_TIMEOUT
        # the runner's pairing (state k with the normals of state k-1, reliable inputs);
        # no safe stop: the simulator steps only on answers, so a stopped state stream
        # leaves nothing to make safe, and a run keeps one command per state
        per["ipc_controller"]["sensor_pairing"] = "exact"
        per["ipc_controller"]["safe_command"] = "none"
        per["surface_normals"]["sensor_pairing"] = "exact"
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
    if opts.sim_mode == "realtime" and not (wrench and "disturbance" in opts.nodes):
        # real time: the same sparse sim clock as lockstep (each /clock wakes the three other
        # processes, CPU the states at 1.5 kHz need); a scenario's wrench keeps one per
        # state, as the disturbance node plays it at every /clock
        per["hand_sim"]["clock_every"] = LOCKSTEP_CLOCK_EVERY
    if opts.object is not None:
        for name, values in object_parameters(parse_object_spec(opts.object)).items():
            per[name].update(values)
    if opts.diagnostics_every is not None:
        per["ipc_controller"]["diagnostics_every"] = int(opts.diagnostics_every)
    if opts.markers_every is not None:
        per["ipc_controller"]["markers_every"] = int(opts.markers_every)
    if opts.trajectory_file:
        per["hand_sim"]["trajectory_file"] = opts.trajectory_file
    if opts.stats_file:
        per["hand_sim"]["stats_file"] = opts.stats_file
    ns = normalize_namespace(opts.namespace)
    # the nodes use relative names; /clock is absolute in rclpy's time source and in
    # hand_sim (the simulator convention), so it is remapped into the namespace
    ns_args = ["-r", f"__ns:={ns}", "-r", f"/clock:={ns}/clock"] if ns else []
    cmds = {}
    for name in opts.nodes:
        module, _pkg = NODES[name]
        cmd = [sys.executable, "-m", module, "--ros-args", "-r", f"__node:={name}", *ns_args]
        pfile = opts.params_files.get(name) or node_config(name)
        cmd += ["--params-file", pfile]
        for k, v in {**common, **per[name]}.items():
            val = param_text(v)
            cmd += ["-p", f"{k}:={val}" if val != "" else f"{k}:=''"]
        for kv in opts.params.get(name, []):
            cmd += ["-p", kv]
        cmds[name] = cmd
    return cmds


def bag_custom_data(opts: GraphOptions) -> dict[str, str]:
    """The bag's ``custom_data``: what was run (scenario, modes, hand, object) and the code.

    The object is the one hand_sim simulates: its parameter file's and then its ``-p``
    object parameters of ``opts``, what they leave unset from the hand's default object
    (:func:`ipc_core.model.scales.object_from_parameters`, as the node resolves them).
    """
    import yaml

    from ipc_bringup.recorder import code_revision
    from ipc_core.errors import IpcError
    from ipc_core.model.hand_description import hand_by_name
    from ipc_core.model.scales import object_from_parameters

    scen = _scenario(opts)
    given: dict[str, Any] = {}
    with contextlib.suppress(OSError, RuntimeError, yaml.YAMLError, AttributeError):
        text = Path(opts.params_files.get("hand_sim") or node_config("hand_sim")).read_text(
            encoding="utf-8")
        doc = yaml.safe_load(text) or {}
        for key in ("/**", "hand_sim", "/hand_sim", "/**/hand_sim"):
            given.update((doc.get(key) or {}).get("ros__parameters") or {})
    given["hand"] = opts.hand  # the command line's parameters win over the file's
    if opts.object is not None:
        given.update(object_parameters(parse_object_spec(opts.object))["hand_sim"])
    for kv in opts.params.get("hand_sim", []):
        key, _, value = kv.partition(":=")
        given[key] = yaml.safe_load(value)
    duration = scen.duration if opts.duration is None else opts.duration
    data = {"scenario": scen.name, "mode": opts.mode, "sim_mode": opts.sim_mode,
            "hand": opts.hand, "duration": repr(float(duration)),
            "namespace": normalize_namespace(opts.namespace),
            "revision": code_revision()}
    # a hand or object the node refuses: the run fails with the node's reason, the bag
    # just has no object entry
    with contextlib.suppress(IpcError, OSError, ValueError, TypeError):
        obj = object_from_parameters(
            hand_by_name(str(given["hand"])), str(given.get("object_shape", "")),
            list(given.get("object_size") or []), float(given.get("object_mass", 0.0)),
            float(given.get("object_friction", 0.0)), owner="hand_sim")
        data.update({"object": obj.shape, "object_size": str(list(obj.size)),
                     "object_mass": str(obj.mass), "object_friction": str(obj.friction)})
    return data


def _wait_graph(node: Any, executor: Any, opts: GraphOptions, procs: dict[str, Any],
                deadline: float) -> None:
    """Block until every node is connected (and the recorder sees every publisher)."""
    ns = opts.namespace
    need_sub = {"/joint_states": 1 if "ipc_controller" in opts.nodes else 0,
                "/hand_sim/contacts": 1 if "surface_normals" in opts.nodes else 0,
                "/effort_controller/commands": 1 if "hand_sim" in opts.nodes else 0}
    need_pub = {"/effort_controller/commands": 1 if "ipc_controller" in opts.nodes else 0,
                "/surface_normals": 1 if "surface_normals" in opts.nodes else 0}
    if opts.record:
        for t in PUBLISHED:
            if t in _PUBLISHER and _PUBLISHER[t] not in opts.nodes:
                continue
            need_pub[t] = max(need_pub.get(t, 0), 1)
        # every node publishes diagnostics: all of them known before the QoS is read
        need_pub["/diagnostics"] = len(opts.nodes)
        for t in need_sub:
            need_sub[t] += 1  # the recorder
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
        for name, p in procs.items():
            if p.poll() is not None:
                raise RuntimeError(f"node {name} exited with code {p.returncode} at start-up")
        ok = all(node.count_subscribers(topic_name(t, ns)) >= n for t, n in need_sub.items()) \
            and all(node.count_publishers(topic_name(t, ns)) >= n for t, n in need_pub.items())
        # the disturbance answers /clock: its subscription known before state 0 is sent (a
        # slow start of that node alone once missed every clock of a 0.3 s run); /clock has
        # other subscribers (every node on sim time), so it is looked up by node name
        if ok and "disturbance" in opts.nodes:
            ok = any(i.node_name == "disturbance" for i in
                     node.get_subscriptions_info_by_topic(topic_name("/clock", ns)))
        if ok:
            return
    raise TimeoutError("the graph did not connect in time")


def _wait_recorder(recorder: Recorder, executor: Any, deadline: float) -> None:
    """Block until the recorder's subscriptions have matched every publisher the graph
    knows: discovered is not matched, and a message published in between (the one zero
    wrench of a run, state 0) would be missing from the bag."""
    while recorder.unmatched():
        if time.monotonic() > deadline:
            raise TimeoutError("the recorder did not match the publishers of "
                               f"{', '.join(recorder.unmatched())} in time")
        executor.spin_once(timeout_sec=0.02)


def _call_pause(node: Any, executor: Any, paused: bool, deadline: float,
                namespace: str = "") -> None:
    from std_srvs.srv import SetBool
    service = f"{normalize_namespace(namespace)}/hand_sim/set_pause"
    cli = node.create_client(SetBool, service)
    while not cli.wait_for_service(timeout_sec=0.1):
        if time.monotonic() > deadline:
            raise TimeoutError(f"{service} not available")
    fut = cli.call_async(SetBool.Request(data=paused))
    while not fut.done():
        executor.spin_once(timeout_sec=0.05)
        if time.monotonic() > deadline:
            raise TimeoutError(f"{service} did not answer")


def _stop_all(procs: dict[str, subprocess.Popen[bytes]], grace: float = 15.0) -> list[str]:
    """SIGINT every node still running; SIGKILL those not ended within ``grace`` seconds
    (their names are returned)."""
    # generous: a node can still be importing rclpy/numpy when a short run ends (first run
    # of a fresh checkout, loaded machine) and only handles SIGINT once that is done
    for p in procs.values():
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    end = time.monotonic() + grace
    killed = []
    for name, p in procs.items():
        try:
            p.wait(timeout=max(0.1, end - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
            killed.append(name)
    return killed


def _cpu_of(procs: dict[str, subprocess.Popen[bytes]]) -> dict[str, float]:
    """CPU seconds so far of each node process still running (all its threads)."""
    from ipc_ros_common.cycle_trace import process_cpu_seconds

    out = {"launcher": process_cpu_seconds()}
    for name, proc in procs.items():
        try:
            out[name] = process_cpu_seconds(proc.pid)
        except OSError:
            continue  # ended
    return out


@contextmanager
def _participant_environ(env: Mapping[str, str]) -> Iterator[None]:
    """``os.environ`` holds ``env``'s discovery variables for the block, then as before.

    rclpy takes the domain id as an argument but no discovery options, and rcl_init reads
    those from the environment; this is the only edit, undone when rclpy.init returns.
    """
    saved = {k: os.environ.get(k) for k in _PARTICIPANT_VARS}
    try:
        for k in _PARTICIPANT_VARS:
            if k in env:
                os.environ[k] = env[k]
            else:
                os.environ.pop(k, None)
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _domain_id(env: Mapping[str, str]) -> int:
    """The ROS_DOMAIN_ID of ``env`` as rcl reads it (unset or empty: domain 0)."""
    text = env.get("ROS_DOMAIN_ID", "").strip()
    return int(text) if text else 0


def run_graph(opts: GraphOptions, env: Mapping[str, str] | None = None, *,
              stop: threading.Event | None = None) -> dict[str, Any]:
    """Run the graph until the scenario's duration (or a failure, the timeout, ``stop``).

    Args:
        opts: what to start (``opts`` itself is not modified).
        env: the environment of the node processes, through :func:`graph_env`
            (default: this process's); its ROS_DOMAIN_ID and discovery range are also the
            launcher's own participant's.
        stop: set it (from a signal handler or another thread) to end the run early; the
            status is then 'interrupted'.

    Returns:
        A summary: ``status`` ('done', 'interrupted', 'timeout', 'failed'), ``failed_node``,
        ``error``, ``exit_codes``, ``teardown_killed`` (nodes SIGKILLed because they had
        not ended 15 s after SIGINT; after a run that reached its duration this does not
        fail it), hand_sim ``stats`` (rtf, rate_hz, steps, ...), ``bag``
        and per-topic ``recorded`` counts, ``cpu_s`` of each process over the run,
        ``run_wall_time``, ``commands`` and ``logs`` (the folder of the node logs when
        ``quiet``).
    """
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    env = graph_env(env)
    tmp = tempfile.mkdtemp(prefix="ipc_graph_")
    if opts.stats_file is None:
        opts = replace(opts, stats_file=os.path.join(tmp, "stats.json"))
    stop = threading.Event() if stop is None else stop
    cmds = node_commands(opts)
    ctx = rclpy.Context()
    with _participant_environ(env):
        rclpy.init(context=ctx, domain_id=_domain_id(env),
                   signal_handler_options=SignalHandlerOptions.NO)
    ns = normalize_namespace(opts.namespace)
    # in the graph's namespace: two launchers in one domain are two distinct nodes
    node = rclpy.create_node("graph_launcher", context=ctx, namespace=ns or None)
    # the recorder takes every message of the graph: the events executor dispatches them
    # with less CPU than the wait-set one, and a recorder that falls behind by more than
    # the publishers' history loses messages
    executor = EventsExecutor(context=ctx)
    executor.add_node(node)
    recorder = Recorder(node, opts.record, {topic_name(t, ns): ty for t, ty in TOPICS.items()},
                        bag_custom_data(opts)) if opts.record else None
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
        if recorder is not None:
            _wait_recorder(recorder, executor, min(deadline, time.monotonic() + 10.0))
            recorder.open_connections()  # every publisher is known: their offered QoS
        if "hand_sim" in procs:
            _call_pause(node, executor, False, time.monotonic() + 30.0, ns)
        t_run = time.monotonic()
        cpu0 = _cpu_of(procs)  # the other nodes' CPU per cycle (hand_sim counts its own)
        # the recorder's subscriptions need spinning; otherwise only the node processes are
        # watched, and a slower loop leaves the cores to the graph
        period = 0.02 if recorder is not None else 0.1
        while True:
            executor.spin_once(timeout_sec=period)
            if stop.is_set():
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
            # the disturbance's one zero wrench (kind none) waits up to its MATCH_WAIT for
            # a writer-side match with the recorder; a short run can end before it goes out
            owed = end + (DISTURBANCE_MATCH_WAIT if "disturbance" in procs else 0.0)
            while time.monotonic() < end or (
                    time.monotonic() < owed
                    and recorder.counts.get(topic_name("/hand_sim/external_wrench", ns), 0)
                    == 0):
                executor.spin_once(timeout_sec=0.02)
    except (RuntimeError, TimeoutError) as exc:
        summary["status"] = "failed"
        summary["error"] = str(exc)
    finally:
        teardown_killed = _stop_all(procs)
        summary["teardown_killed"] = teardown_killed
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
        # detached before it is destroyed (as rclpy.spin does): the events executor can
        # still be dispatching the nodes' unmatch events
        with contextlib.suppress(Exception):
            executor.remove_node(node)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    if summary["status"] == "done":
        # a node killed after the run reached its duration had done its work: its middleware
        # teardown hung (rare in this rclpy build; the node's own watchdog could not run),
        # which the summary names without failing the run
        bad = {n: c for n, c in summary["exit_codes"].items()
               if c not in (0, -signal.SIGINT)
               and not (c == -signal.SIGKILL and n in summary["teardown_killed"])}
        if bad:
            summary["status"] = "failed"
            summary["failed_node"] = next(iter(bad))
    try:
        with open(opts.stats_file, encoding="utf-8") as fh:
            summary["stats"] = json.load(fh)
    except (OSError, ValueError):
        summary["stats"] = None
    return summary
