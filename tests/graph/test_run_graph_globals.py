"""run_graph as a library: it leaves the process's signal handlers and environment alone.

The node processes get the caller's environment explicitly and the launcher's own
participant its domain id explicitly, so a caller whose ``os.environ`` names another
domain still gets a connected graph; ``stop`` ends a run from another thread.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from ipc_bringup.graph import GraphOptions, node_commands, run_graph

pytestmark = pytest.mark.graph
SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _sentinel(_sig: int, _frame: Any) -> None:  # a handler run_graph must keep
    raise AssertionError("the test's own handler is never called")


def test_run_graph_leaves_signal_handlers_and_environ_as_found(
        ros_env: dict[str, str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    # this process's own environment names another domain and no discovery range: the
    # graph connects only if the launcher takes both from the env it is given
    monkeypatch.setenv("ROS_DOMAIN_ID", str(int(ros_env["ROS_DOMAIN_ID"]) + 100))
    monkeypatch.delenv("ROS_AUTOMATIC_DISCOVERY_RANGE", raising=False)
    opts = GraphOptions(scenario="hold", duration=0.05, quiet=True, timeout=120.0)
    # imported first: mujoco sets PYOPENGL_PLATFORM on its first import (with
    # MUJOCO_GL=osmesa), a library's import side effect and not the launcher's doing
    node_commands(opts)
    previous = {sig: signal.signal(sig, _sentinel) for sig in SIGNALS}
    try:
        environ_before = dict(os.environ)
        seen: set[Any] = set()
        done = threading.Event()

        def watch() -> None:  # the handlers during the run, not only after it
            while not done.is_set():
                seen.update(signal.getsignal(sig) for sig in SIGNALS)
                time.sleep(0.01)

        watcher = threading.Thread(target=watch, daemon=True)
        watcher.start()
        try:
            res = run_graph(opts, ros_env)
        finally:
            done.set()
            watcher.join(timeout=5)
        handlers_after = {sig: signal.getsignal(sig) for sig in SIGNALS}
        environ_after = dict(os.environ)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    assert res["status"] == "done", res
    assert res["stats"]["steps"] == round(0.05 / res["stats"]["timestep"]), res["stats"]
    assert seen == {_sentinel}, seen
    assert handlers_after == {sig: _sentinel for sig in SIGNALS}
    assert environ_after == environ_before


def test_stop_event_ends_the_run(ros_env: dict[str, str]) -> None:
    stop = threading.Event()
    timer = threading.Timer(5.0, stop.set)
    timer.start()
    try:
        res = run_graph(GraphOptions(scenario="hold", duration=1000.0, quiet=True,
                                     timeout=300.0), ros_env, stop=stop)
    finally:
        timer.cancel()
    assert res["status"] == "interrupted", res
    assert all(code in (0, -signal.SIGINT) for code in res["exit_codes"].values()), res
