"""The parameters of ``ipc_controller``: declaration, and the validated core configurations.

ROS parameter -> :class:`~ipc_core.control.controller_config.ControllerConfig` field for the
gains (:data:`GAINS`, changeable at run time), and -> :class:`~ipc_core.loop.controller_loop.
ControllerLoopConfig` for the policy (scenario, normals degradation, hold, safety limits).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.node import Node

from ipc_core.control.controller_config import ControllerConfig
from ipc_core.loop.controller_loop import ControllerLoopConfig
from ipc_core.loop.runner import controller_config_for
from ipc_core.loop.scenario import Scenario, parse_pose_steps, scenario_by_name
from ipc_core.model.grasp import solve_initial_grasp
from ipc_core.model.hand_description import HandDescription
from ipc_core.model.scales import object_from_parameters

# ROS parameter -> ControllerConfig field; (kind, description)
GAINS: dict[str, tuple[str, str]] = {
    "mode": ("str", "ipc (connection springs) or ipc_if (normal internal forces)"),
    "stiffness_translational": ("vec", "K_o,t diagonal in the virtual frame [N/m], 3 values > 0"),
    "stiffness_rotational": ("vec", "K_o,r diagonal [N m/rad], 3 values > 0"),
    "damping_ratio": ("vec", "xi for translational, rotational, internal coordinates in [0,1]"),
    "connection_stiffness": ("fingers", "K_conn,i [N/m], 1 or N values > 0"),
    "rest_length": ("fingers", "l_i,des, 1 or N values >= 0"),
    "internal_force": ("fingers", "IPC-IF desired normal force f_s,i [N], 1 or N values >= 0"),
    "null_stiffness": ("float", "K_N of the coupling subtask [N m/rad] >= 0"),
    "null_damping": ("float", "D_N [N m s/rad] >= 0"),
    "coupling": ("float", "alpha of theta_3 = alpha theta_4, in [0, 1]"),
    "gravity_compensation": ("bool", "add the object's weight to f_o, m_o"),
    "object_mass": ("float", "object mass the compensation and damping assume > 0"),
    "object_inertia": ("float", "scalar object inertia for the damping design >= 0"),
    "torque_limit": ("float", "per-joint torque saturation [N m] > 0"),
    "tip_force_limit": ("float", "fingertip force saturation of the internal forces [N] > 0"),
    "grasp_rank_tol": ("float", "IPC-IF grasp-matrix rank tolerance, in (0, 0.1]"),
    "internal_force_mode": ("str", "IPC-IF squeeze: fixed (the thesis's projected f_s) or "
                                   "friction_cone (f_s scaled by the least factor >= 1 that "
                                   "keeps every commanded fingertip force in its cone)"),
    "friction_coefficient": ("float", "mu of the fingertip/object contacts the "
                                      "friction_cone mode assumes > 0 (the simulation's: 1.0 "
                                      "for the shipped objects)"),
    "friction_cone_margin": ("float", "friction_cone mode: keep |f_t| <= margin mu f_n, "
                                      "margin in (0, 1]"),
    "internal_force_max_scale": ("float", "friction_cone mode: the largest factor on f_s, "
                                          ">= 1"),
}
RANGES = {"null_stiffness": (0.0, 1e9), "null_damping": (0.0, 1e9), "coupling": (0.0, 1.0),
          "object_inertia": (0.0, 1e9)}


def to_param(kind: str, value: Any) -> Any:
    """A ControllerConfig value as a ROS parameter value."""
    if kind in ("vec", "fingers"):
        arr = np.atleast_1d(np.asarray(value, dtype=float))
        if kind == "vec" and arr.ndim == 2:
            arr = np.diag(arr)
        return [float(v) for v in arr.reshape(-1)]
    if kind == "float":
        return float(value)
    return value


def to_config(kind: str, value: Any) -> Any:
    """A ROS parameter value as a ControllerConfig value."""
    if kind == "fingers":
        vals = list(value)
        return float(vals[0]) if len(vals) == 1 else tuple(float(v) for v in vals)
    if kind == "vec":
        return tuple(float(v) for v in value)
    return value


def _d(text: str, read_only: bool = False, lo: float | None = None,
       hi: float | None = None) -> ParameterDescriptor:
    d = ParameterDescriptor(description=text, read_only=read_only)
    if lo is not None:
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    return d


def _policy_parameters(hand: HandDescription) -> list[tuple[str, Any, ParameterDescriptor]]:
    """(name, default, descriptor) of every parameter beside the model and the gains; the
    loop's defaults are the hand's (:meth:`ControllerLoopConfig.for_hand`, as the in-process
    runner's)."""
    ro = True
    loop = ControllerLoopConfig.for_hand(hand)
    return [
        ("scenario", "", _d("built-in scenario whose pose steps / compensation event to play",
                            ro)),
        ("pose_steps", [float("nan")], _d("[t, tx, ty, tz, rx, ry, rz] * k offsets from the "
                                          "initial frame (nan = unused; overrides the "
                                          "scenario's)", ro)),
        ("compensation_on_at", -1.0, _d("sim time gravity compensation switches on [s], <0 = "
                                        "never/scenario", ro)),
        ("normals_timeout", 0.05, _d("wall time to wait for the normals of the current state "
                                     "[s]", lo=0.0, hi=10.0)),
        ("first_normals_timeout", 5.0, _d(
            "at the first state of a run, wait this long [wall s] for its normals (the "
            "normals node's subscriptions may still be matching; hand_sim re-publishes "
            "state 0 meanwhile)", lo=0.0, hi=60.0)),
        ("diagnostics_every", 1, _d("publish virtual_frame/object_wrench/internal_forces "
                                    "every N ticks")),
        ("markers_every", 50, _d("publish RViz markers every N ticks while subscribed (0 = "
                                 "never)")),
        ("fingertip_force_limit", loop.tip_force_limit, _d(
            "limit of the commanded Cartesian fingertip force |(J_i^T)^+ (tau_i - g_i)| [N]; "
            "finger torques are scaled down (DLR Hand II: 30 N; thesis units: 1000)",
            lo=1e-6, hi=1e12)),
        ("max_position_abs", 100.0, _d("reject joint states with |q| above [rad]", ro)),
        ("max_velocity_abs", 1.0e4, _d("reject joint states with |qd| above [rad/s]", ro)),
        ("max_state_age", 0.5, _d("with use_sim_time: reject states/poses older than this "
                                  "[s]", ro)),
        ("max_desired_offset", 1.0 * hand.length_unit, _d(
            "reject desired poses farther than this from the initial frame", ro)),
        ("normals_max_age", loop.normals_max_age, _d(
            "IPC-IF: hold the last normals at most this long [sim s], then fall back to the "
            "IPC springs", ro)),
        ("min_frame_conditioning", 0.02, _d("hold the joints when the virtual frame is worse "
                                            "conditioned", ro)),
        ("max_inertia_condition", 1.0e6, _d("hold the joints when cond(M) exceeds this", ro)),
        ("hold_kp", loop.hold_kp, _d("fallback hold stiffness", ro)),
        ("hold_kd", loop.hold_kd, _d("fallback hold damping", ro)),
        ("diagnostics_period", 1.0, _d("/diagnostics period [wall s]", ro)),
        ("sensor_pairing", "latest", _d(
            "how /surface_normals pair with a joint state: latest (real time, a real hand: "
            "the latest cloud not newer than the state within sensor_max_age, never a "
            "wait) or exact (lockstep: the previous state's cloud, waited for up to "
            "normals_timeout; deterministic)", ro)),
        ("sensor_max_age", 0.1, _d("latest pairing: the oldest normals [s of the stamps' "
                                   "clock] still paired with a state; older ones are stale "
                                   "(normals_held, then ipc_springs)", ro, lo=1e-6, hi=1e3)),
        ("state_timeout", 0.5, _d("no joint state for this long [wall s] after one was "
                                  "answered: publish safe_command, fallback state_timeout "
                                  "(ERROR)", ro, lo=1e-3, hi=1e3)),
        ("safe_command", "gravity_hold", _d(
            "the command at a state timeout and at SIGINT/SIGTERM: gravity_hold (the hold "
            "law at the last state: its gravity torques), zero, or none (no safe stop: a "
            "lockstep simulator steps only on answers)", ro)),
        ("object_feedback", False, _d(
            "object-pose feedback: subscribe hand_sim/object_pose (a pose tracker on a real "
            "hand; remap it) and shift the desired pose by the filtered offset of the virtual "
            "frame from the frame the object carries, so the impedance acts on the object "
            "(ipc_core.loop.object_feedback); paired with the states as the normals are",
            ro)),
        ("object_feedback_time_constant", loop.object_feedback_time_constant, _d(
            "object_feedback: the offset's low-pass time constant [sim s]", ro,
            lo=1e-6, hi=1e3)),
        ("object_feedback_max_translation", loop.object_feedback_max_translation, _d(
            "object_feedback: the largest position correction [length unit]", ro,
            lo=1e-9, hi=1e3)),
        ("object_feedback_max_rotation", loop.object_feedback_max_rotation, _d(
            "object_feedback: the largest orientation correction [rad]", ro, lo=1e-9,
            hi=3.2)),
    ]


def declare(node: Node, hand_param: str = "hand") -> tuple[ControllerConfig,
                                                           ControllerLoopConfig]:
    """Declare every parameter of ``node`` (the ``hand`` and object ones first) and build
    the validated configurations: (the control law's, the loop's)."""
    from ipc_core.model.hand_description import hand_by_name

    p = node.declare_parameter
    g = node.get_parameter
    p(hand_param, "thesis", _d("hand model", True))
    # the object: a parameter not given (its default: "", [0.0], 0.0) is the hand's default
    # object's (ipc_core.model.scales.object_from_parameters), as in the in-process runner
    p("object_shape", "", _d("object shape (sphere, cylinder, box) of the initial grasp; "
                             "empty = the hand's default object (its size and mass too, "
                             "unless given)", True))
    p("object_size", [0.0], _d("object half sizes, as hand_sim's; [0.0] = the hand's "
                               "default object's (its shape only)", True))
    p("object_model_mass", 0.0, _d("mass of the object model [kg], the default of the "
                                   "object_mass gain; 0 = the hand's default object's",
                                   True, lo=0.0, hi=1e9))
    hand = hand_by_name(g(hand_param).value)
    obj = object_from_parameters(hand, g("object_shape").value, list(g("object_size").value),
                                 float(g("object_model_mass").value), owner="ipc_controller")
    initial = solve_initial_grasp(hand, obj)
    base = controller_config_for(hand, obj, initial)
    p("joints", list(hand.joint_names), _d(
        "the joint order of /effort_controller/commands (a permutation of the hand model's "
        "joint names; a driver's controller expects its own order). /joint_states are "
        "mapped by name: any order, extra joints ignored, a missing joint refused", True))
    for name, (kind, text) in GAINS.items():
        desc = _d(text)
        if name in RANGES:
            desc = _d(text, lo=RANGES[name][0], hi=RANGES[name][1])
        p(name, to_param(kind, getattr(base, name)), desc)
    for name, default, desc in _policy_parameters(hand):
        p(name, default, desc)
    changes = {n: to_config(k, g(n).value) for n, (k, _) in GAINS.items()}
    # the COM lever arm belongs to the frame the chosen mode controls (runner's rule)
    base = controller_config_for(hand, obj, initial, mode=changes.get("mode", base.mode))
    config = base.with_changes(**changes)
    scen_name = g("scenario").value
    scen = scenario_by_name(scen_name, hand.length_unit) if scen_name \
        else Scenario("topic", 1.0)
    flat = list(g("pose_steps").value)
    steps = parse_pose_steps(flat) if flat and not all(math.isnan(v) for v in flat) \
        else scen.pose_steps
    comp = float(g("compensation_on_at").value)
    scen = Scenario(scen.name, scen.duration, steps,
                    compensation_on_at=comp if comp >= 0 else scen.compensation_on_at)
    loop_config = ControllerLoopConfig(
        scenario=scen, normals_max_age=float(g("normals_max_age").value),
        hold_kp=float(g("hold_kp").value), hold_kd=float(g("hold_kd").value),
        tip_force_limit=float(g("fingertip_force_limit").value),
        min_frame_conditioning=float(g("min_frame_conditioning").value),
        max_inertia_condition=float(g("max_inertia_condition").value),
        sensor_pairing=str(g("sensor_pairing").value),
        sensor_max_age=float(g("sensor_max_age").value),
        state_timeout=float(g("state_timeout").value),
        safe_command=str(g("safe_command").value),
        normals_timeout=float(g("normals_timeout").value),
        first_normals_timeout=float(g("first_normals_timeout").value),
        max_desired_offset=float(g("max_desired_offset").value),
        object_feedback=bool(g("object_feedback").value),
        object_feedback_time_constant=float(g("object_feedback_time_constant").value),
        object_feedback_max_translation=float(g("object_feedback_max_translation").value),
        object_feedback_max_rotation=float(g("object_feedback_max_rotation").value))
    return config, loop_config


@dataclass
class Update:
    """A checked run-time parameter change (None / empty: unchanged).

    Attributes:
        gains: ControllerConfig fields to change.
        tip_force_limit: the loop's fingertip force limit [N].
        normals_timeout: the loop's wait for the normals [wall s].
        diagnostics_every: the per-tick diagnostics every N ticks.
        markers_every: the markers every N ticks.
    """

    gains: dict[str, Any] = field(default_factory=dict)
    tip_force_limit: float | None = None
    normals_timeout: float | None = None
    diagnostics_every: int | None = None
    markers_every: int | None = None


def parse_update(params: list[Any]) -> Update | str:
    """The change ``params`` ask for, or the reason it is refused (then nothing changes)."""
    upd = Update()
    for prm in params:
        if prm.name in GAINS:
            try:
                upd.gains[prm.name] = to_config(GAINS[prm.name][0], prm.value)
            except (TypeError, ValueError, IndexError) as exc:
                return f"{prm.name} = {prm.value!r}: {exc}"
        elif prm.name == "fingertip_force_limit":
            tip_limit = float(prm.value)
            if not (math.isfinite(tip_limit) and tip_limit > 0):
                return f"fingertip_force_limit = {tip_limit}: must be > 0"
            upd.tip_force_limit = tip_limit
        elif prm.name == "normals_timeout":
            upd.normals_timeout = float(prm.value)
        elif prm.name == "diagnostics_every":
            if int(prm.value) < 1:
                return "diagnostics_every must be >= 1"
            upd.diagnostics_every = int(prm.value)
        elif prm.name == "markers_every":
            upd.markers_every = int(prm.value)
    return upd
