"""The ROS backend of the experiments: an ipc_core ``Scenario`` through the node graph.

:func:`run_scenario_ros` is the graph's counterpart of ``InProcessRunner.run``: the same
scenario, played by the nodes in lockstep, recorded into a bag and read back into the
runner's arrays (:mod:`ipc_bringup.bag_reader`), so the analysis takes either.
"""

from __future__ import annotations

import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ipc_bringup.bag_reader import read_bag_arrays
from ipc_bringup.graph import GraphOptions, param_text, run_graph
from ipc_core.model.hand_description import hand_by_name


def _config_param(value: Any) -> Any:
    """A ControllerConfig override as an ipc_controller parameter value."""
    if isinstance(value, (bool, str)):
        return value
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return float(arr)
    if arr.ndim == 2:  # a diagonal stiffness given as a matrix
        arr = np.diag(arr)
    return [float(v) for v in arr.reshape(-1)]


def run_scenario_ros(scenario: Any, mode: str, out_dir: str | Path,
                     config_overrides: dict[str, Any] | None = None, *, hand: str = "thesis",
                     env: Mapping[str, str] | None = None, timeout: float | None = None,
                     namespace: str = "", obj: str | None = None) -> dict[str, Any]:
    """Run an ipc_core ``Scenario`` through the ROS graph in lockstep and read it back.

    Pose steps and compensation_on_at go to ipc_controller (``pose_steps``,
    ``compensation_on_at``), gravity_on_at to hand_sim, the wrench profile to the
    disturbance node (with ``wrench_lockstep``); ``config_overrides`` (ControllerConfig
    fields that are ipc_controller parameters) become ``-p`` parameters. Diagnostics are
    published every tick; the bag is written to ``out_dir/bag`` (replaced if present) and
    the arrays to ``out_dir/recording.npz``.

    Args:
        scenario: the ipc_core ``Scenario`` to play.
        mode: the controller, 'ipc' or 'ipc_if'.
        out_dir: where the bag and ``recording.npz`` go (created if missing).
        config_overrides: ControllerConfig fields that are ipc_controller parameters.
        hand: the hand model's name.
        env: the node processes' environment (see :func:`ipc_bringup.graph.run_graph`).
        timeout: wall-time bound [s] (default: 120 s plus 100 s per simulated second).
        namespace: the graph's ROS namespace ("" = the root).
        obj: the object as ``sphere:D:M | cylinder:D:H:M | box:X:Y:Z:M`` (None: the hand's
            default object, the nodes' default, as ``InProcessRunner(hand)``'s).

    Returns:
        The arrays of :func:`ipc_bringup.bag_reader.read_bag_arrays` (the keys and sampling
        of ``runner.Recording.arrays`` where a topic carries them, plus ``qd``).

    Raises:
        RuntimeError: the graph run did not finish ('failed', 'timeout', 'interrupted').
    """
    ctl_params = [f"mode:={mode}"]
    for key, value in (config_overrides or {}).items():
        if key == "mode":
            continue
        ctl_params.append(f"{key}:={param_text(_config_param(value))}")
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
                        timeout=timeout or 120.0 + 100.0 * scenario.duration,
                        namespace=namespace, object=obj)
    res = run_graph(opts, env)
    if res["status"] != "done":
        why = res.get("error") or res["status"]
        raise RuntimeError(f"graph run of {scenario.name} failed: {why} "
                           f"(node {res['failed_node']}, logs in {res['logs']})")
    rec = read_bag_arrays(bag, scenario, hand_desc.timestep, hand_desc.n_fingers, namespace)
    np.savez_compressed(out / "recording.npz", **rec)
    return rec
