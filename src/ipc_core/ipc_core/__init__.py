"""ipc_core: object-level impedance control of a multi-finger hand (numpy + MuJoCo only).

Subpackages, by idea:

* :mod:`ipc_core.model`: hand descriptions, objects, MJCF, kinematics, the dynamics model,
  the initial grasp and its reachability on a moved object;
* :mod:`ipc_core.control`: the IPC / IPC-IF control law, its configuration, safety limits;
* :mod:`ipc_core.sim`: the MuJoCo simulation, surface normals, external wrenches;
* :mod:`ipc_core.io`: message-free layouts, input checks, health counters;
* :mod:`ipc_core.loop`: scenarios, the loop objects and the in-process runner;
* :mod:`ipc_core.report`: analysis, plots and rendering.

The names below are the public API; they are imported on first use (PEP 562), so that
``import ipc_core`` stays cheap and no subpackage imports another through this module.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS: dict[str, str] = {
    # errors
    "IpcError": "errors", "ConfigError": "errors", "ModelError": "errors",
    # model
    "FingerSpec": "model.hand_description", "HandDescription": "model.hand_description",
    "hand_by_name": "model.hand_description", "thesis_hand": "model.hand_description",
    "dlr_hand2": "model.hand_description", "ModelFinger": "model.hand_description",
    "Coupling": "model.hand_description", "load_hand_file": "model.hand_file",
    "ObjectSpec": "model.objects",
    "HandModel": "model.hand_model", "GraspSpec": "model.grasp",
    "InitialGrasp": "model.grasp", "solve_initial_grasp": "model.grasp",
    "FingerReach": "model.grasp", "grasp_reachability": "model.grasp",
    "ContactParams": "model.mjcf", "build_mjcf": "model.mjcf",
    # control
    "ControllerConfig": "control.controller_config", "IpcController": "control.controller",
    "ControlOutput": "control.controller", "VirtualFrame": "control.virtual_frame",
    "virtual_frame": "control.virtual_frame", "SafetyConfig": "control.safety",
    # sim
    "HandSimulation": "sim.simulation", "NormalExtractor": "sim.normals",
    "NormalsConfig": "sim.normals", "WrenchProfile": "sim.disturbance",
    # io
    "Contacts": "io.contacts", "InputBounds": "io.input_checks", "Health": "io.health",
    # loop
    "Scenario": "loop.scenario", "PoseStep": "loop.scenario",
    "scenario_by_name": "loop.scenario", "builtin_scenarios": "loop.scenario",
    "InProcessRunner": "loop.runner", "Recording": "loop.runner",
    "ControllerLoop": "loop.controller_loop", "ControllerLoopConfig": "loop.controller_loop",
    "SimulationLoop": "loop.simulation_loop", "SimulationLoopConfig": "loop.simulation_loop",
    "NormalsDropout": "loop.scenario",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'ipc_core' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
