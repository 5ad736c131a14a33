#!/usr/bin/env python3
"""Performance benchmark of the IPC core: controller tick, simulator step, in-process loop.

    scripts/bench.py            readable table
    scripts/bench.py --json     the same figures; the LAST line of stdout is one JSON object
    scripts/bench.py --graph    also run the ROS-graph lockstep benchmark, if available
                                (ipc_bringup.lockstep_bench; lockstep_rtf and
                                lockstep_rate_hz in the JSON)
    scripts/bench.py --realtime only the real-time graph benchmark (ipc_bringup.realtime_bench:
                                speed 1.0, quiet and with a busy core; ``realtime`` in the JSON)

What is measured (time.perf_counter_ns, warm-up first, median and p99 over many repetitions):

* ``controller_tick_us``: IpcController.compute (model terms + control law) per mode, on
  realistic states (q, qd, normals, contact points) sampled from a short closed-loop run;
  ``tick_path`` says which implementation compute() runs ("numba": the compiled kernel
  ipc_core.control.tick_kernel, "python": the numpy specification
  ipc_core.control.tick_spec); with numba active, ``controller_tick_us_python`` times the
  specification path too (IPC_CORE_NO_JIT=1 forces it), and ``jit_warm_up_s`` is
  IpcController.warm_up() (kernel load or compile);
* ``tick_breakdown_us``: parts of that tick, each timed on its own on the same states (the
  hand model through the bindings, plain and at the contact points as IPC-IF runs it; the
  compiled tick with its output wrapping; the specification), and
  ``kernel_vs_spec_tau_rel``, the largest relative difference of the kernel's torques from
  the specification's on those states;
* ``sim_step_us``: HandSimulation.step with the grasp in contact (closed loop, IPC-IF);
* ``loop_breakdown_us``: median per-step cost of the closed-loop parts, with the loops
  run() drives (ControllerLoop, SimulationLoop): sim step, contacts, normals, controller
  (the control law), ``controller_loop_policy`` (ControllerLoop.step around the law:
  pairing, scenario, degradation, the safety checks), ``simulation_loop_policy``
  (SimulationLoop.step around the physics: events, the divergence check, checkpoints),
  ``after_tick`` (the cond(M) check every ``inertia_check_every`` ticks: its median is the
  other ticks'), ``contacts_normals_run`` (contacts to the normals and the per-finger sums
  in one call, NormalExtractor.from_simulation: what run() does instead of contacts +
  normals), and the rest, ``recording_and_scenario`` (the recording row, the normals
  stage around from_simulation: the median step of the measured run minus the parts);
  ``loop_breakdown_detail_us`` has their p99 and means;
* ``inprocess_rtf``: simulated seconds per wall second of InProcessRunner.run.

``--hand NAME|PATH.yaml`` and ``--object SPEC`` set the hand and the object of every figure,
the graph benchmarks' too (default: the thesis hand and its default object); the JSON
carries them as ``hand`` and ``object`` (None: the hand's default object).

The machine is typically shared and noisy: compare medians, not single runs.
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import json
import os
import platform
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ipc_core.control import internal_forces as ifm
from ipc_core.control import potentials as pot
from ipc_core.control import virtual_frame as vfm
from ipc_core.control.controller import IpcController
from ipc_core.control.controller_config import MODES
from ipc_core.control.tick_spec import TickParams, control_tick
from ipc_core.io.cli_specs import (
    OBJECT_SPEC_HELP,
    hand_arg,
    hand_help,
    object_arg,
    object_spec_text,
)
from ipc_core.jit import load_kernel
from ipc_core.loop.controller_loop import ControllerLoop
from ipc_core.loop.runner import InProcessRunner
from ipc_core.loop.scenario import PoseStep, Scenario, desired_pose
from ipc_core.loop.simulation_loop import SimulationLoop, SimulationLoopConfig, stamp_ns_of
from ipc_core.model.hand_description import hand_by_name
from ipc_core.model.hand_model import HandModel
from ipc_core.model.rotations import mat_to_quat
from ipc_core.report.progress import PhaseLog
from ipc_core.sim.normals import SUM_ROWS


# -- timing helpers ---------------------------------------------------------------------------
def _stats(ns: list[int] | np.ndarray) -> dict[str, float]:
    arr = np.asarray(ns, dtype=float) / 1e3
    return {"median": round(float(np.median(arr)), 3),
            "p99": round(float(np.percentile(arr, 99)), 3),
            "mean": round(float(arr.mean()), 3),
            "min": round(float(arr.min()), 3),
            "n": int(arr.size)}


def time_calls(fn: Callable[[int], Any], reps: int, warmup: int) -> dict[str, float]:
    """Time fn(i) for i in range(reps) after ``warmup`` untimed calls."""
    for i in range(warmup):
        fn(i)
    out = np.empty(reps, dtype=np.int64)
    clock = time.perf_counter_ns
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for i in range(reps):
            t0 = clock()
            fn(i)
            out[i] = clock() - t0
    finally:
        if gc_was:
            gc.enable()
    return _stats(out)


# -- states -----------------------------------------------------------------------------------
#: (hand, object) of every in-process figure: --hand, --object (None: the defaults); the
#: graph benchmarks get the same from the arguments
SETUP: list[Any] = [None, None]


def rotz(duration: float, at: float = 0.05) -> Scenario:
    return Scenario("rotz_bench", duration, (PoseStep(at, rotation=(0.0, 0.0, 0.6)),))


def sample_states(duration: float = 0.25) -> tuple[InProcessRunner, list[tuple]]:
    """Closed-loop IPC-IF run; returns the runner and the (q, qd, normals, points) it saw."""
    runner = InProcessRunner(*SETUP, config_overrides={"mode": "ipc_if"})
    states: list[tuple] = []
    ctl = runner.controller
    orig = ctl.compute

    def spy(q, qd, normals=None, points=None):  # type: ignore[no-untyped-def]
        states.append((q.copy(), qd.copy(), None if normals is None else normals.copy(),
                       None if points is None else points.copy()))
        return orig(q, qd, normals, points)

    ctl.compute = spy  # type: ignore[method-assign]
    try:
        runner.run(rotz(duration))
    finally:
        del ctl.compute
    with_normals = [s for s in states if s[2] is not None]
    return runner, with_normals or states


def make_controller(runner: InProcessRunner, mode: str, python: bool = False
                    ) -> IpcController:
    """A controller like the runner's in ``mode``; ``python``: force the reference path."""
    old = os.environ.get("IPC_CORE_NO_JIT")
    if python:
        os.environ["IPC_CORE_NO_JIT"] = "1"
    try:
        ctl = IpcController(runner.hand, runner.config.with_changes(mode=mode))
    finally:
        if python:
            if old is None:
                del os.environ["IPC_CORE_NO_JIT"]
            else:
                os.environ["IPC_CORE_NO_JIT"] = old
    pos0, rot0 = ctl.current_frame(runner.sim.initial.q)
    pos_d, rot_d = desired_pose(pos0, rot0, np.zeros(3), np.array([0.0, 0.0, 0.6]))
    ctl.set_desired(pos_d, mat_to_quat(rot_d))
    return ctl


def bench_ticks(runner: InProcessRunner, states: list[tuple], reps: int, warmup: int,
                python: bool = False) -> dict[str, dict[str, float]]:
    out = {}
    ns = len(states)
    for mode in MODES:
        ctl = make_controller(runner, mode, python)

        def tick(i: int, ctl: IpcController = ctl) -> None:
            q, qd, nrm, pts = states[i % ns]
            ctl.compute(q, qd, nrm, pts)

        out[mode] = time_calls(tick, reps, warmup)
    return out


def bench_tick_breakdown(runner: InProcessRunner, states: list[tuple], reps: int,
                         warmup: int) -> dict[str, Any]:
    """Parts of IpcController.compute (ipc_if), each timed alone on the sampled states:
    the hand model through the bindings (plain, and at the contact points as IPC-IF runs
    it), the compiled tick (tick_kernel.CompiledTick.run: the kernel and its ControlOutput)
    when numba is there, and the numpy specification (tick_spec.control_tick); also the
    largest relative difference of the kernel's torques from the specification's."""
    ctl = make_controller(runner, "ipc_if", python=True)
    hand = runner.hand
    ns = len(states)
    q0, qd0, n0, p0 = states[0]
    res: dict[str, Any] = {}

    def upd(i: int) -> None:
        ctl.model.update(states[i % ns][0])

    res["hand_model.update"] = time_calls(upd, reps, warmup)
    if n0 is not None and ctl.config.contact_point_kinematics:
        # what an IPC-IF tick with normals runs: the model at the contact points
        off0 = np.asarray(n0, dtype=float) * -np.asarray(hand.tip_radius)[:, None]

        def upd_off(i: int) -> None:
            ctl.model.update(states[i % ns][0], offsets=off0)

        res["hand_model.update(offsets)"] = time_calls(upd_off, reps, warmup)
    params = TickParams.from_config(ctl.config, hand.tip_radius, ctl.pairs)
    spec_model = HandModel(hand)
    pos_des, rot_des = ctl.pos_des, ctl.rot_des

    def spec(i: int) -> Any:
        q, qd, nrm, pts = states[i % ns]
        return control_tick(spec_model, params, q, qd, pos_des, rot_des, nrm, pts)

    res["specification"] = time_calls(spec, max(reps // 3, 100), warmup)
    kernel = load_kernel("control.tick_kernel")
    if kernel is not None:
        compiled = kernel.CompiledTick(HandModel(hand), params)

        def fast(i: int) -> Any:
            q, qd, nrm, pts = states[i % ns]
            return compiled.run(q, qd, pos_des, rot_des, nrm, pts)[1]

        res["kernel"] = time_calls(fast, reps, warmup)
        worst = 0.0
        for i in range(ns):
            a, b = fast(i), spec(i)
            if a is None:  # a degenerate state: the specification decides
                continue
            worst = max(worst, float(np.max(np.abs(a.tau_unsaturated - b.tau_unsaturated))
                                     / max(np.max(np.abs(b.tau_unsaturated)), 1e-300)))
        res["kernel_vs_spec_tau_rel"] = worst
    # the public building blocks, called the way a user would
    hm = ctl.model
    hm.update(q0)
    tips, jac = hm.tips.copy(), hm.jac.copy()
    cfg = ctl.config
    vf = vfm.virtual_frame(tips, ctl.pairs)
    normals_in = -(n0 if n0 is not None else tips / np.linalg.norm(tips, axis=1)[:, None])
    points = p0 if p0 is not None else tips
    grasp = ifm.grasp_matrix(normals_in, points, vf.pos)
    api = {
        "virtual_frame()": lambda i: vfm.virtual_frame(tips, ctl.pairs),
        "virtual_frame_jacobians()": lambda i: vfm.virtual_frame_jacobians(vf, jac, ctl.n,
                                                                         ctl.pairs),
        "translational()": lambda i: pot.translational(vf.pos, vf.rot, ctl.pos_des,
                                                       cfg.k_trans),
        "rotational()": lambda i: pot.rotational(vf.rot, ctl.rot_des, cfg.k_rot),
        "connection()": lambda i: pot.connection(tips, cfg.k_conn, cfg.l_rest),
        "nullspace_coupling()": lambda i: pot.nullspace_coupling(q0, cfg.null_stiffness,
                                                                 cfg.coupling, ctl.n),
        "grasp_matrix()": lambda i: ifm.grasp_matrix(normals_in, points, vf.pos),
        "null_projector()": lambda i: ifm.null_projector(grasp, cfg.grasp_rank_tol),
        "internal_forces()": lambda i: ifm.internal_forces(normals_in, points, vf.pos,
                                                           cfg.f_internal,
                                                           cfg.grasp_rank_tol),
    }
    res["api"] = {k: time_calls(f, max(reps // 2, 100), warmup) for k, f in api.items()}
    return res


def bench_loop(steps: int, warmup_steps: int) -> dict[str, Any]:
    """The runner's loop body, instrumented part by part (IPC-IF, rotz, grasp in contact):
    the controller and simulation loops as run() drives them, with the control law
    (``controller``) and the physics step (``sim_step``) timed inside them, so that their
    policies (``controller_loop_policy``, ``simulation_loop_policy``: the loop's step
    minus the part inside it, per step) and ``after_tick`` (the cond(M) check every
    ``inertia_check_every`` ticks) are figures of their own."""
    runner = InProcessRunner(*SETUP, config_overrides={"mode": "ipc_if"})
    sim, ctl, ext = runner.sim, runner.controller, runner.extractor
    scenario = rotz((steps + warmup_steps + 1) * runner.hand.timestep)
    sim.reset()
    ext.reset()
    loop = ControllerLoop(runner.hand, runner.config,
                          dataclasses.replace(runner.loop_config, scenario=scenario), ctl)
    sim_loop = SimulationLoop(sim, SimulationLoopConfig.for_hand(runner.hand, scenario=scenario))
    clock = time.perf_counter_ns
    inner: dict[str, list[int]] = {"controller": [], "sim_step": []}

    def timed(fn: Callable[..., Any], into: list[int]) -> Callable[..., Any]:
        def call(*args: Any) -> Any:
            t0 = clock()
            result = fn(*args)
            into.append(clock() - t0)
            return result
        return call

    ctl.compute = timed(ctl.compute, inner["controller"])  # type: ignore[method-assign]
    sim.step = timed(sim.step, inner["sim_step"])  # type: ignore[method-assign]
    parts: dict[str, list[int]] = {k: [] for k in (
        "sim_step", "contacts", "normals", "controller", "controller_loop_policy",
        "simulation_loop_policy", "after_tick")}
    # what run() does instead of contacts() + from_contacts(): the contacts to the normals
    # and the per-finger sums (ext.from_simulation), timed on a second extractor (same
    # inputs, same results)
    parts["contacts_normals_run"] = []
    ext2 = type(ext)(ext.config, runner.obj, runner.hand.tip_radius)
    totals = np.zeros((SUM_ROWS, runner.hand.n_fingers))
    ncon = []
    res = ext.from_contacts(sim.contacts(), sim.time)
    ns = stamp_ns_of(sim.time)
    loop.offer_normals(ns, (res.points, res.normals, res.valid))
    try:
        for k in range(warmup_steps + steps):
            t0 = clock()
            tick = loop.step(ns, sim.q, sim.qd)
            t1 = clock()
            sim_loop.step(tick.tau)
            t2 = clock()
            loop.after_tick(tick)
            t3 = clock()
            contacts = sim.contacts()
            t4 = clock()
            res = ext.from_contacts(contacts, sim.time)
            t5 = clock()
            ext2.from_simulation(sim, totals)
            t6 = clock()
            ns = stamp_ns_of(sim.time)
            loop.offer_normals(ns, (res.points, res.normals, res.valid))
            if k >= warmup_steps:
                ctl_ns, sim_ns = inner["controller"][-1], inner["sim_step"][-1]
                parts["controller"].append(ctl_ns)
                parts["controller_loop_policy"].append(t1 - t0 - ctl_ns)
                parts["sim_step"].append(sim_ns)
                parts["simulation_loop_policy"].append(t2 - t1 - sim_ns)
                parts["after_tick"].append(t3 - t2)
                parts["contacts"].append(t4 - t3)
                parts["normals"].append(t5 - t4)
                parts["contacts_normals_run"].append(t6 - t5)
                ncon.append(len(contacts))
    finally:
        del ctl.compute, sim.step
    stats = {k: _stats(v) for k, v in parts.items()}
    return {"stats": stats, "mean_contacts": float(np.mean(ncon)) if ncon else 0.0}


def bench_rtf(duration: float, mode: str, repeats: int) -> dict[str, Any]:
    """InProcessRunner.run wall time; per-step times from the progress callback."""
    runner = InProcessRunner(*SETUP, config_overrides={"mode": mode})
    runner.run(rotz(0.05))  # warm-up
    walls = []
    step_ns: list[int] = []
    clock = time.perf_counter_ns
    for _ in range(repeats):
        stamps: list[int] = []

        def progress(k: int, n: int, stamps: list[int] = stamps) -> None:
            stamps.append(clock())

        t0 = time.perf_counter()
        runner.run(rotz(duration), progress=progress)
        walls.append(time.perf_counter() - t0)
        step_ns += np.diff(stamps).tolist()
    wall = float(np.median(walls))
    steps = int(round(duration / runner.hand.timestep))
    return {"rtf": round(duration / wall, 3), "wall_s": round(wall, 4),
            "step_us_mean": round(wall / steps * 1e6, 2), "step_us": _stats(step_ns),
            "steps": steps, "timestep_us": runner.hand.timestep * 1e6}


# -- optional ROS-graph lockstep benchmark ----------------------------------------------------
def _find_lockstep() -> tuple[Callable[..., Any], str]:
    from ipc_bringup.lockstep_bench import benchmark_lockstep

    return benchmark_lockstep, "ipc_bringup.lockstep_bench.benchmark_lockstep"


def _as_float(value: Any) -> float | None:
    try:
        return float(value)
    except (TypeError, ValueError):
        return None


def bench_graph(duration: float, hand: str = "thesis", obj: str | None = None
                ) -> dict[str, Any]:
    try:
        fn, where = _find_lockstep()
    except Exception as exc:  # noqa: BLE001 - a broken optional module must not kill the bench
        return {"lockstep_rtf": None, "lockstep_rate_hz": None,
                "graph_error": f"import failed: {type(exc).__name__}: {exc}"}
    try:
        result = fn(duration, hand=hand, obj=obj)
    except Exception as exc:  # noqa: BLE001
        return {"lockstep_rtf": None, "lockstep_rate_hz": None, "graph_source": where,
                "graph_error": f"{type(exc).__name__}: {exc}"}
    out: dict[str, Any] = {"graph_source": where}
    if isinstance(result, dict):
        out["lockstep_rtf"] = _as_float(result.get("lockstep_rtf", result.get("rtf")))
        out["lockstep_rate_hz"] = _as_float(result.get("lockstep_rate_hz",
                                                       result.get("rate_hz")))
        extra = {k: v for k, v in result.items() if k not in ("lockstep_rtf", "rtf",
                                                              "lockstep_rate_hz", "rate_hz")}
        if extra:
            try:
                json.dumps(extra)
                out["graph_details"] = extra
            except (TypeError, ValueError):
                out["graph_details"] = repr(extra)
    elif isinstance(result, (tuple, list)) and len(result) >= 2:
        out["lockstep_rtf"], out["lockstep_rate_hz"] = _as_float(result[0]), \
            _as_float(result[1])
    else:
        out["lockstep_rtf"], out["lockstep_rate_hz"] = _as_float(result), None
    return out


def bench_realtime(args: argparse.Namespace) -> dict[str, Any]:
    from ipc_bringup.realtime_bench import benchmark_realtime

    return benchmark_realtime(args.realtime_duration, state_rate=args.state_rate,
                              busy_core=not args.no_busy_core, rt_priority=args.rt_priority,
                              hand=args.hand, obj=_object_text(args))


def _object_text(args: argparse.Namespace) -> str | None:
    """``--object`` as the graph's specification text (None: the hand's default object)."""
    return None if args.object is None else object_spec_text(args.object)


# -- environment ------------------------------------------------------------------------------
def environment() -> dict[str, Any]:
    import mujoco
    env: dict[str, Any] = {
        "python": platform.python_version(), "numpy": np.__version__,
        "mujoco": mujoco.__version__, "cpus": os.cpu_count(),
        "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE"),
    }
    try:
        env["loadavg"] = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        pass
    try:
        from threadpoolctl import threadpool_info
        env["threadpools"] = [{k: p.get(k) for k in ("internal_api", "num_threads", "version",
                                                     "architecture")}
                              for p in threadpool_info()]
    except Exception:  # noqa: BLE001 - optional
        pass
    return env


# -- main -------------------------------------------------------------------------------------
def run(args: argparse.Namespace, log: PhaseLog | None = None) -> dict[str, Any]:
    """Every figure of the benchmark; ``log`` prints a line per phase (stderr)."""
    log = log or PhaseLog("bench")
    if args.realtime:
        with log.phase("real-time graph benchmark"):
            return {"environment": environment(), "realtime": bench_realtime(args)}
    reps, warmup = args.reps, max(args.reps // 10, 50)
    with log.phase("sample states (closed-loop IPC-IF run)"):
        runner, states = sample_states()
    result: dict[str, Any] = {"environment": environment(), "states": len(states)}
    probe = make_controller(runner, "ipc_if")
    result["tick_path"] = probe.tick_path
    with log.phase("kernel warm-up"):
        result["jit_warm_up_s"] = (round(probe.warm_up(), 4) if probe.tick_path == "numba"
                                   else None)
    with log.phase(f"controller ticks ({', '.join(MODES)}; {reps} repetitions)"):
        result["controller_tick_us"] = bench_ticks(runner, states, reps, warmup)
    if probe.tick_path != "python":
        with log.phase("controller ticks, specification path"):
            result["controller_tick_us_python"] = bench_ticks(runner, states, reps, warmup,
                                                              python=True)
    with log.phase("tick breakdown and public building blocks"):
        breakdown = bench_tick_breakdown(runner, states, reps, warmup)
    timed = {k: v for k, v in breakdown.items() if k not in ("api", "kernel_vs_spec_tau_rel")}
    result["tick_breakdown_us"] = {k: v["median"] for k, v in timed.items()}
    result["tick_breakdown_detail_us"] = timed
    if "kernel_vs_spec_tau_rel" in breakdown:
        result["kernel_vs_spec_tau_rel"] = breakdown["kernel_vs_spec_tau_rel"]
    result["api_us"] = {k: v["median"] for k, v in breakdown["api"].items()}
    with log.phase(f"in-process loop breakdown ({args.loop_steps} steps)"):
        loop = bench_loop(args.loop_steps, 200)
    result["sim_step_us"] = loop["stats"]["sim_step"]
    result["mean_contacts"] = loop["mean_contacts"]
    with log.phase(f"in-process RTF ({args.duration:g} s sim x {args.rtf_repeats} per mode)"):
        rtf = {mode: bench_rtf(args.duration, mode, args.rtf_repeats) for mode in MODES}
    result["inprocess_rtf"] = rtf["ipc_if"]["rtf"]
    result["inprocess_rtf_by_mode"] = {m: v["rtf"] for m, v in rtf.items()}
    result["inprocess"] = rtf
    # medians (robust on a shared machine); the rest of a step (scenario, wrench, recording)
    # is the median full step of run() minus the median parts run() runs: with the kernels
    # it takes the one-call contacts_normals_run instead of contacts + normals
    parts = {k: v["median"] for k, v in loop["stats"].items()}
    step = rtf["ipc_if"]["step_us"]["median"]
    in_run = ["sim_step", "controller", "controller_loop_policy", "simulation_loop_policy",
              "after_tick", "contacts_normals_run"]
    parts["recording_and_scenario"] = round(max(step - sum(parts[k] for k in in_run), 0.0),
                                            3)
    parts["total_step"] = step
    result["loop_breakdown_us"] = parts
    result["loop_breakdown_detail_us"] = loop["stats"]
    if args.graph:
        with log.phase(f"ROS graph lockstep ({args.graph_duration:g} s sim)"):
            result.update(bench_graph(args.graph_duration, args.hand, _object_text(args)))
    return result


def print_realtime(rt: dict[str, Any]) -> None:
    print(f"\nreal-time graph ({rt.get('hand')} hand, {rt['scenario']} {rt['mode']}, "
          f"{rt['sim_seconds']} s at speed 1.0; load before {rt['loadavg_before']})")
    for name, st in (("quiet", rt), ("busy core", rt.get("busy_core"))):
        if not st:
            continue
        lat = st["latency_us"] or {}
        print(f"  {name:<10} states {st['state_rate_hz']} Hz (physics {st['physics_rate_hz']} "
              f"Hz), answered {st['answered_fraction']}, latency median {lat.get('median')} "
              f"p99 {lat.get('p99')} max {lat.get('max')} us, final pose vs lockstep "
              f"{st['final_position_error_vs_lockstep_m']:.2e} m "
              f"{st['final_orientation_error_vs_lockstep_rad']:.2e} rad")


def print_table(res: dict[str, Any]) -> None:
    env = res["environment"]
    if "realtime" in res:
        print(f"cpus {env['cpus']}  load {env.get('loadavg')}")
        print_realtime(res["realtime"])
        return
    print(f"numpy {env['numpy']}  mujoco {env['mujoco']}  cpus {env['cpus']}  "
          f"load {env.get('loadavg')}  OPENBLAS_CORETYPE={env['OPENBLAS_CORETYPE']}")
    print(f"\ncontroller tick (IpcController.compute, {res['states']} sampled states, "
          f"path {res.get('tick_path')}) [us]")
    print(f"  {'mode':<10}{'median':>10}{'p99':>10}{'min':>10}")
    for mode, st in res["controller_tick_us"].items():
        print(f"  {mode:<10}{st['median']:>10.1f}{st['p99']:>10.1f}{st['min']:>10.1f}")
    for mode, st in res.get("controller_tick_us_python", {}).items():
        print(f"  {mode + ' (py)':<10}{st['median']:>10.1f}{st['p99']:>10.1f}"
              f"{st['min']:>10.1f}")
    print("\ntick breakdown, ipc_if (each part alone, median) [us]")
    for k, v in res["tick_breakdown_us"].items():
        print(f"  {k:<28}{v:>10.1f}")
    if "kernel_vs_spec_tau_rel" in res:
        print(f"  kernel vs specification: max relative tau difference "
              f"{res['kernel_vs_spec_tau_rel']:.1e}")
    print("\npublic building blocks (median) [us]")
    for k, v in res["api_us"].items():
        print(f"  {k:<28}{v:>10.1f}")
    st = res["sim_step_us"]
    print(f"\nsim step (grasp in contact, {res['mean_contacts']:.1f} contacts): "
          f"median {st['median']:.1f} us, p99 {st['p99']:.1f} us")
    print("\nin-process loop, per step (median) [us]")
    for k, v in res["loop_breakdown_us"].items():
        print(f"  {k:<28}{v:>10.1f}")
    print("\nin-process RTF (rotz, default timestep): "
          + ", ".join(f"{m} {v:.2f}" for m, v in res["inprocess_rtf_by_mode"].items()))
    if "lockstep_rtf" in res or "graph_error" in res:
        print(f"\nROS graph lockstep: rtf {res.get('lockstep_rtf')}, rate "
              f"{res.get('lockstep_rate_hz')} Hz"
              + (f"  ({res['graph_error']})" if res.get("graph_error") else ""))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true",
                    help="print one JSON object as the last line of stdout (progress lines "
                         "go to stderr)")
    ap.add_argument("--graph", action="store_true",
                    help="also run the lockstep ROS graph (ipc_bringup.lockstep_bench)")
    ap.add_argument("--reps", type=int, default=3000, metavar="N",
                    help="timed repetitions per figure (default 3000)")
    ap.add_argument("--duration", type=float, default=2.0, metavar="S",
                    help="simulated seconds of each in-process RTF run, modes "
                         f"{', '.join(MODES)} (default 2.0)")
    ap.add_argument("--rtf-repeats", type=int, default=3, metavar="N",
                    help="runs per RTF figure, the median is reported (default 3)")
    ap.add_argument("--loop-steps", type=int, default=2000, metavar="N",
                    help="instrumented in-process loop steps (default 2000)")
    ap.add_argument("--graph-duration", type=float, default=2.0, metavar="S",
                    help="simulated seconds of the ROS graph lockstep run (--graph; "
                         "default 2.0)")
    ap.add_argument("--realtime", action="store_true",
                    help="only the real-time graph benchmark (speed 1.0, quiet and busy core; "
                         "ipc_bringup.realtime_bench)")
    ap.add_argument("--realtime-duration", type=float, default=20.0, metavar="S",
                    help="simulated seconds of each real-time run (default 20.0)")
    ap.add_argument("--state-rate", type=float, default=0.0, metavar="HZ",
                    help="hand_sim state_rate of the real-time runs (0: a state every "
                         "physics step; default 0)")
    ap.add_argument("--no-busy-core", action="store_true",
                    help="skip the real-time run with one core kept busy")
    ap.add_argument("--rt-priority", type=int, default=10, metavar="N",
                    help="SCHED_FIFO priority of hand_sim and the controller in the real-time "
                         "runs, as a ros2_control hand runs its loop (0: normal scheduling; "
                         "default 10; refused without the privilege, which the JSON's "
                         "graph_details.scheduling says)")
    ap.add_argument("--hand", default="thesis", type=hand_arg, metavar="NAME",
                    help=hand_help() + "; every figure, the graph benchmarks' (--graph, "
                         "--realtime) too")
    ap.add_argument("--object", default=None, type=object_arg, metavar="SPEC",
                    help=OBJECT_SPEC_HELP + "; every figure, the graph benchmarks' too")
    args = ap.parse_args(argv)
    SETUP[:] = [hand_by_name(args.hand), args.object]
    res = run(args)
    res["hand"] = args.hand
    res["object"] = _object_text(args)
    if args.json:
        sys.stdout.flush()
        print(json.dumps(res))
    else:
        print_table(res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
