"""The parameters of ``hand_sim`` (declared in one place; read by the node)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from ipc_core.errors import IpcError
from ipc_core.io.input_checks import InputBounds
from ipc_core.loop.scenario import Scenario, scenario_by_name
from ipc_core.loop.simulation_loop import SimulationLoopConfig
from ipc_core.model.hand_description import HandDescription, hand_by_name
from ipc_core.model.objects import ObjectSpec
from ipc_core.model.scales import object_from_parameters
from ipc_ros_common.node_runtime import descriptor, rt_priority_descriptor


def declare(node: Node) -> None:
    """Declare every parameter of the ``hand_sim`` node; the watchdog's defaults are the
    hand's (:meth:`SimulationLoopConfig.for_hand`, as the in-process runner's), so ``hand``
    is declared and read first (raises IpcError for an unknown hand)."""
    p = node.declare_parameter
    p("hand", "thesis", descriptor("hand model: a shipped hand's name (thesis, thesis3, "
                                   "dlr_hand2, tripod) or a hand file's path", read_only=True))
    loop = SimulationLoopConfig.for_hand(hand_by_name(node.get_parameter("hand").value))
    # the object: a parameter not given (its default: "", [0.0], 0.0) is the hand's default
    # object's (ipc_core.model.scales.object_from_parameters), as in the in-process runner
    p("object_shape", "", descriptor("sphere, cylinder or box; empty = the hand's default "
                                     "object (its size, mass and friction too, unless given)",
                                     read_only=True))
    p("object_size", [0.0], descriptor(
        "half sizes in the hand model's length unit: sphere (r,), cylinder (r, half_h), box "
        "(hx, hy, hz) (the launcher's --object sphere:D:M etc. sets them); [0.0] = the "
        "hand's default object's (its shape only)", read_only=True))
    p("object_mass", 0.0, descriptor("object mass [kg]; 0 = the hand's default object's",
                                     read_only=True, lo=0.0, hi=1e9))
    p("object_friction", 0.0, descriptor("sliding friction; 0 = the hand's default object's",
                                         read_only=True, lo=0.0, hi=1e3))
    p("timestep", 0.0, descriptor("physics step [s]; 0 = the hand's (656.25 us)",
                             read_only=True, lo=0.0, hi=0.1))
    p("mode", "lockstep", descriptor("lockstep or realtime", read_only=True))
    p("state_rate", 0.0, descriptor("real-time mode: /joint_states per sim second [Hz], on "
                                 "an absolute schedule; 0 = one per physics step",
                                 read_only=True, lo=0.0, hi=1e6))
    p("speed_factor", 1.0, descriptor("real-time mode: sim seconds per wall second",
                                 lo=1e-3, hi=1e3))
    p("command_timeout", 0.5, descriptor("watchdog timeout [wall s]: lockstep, the wait "
                                         "for the state's command; real time, the oldest "
                                         "command applied (with command_max_age)",
                                    lo=1e-4, hi=1e3))
    p("command_max_age", loop.command_max_age, descriptor(
        "real time: the oldest command applied [sim s] (the hand's default: the held "
        "command is open-loop torque, a grasp under gravity slips after about four times "
        "this)", lo=1e-6, hi=1e3))
    p("handshake_period", 0.2, descriptor("lockstep: re-publish state 0 until a command [s]",
                                     lo=1e-3, hi=1e3))
    p("watchdog_kp", loop.watchdog_kp, descriptor("watchdog hold stiffness [N m/rad] (the "
                                                  "hand's default)", lo=0.0, hi=1e6))
    p("watchdog_kd", loop.watchdog_kd, descriptor("watchdog hold damping [N m s/rad] (the "
                                                  "hand's default)", lo=0.0, hi=1e6))
    p("object_gravity", False, descriptor("gravity on the object (switchable at run time)"))
    p("scenario", "", descriptor("scenario whose gravity_on_at event this node applies",
                            read_only=True))
    p("gravity_on_at", -1.0, descriptor("sim time object gravity switches on [s], <0 never",
                                   read_only=True))
    p("wrench_lockstep", False, descriptor("lockstep: also wait for the wrench stamped t_k",
                                      read_only=True))
    p("max_sim_time", 0.0, descriptor("stop and exit after this sim time [s], 0 = run forever",
                                 read_only=True, lo=0.0, hi=1e9))
    p("start_paused", False, descriptor("start paused (unpause with ~/set_pause)",
                                   read_only=True))
    p("rt_priority", 0, rt_priority_descriptor())
    p("trajectory_file", "", descriptor("write the state trajectory (npz) here at exit",
                                   read_only=True))
    p("stats_file", "", descriptor("write run statistics (json) here at exit", read_only=True))
    p("clock_every", 1, ParameterDescriptor(
        description="publish /clock with every N-th state (and the first and last); 1 = "
                    "every state. Forced to 1 with wrench_lockstep (the disturbance node "
                    "answers each /clock)", read_only=True))
    p("max_command_abs", 1.0e5, descriptor("reject commands with |tau| above this [N m] "
                                      "(absurd, not saturated)", read_only=True,
                                      lo=1e-9, hi=1e300))
    p("max_wrench_abs", 1.0e6, descriptor("reject wrenches with a component above this",
                                     read_only=True, lo=1e-9, hi=1e300))
    p("wrench_max_age", 1.0, descriptor("reject a wrench stamped more than this before the "
                                   "state [s]", read_only=True, lo=0.0, hi=1e9))
    p("checkpoint_every", 200, ParameterDescriptor(
        description="steps between checkpoints the divergence fallback restores",
        read_only=True))
    p("watchdog_hold_command", True, descriptor("watchdog: keep the last command's grasp "
                                           "forces (last tau - bias) as a feed-forward",
                                           read_only=True))
    p("diagnostics_period", 1.0, descriptor("/diagnostics period [wall s]", read_only=True,
                                       lo=0.01, hi=3600.0))


def configs(node: Node) -> tuple[HandDescription, ObjectSpec, SimulationLoopConfig]:
    """The hand, the object and the simulation loop's validated configuration."""
    g = node.get_parameter
    hand = hand_by_name(g("hand").value)
    ts = float(g("timestep").value)
    if ts > 0.0:
        hand = replace(hand, timestep=ts)
    obj = object_from_parameters(hand, g("object_shape").value, list(g("object_size").value),
                                 float(g("object_mass").value),
                                 float(g("object_friction").value), owner="hand_sim")
    name = g("scenario").value
    scen = scenario_by_name(name, hand.length_unit) if name else Scenario("topic", 1.0)
    if float(g("gravity_on_at").value) >= 0:
        scen = replace(scen, gravity_on_at=float(g("gravity_on_at").value))
    # the wrench comes from /hand_sim/external_wrench (the disturbance node plays it)
    return hand, obj, SimulationLoopConfig.for_hand(
        hand, scenario=scen, scenario_wrench=False,
        watchdog_kp=float(g("watchdog_kp").value), watchdog_kd=float(g("watchdog_kd").value),
        command_max_age=float(g("command_max_age").value),
        watchdog_hold_command=bool(g("watchdog_hold_command").value),
        checkpoint_every=max(1, int(g("checkpoint_every").value)))


def refused(params: list[Any]) -> str | None:
    """The reason a run-time parameter change is refused (None: accepted)."""
    for prm in params:
        name, value = prm.name, prm.value
        if name == "speed_factor" and not (value > 0 and math.isfinite(value)):
            return f"speed_factor = {value}: must be > 0"
        if name == "command_timeout" and not value > 0:
            return f"command_timeout = {value}: must be > 0"
    return None


MODES = ("lockstep", "realtime")


@dataclass(frozen=True)
class Settings:
    """The node's own settings, read once (``speed_factor`` and ``command_timeout`` also
    change at run time: the node keeps their current values).

    Attributes:
        mode: one of :data:`MODES`.
        speed: ``speed_factor`` at start.
        timeout: ``command_timeout`` at start [s].
        handshake: ``handshake_period`` [s].
        wrench_lockstep: lockstep also waits for the wrench of the state.
        clock_every: ``/clock`` every N states (1 with ``wrench_lockstep``).
        max_steps: stop after this many steps (-1: never).
        paused: ``start_paused``.
        state_rate: real time: states per sim second (0: every step).
        bounds: the absurd-magnitude bounds of the inputs.
        wrench_max_age: the oldest wrench still applied [s].
        diagnostics_period: ``/diagnostics`` period [wall s].
    """

    mode: str
    speed: float
    timeout: float
    handshake: float
    wrench_lockstep: bool
    clock_every: int
    max_steps: int
    paused: bool
    state_rate: float
    bounds: InputBounds
    wrench_max_age: float
    diagnostics_period: float


def settings(node: Node, hand: HandDescription) -> Settings:
    """The node's settings (see :class:`Settings`); raises IpcError for a bad ``mode``."""
    g = node.get_parameter
    mode = g("mode").value
    if mode not in MODES:
        raise IpcError(f"hand_sim.mode = {mode!r}: must be one of {MODES}")
    wrench_lockstep = bool(g("wrench_lockstep").value)
    max_sim_time = g("max_sim_time").value
    max_wrench = float(g("max_wrench_abs").value)
    return Settings(
        mode=mode, speed=float(g("speed_factor").value),
        timeout=float(g("command_timeout").value),
        handshake=float(g("handshake_period").value), wrench_lockstep=wrench_lockstep,
        clock_every=1 if wrench_lockstep else max(1, int(g("clock_every").value)),
        max_steps=int(round(max_sim_time / hand.timestep)) if max_sim_time > 0 else -1,
        paused=bool(g("start_paused").value), state_rate=float(g("state_rate").value),
        bounds=InputBounds(torque=float(g("max_command_abs").value), force=max_wrench,
                           moment=max_wrench),
        wrench_max_age=float(g("wrench_max_age").value),
        diagnostics_period=float(g("diagnostics_period").value))
