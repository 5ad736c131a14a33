"""Plain Python launcher of the node graph (no ros2 launch needed).

Starts hand_sim, surface_normals, disturbance and ipc_controller as separate processes
(:func:`ipc_bringup.graph.run_graph`) and stops them on Ctrl-C / SIGTERM, when the run's sim
duration is reached, or when a node dies (non-zero exit naming the node). ``--record DIR``
records every topic of the graph into a rosbag2 bag (MCAP storage, metadata version 9).

    ros2 run ipc_bringup ipc_launch --scenario rotz --mode ipc_if --duration 2 --record out/bag
    scripts/launch.py --scenario demo --sim-mode realtime --speed-factor 0.5
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from ipc_bringup.graph import (
    MODES,
    NODES,
    NORMALS_SOURCES,
    RT_NODES,
    RT_PRIORITY,
    SIM_MODES,
    GraphOptions,
    normalize_namespace,
    run_graph,
)
from ipc_core.io.cli_specs import OBJECT_SPEC_HELP, hand_arg, hand_help, object_arg
from ipc_core.loop.scenario import builtin_scenarios


@contextmanager
def stop_on_signals(stop: threading.Event) -> Iterator[None]:
    """SIGINT and SIGTERM set ``stop`` inside the block; the previous handlers after it."""

    def handler(_sig: int, _frame: Any) -> None:
        stop.set()

    old = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, previous in old.items():
            signal.signal(sig, previous)


def _names(values: Any) -> str:
    return ", ".join(sorted(values))


def _namespace(text: str) -> str:
    try:
        return normalize_namespace(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).split(": ", 1)[-1]) from None


def _object(text: str) -> str:
    """``--object``: the specification text, once it parses (the nodes get parameters)."""
    object_arg(text)
    return text


def parser() -> argparse.ArgumentParser:
    """The launcher's argument parser (every option with its valid names)."""
    scenarios = builtin_scenarios()
    nodes = _names(NODES)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="rotz", choices=sorted(scenarios), metavar="NAME",
                    help=f"built-in scenario: {_names(scenarios)} (default rotz)")
    ap.add_argument("--mode", default="ipc_if", choices=MODES,
                    help=f"controller: {_names(MODES)} (default ipc_if)")
    ap.add_argument("--gravity-compensation", action="store_true",
                    help="ipc_controller parameter gravity_compensation:=true (compensate the "
                         "object's weight)")
    ap.add_argument("--sim-mode", default="lockstep", choices=SIM_MODES,
                    help="hand_sim pacing: lockstep (one step per command, deterministic; "
                         "default) or realtime (wall clock times --speed-factor)")
    ap.add_argument("--speed-factor", type=float, default=1.0, metavar="X",
                    help="realtime mode: sim seconds per wall second (default 1.0)")
    ap.add_argument("--duration", type=float, default=None, metavar="S",
                    help="sim seconds (default: the scenario's)")
    ap.add_argument("--timestep", type=float, default=0.0, metavar="S",
                    help="sim timestep [s] (default 0: the hand's)")
    ap.add_argument("--hand", default="thesis", type=hand_arg, metavar="NAME",
                    help=hand_help())
    ap.add_argument("--object", default=None, type=_object, metavar="SPEC",
                    help=OBJECT_SPEC_HELP + "; sets the object parameters of hand_sim, "
                         "ipc_controller and surface_normals")
    ap.add_argument("--normals-source", default="contacts", choices=NORMALS_SOURCES,
                    help="surface_normals input: contacts (the simulated contact points; "
                         "default) or geometry (the object pose and its known shape)")
    ap.add_argument("--record", default=None, metavar="DIR",
                    help="record every topic of the graph into a rosbag2 bag DIR")
    ap.add_argument("--params-file", action="append", default=[], metavar="NODE=YAML",
                    help=f"parameter file of a node instead of its package's ({nodes}); "
                         "repeatable")
    ap.add_argument("-p", "--param", action="append", default=[], metavar="NODE:KEY:=VALUE",
                    help=f"one parameter of a node ({nodes}); repeatable")
    ap.add_argument("--trajectory", default=None, metavar="NPZ",
                    help="hand_sim writes the state trajectory to this npz")
    ap.add_argument("--timeout", type=float, default=3600.0, metavar="S",
                    help="wall-time bound of the whole run [s] (default 3600)")
    ap.add_argument("--quiet", action="store_true",
                    help="node output to log files (their folder is printed)")
    ap.add_argument("--diagnostics-every", type=int, default=None, metavar="N",
                    help="controller virtual_frame/object_wrench/internal_forces every N "
                         "ticks (1 for analysis runs; default: the yaml's)")
    ap.add_argument("--markers-every", type=int, default=None, metavar="N",
                    help="controller RViz markers every N ticks (0 = never; default: the "
                         "yaml's)")
    ap.add_argument("--namespace", default="", metavar="NAME", type=_namespace,
                    help="ROS namespace of the whole graph: nodes, topics, services and "
                         "/clock move under /NAME (/diagnostics stays global), so that "
                         "several graphs share one ROS domain (default: the root)")
    ap.add_argument("--rt-priority", type=int, default=RT_PRIORITY, metavar="N",
                    help=f"SCHED_FIFO priority of {' and '.join(RT_NODES)} once started "
                         "(surface_normals: half of it), where permitted (default "
                         f"{RT_PRIORITY} = normal scheduling)")
    return ap


def options(a: argparse.Namespace) -> GraphOptions:
    """The graph options of parsed arguments."""
    params: dict[str, list[str]] = {}
    for item in a.param:
        nodename, _, kv = item.partition(":")
        params.setdefault(nodename, []).append(kv)
    if a.gravity_compensation:
        params.setdefault("ipc_controller", []).append("gravity_compensation:=true")
    files = dict(item.split("=", 1) for item in a.params_file)
    return GraphOptions(scenario=a.scenario, mode=a.mode, sim_mode=a.sim_mode,
                        speed_factor=a.speed_factor, duration=a.duration, timestep=a.timestep,
                        hand=a.hand, normals_source=a.normals_source, record=a.record,
                        params=params, params_files=files, trajectory_file=a.trajectory,
                        timeout=a.timeout, quiet=a.quiet,
                        diagnostics_every=a.diagnostics_every, markers_every=a.markers_every,
                        rt_priority=a.rt_priority, namespace=a.namespace,
                        object=a.object)


def print_summary(res: dict[str, Any]) -> None:
    """The run's summary on stdout (status, hand_sim's figures, exit codes, bag counts)."""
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
    if res.get("teardown_killed"):
        print(f"warning: killed after 15 s of teardown (middleware hang): "
              f"{', '.join(res['teardown_killed'])}")
    if res.get("logs"):
        print(f"node logs: {res['logs']}")
    if res.get("bag"):
        print(f"bag: {res['bag']} (mcap, version 9)")
        for t, n in res.get("recorded", {}).items():
            print(f"  {t}: {n}")


def main(argv: list[str] | None = None) -> int:
    """Run the graph from the command line; 0 when it finished or was interrupted."""
    opts = options(parser().parse_args(argv))
    stop = threading.Event()
    with stop_on_signals(stop):
        res = run_graph(opts, stop=stop)
    print_summary(res)
    return 0 if res["status"] in ("done", "interrupted") else 1


if __name__ == "__main__":
    sys.exit(main())
