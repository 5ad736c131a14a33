#!/usr/bin/env python3
"""Reproduce the thesis's Chapter 4 experiments (sections 4.2-4.5) for IPC and IPC-IF.

    reproduce_thesis.py --out DIR [--backend inprocess|ros] [--jobs N] [--hand NAME|PATH.yaml]
                        [--object SPEC] [--tranx SIZE]

Runs the step responses rotz(0.6 rad) and tranx(0.40), the disturbance staircase and the
gravity experiment for both controllers with the gains of section 4.2, and writes
DIR/report.md, DIR/results.json, the plots (PNG), offscreen MuJoCo renderings and a video
(MP4) of every run.

Both backends hand the analysis the same thing: a dict of arrays with the keys of
:class:`ipc_core.loop.runner.Recording` (t, object_pos, object_quat, frame_pos, frame_quat,
desired_pos, desired_quat, force, torque, external_wrench, internal, tau, q, ...). The ROS
backend is :func:`ipc_bringup.experiments.run_scenario_ros`.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from ipc_core.report.render import ensure_offscreen_gl

# offscreen GL for the renderings and videos, chosen before anything imports mujoco or OpenGL
# (they read it at import); even under a display, since the videos render in forked workers
ensure_offscreen_gl(keep_display=False)

import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from ipc_core.control.controller_config import MODES  # noqa: E402
from ipc_core.io.cli_specs import (  # noqa: E402
    OBJECT_SPEC_HELP,
    hand_arg,
    hand_help,
    object_arg,
    object_spec_text,
    parse_object_spec,
)
from ipc_core.loop.runner import BACKENDS  # noqa: E402
from ipc_core.loop.scenario import Scenario  # noqa: E402
from ipc_core.report import analysis  # noqa: E402
from ipc_core.report.progress import PhaseLog  # noqa: E402

CONTROLLERS = MODES
LABEL = {"ipc": "IPC", "ipc_if": "IPC-IF"}
GRAVITY_DURATION = 2.5  # s; the builtin 'gravity' scenario (settles within 1.2 s after 1.3 s)

THESIS = {
    "stiffness_translational_measured": {"ipc": [697.9, 703.2, 710.2],
                                         "ipc_if": [699.0, 704.0, 698.0]},
    "stiffness_rotational_measured": {"ipc": [189.0, 195.0, 192.0],
                                      "ipc_if": [191.0, 196.0, 192.0]},
    "mse_translational": {"ipc": [1.29, 1.36, 3.58], "ipc_if": [0.62, 1.23, 0.68]},
    "mse_rotational": {"ipc": [1.67, 0.49, 0.87], "ipc_if": [1.19, 0.26, 0.73]},
    "impedance_force_error_z": {"ipc": 3.8, "ipc_if": 2.0},
}
GOALS = {"stiffness_diag_rel": 0.01, "coupling": 0.01, "ipc_if_force_error_N": 0.5,
         "sag_m": 0.5e-3, "tilt_rad": 1e-3}
#: object-level goals (staircase at H_o, stiffness from the object's motion): the thesis's
#: own worst per-axis deviations from the commanded stiffness (Sections 4.2.2, 4.3.2:
#: translational 710.2 / 700 = +1.46 %, rotational 189 / 200 = -5.5 %), coupling as at the
#: frame
OBJECT_GOALS = {"stiffness_translational_rel": 0.015, "stiffness_rotational_rel": 0.055,
                "coupling": 0.01}


# -- the hand (--hand) ------------------------------------------------------------------------
#: the hand the experiments run on (--hand: a shipped name or a hand file), its object
#: (--object as ``sphere:D:M | ...``; None: the hand's default object) and the tranx step
#: [the hand's lengths] (--tranx; None: the thesis's 0.40 at the hand's scale); the runs get
#: the hand and object as arguments, the analysis and the report read them here
HAND = "thesis"
OBJECT: str | None = None
TRANX: float | None = None


def _hand() -> Any:
    from ipc_core.model.hand_description import hand_by_name

    return hand_by_name(HAND)


def _hand_scenarios() -> dict[str, Scenario]:
    """The built-in scenarios at the hand's scales (docs/units.md; the thesis hand's are
    the built-in ones), the tranx step set by --tranx, and for another hand than the
    thesis's also the 10 s hold."""
    from ipc_core.loop.scenario import PoseStep, scenarios_for_hand

    table = scenarios_for_hand(_hand())
    if TRANX is not None:
        t0 = table["tranx"].pose_steps[0].time
        table["tranx"] = replace(table["tranx"], pose_steps=(
            PoseStep(t0, translation=(TRANX, 0.0, 0.0)),))
    if HAND != "thesis":
        table["hold_10s"] = replace(table["hold"], name="hold_10s")
    return table


def _controller_config(mode: str) -> Any:
    """The controller configuration of the runs of ``mode`` (the hand's defaults)."""
    from ipc_core.loop.runner import InProcessRunner

    return InProcessRunner(_hand(), OBJECT, config_overrides=config_overrides_for(mode)).config


def _object() -> Any:
    """The object of the runs (--object, else the hand's default object)."""
    from ipc_core.model.scales import default_object

    return parse_object_spec(OBJECT) if OBJECT else default_object(_hand())


def experiments() -> dict[str, Scenario]:
    table = _hand_scenarios()
    grav = table["gravity"]
    if grav.duration < GRAVITY_DURATION:
        grav = replace(grav, duration=GRAVITY_DURATION)
    return {"rotz": table["rotz"], "tranx": table["tranx"], "staircase": table["staircase"],
            "gravity": grav, **({"hold_10s": table["hold_10s"]} if "hold_10s" in table else {})}


# -- backends -------------------------------------------------------------------------------
def config_overrides_for(mode: str) -> dict[str, Any]:
    """Controller overrides of the reproduction (the same for both backends)."""
    # the COM lever arm of the compensation is the runner's default for the mode
    # (runner.controller_config_for: the contact-point frame for IPC-IF), on both backends
    return {"mode": mode}


def run_scenario_inprocess(scenario: Scenario, mode: str,
                           progress: Callable[[int, int], None] | None = None,
                           config_overrides: dict[str, Any] | None = None,
                           contact: Any = None, model_options: dict[str, Any] | None = None,
                           hand: str = "thesis", obj: Any = None,
                           loop_options: dict[str, Any] | None = None
                           ) -> dict[str, np.ndarray]:
    """One run with the in-process runner. Also records the normals and contact points the
    controller used (for the IPC-IF internal-force resultant), keys 'normals', 'points'.

    ``contact`` (an ``ipc_core.model.mjcf.ContactParams``) and ``model_options`` (MjModel.opt
    fields, e.g. ``noslip_iterations``) change the simulated contact model; they are for the
    gravity diagnosis and the object-level stiffness (the ROS backend's hand_sim does not
    take them). ``hand`` is ``--hand``; ``obj`` (an ``ipc_core.model.objects.ObjectSpec``
    or its ``sphere:D:M | ...`` text, ``--object``) replaces the hand's default object;
    ``loop_options`` are ControllerLoopConfig fields (e.g. ``object_feedback``)."""
    from ipc_core.loop.controller_loop import ControllerLoopConfig
    from ipc_core.loop.runner import InProcessRunner
    from ipc_core.model.hand_description import hand_by_name
    from ipc_core.sim.simulation import HandSimulation

    the_hand = hand_by_name(hand)
    runner = InProcessRunner(the_hand, obj,
                             config_overrides=config_overrides or {"mode": mode},
                             loop_config=ControllerLoopConfig.for_hand(
                                 the_hand, **(loop_options or {})))
    if contact is not None:
        runner.sim = HandSimulation(runner.hand, runner.obj, None, contact)
    for key, value in (model_options or {}).items():
        setattr(runner.sim.model.opt, key, value)
    seen: list[tuple[np.ndarray, np.ndarray, bool]] = []
    original = runner.extractor.from_contacts

    def spy(contacts: Any, stamp: float) -> Any:
        res = original(contacts, stamp)
        seen.append((res.normals.copy(), res.points.copy(), bool(res.valid.all())))
        return res

    runner.extractor.from_contacts = spy  # type: ignore[method-assign]
    rec = runner.run(scenario, progress=progress)
    arrays = dict(rec.arrays)
    steps = arrays["t"].size
    # seen[k] was extracted from the contacts published with state k; the controller at
    # tick k used those of state k-1 (state 0 at the first tick), see runner.py
    used = [seen[max(k - 1, 0)] for k in range(steps)]
    arrays["normals"] = np.array([u[0] for u in used])
    arrays["points"] = np.array([u[1] for u in used])
    arrays["normals_valid"] = np.array([u[2] for u in used], dtype=float)
    return arrays


#: gravity diagnosis (in-process only): the same gravity run with other contact models, to
#: show where the object's residual sag after compensation comes from.
DIAGNOSIS = {
    "soft_friction": {"label": "noslip_iterations = 0 (MuJoCo's soft friction alone)",
                      "options": {"noslip_iterations": 0}},
    "stiffer_contact_soft_friction": {
        "label": "solref (0.002, 1), solimp (0.99, 0.999, 0.001), noslip_iterations = 0",
        "contact": {"solref": (0.002, 1.0), "solimp": (0.99, 0.999, 0.001)},
        "options": {"noslip_iterations": 0}},
}


def _job(args: tuple[str, str, Scenario, str, dict[str, Any], str, str | None]
         ) -> tuple[str, str, dict[str, np.ndarray], list[str]]:
    mode, name, scenario, out_dir, overrides, hand, obj = args
    if name in SETUPS:
        return _setup_job(mode, name, scenario, Path(out_dir), overrides)
    if name.startswith("diag_"):
        from ipc_core.model.mjcf import ContactParams

        d = DIAGNOSIS[name[5:]]
        contact = ContactParams(**d["contact"]) if "contact" in d else None
        rec = run_scenario_inprocess(scenario, mode, config_overrides=overrides,
                                     contact=contact, model_options=d.get("options"),
                                     hand=hand, obj=obj)
        return mode, name, _slim(rec), []
    rec = run_scenario_inprocess(scenario, mode, config_overrides=overrides, hand=hand,
                                 obj=obj)
    paths = _plots(rec, Path(out_dir), name, mode)
    return mode, name, rec, paths


def _slim(rec: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    keep = ("t", "object_pos", "object_quat", "frame_pos", "frame_quat", "force", "torque")
    return {k: rec[k] for k in keep}


# -- the thesis's set-ups where the builtin scenarios differ --------------------------------
#: in-process runs on both backends (the ROS graph's hand_sim has the sphere, the disturbance
#: node the palm-axes wrench): name -> what it is
SETUPS = {
    "gravity_cylinder": "gravity compensation on the cylinder of Figure 4.37 (section 4.5)",
    "staircase_ho": "the staircase at H_o along H_o's axes (sections 4.2.2, 4.3.2)",
    "staircase_ho_stiff_contact": (
        "the staircase at H_o with a stiffer contact: solref (0.002, 1), "
        "solimp (0.99, 0.999, 0.001)"),
    "staircase_ho_object_feedback": (
        "the staircase at H_o with object-pose feedback (the option "
        "ControllerLoopConfig.object_feedback; the simulator's object pose stands in for a "
        "tracker)"),
    "step_combined": ("rotz(0.6) then tranx(0.40) without undoing the rotation, each a "
                      "minimum-jerk path over 1 s (the orientation workspace, thesis 5.2)"),
    "step_combined_steps": "the same combined motion as two steps (at 0.2 s and 1.6 s)",
}
#: the combined motion's goal (IPC-IF): settled within these, every fingertip in contact at
#: every tick
COMBINED_GOALS = {"position_m": 1e-3, "orientation_rad": 1e-3}


def combined_scenario(smooth: bool = True) -> Scenario:
    """rotz(0.6) over 0.2-1.2 s, then tranx(0.40) keeping the rotation over 1.6-2.6 s
    (minimum-jerk; ``smooth=False``: steps at 0.2 and 1.6 s), held to 5 s."""
    from ipc_core.loop.scenario import PoseStep

    kw: dict[str, Any] = {"profile": "min_jerk", "duration": 1.0} if smooth else {}
    return Scenario("step_combined" if smooth else "step_combined_steps", 5.0, (
        PoseStep(0.2, rotation=(0.0, 0.0, 0.6), **kw),
        PoseStep(1.6, translation=(0.40, 0.0, 0.0), rotation=(0.0, 0.0, 0.6), **kw)))
def combined_variants() -> dict[str, tuple[str, dict[str, Any], Scenario]]:
    """IPC-IF variants of the combined motion within the controller's options, the same
    final desired pose (diagnosis runs): name -> (what it changes, overrides, scenario).
    The overrides are ControllerConfig fields, and ControllerLoopConfig fields under the key
    ``loop`` (object-pose feedback: its figures are then the object's tracked frame, which
    the corrected set-point puts the spring on, against the desired pose)."""
    from ipc_core.loop.scenario import PoseStep

    rot, tr = (0.0, 0.0, 0.6), (0.40, 0.0, 0.0)
    mj: dict[str, Any] = {"profile": "min_jerk", "duration": 1.0}
    return {
        "step_combined_fint75": ("internal force 75 N (default 150 N)",
                                 {"internal_force": 75.0}, combined_scenario()),
        # held to 12 s: with the feedback the pose creeps by stick-slip until about 8 s
        "step_combined_object_feedback": (
            "object-pose feedback, held to 12 s (the object's tracked frame, which it "
            "regulates, against the desired pose; not ranked with the frame's figures)",
            {"loop": {"object_feedback": True}},
            replace(combined_scenario(), name="step_combined_object_feedback", duration=12.0)),
        "step_combined_stiff": ("translational stiffness 1400 N/m (default 700 N/m)",
                                {"stiffness_translational": (1400.0,) * 3},
                                combined_scenario()),
        "step_combined_slow": ("each minimum-jerk path over 3 s, held to 9 s", {}, Scenario(
            "step_combined_slow", 9.0, (
                PoseStep(0.2, rotation=rot, profile="min_jerk", duration=3.0),
                PoseStep(3.6, translation=tr, rotation=rot, profile="min_jerk",
                         duration=3.0)))),
        "step_combined_together": ("rotation and translation on one 2 s path", {}, Scenario(
            "step_combined_together", 5.0, (
                PoseStep(0.2, translation=tr, rotation=rot, profile="min_jerk",
                         duration=2.0),))),
        "step_combined_quarters": ("the translation in four 0.10 paths of 1 s, 0.4 s "
                                   "apart, held to 8 s", {}, Scenario(
            "step_combined_quarters", 8.0, (PoseStep(0.2, rotation=rot, **mj),) + tuple(
                PoseStep(1.6 + 1.4 * k, translation=(0.1 * (k + 1), 0.0, 0.0), rotation=rot,
                         **mj) for k in range(4)))),
    }


SETUPS.update({name: f"the combined motion (IPC-IF), {label}"
               for name, (label, _, _) in combined_variants().items()})
#: the set-ups that diagnose (skipped with --no-diagnosis)
DIAGNOSTIC_SETUPS = ("staircase_ho_stiff_contact", "step_combined_steps",
                     *combined_variants())
STIFF_CONTACT = {"solref": (0.002, 1.0), "solimp": (0.99, 0.999, 0.001)}


def setup_scenarios(scen: dict[str, Scenario]) -> dict[tuple[str, str], Scenario]:
    """(mode, setup name) -> the scenario it plays; the staircase at each controller's H_o
    (the frame its own kinematics builds from the initial grasp)."""
    from ipc_core.report.thesis_setups import initial_frame, staircase_at_frame

    out: dict[tuple[str, str], Scenario] = {}
    for mode in CONTROLLERS:
        pos, rot, com = initial_frame(mode)
        ho = staircase_at_frame(scen["staircase"], pos, rot, com)
        out[(mode, "gravity_cylinder")] = replace(scen["gravity"], name="gravity_cylinder")
        out[(mode, "staircase_ho")] = ho
        out[(mode, "staircase_ho_stiff_contact")] = replace(ho, name="staircase_ho_stiff_contact")
        out[(mode, "staircase_ho_object_feedback")] = replace(
            ho, name="staircase_ho_object_feedback")
        out[(mode, "step_combined")] = combined_scenario()
        out[(mode, "step_combined_steps")] = combined_scenario(smooth=False)
    for name, (_, _, scenario) in combined_variants().items():
        out[("ipc_if", name)] = scenario
    return out


def _setup_job(mode: str, name: str, scenario: Scenario, out: Path,
               overrides: dict[str, Any]) -> tuple[str, str, dict[str, np.ndarray], list[str]]:
    from ipc_core.model.mjcf import ContactParams
    from ipc_core.report.thesis_setups import THESIS_CYLINDER, in_frame

    if name == "gravity_cylinder":
        rec = run_scenario_inprocess(scenario, mode, config_overrides=overrides,
                                     obj=THESIS_CYLINDER)
        return mode, name, rec, _plots(rec, out, name, mode)
    if name.startswith("step_combined"):
        variant = dict(combined_variants()[name][1]) if name in combined_variants() else {}
        loop = variant.pop("loop", None)
        rec = run_scenario_inprocess(scenario, mode, config_overrides={
            **overrides, **variant}, loop_options=loop)
        return mode, name, rec, (_plots(rec, out, name, mode) if name == "step_combined"
                                 else [])
    contact = ContactParams(**STIFF_CONTACT) if name.endswith("stiff_contact") else None
    feedback = {"object_feedback": True} if name.endswith("object_feedback") else None
    rec = in_frame(run_scenario_inprocess(scenario, mode, config_overrides=overrides,
                                          contact=contact, loop_options=feedback),
                   scenario.wrench)
    if contact is not None or feedback is not None:
        return mode, name, rec, []
    paths = [p.name for p in _plot_frame_staircase(rec, out, name, mode)]
    return mode, name, rec, paths


# -- the workspace map (opt-in: --workspace) -------------------------------------------------
#: offsets of the map: translations [thesis length] along x, y, z and rotations [rad] about
#: x, y, z, each a minimum-jerk path over WORKSPACE_PATH_S from 0.1 s, held to WORKSPACE_S
WORKSPACE_TRANSLATIONS = (-0.4, -0.2, -0.1, 0.1, 0.2, 0.4)
WORKSPACE_ROTATIONS = (-0.6, -0.4, -0.2, 0.2, 0.4, 0.6)
WORKSPACE_PATH_S, WORKSPACE_S = 0.6, 2.5
AXIS_NAMES = ("tx", "ty", "tz", "rx", "ry", "rz")


def workspace_scenarios() -> dict[str, Scenario]:
    from ipc_core.loop.scenario import PoseStep

    out: dict[str, Scenario] = {}
    for a, axis in enumerate(AXIS_NAMES):
        for v in (WORKSPACE_TRANSLATIONS if a < 3 else WORKSPACE_ROTATIONS):
            vec = [0.0, 0.0, 0.0]
            vec[a % 3] = v
            kw = {"translation": tuple(vec)} if a < 3 else {"rotation": tuple(vec)}
            name = f"workspace_{axis}_{v:+.2f}"
            out[name] = Scenario(name, WORKSPACE_S, (PoseStep(
                0.1, profile="min_jerk", duration=WORKSPACE_PATH_S, **kw),))
    return out


def workspace_metrics(rec: dict[str, np.ndarray], tail: float = 0.3) -> dict[str, Any]:
    """Final pose error of the frame, contacts at every tick, the motion at the end; 'held'
    = within the combined motion's goal (1 mm, 1 mrad), every contact kept, settled (frame
    motion over the last ``tail`` s < 0.1 mm)."""
    from ipc_core.model.rotations import quat_to_mat

    t = rec["t"]
    pos_err = float(np.linalg.norm(rec["frame_pos"][-1] - rec["desired_pos"][-1]))
    rot_err = float(np.linalg.norm(analysis.rotvec(
        quat_to_mat(rec["frame_quat"][-1]) @ quat_to_mat(rec["desired_quat"][-1]).T)))
    kept = bool(np.all(rec["contact_count"] >= 1))
    motion = float(np.max(np.ptp(rec["frame_pos"][t >= t[-1] - tail], axis=0)))
    held = (kept and pos_err <= COMBINED_GOALS["position_m"]
            and rot_err <= COMBINED_GOALS["orientation_rad"] and motion < 1e-4)
    return {"final_position_error_m": pos_err, "final_orientation_error_rad": rot_err,
            "contacts_kept": kept, "tail_motion_m": motion, "held": bool(held)}


def _workspace_job(args: tuple[str, str, Scenario]) -> tuple[str, str, dict[str, Any]]:
    mode, name, scenario = args
    rec = run_scenario_inprocess(scenario, mode)
    return mode, name, workspace_metrics(rec)


def run_workspace(jobs: int) -> dict[str, Any]:
    """mode -> scenario name -> workspace_metrics, plus 'offsets' (axis -> values)."""
    scen = workspace_scenarios()
    payload = [(m, n, s) for m in CONTROLLERS for n, s in scen.items()]
    res: dict[str, Any] = {m: {} for m in CONTROLLERS}
    bar = tqdm(total=len(payload), unit="run", desc="workspace map")
    if jobs > 1:
        ctx = mp.get_context("fork" if sys.platform.startswith("linux") else "spawn")
        with ctx.Pool(jobs) as pool:
            for mode, name, d in pool.imap_unordered(_workspace_job, payload):
                res[mode][name] = d
                bar.update(1)
    else:
        for p in payload:
            mode, name, d = _workspace_job(p)
            res[mode][name] = d
            bar.update(1)
    bar.close()
    # the scenarios' order, whatever order the workers finished in (a stable results.json)
    res = {m: {n: res[m][n] for n in scen} for m in CONTROLLERS}
    res["offsets"] = {a: list(WORKSPACE_TRANSLATIONS if i < 3 else WORKSPACE_ROTATIONS)
                      for i, a in enumerate(AXIS_NAMES)}
    return res


def _workspace_name(axis: str, v: float) -> str:
    return f"workspace_{axis}_{v:+.2f}"


def workspace_plot(ws: dict[str, Any], out: Path) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    fig, axes = plt.subplots(1, len(CONTROLLERS), figsize=(12, 4))
    cmap = ListedColormap(["#d62728", "#ff7f0e", "#2ca02c"])
    for ax, mode in zip(axes, CONTROLLERS, strict=True):
        grid = np.zeros((6, len(WORKSPACE_TRANSLATIONS)))
        for i, axis in enumerate(AXIS_NAMES):
            for j, v in enumerate(ws["offsets"][axis]):
                d = ws[mode][_workspace_name(axis, v)]
                grid[i, j] = 2 if d["held"] else (1 if d["contacts_kept"] else 0)
                err = d["final_position_error_m"] * 1e3
                ax.text(j, i, f"{err:.1f}", ha="center", va="center", fontsize=7)
        ax.imshow(grid, cmap=cmap, vmin=0, vmax=2, aspect="auto")
        ax.set_yticks(range(6), [f"{a} [{'length' if k < 3 else 'rad'}]"
                                 for k, a in enumerate(AXIS_NAMES)])
        ax.set_xticks(range(len(WORKSPACE_TRANSLATIONS)),
                      [f"{t:+.1f} / {r:+.1f}" for t, r in zip(WORKSPACE_TRANSLATIONS,
                                                              WORKSPACE_ROTATIONS,
                                                              strict=True)], fontsize=7)
        ax.set_xlabel("offset (translation / rotation)")
        ax.set_title(f"{LABEL[mode]}: green held, orange contacts kept only, red lost "
                     "(text: final error [mm])", fontsize=8)
    fig.tight_layout()
    path = out / "workspace_map.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name


def _workspace_lines(results: dict[str, Any]) -> list[str]:
    ws = results.get("workspace")
    if not ws:
        return []
    L = ["## 2d. Workspace map (thesis 5.2)\n",
         f"Each cell: the desired pose offset along one axis from the initial grasp, a "
         f"minimum-jerk path over {WORKSPACE_PATH_S} s from 0.1 s, held to {WORKSPACE_S} s. "
         "'held' = the frame within 1 mm and 1 mrad at the end, every fingertip in contact "
         "at every tick, frame motion over the last 0.3 s < 0.1 mm; otherwise the final "
         "position error [mm] / orientation error [mrad], and 'lost' if a contact was lost. "
         "Translations in thesis length units, rotations in rad. Single-axis offsets: "
         "where the workspace ends is in their combination (section 2c).\n"]
    for mode in CONTROLLERS:
        L.append(f"**{LABEL[mode]}**\n")
        L.append("| axis | " + " | ".join(f"{v:+.2f}" for v in WORKSPACE_TRANSLATIONS)
                 + " | rotation offsets |")
        L.append("|---|" + "---|" * (len(WORKSPACE_TRANSLATIONS) + 1))
        for i, axis in enumerate(AXIS_NAMES):
            cells = []
            for v in ws["offsets"][axis]:
                d = ws[mode][_workspace_name(axis, v)]
                cells.append("held" if d["held"] else
                             f"{d['final_position_error_m'] * 1e3:.1f} / "
                             f"{d['final_orientation_error_rad'] * 1e3:.1f}"
                             + ("" if d["contacts_kept"] else " lost"))
            rot = ", ".join(f"{v:+.1f}" for v in WORKSPACE_ROTATIONS) if i >= 3 else "-"
            L.append(f"| {axis} | " + " | ".join(cells) + f" | {rot} |")
        n_held = sum(1 for k, d in ws[mode].items() if d["held"])
        L.append(f"\n{n_held} of {len(ws[mode])} offsets held.\n")
    L.append(f"![workspace map]({ws['plot']})\n")
    return L


def _plot_frame_staircase(rec: dict[str, np.ndarray], out: Path, name: str, mode: str
                          ) -> list[Path]:
    """Frame and object pose under the staircase at H_o, in H_o's axes (Figs. 4.16-4.21,
    4.31-4.36)."""
    from ipc_core.report.plots import AXES, plot_series

    units = _units()
    prefix = f"{name}_{mode}"
    t = rec["t"]
    return [
        plot_series(out / f"{prefix}_frame_position.png", t, rec["frame_pos"], AXES,
                    "virtual frame position x_o (H_o axes)", f"[{units.length}]"),
        plot_series(out / f"{prefix}_frame_quaternion.png", t, rec["frame_quat"][:, 1:], AXES,
                    "virtual frame quaternion vector e_b (H_o axes)", "[-]"),
        plot_series(out / f"{prefix}_object_position.png", t, rec["object_pos"], AXES,
                    "object point at H_o (H_o axes)", f"[{units.length}]"),
        plot_series(out / f"{prefix}_object_quaternion.png", t, rec["object_quat"][:, 1:],
                    AXES, "object quaternion vector (H_o axes)", "[-]"),
        plot_series(out / f"{prefix}_external_wrench.png", t, rec["external_wrench"],
                    ("fx", "fy", "fz", "mx", "my", "mz"), "applied wrench at H_o (H_o axes)",
                    f"[{units.force}], [{units.torque}]"),
    ]


# -- plots ----------------------------------------------------------------------------------
def _units() -> Any:
    """The plot units of the reproduction's hand (the thesis hand: the in-process runner's
    default and run_scenario_ros's)."""
    from ipc_core.report.plots import PlotUnits

    return PlotUnits.of(_hand())


def _plots(rec: dict[str, np.ndarray], out: Path, name: str, mode: str) -> list[str]:
    from ipc_core.report.plots import AXES, plot_run, plot_series

    prefix = f"{name}_{mode}"
    units = _units()
    paths = [p.name for p in plot_run(rec, out, prefix, units=units)]
    t = rec["t"]
    paths.append(plot_series(out / f"{prefix}_frame_position.png", t, rec["frame_pos"], AXES,
                             "virtual frame position x_o (dashed: desired)",
                             f"[{units.length}]", reference=rec["desired_pos"]).name)
    paths.append(plot_series(out / f"{prefix}_frame_quaternion.png", t, rec["frame_quat"][:, 1:],
                             AXES, "virtual frame quaternion vector e_b", "[-]").name)
    if name == "staircase":
        paths.append(plot_series(out / f"{prefix}_external_wrench.png", t,
                                 rec["external_wrench"],
                                 ("fx", "fy", "fz", "mx", "my", "mz"),
                                 "applied external wrench",
                                 f"[{units.force}], [{units.torque}]").name)
    return paths


def _stiffness_plot(samples: analysis.StaircaseSamples, fits: dict[str, analysis.StiffnessFit],
                    out: Path, mode: str, stem: str = "stiffness_fit",
                    where: str = "virtual frame") -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    units = _units()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, kind, shift, dx, unit in ((axes[0], "translational", 0, samples.frame_dx,
                                       units.length),
                                      (axes[1], "rotational", 3, samples.frame_dr, "rad")):
        k = fits[kind].stiffness
        for a, c in zip(range(3), ("C0", "C1", "C2"), strict=True):
            rows = samples.axis == a + shift
            f = samples.wrench[rows, a + shift]
            d = dx[rows, a]
            ax.plot(d, f, "o", color=c, label=f"axis {'xyz'[a]}: K={k[a, a]:.1f}")
            xs = np.linspace(min(d.min(), 0), d.max(), 10)
            ax.plot(xs, k[a, a] * xs + fits[kind].offset[a], "-", color=c, linewidth=0.8)
        ax.set_xlabel(f"steady-state displacement [{unit}]")
        ax.set_ylabel("applied " + (f"force [{units.force}]" if shift == 0
                                    else f"torque [{units.torque}]"))
        ax.set_title(f"{LABEL[mode]} {kind} stiffness ({where})")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    path = out / f"{stem}_{mode}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name


# -- analysis -------------------------------------------------------------------------------
def _internal_resultants(rec: dict[str, np.ndarray], mode: str, tail: float = 0.3
                         ) -> dict[str, float]:
    """Resultant wrench on the object of the internal forces alone.

    IPC-IF: the projected normal forces ``-n_i f_i`` (``rec['internal']``) at the contact
    points, with the normals and points the controller used at that tick (recorded), moments
    about the virtual-frame origin (the reference point of the controller's grasp matrix).
    IPC: the connection-spring forces at the fingertips, moments about the object COM.
    Relative measures: ``|sum f_i| / sum |f_i|`` and ``|sum r_i x f_i| / sum |r_i| |f_i|``.
    'peak' is over the whole run (every 10th step), 'steady' the mean over the last ``tail`` s
    (every step). The controller takes the IPC-IF residual back through the virtual frame,
    so what it applies has no resultant; the observable consequence is the steady-state
    impedance force (spring term f_o) it leaves, recorded here too.
    """
    from ipc_core.model.dh_kinematics import hand_tips_and_jacobian
    from ipc_core.model.hand_model import HandModel

    hand = _hand()
    n = hand.n_fingers
    cfg = _controller_config(mode)
    model = None if hand.is_dh else HandModel(hand)
    t = rec["t"]
    steady = np.nonzero(t >= t[-1] - tail)[0]
    sparse = np.arange(0, t.size, 10)
    rows: dict[int, tuple[float, float, float, float, float]] = {}
    for k in sorted(set(sparse.tolist()) | set(steady.tolist())):
        if mode == "ipc_if":
            if "normals" not in rec or not rec["normals_valid"][k]:
                continue
            normals, points, mags = rec["normals"][k], rec["points"][k], rec["internal"][k]
            center = rec["frame_pos"][k]
            w = analysis.internal_resultant(normals, points, mags, center)
            forces = -normals * mags[:, None]
        else:
            if model is None:
                tips = np.asarray(hand_tips_and_jacobian(hand.fingers, rec["q"][k])[0])
            else:
                model.update(rec["q"][k])
                tips = model.tips.copy()
            tips = tips.reshape(n, 3)
            center = rec["object_pos"][k]
            w = analysis.connection_resultant(tips, cfg.k_conn, cfg.l_rest, center)
            from ipc_core.control.potentials import connection
            forces = -connection(tips, cfg.k_conn, cfg.l_rest)[1]
            points = tips
        mag = np.linalg.norm(forces, axis=1)
        lever = np.linalg.norm(points - center, axis=1)
        fn, mn = float(np.linalg.norm(w[:3])), float(np.linalg.norm(w[3:]))
        rows[k] = (fn, mn, fn / max(mag.sum(), 1e-12),
                   mn / max(float(np.sum(mag * lever)), 1e-12), float(mag.mean()))
    if not rows:
        return {}
    pk = np.array([rows[k] for k in sparse if k in rows])
    st = np.array([rows[k] for k in steady if k in rows])
    end = t >= t[-1] - tail
    return {
        "max_resultant_force_N": float(pk[:, 0].max()),
        "max_resultant_moment_Nm": float(pk[:, 1].max()),
        "max_relative_resultant_force": float(pk[:, 2].max()),
        "max_relative_resultant_moment": float(pk[:, 3].max()),
        "steady_resultant_force_N": float(st[:, 0].mean()),
        "steady_resultant_moment_Nm": float(st[:, 1].mean()),
        "steady_relative_resultant_force": float(st[:, 2].mean()),
        "steady_relative_resultant_moment": float(st[:, 3].mean()),
        "mean_internal_force_N": float(np.mean(np.abs(rec["internal"]))),
        "steady_internal_force_per_finger_N": float(st[:, 4].mean()),
        "steady_impedance_force_N": float(np.linalg.norm(rec["force"][end].mean(axis=0))),
        "steady_impedance_torque_Nm": float(np.linalg.norm(rec["torque"][end].mean(axis=0))),
    }


def overrides_com(mode: str) -> tuple[float, float, float]:
    """The gravity-compensation lever arm the run used (object COM in the virtual frame)."""
    com = config_overrides_for(mode).get("object_com_virtual")
    if com is None:
        com = _controller_config(mode).object_com_virtual
    return tuple(float(c) for c in com)


def analyse(recs: dict[tuple[str, str], dict[str, np.ndarray]], scen: dict[str, Scenario],
            out: Path) -> dict[str, Any]:
    results: dict[str, Any] = {}
    for mode in CONTROLLERS:
        cfg = _controller_config(mode)
        r: dict[str, Any] = {"stiffness_translational_commanded": cfg.k_trans.diagonal().tolist(),
                             "stiffness_rotational_commanded": cfg.k_rot.diagonal().tolist()}
        profile = scen["staircase"].wrench
        samples = analysis.staircase_samples(recs[(mode, "staircase")], profile)
        fits = analysis.stiffness_fits(samples)
        for kind in ("translational", "rotational"):
            cmd = np.array(r[f"stiffness_{kind}_commanded"])
            for suffix in ("", "_object"):
                fit = fits[kind + suffix]
                r[f"stiffness_{kind}_measured{suffix}"] = fit.stiffness.tolist()
                r[f"stiffness_{kind}_offset{suffix}"] = fit.offset.tolist()
                r[f"diagonal_error_{kind}{suffix}"] = analysis.diagonal_error(
                    fit.stiffness, cmd).tolist()
                r[f"coupling_{kind}{suffix}"] = analysis.coupling(fit.stiffness)
                r[f"fit_error_{kind}{suffix}"] = fit.rms_relative_residual
                r[f"mse_{kind}{suffix}"] = fit.mse_per_axis.tolist()
                r[f"apparent_stiffness_{kind}{suffix}"] = fit.apparent_stiffness
        r["staircase_residual_motion_max_m"] = float(np.max(samples.residual_motion))
        r["staircase_residual_rotation_max_rad"] = float(np.max(samples.residual_rotation))
        r["step_rotz"] = analysis.step_response(recs[(mode, "rotz")], "rot",
                                                scen["rotz"].pose_steps[0].rotation[2],
                                                scen["rotz"].pose_steps[0].time, 2)
        r["step_tranx"] = analysis.step_response(recs[(mode, "tranx")], "trans",
                                                 scen["tranx"].pose_steps[0].translation[0],
                                                 scen["tranx"].pose_steps[0].time, 0)
        g = scen["gravity"]
        r["gravity"] = analysis.gravity_metrics(recs[(mode, "gravity")], g.gravity_on_at,
                                                g.compensation_on_at)
        r["gravity_diagnosis"] = {
            d: {"contact_model": DIAGNOSIS[d]["label"],
                **analysis.gravity_metrics(recs[(mode, f"diag_{d}")], g.gravity_on_at,
                                           g.compensation_on_at)}
            for d in DIAGNOSIS if (mode, f"diag_{d}") in recs}
        r["object_com_virtual"] = list(overrides_com(mode))
        r["internal_forces"] = {name: _internal_resultants(recs[(mode, name)], mode)
                                for name in ("rotz", "tranx")}
        r["plots"] = {"stiffness_fit": _stiffness_plot(samples, fits, out, mode)}
        results[mode] = r
    results["thesis"] = THESIS
    results["goals"] = GOALS
    results["fit_error_definition"] = (
        "fit_error_*: RMS relative residual sqrt(sum_i ||F_i - K dx_i - b||^2 / sum_i ||F_i||^2)"
        " over the steady-state samples (last 30% of each 0.7 s step, plus the zero-wrench rest"
        " samples) of the affine least-squares fit F = K dx + b. mse_*: the thesis's"
        " sum e^2/N per axis, e_i = F_a,i / dx_a,i - K_aa (apparent stiffness of each loaded"
        " step minus the fitted diagonal), dx from the rest sample before that axis.")
    return results


def _fit_keys(fits: dict[str, analysis.StiffnessFit]) -> dict[str, Any]:
    """The stiffness keys of a staircase (the names of the palm-axes keys)."""
    r: dict[str, Any] = {}
    for kind, kc in (("translational", 700.0), ("rotational", 200.0)):
        for suffix in ("", "_object"):
            fit = fits[kind + suffix]
            r[f"stiffness_{kind}_measured{suffix}"] = fit.stiffness.tolist()
            r[f"diagonal_error_{kind}{suffix}"] = analysis.diagonal_error(
                fit.stiffness, np.full(3, kc)).tolist()
            r[f"coupling_{kind}{suffix}"] = analysis.coupling(fit.stiffness)
            r[f"fit_error_{kind}{suffix}"] = fit.rms_relative_residual
            r[f"mse_{kind}{suffix}"] = fit.mse_per_axis.tolist()
    return r


def analyse_setups(recs: dict[tuple[str, str], dict[str, np.ndarray]],
                   setups: dict[tuple[str, str], Scenario], out: Path) -> dict[str, Any]:
    """mode -> the keys of the thesis's set-ups: 'gravity_cylinder', 'staircase_ho',
    'staircase_ho_stiff_contact' (each with the keys of its palm-axes / sphere counterpart),
    and 'staircase_ho.compliance_split' (rolling against contact compliance)."""
    from ipc_core.report.thesis_setups import THESIS_CYLINDER, FrameWrenchProfile

    res: dict[str, Any] = {}
    for mode in CONTROLLERS:
        r: dict[str, Any] = {}
        g = setups[(mode, "gravity_cylinder")]
        r["gravity_cylinder"] = {
            "object": {"shape": THESIS_CYLINDER.shape, "size": list(THESIS_CYLINDER.size),
                       "mass": THESIS_CYLINDER.mass},
            **analysis.gravity_metrics(recs[(mode, "gravity_cylinder")], g.gravity_on_at,
                                       g.compensation_on_at)}
        for name in ("staircase_ho", "staircase_ho_stiff_contact",
                     "staircase_ho_object_feedback"):
            if (mode, name) not in setups:
                continue
            sc = setups[(mode, name)]
            prof = sc.wrench
            assert isinstance(prof, FrameWrenchProfile)
            rec = recs[(mode, name)]
            samples = analysis.staircase_samples(rec, prof)
            fits = analysis.stiffness_fits(samples)
            d: dict[str, Any] = {"frame_rotation": list(prof.rotation),
                                 "lever_m": list(prof.lever), **_fit_keys(fits)}
            d["residual_motion_max_m"] = float(np.max(samples.residual_motion))
            d["residual_rotation_max_rad"] = float(np.max(samples.residual_rotation))
            force_rows = samples.axis < 3
            d["object_rotation_max_under_force_rad"] = float(
                np.max(np.linalg.norm(samples.object_dr[force_rows], axis=1)))
            d["contacts_kept"] = bool(np.all(rec["contact_count"] >= 1))
            if name == "staircase_ho":
                split = analysis.contact_point_motion(rec, prof)
                for kind in ("translational", "rotational"):
                    split[kind]["frame"] = np.diag(np.linalg.inv(
                        fits[kind].stiffness)).tolist()
                    split[kind]["object"] = np.diag(np.linalg.inv(
                        fits[kind + "_object"].stiffness)).tolist()
                d["compliance_split"] = split
                d["plots"] = {"stiffness_fit": _stiffness_plot(
                    samples, fits, out, mode, "stiffness_fit_ho", "H_o, virtual frame")}
            r[name] = d
        for name in ("step_combined", "step_combined_steps"):
            if (mode, name) in setups:
                r[name] = combined_metrics(recs[(mode, name)])
        if mode == "ipc_if" and (mode, "step_combined") in setups:
            rec = recs[(mode, "step_combined")]
            r["step_combined"]["reachability"] = combined_reachability(rec)
            r["step_combined"]["end_contacts"] = combined_end_contacts(rec)
            variants = {name: {"label": label, **combined_metrics(recs[(mode, name)])}
                        for name, (label, _, _) in combined_variants().items()
                        if (mode, name) in setups}
            if variants:
                r["step_combined_variants"] = variants
        res[mode] = r
    return res


def combined_metrics(rec: dict[str, np.ndarray], tail: float = 0.5) -> dict[str, Any]:
    """The combined motion: final pose error of the virtual frame, contacts at every tick,
    the motion over the last ``tail`` s, and the kinematic cause the issue names (the
    abduction of each finger and the smallest singular value of its positional Jacobian)."""
    from ipc_core.model.dh_kinematics import hand_tips_and_jacobian
    from ipc_core.model.hand_description import thesis_hand
    from ipc_core.model.rotations import quat_to_mat

    hand = thesis_hand()
    n = hand.n_fingers
    t = rec["t"]
    pos_err = rec["frame_pos"][-1] - rec["desired_pos"][-1]
    rot_err = analysis.rotvec(quat_to_mat(rec["frame_quat"][-1])
                              @ quat_to_mat(rec["desired_quat"][-1]).T)
    end = t >= t[-1] - tail
    counts = rec["contact_count"]
    sigma = np.full(n, np.inf)
    for k in range(0, t.size, 20):
        jac = hand_tips_and_jacobian(hand.fingers, rec["q"][k])[1]
        for i in range(n):
            sv = np.linalg.svd(jac[3 * i:3 * i + 3, 4 * i:4 * i + 4], compute_uv=False)
            sigma[i] = min(sigma[i], float(sv[-1]))
    jac0 = hand_tips_and_jacobian(hand.fingers, rec["q"][0])[1]
    sigma0 = [float(np.linalg.svd(jac0[3 * i:3 * i + 3, 4 * i:4 * i + 4],
                                  compute_uv=False)[-1]) for i in range(n)]
    q = rec["q"].reshape(t.size, n, 4)
    return {
        "final_position_error_m": float(np.linalg.norm(pos_err)),
        "final_orientation_error_rad": float(np.linalg.norm(rot_err)),
        "contacts_kept": bool(np.all(counts >= 1)),
        "ticks_without_all_contacts": int(np.sum(np.any(counts < 1, axis=1))),
        "tail_motion_m": float(np.max(np.ptp(rec["frame_pos"][end], axis=0))),
        "final_impedance_force_N": float(np.linalg.norm(rec["force"][end].mean(axis=0))),
        "peak_impedance_force_N": float(np.max(np.linalg.norm(rec["force"], axis=1))),
        "max_abduction_rad": np.max(np.abs(q[:, :, 0]), axis=0).tolist(),
        "min_jacobian_singular_value": sigma.tolist(),
        "initial_jacobian_singular_value": sigma0,
        "saturated_ticks": int(np.sum(rec["saturated"] > 0)),
    }


#: path points of the combined motion's reachability table: (label, fraction of the rotation,
#: fraction of the translation); the translation comes after the whole rotation
COMBINED_PATH = (("rotz 0.3", 0.5, 0.0), ("rotz 0.6", 1.0, 0.0),
                 ("rotz 0.6, tranx 0.10", 1.0, 0.25), ("rotz 0.6, tranx 0.20", 1.0, 0.5),
                 ("rotz 0.6, tranx 0.30", 1.0, 0.75), ("rotz 0.6, tranx 0.40 (goal)", 1.0, 1.0))
#: step of the translation fractions scanned for the last one whose material contacts are
#: all fingertip contacts
COMBINED_SCAN_STEP = 0.05
#: couplings alpha (theta_3 = alpha theta_4) of the goal's material contacts: the fingers'
#: null space, where a posture term would act
COMBINED_COUPLINGS = (1.0, 0.75, 0.5, 0.25)


def _combined_motion(rec: dict[str, np.ndarray], rot_frac: float, trans_frac: float
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The rigid motion x -> R x + t that takes the initial virtual frame (the desired pose
    at t = 0) to the desired pose a fraction of the way along the combined path."""
    from ipc_core.model.rotations import axis_angle_to_mat, quat_to_mat

    p0, r0 = rec["desired_pos"][0], quat_to_mat(rec["desired_quat"][0])
    p1, r1 = rec["desired_pos"][-1], quat_to_mat(rec["desired_quat"][-1])
    w = rot_frac * analysis.rotvec(r1 @ r0.T)
    angle = float(np.linalg.norm(w))
    rot = np.eye(3) if angle == 0.0 else axis_angle_to_mat(w / angle, angle)
    return rot, p0 + trans_frac * (p1 - p0) - rot @ p0


def combined_reachability(rec: dict[str, np.ndarray]) -> dict[str, Any]:
    """Whether the thesis hand can hold the object moved rigidly with the virtual frame along
    the combined path (:func:`ipc_core.model.grasp.grasp_reachability`): per path point of
    COMBINED_PATH and finger, the material and the surface (rolling) contact; and the last
    translation fraction (on a COMBINED_SCAN_STEP grid) whose material contacts are all
    fingertip contacts."""
    from ipc_core.model.grasp import grasp_reachability, solve_initial_grasp
    from ipc_core.model.hand_description import thesis_hand
    from ipc_core.model.scales import default_object

    hand = thesis_hand()
    obj = default_object(hand)
    initial = solve_initial_grasp(hand, obj)
    keys = ("residual", "penetration", "sigma_min", "limit_margin", "rolling", "reachable",
            "branches")
    points = []
    for label, rf, tf in COMBINED_PATH:
        rows = grasp_reachability(hand, obj, initial, *_combined_motion(rec, rf, tf))
        entry: dict[str, Any] = {"label": label, "rotation_fraction": rf,
                                 "translation_fraction": tf}
        for kind in ("material", "surface"):
            sel = [r for r in rows if r.kind == kind]
            entry[kind] = {k: [getattr(r, k) for r in sel] for k in keys}
            entry[kind]["q"] = [r.q.tolist() for r in sel]
        points.append(entry)
    last, first_out = 0.0, []
    for k in range(1, int(round(1.0 / COMBINED_SCAN_STEP)) + 1):
        frac = k * COMBINED_SCAN_STEP
        rows = grasp_reachability(hand, obj, initial, *_combined_motion(rec, 1.0, frac),
                                  surface=False)
        if not all(r.reachable for r in rows):
            first_out = [i for i, r in enumerate(rows) if not r.reachable]
            break
        last = frac
    # the one-dimensional null space of a 4-joint finger (what a null-space posture term
    # could move): the material contacts at the goal with theta_3 = alpha theta_4
    coupled = []
    for alpha in COMBINED_COUPLINGS:
        rows = grasp_reachability(hand, obj, initial, *_combined_motion(rec, 1.0, 1.0),
                                  coupling=alpha, surface=False)
        coupled.append({"coupling": alpha, "residual": [r.residual for r in rows],
                        "site_reached": [r.residual <= 1e-6 * max(1.0, f.reach)
                                         for r, f in zip(rows, hand.fingers, strict=True)],
                        "penetration": [r.penetration for r in rows],
                        "reachable": [r.reachable for r in rows]})
    return {"path": points, "material_reachable_up_to": last,
            "first_unreachable_fingers": first_out, "scan_step": COMBINED_SCAN_STEP,
            "goal_with_coupling": coupled}


def combined_end_contacts(rec: dict[str, np.ndarray]) -> dict[str, Any]:
    """The contacts at the combined run's last recorded state, as MuJoCo solves them at rest
    (the recorded joint angles, object pose and last command, zero velocities): per finger
    where its contact lies along the distal link measured from the fingertip site (< 0:
    behind the tip, on the link's side), normal and tangential force, the force on the
    object, and the force the finger's torques produce at the tip site (J_i^T f = tau_i -
    bias_i); the resultant on the object; the joint-limit constraints active."""
    import mujoco

    from ipc_core.model.hand_description import thesis_hand
    from ipc_core.model.scales import default_object
    from ipc_core.sim.simulation import HandSimulation

    hand = thesis_hand()
    sim = HandSimulation(hand, default_object(hand))
    m, d = sim.model, sim.data
    nj = hand.n_joints
    jnt = m.body_jntadr[sim.object_body]
    qa = int(m.jnt_qposadr[jnt])
    d.qpos[:nj] = rec["q"][-1]
    d.qpos[qa:qa + 3] = rec["object_pos"][-1]
    d.qpos[qa + 3:qa + 7] = rec["object_quat"][-1]
    d.qvel[:] = 0.0
    d.ctrl[:nj] = rec["tau"][-1]
    mujoco.mj_forward(m, d)
    n = hand.n_fingers
    along, fn, ft = np.zeros(n), np.zeros(n), np.zeros(n)
    on_object = np.zeros((n, 3))
    f6 = np.zeros(6)
    for c in range(d.ncon):
        con = d.contact[c]
        if sim.object_geom not in (con.geom1, con.geom2):
            continue
        other = con.geom2 if con.geom1 == sim.object_geom else con.geom1
        i = int(sim._geom_finger[other])
        if i < 0:
            continue
        mujoco.mj_contactForce(m, d, c, f6)
        frame = con.frame.reshape(3, 3)
        # the force is geom1's on geom2, in the contact frame (rows: normal, tangents)
        force = frame.T @ f6[:3]
        on_object[i] += force if con.geom2 == sim.object_geom else -force
        fn[i] += f6[0]
        ft[i] += float(np.hypot(f6[1], f6[2]))
        site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, hand.fingers[i].tip_site)
        along[i] = float((con.pos - d.site_xpos[site]) @ d.site_xmat[site].reshape(3, 3)[:, 0])
    jac = np.zeros((3, m.nv))
    commanded = np.zeros((n, 3))
    for i, (a, b) in enumerate(hand.finger_joints):
        site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, hand.fingers[i].tip_site)
        mujoco.mj_jacSite(m, d, jac, None, site)
        commanded[i] = np.linalg.lstsq(jac[:, a:b].T, (d.qfrc_actuator - d.qfrc_bias)[a:b],
                                       rcond=None)[0]
    limits = int(np.sum(d.efc_type[:d.nefc] == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT))
    return {"along_distal_link_m": along.tolist(), "normal_force_N": fn.tolist(),
            "tangential_force_N": ft.tolist(),
            "friction_use": (ft / np.maximum(fn, 1e-12)).tolist(),
            "friction_coefficient": float(sim.obj.friction),
            "force_on_object_N": on_object.tolist(),
            "commanded_tip_force_N": commanded.tolist(),
            "resultant_on_object_N": on_object.sum(axis=0).tolist(),
            "active_joint_limits": limits}


# -- renderings -----------------------------------------------------------------------------
def _simulation(hand: str, obj: str | None) -> Any:
    """The model the runs simulated (``--hand``, ``--object``; the runner's default object,
    :func:`~ipc_core.model.scales.default_object`, without one)."""
    from ipc_core.model.hand_description import hand_by_name
    from ipc_core.model.scales import default_object
    from ipc_core.sim.simulation import HandSimulation

    desc = hand_by_name(hand)
    return HandSimulation(desc, parse_object_spec(obj) if obj else default_object(desc))


def render_all(recs: dict[tuple[str, str], dict[str, np.ndarray]], out: Path,
               hand: str = "thesis", obj: str | None = None) -> list[str]:
    from ipc_core.report.render import render_state, save_png

    sim = _simulation(hand, obj)
    names = []
    shots = [("initial", recs[("ipc_if", "rotz")], 0)]
    for mode in CONTROLLERS:
        for name in ("rotz", "tranx", "gravity"):
            shots.append((f"{name}_{mode}_final", recs[(mode, name)], -1))
    g = recs[("ipc", "gravity")]
    before = int(np.nonzero(g["t"] < 1.3)[0][-1])
    shots.append(("gravity_ipc_before_compensation", g, before))
    for label, rec, k in shots:
        images = render_state(sim.model, sim.data, rec["q"][k], rec["object_pos"][k],
                              rec["object_quat"][k])
        for cam, img in images.items():
            names.append(save_png(out / f"render_{label}_{cam}.png", img).name)
    return names


def render_cylinder(recs: dict[tuple[str, str], dict[str, np.ndarray]], out: Path) -> list[str]:
    """Figure 4.37: the cylinder before compensation (a) and after it (b), IPC-IF."""
    from ipc_core.model.hand_description import thesis_hand
    from ipc_core.report.render import render_state, save_png
    from ipc_core.report.thesis_setups import THESIS_CYLINDER
    from ipc_core.sim.simulation import HandSimulation

    sim = HandSimulation(thesis_hand(), THESIS_CYLINDER)
    rec = recs[("ipc_if", "gravity_cylinder")]
    before = int(np.nonzero(rec["t"] < 1.3)[0][-1])
    names = []
    for label, k in (("before_compensation", before), ("final", -1)):
        images = render_state(sim.model, sim.data, rec["q"][k], rec["object_pos"][k],
                              rec["object_quat"][k])
        for cam, img in images.items():
            names.append(save_png(out / f"render_gravity_cylinder_ipc_if_{label}_{cam}.png",
                                  img).name)
    return names


#: longest video [s of video]: a longer run plays faster, so each file stays small and quick
VIDEO_SECONDS = 6.0


def _video_job(args: tuple[str, dict[str, np.ndarray], str]) -> tuple[str, int]:
    from ipc_core.report.video import render_video

    xml, rec, path = args
    shown = float(rec["t"][-1] - rec["t"][0])
    info = render_video(xml, rec, path, speed=max(1.0, shown / VIDEO_SECONDS))
    return info.path.name, info.size_bytes


def render_videos(recs: dict[tuple[str, str], dict[str, np.ndarray]], out: Path, jobs: int,
                  hand: str = "thesis", obj: str | None = None) -> dict[str, int]:
    """An MP4 of every experiment run (not the diagnosis variants); file name -> bytes."""
    from ipc_core.report.video import REQUIRED_KEYS

    xml = _simulation(hand, obj).xml
    keys = (*REQUIRED_KEYS, "tau")
    payload = [(xml, {k: rec[k] for k in keys if k in rec}, str(out / f"video_{name}_{mode}.mp4"))
               for (mode, name), rec in sorted(recs.items())
               if not name.startswith("diag_") and name not in SETUPS]
    if jobs > 1 and len(payload) > 1:
        ctx = mp.get_context("fork" if sys.platform.startswith("linux") else "spawn")
        with ctx.Pool(jobs) as pool:
            done = list(pool.imap(_video_job, payload))
    else:
        done = [_video_job(p) for p in payload]
    for name, size in done:
        print(f"video: {out / name} ({size / 1e3:.0f} kB)")
    return dict(done)


# -- report ---------------------------------------------------------------------------------
def _f(x: float, nd: int = 2) -> str:
    return "n/a" if x is None or not np.isfinite(x) else f"{x:.{nd}f}"


def _vec(v: list[float], nd: int = 4) -> str:
    return "(" + ", ".join(f"{x:.{nd}f}" for x in v) + ")"


def _mat(k: list[list[float]], nd: int = 1) -> str:
    return "<br>".join("[" + ", ".join(f"{v:.{nd}f}" for v in row) + "]" for row in k)


def write_report(results: dict[str, Any], out: Path, backend: str, wall: float,
                 scen: dict[str, Scenario], plots: dict[tuple[str, str], list[str]],
                 renders: list[str]) -> None:
    ipc, iff = results["ipc"], results["ipc_if"]
    L: list[str] = []
    a = L.append
    a("# Reproduction of the thesis, Chapter 4 (IPC and IPC-IF)\n")
    a(f"Backend: `{backend}`; wall time {wall:.1f} s. "
      "Generated by `scripts/reproduce_thesis.py`.\n")
    a("## What was run\n")
    if HAND != "thesis":
        a(_hand_text())
    else:
        a("Thesis hand (4 fingers), sphere of section 4.2.1 (diameter 0.54, mass 0.8), gains "
          "of section 4.2: K_t = 700 N/m, K_r = 200 N m/rad (isotropic), xi = 0.9, l_des = "
          "0.15, K_conn = 800 (IPC), K_N = 50, D_N = 0.13 sqrt(K_N); IPC-IF desired internal "
          "force 150 N per finger, soft rank tolerance 0.01 (controller defaults). Physics "
          "step 656.25 us.\n")
    for name, s in scen.items():
        a(f"- `{name}`: {s.duration:.2f} s simulated; "
          + {"rotz": "desired orientation steps by 0.6 rad about z at 0.1 s.",
             "tranx": ("desired position steps by 0.40 along x at 0.1 s." if HAND == "thesis"
                       or not s.pose_steps else f"desired position steps by "
                       f"{s.pose_steps[0].translation[0]:.4g} along x at 0.1 s."),
             "hold_10s": "the initial grasp held, no step, no wrench.",
             "staircase": (f"external wrench at the object COM (palm frame) from "
                           f"{s.wrench.start} s: +{s.wrench.force_step} N every "
                           f"{s.wrench.step_time} s, {s.wrench.steps_per_axis} steps along x, "
                           f"y, z, then +{s.wrench.torque_step} N m about x, y, z; "
                           f"{s.wrench.rest_time} s of zero wrench between axes."),
             "gravity": (f"object gravity on at {s.gravity_on_at} s, gravity compensation "
                         f"on at {s.compensation_on_at} s.")}[name])
    a("")
    a("## 1. Step responses (4.2.1, 4.3.1)\n")
    a("Settling time: last exit from the 2 % band of the step size (virtual frame, after the "
      "step at 0.1 s). Overshoot relative to the step. Steady-state pose error: |virtual frame "
      "- desired| at the end. Impedance force/torque error: mean f_o, m_o (spring terms, without "
      "gravity compensation) over the last 0.3 s. Coupling: largest displacement of the "
      "virtual frame in the other axes (peak during the run / at the end).\n")
    a("| quantity | rotz IPC | rotz IPC-IF | tranx IPC | tranx IPC-IF | thesis |")
    a("|---|---|---|---|---|---|")
    rows = [
        ("settling time [s]", "settling_time_s", 1, 3, ""),
        ("overshoot [%]", "overshoot", 100, 2, ""),
        ("steady-state position error [mm]", "steady_state_error", 1e3, 3, ""),
        ("steady-state orientation error [mrad]", "steady_state_rotation_error_rad", 1e3, 3, ""),
        ("impedance force error abs(f_o) [N]", "impedance_force_error", 1, 3,
         "IPC 3.8 (z), 0.7 (y); IPC-IF 2 (z)"),
        ("impedance torque error abs(m_o) [N m]", "impedance_torque_error", 1, 3,
         "IPC 0.1 (x, y)"),
        ("coupling translation peak / final [mm]", None, 1e3, 2, "small or zero"),
        ("coupling rotation peak / final [mrad]", None, 1e3, 2, "small or zero"),
    ]
    for label, key, scale, nd, th in rows:
        cells = []
        for exp in ("step_rotz", "step_tranx"):
            for r in (ipc, iff):
                s = r[exp]
                if key is None:
                    base = "coupling_translation" if "translation" in label else "coupling_rotation"
                    unit = "_m" if "translation" in label else "_rad"
                    cells.append(f"{s[base + '_peak' + unit] * scale:.{nd}f} / "
                                 f"{s[base + '_final' + unit] * scale:.{nd}f}")
                else:
                    cells.append(_f(s[key] * scale, nd))
        a(f"| {label} | " + " | ".join(cells) + f" | {th} |")
    a("")
    a("Per-axis steady-state impedance force f_o [N] and torque m_o [N m]:\n")
    a("| run | f_o (x, y, z) | m_o (x, y, z) |")
    a("|---|---|---|")
    for exp in ("step_rotz", "step_tranx"):
        for mode, r in (("ipc", ipc), ("ipc_if", iff)):
            s = r[exp]
            a(f"| {exp[5:]} {LABEL[mode]} | "
              + ", ".join(f"{v:+.3f}" for v in s["impedance_force_error_vec_N"]) + " | "
              + ", ".join(f"{v:+.4f}" for v in s["impedance_torque_error_vec_Nm"]) + " |")
    a("")
    a("## 2. Stiffness (4.2.2, 4.3.2, 4.4)\n")
    a(results["fit_error_definition"] + " Coupling = max over i != j of abs(K_ij) / K_ii. "
      "Translation in the palm frame, rotation as rotation vector of R R_ref^T (palm frame).\n")
    a("| | IPC (ours) | IPC (thesis) | IPC-IF (ours) | IPC-IF (thesis) |")
    a("|---|---|---|---|---|")
    for kind, nd in (("translational", 1), ("rotational", 1)):
        for suffix, where in (("", "virtual frame"), ("_object", "object")):
            th_i = THESIS[f"stiffness_{kind}_measured"]
            cells = []
            for mode in CONTROLLERS:
                cells.append(_mat(results[mode][f"stiffness_{kind}_measured{suffix}"], nd))
                cells.append(_mat(np.diag(th_i[mode]).tolist(), 1) if suffix == "" else "-")
            a(f"| K {kind} ({where}) | " + " | ".join(cells) + " |")
            cells = []
            for mode in CONTROLLERS:
                de = results[mode][f"diagonal_error_{kind}{suffix}"]
                cells.append(", ".join(f"{100 * v:+.2f}" for v in de))
                th = (np.array(th_i[mode]) / (700.0 if kind == "translational" else 200.0) - 1)
                cells.append(", ".join(f"{100 * v:+.2f}" for v in th) if suffix == "" else "-")
            a(f"| diagonal error vs commanded [%] ({where}) | " + " | ".join(cells) + " |")
            cells = []
            for mode in CONTROLLERS:
                cells.append(f"{100 * results[mode][f'coupling_{kind}{suffix}']:.2f}")
                cells.append("'small' (not given)" if suffix == "" else "-")
            a(f"| coupling [%] ({where}) | " + " | ".join(cells) + " |")
            cells = []
            for mode in CONTROLLERS:
                cells.append(f"{100 * results[mode][f'fit_error_{kind}{suffix}']:.3f}")
                cells.append("-")
            a(f"| fit error, RMS relative residual [%] ({where}) | " + " | ".join(cells) + " |")
            cells = []
            for mode in CONTROLLERS:
                cells.append(", ".join(f"{v:.2f}" for v in
                                       results[mode][f"mse_{kind}{suffix}"]))
                key = "mse_translational" if kind == "translational" else "mse_rotational"
                cells.append(", ".join(f"{v:.2f}" for v in THESIS[key][mode])
                             if suffix == "" else "-")
            tab = "4.4" if kind == "translational" else "4.5"
            a(f"| MSE sum e^2/N per axis x, y, z (Table {tab}) ({where}) | "
              + " | ".join(cells) + " |")
    a("")
    a(f"Residual motion in the steady-state windows (max peak-to-peak of the virtual frame): "
      f"IPC {ipc['staircase_residual_motion_max_m'] * 1e3:.3f} mm / "
      f"{ipc['staircase_residual_rotation_max_rad'] * 1e3:.3f} mrad, IPC-IF "
      f"{iff['staircase_residual_motion_max_m'] * 1e3:.3f} mm / "
      f"{iff['staircase_residual_rotation_max_rad'] * 1e3:.3f} mrad.\n")
    a(f"![stiffness IPC]({ipc['plots']['stiffness_fit']}) "
      f"![stiffness IPC-IF]({iff['plots']['stiffness_fit']})\n")
    L.extend(_staircase_ho_lines(results))
    L.extend(_combined_lines(results))
    L.extend(_workspace_lines(results))
    a("## 3. Gravity compensation (4.5)\n")
    a("Sag = displacement from the pose just before gravity is switched on (0.3 s); tilt = "
      "rotation angle vs that pose; for the object and for the virtual frame (what the "
      "controller regulates). 'Before' = mean over the 0.2 s before compensation (1.3 s), "
      "'after' = mean over the last 0.2 s. Creep = speed of the object relative to the "
      "virtual frame over the last 0.5 s. Lever arm of the compensation moment (object COM "
      f"in the virtual frame): IPC {_vec(ipc['object_com_virtual'])}, IPC-IF "
      f"{_vec(iff['object_com_virtual'])} (IPC-IF: frame built from the contact points, see "
      "below).\n")
    a("| | IPC | IPC-IF | goal |")
    a("|---|---|---|---|")
    for label, key, scale, goal in (
            ("object sag before compensation [mm]", "error_before_compensation_m", 1e3, ""),
            ("object tilt before compensation [mrad]", "tilt_before_compensation_rad", 1e3, ""),
            ("object sag after compensation [mm]", "error_after_compensation_m", 1e3,
             "<= 0.5"),
            ("object tilt after compensation [mrad]", "tilt_after_compensation_rad", 1e3,
             "<= 1"),
            ("reduction factor (object sag)", "reduction_factor", 1, ">= 10 (test)"),
            ("virtual frame sag before / after [mm]", None, 1e3, ""),
            ("virtual frame tilt before / after [mrad]", None, 1e3, ""),
            ("object creep relative to the frame [mm/s]", "object_creep_rate_mps", 1e3, ""),
            ("residual motion in the 'after' window [mm]", "residual_motion_after_m", 1e3, "")):
        if key is None:
            k = "error" if "sag" in label else "tilt"
            unit = "m" if k == "error" else "rad"
            cells = [f"{_f(r['gravity'][f'frame_{k}_before_compensation_{unit}'] * scale, 3)}"
                     f" / {_f(r['gravity'][f'frame_{k}_after_compensation_{unit}'] * scale, 3)}"
                     for r in (ipc, iff)]
            a(f"| {label} | {cells[0]} | {cells[1]} | {goal} |")
            continue
        a(f"| {label} | {_f(ipc['gravity'][key] * scale, 3)} | "
          f"{_f(iff['gravity'][key] * scale, 3)} | {goal} |")
    a("")
    if ipc.get("gravity_diagnosis"):
        a("**Diagnosis: the same gravity run with other contact models** (in-process only; "
          "not the reproduction's contact model, which both backends share):\n")
        a("| contact model | controller | object sag after [mm] | object tilt after [mrad] | "
          "reduction | frame sag after [mm] | creep [mm/s] |")
        a("|---|---|---|---|---|---|---|")
        rows = [("default: solref (0.004, 1), solimp (0.95, 0.99, 0.001), noslip 10", m,
                 results[m]["gravity"]) for m in CONTROLLERS]
        for d in DIAGNOSIS:
            rows += [(DIAGNOSIS[d]["label"], m, results[m]["gravity_diagnosis"][d])
                     for m in CONTROLLERS if d in results[m]["gravity_diagnosis"]]
        for label, m, gd in rows:
            a(f"| {label} | {LABEL[m]} | {gd['error_after_compensation_m'] * 1e3:.3f} | "
              f"{gd['tilt_after_compensation_rad'] * 1e3:.3f} | {gd['reduction_factor']:.1f} | "
              f"{gd['frame_error_after_compensation_m'] * 1e3:.3f} | "
              f"{gd['object_creep_rate_mps'] * 1e3:.3f} |")
        a("")
    a(GRAVITY_TEXT)
    L.extend(_cylinder_lines(results))
    a("## Internal forces\n")
    a(INTERNAL_TEXT)
    a("| run | controller | peak abs(sum f) [N] / rel. | peak abs(sum r x f) [N m] / rel. | "
      "steady abs(sum f) [N] / rel. | steady abs(sum r x f) [N m] / rel. | steady squeeze per "
      "finger [N] | steady f_o [N] |")
    a("|---|---|---|---|---|---|---|---|")
    for name in ("rotz", "tranx"):
        for mode in CONTROLLERS:
            d = results[mode]["internal_forces"][name]
            a(f"| {name} | {LABEL[mode]} | {d['max_resultant_force_N']:.2e} / "
              f"{100 * d['max_relative_resultant_force']:.2f} % | "
              f"{d['max_resultant_moment_Nm']:.2e} / "
              f"{100 * d['max_relative_resultant_moment']:.2f} % | "
              f"{d['steady_resultant_force_N']:.2e} / "
              f"{100 * d['steady_relative_resultant_force']:.3f} % | "
              f"{d['steady_resultant_moment_Nm']:.2e} / "
              f"{100 * d['steady_relative_resultant_moment']:.3f} % | "
              f"{d['steady_internal_force_per_finger_N']:.1f} | "
              f"{d['steady_impedance_force_N']:.3f} |")
    a("")
    a("## Goals\n")
    a(_goals_text(results))
    a("## Plots\n")
    a("Figure correspondence: rotz -> 4.7-4.10 (IPC), 4.22-4.25 (IPC-IF); tranx -> 4.11-4.15, "
      "4.26-4.30; staircase -> 4.16-4.21, 4.31-4.36 (virtual frame position / quaternion, "
      "object position / quaternion); gravity -> 4.38-4.41. 'internal forces' are the "
      "connection forces f_conn (IPC) or the internal normal forces f_sn (IPC-IF).\n")
    for name in scen:
        a(f"### {name}\n")
        for mode in CONTROLLERS:
            a(f"**{LABEL[mode]}**\n")
            a(" ".join(f"![{p}]({p})" for p in plots.get((mode, name), [])) + "\n")
    for name in SETUPS:
        if any(plots.get((mode, name)) for mode in CONTROLLERS):
            a(f"### {name}\n")
            for mode in CONTROLLERS:
                a(f"**{LABEL[mode]}**\n")
                a(" ".join(f"![{p}]({p})" for p in plots.get((mode, name), [])) + "\n")
    if renders:
        a("## Renderings (offscreen MuJoCo, cameras 'front' and 'top')\n")
        a("Initial grasp (Fig. 4.4), final poses after rotz (Fig. 4.5) and tranx (Fig. 4.6), "
          "gravity before compensation / final (Fig. 4.37; the sphere, and the cylinder "
          "with IPC-IF).\n")
        a(" ".join(f"![{p}]({p})" for p in renders) + "\n")
    if "hand_goals" in results:
        a(_hand_goals_text(results))
    (out / "report.md").write_text("\n".join(L))


def _pct(values: list[float]) -> str:
    return ", ".join(f"{100 * v:+.2f}" for v in values)


def _staircase_ho_lines(results: dict[str, Any]) -> list[str]:
    """Section 2b: the staircase at H_o along H_o's axes, frame and object, per axis."""
    if "staircase_ho" not in results["ipc"]:  # the thesis hand's set-ups only
        return []
    turn = {m: results[m]["staircase_ho"]["object_rotation_max_under_force_rad"]
            for m in CONTROLLERS}
    L = ["## 2b. Stiffness at H_o along H_o's axes (the thesis's set-up of 4.2.2, 4.3.2)\n",
         "The staircase of section 2, applied at each controller's H_o (its virtual frame at "
         "the initial grasp: turned -135 deg (225 deg) about z, origin 0.11-0.12 from the "
         "centre of mass) along H_o's axes, as the thesis does; section 2 applies it at the "
         "centre of mass along the palm axes, which loads the frame with a moment r x F as "
         "well. The frame's displacement and the displacement of the object's point at H_o's "
         "origin are expressed in H_o's axes (`ipc_core.report.thesis_setups`). The lever is "
         "held at its initial value; the object turns by at most "
         + ", ".join(f"{LABEL[m]} {turn[m] * 1e3:.1f}" for m in CONTROLLERS)
         + " mrad under the force steps, which moves the point of application by under "
           "1 mm.\n",
         "| axis | K IPC frame | K IPC object | IPC thesis | K IPC-IF frame | K IPC-IF object "
         "| IPC-IF thesis |", "|---|---|---|---|---|---|---|"]
    for kind, th_key, unit in (("translational", "stiffness_translational_measured", "N/m"),
                               ("rotational", "stiffness_rotational_measured", "N m/rad")):
        for a_ in range(3):
            cells = []
            for mode in CONTROLLERS:
                d = results[mode]["staircase_ho"]
                kf = np.array(d[f"stiffness_{kind}_measured"])[a_, a_]
                ko = np.array(d[f"stiffness_{kind}_measured_object"])[a_, a_]
                cmd = 700.0 if kind == "translational" else 200.0
                th = THESIS[th_key][mode][a_]
                cells += [f"{kf:.1f} ({100 * (kf / cmd - 1):+.2f} %)",
                          f"{ko:.1f} ({100 * (ko / cmd - 1):+.2f} %)",
                          f"{th:.1f} ({100 * (th / cmd - 1):+.2f} %)"]
            L.append(f"| {kind[:5]}. {'xyz'[a_]} [{unit}] | " + " | ".join(cells) + " |")
    for label, key in (("coupling [%]", "coupling"), ("fit error [%]", "fit_error")):
        for kind in ("translational", "rotational"):
            cells = []
            for mode in CONTROLLERS:
                d = results[mode]["staircase_ho"]
                cells += [f"{100 * d[f'{key}_{kind}']:.2f}",
                          f"{100 * d[f'{key}_{kind}_object']:.2f}", "-"]
            L.append(f"| {label} {kind[:5]}. | " + " | ".join(cells) + " |")
    for kind, tab in (("translational", "4.4"), ("rotational", "4.5")):
        cells = []
        for mode in CONTROLLERS:
            d = results[mode]["staircase_ho"]
            th = THESIS[f"mse_{kind}"][mode]
            cells += [", ".join(f"{v:.2f}" for v in d[f"mse_{kind}"]),
                      ", ".join(f"{v:.2f}" for v in d[f"mse_{kind}_object"]),
                      ", ".join(f"{v:.2f}" for v in th)]
        L.append(f"| MSE x, y, z (Table {tab}) {kind[:5]}. | " + " | ".join(cells) + " |")
    L.append("")
    L.append("**Why the object is softer than the frame, measured.** Compliance per axis "
             "(displacement per load) as a percentage of the commanded one (1/700 m/N, "
             "1/200 rad/(N m)): the object's beyond the frame's, and what the contact points' "
             "motion over the object's surface predicts for it, split into the motion across "
             "the normal (the fingertips rolling or slipping) and along it (the penetration "
             "changing: contact compliance); `analysis.contact_point_motion`. The last column "
             "is the object's stiffness with a stiffer contact model (solref (0.002, 1), "
             "solimp (0.99, 0.999, 0.001)).\n")
    L.append("| controller | axis | object - frame [%] | rolling [%] | penetration [%] | "
             "unexplained [%] | K object, default contact | K object, stiffer contact |")
    L.append("|---|---|---|---|---|---|---|---|")
    for mode in CONTROLLERS:
        d = results[mode]["staircase_ho"]
        ds = results[mode].get("staircase_ho_stiff_contact")
        for kind, cmd in (("translational", 700.0), ("rotational", 200.0)):
            sp = d["compliance_split"][kind]
            for a_ in range(3):
                ko = np.array(d[f"stiffness_{kind}_measured_object"])[a_, a_]
                ks = ("-" if ds is None else
                      f"{np.array(ds[f'stiffness_{kind}_measured_object'])[a_, a_]:.1f}")
                L.append(f"| {LABEL[mode]} | {kind[:5]}. {'xyz'[a_]} | "
                         f"{100 * cmd * sp['object_minus_frame'][a_]:.2f} | "
                         f"{100 * cmd * sp['rolling'][a_]:.2f} | "
                         f"{100 * cmd * sp['penetration'][a_]:.2f} | "
                         f"{100 * cmd * sp['closure'][a_]:.2f} | {ko:.1f} | {ks} |")
    L.append("")
    L.append(EQUILIBRIUM_TEXT)
    L.append("")
    L.extend(_object_feedback_lines(results))
    L.append(f"![stiffness at H_o IPC]({results['ipc']['staircase_ho']['plots']['stiffness_fit']})"
             f" ![stiffness at H_o IPC-IF]"
             f"({results['ipc_if']['staircase_ho']['plots']['stiffness_fit']})\n")
    return L


def _object_feedback_lines(results: dict[str, Any]) -> list[str]:
    """Section 2b's last table: the staircase at H_o with object-pose feedback."""
    if "staircase_ho_object_feedback" not in results["ipc_if"]:
        return []
    L = ["**With object-pose feedback (an option).** `ControllerLoopConfig.object_feedback` "
         "(node parameter `object_feedback` of `ipc_controller`, which then subscribes "
         "`/hand_sim/object_pose`; a pose tracker on a real hand): the desired pose is "
         "shifted by the low-pass filtered offset of the virtual frame from the frame the "
         "object carries (fixed to the object at the first tick), so the impedance acts on "
         "the object (`ipc_core.loop.object_feedback`). The same staircase at H_o, "
         "diagonal stiffness and deviation from the commanded one:\n",
         "| axis | IPC object | IPC object, feedback | IPC frame, feedback | IPC-IF object "
         "| IPC-IF object, feedback | IPC-IF frame, feedback |",
         "|---|---|---|---|---|---|---|"]
    for kind, cmd, unit in (("translational", 700.0, "N/m"), ("rotational", 200.0, "N m/rad")):
        for a_ in range(3):
            cells = []
            for mode in CONTROLLERS:
                d = results[mode]["staircase_ho"]
                f = results[mode]["staircase_ho_object_feedback"]
                for k in (np.array(d[f"stiffness_{kind}_measured_object"])[a_, a_],
                          np.array(f[f"stiffness_{kind}_measured_object"])[a_, a_],
                          np.array(f[f"stiffness_{kind}_measured"])[a_, a_]):
                    cells.append(f"{k:.1f} ({100 * (k / cmd - 1):+.2f} %)")
            L.append(f"| {kind[:5]}. {'xyz'[a_]} [{unit}] | " + " | ".join(cells) + " |")
    for kind in ("translational", "rotational"):
        cells = []
        for mode in CONTROLLERS:
            d = results[mode]["staircase_ho"]
            f = results[mode]["staircase_ho_object_feedback"]
            cells += [f"{100 * d[f'coupling_{kind}_object']:.2f}",
                      f"{100 * f[f'coupling_{kind}_object']:.2f}",
                      f"{100 * f[f'coupling_{kind}']:.2f}"]
        L.append(f"| coupling [%] {kind[:5]}. | " + " | ".join(cells) + " |")
    L += ["", FEEDBACK_TEXT, ""]
    return L


FEEDBACK_TEXT = """With the feedback, IPC-IF's object is as stiff as commanded, and its frame
now measures stiffer than commanded by the rolling: the frame moves less than the object by
the offset the fingertips roll, which the set-point takes up. IPC gains the rolling share
only: its object ends as stiff as its frame was without the feedback (-10.4 % in rotation),
because the rest of its error is in the wrench it applies, not in its kinematics (its frame
is built from the fingertip centres, so the commanded moment reaches the object with the
contact points' shorter levers), and a shift of the set-point by the kinematic offset does
not remove it. The feedback is an outer loop on a measurement, not part of the passive law:
the law's storage function no longer bounds the closed loop, which is why it is an option
(off by default) with its measurement filtered and its correction clamped."""


EQUILIBRIUM_TEXT = """Why the frame figure follows from equilibrium, and the object figure does not.
IPC-IF builds its virtual frame from the contact points, where its fingertip forces act, and
its squeeze lies in the null space of the grasp matrix of those points (what the soft rank
decision leaves is taken back through the frame): the squeeze has no resultant. At rest the
hand is static, so the forces the fingertips apply are the commanded ones, and the object is
static, so they balance the applied wrench. The commanded wrench at H_o is therefore the
applied wrench, and since it is K (x_des - x_o), the frame moves by K^-1 W: the frame-measured
stiffness is the commanded one whatever the contact model, and measuring it tests the
equilibrium and the projection, not the grasp. The object moves with the frame only as long
as the contact points stay where they are on its surface. They do not: under load the
fingertips roll over the object (the tips are balls on compliant finger joints), and the
table shows that this rolling accounts for the whole difference between the object and the
frame (the unexplained column is the rest of the linearisation), while the contact
compliance (the penetration changing) accounts for hundredths of a percent -- which is why a
stiffer contact model leaves the object's stiffness where it is. Making the object follow
the frame needs a controller that regulates the object's pose (object-pose feedback, or
contact kinematics that integrate the rolling), not a stiffer contact; MuJoCo's rolling and
torsional friction (condim 6) did not give a clean rolling-free contact either: with
coefficients 0.002-0.05 the frame's own stiffness moved by 5-30 % and at 0.05 contacts were
lost (stick-slip of the rolling constraint), so that variant is not run here."""


def _combined_lines(results: dict[str, Any]) -> list[str]:
    """Section 2c: the combined motion (orientation workspace, thesis 5.2)."""
    if "step_combined" not in results["ipc_if"]:
        return []
    L = ["## 2c. The combined motion: rotz(0.6) then tranx(0.40) (thesis 5.2)\n",
         SETUPS["step_combined"] + "; the desired pose then held until 5 s. The goal "
         f"(IPC-IF): the virtual frame within {COMBINED_GOALS['position_m'] * 1e3:.0f} mm and "
         f"{COMBINED_GOALS['orientation_rad'] * 1e3:.0f} mrad of the desired pose at the end, "
         "every fingertip in contact at every tick. 'steps': the same motion as two steps "
         "(a diagnosis run). Fingers are numbered as in the thesis (finger 1 the thumb).\n",
         "| | " + " | ".join(f"{LABEL[m]}{' (steps)' if st else ''}"
                            for m in CONTROLLERS for st in (False, True)) + " |",
         "|---|" + "---|" * (2 * len(CONTROLLERS))]
    rows = (("final position error [mm]", "final_position_error_m", 1e3),
            ("final orientation error [mrad]", "final_orientation_error_rad", 1e3),
            ("every fingertip in contact at every tick", "contacts_kept", None),
            ("ticks with a fingertip out of contact", "ticks_without_all_contacts", None),
            ("frame motion over the last 0.5 s [mm]", "tail_motion_m", 1e3),
            ("peak impedance force abs(f_o) [N]", "peak_impedance_force_N", 1.0),
            ("final impedance force abs(f_o) [N]", "final_impedance_force_N", 1.0),
            ("largest abduction per finger [rad]", "max_abduction_rad", None),
            ("smallest singular value of J_i (start -> lowest)",
             "min_jacobian_singular_value", None),
            ("saturated ticks", "saturated_ticks", None))
    for label, key, scale in rows:
        cells = []
        for mode in CONTROLLERS:
            for name in ("step_combined", "step_combined_steps"):
                d = results[mode].get(name)
                if d is None:
                    cells.append("-")
                elif key == "min_jacobian_singular_value":
                    cells.append(", ".join(f"{a:.2f}->{b:.2f}" for a, b in zip(
                        d["initial_jacobian_singular_value"], d[key], strict=True)))
                elif isinstance(d[key], list):
                    cells.append(", ".join(f"{v:.2f}" for v in d[key]))
                elif scale is None:
                    cells.append(str(d[key]))
                else:
                    cells.append(_f(d[key] * scale, 2))
        L.append(f"| {label} | " + " | ".join(cells) + " |")
    L.append("")
    L.extend(_reachability_lines(results["ipc_if"]["step_combined"]))
    L.extend(_variant_lines(results["ipc_if"]))
    L.append(_combined_text(results))
    L.append("")
    return L


def _reachability_lines(d: dict[str, Any]) -> list[str]:
    """Section 2c's reachability table (per path point and finger) and the end contacts."""
    reach, end = d.get("reachability"), d.get("end_contacts")
    if reach is None or end is None:
        return []
    n = len(reach["path"][0]["material"]["penetration"])
    L = ["**Is the pose reachable?** The object moved rigidly with the desired frame (its "
         "pose relative to the initial one), per finger the fingertip IK of the initial "
         "grasp (joint limits, theta_3 = theta_4; `ipc_core.model.grasp.grasp_reachability`)"
         ": 'material', the fingertip site at the moved material contact (no slip, no roll); "
         "'inside' how far the finger's links would reach into the object beyond the "
         "fingertip sphere's own 1 mm preload (MuJoCo's geom distances; 0 = the fingertip "
         "sphere is what touches); sigma the smallest singular value of the finger's "
         "positional Jacobian (0.41-0.43 at the initial grasp). Where the material contact "
         "is not a fingertip contact, 'rolled': the nearest fingertip-sphere contact "
         "anywhere on the surface (rolling allowed; normals searched on rings of 2.5 deg), "
         "the angle its normal rolls from the material one.\n",
         "| path point | " + " | ".join(f"finger {i + 1}" for i in range(n)) + " |",
         "|---|" + "---|" * n]
    for p in reach["path"]:
        cells = []
        m, sf = p["material"], p["surface"]
        for i in range(n):
            cell = f"inside {m['penetration'][i] * 1e3:.1f} mm, sigma {m['sigma_min'][i]:.2f}"
            if not m["reachable"][i]:
                cell += (f"; rolled {np.degrees(sf['rolling'][i]):.1f} deg, sigma "
                         f"{sf['sigma_min'][i]:.2f}" if sf["reachable"][i]
                         else "; no fingertip contact on the surface")
            cells.append(cell)
        L.append(f"| {p['label']} | " + " | ".join(cells) + " |")
    L.append("")
    L.append("**The contacts at the end** (MuJoCo's constraint forces at the last recorded "
             "state, at rest): 'along the distal link', the contact measured from the "
             "fingertip site along the link (< 0: behind the tip, on the link's side); "
             "'commanded at the tip site', the force the finger's torques produce at its "
             "fingertip site (J_i^T f = tau_i - bias_i), what the controller's model "
             "delivers.\n")
    L.append("| | " + " | ".join(f"finger {i + 1}" for i in range(n)) + " |")
    L.append("|---|" + "---|" * n)
    rows = (("along the distal link [mm]", [f"{v * 1e3:+.1f}"
                                            for v in end["along_distal_link_m"]]),
            ("normal force [N]", [f"{v:.1f}" for v in end["normal_force_N"]]),
            (f"tangential / normal force (mu = {end['friction_coefficient']:g})",
             [f"{v:.3f}" for v in end["friction_use"]]),
            ("force on the object [N]", [_vec(v, 1) for v in end["force_on_object_N"]]),
            ("commanded at the tip site [N]", [_vec(v, 1)
                                               for v in end["commanded_tip_force_N"]]))
    for label, cells in rows:
        L.append(f"| {label} | " + " | ".join(cells) + " |")
    L.append("")
    return L


def _variant_lines(r: dict[str, Any]) -> list[str]:
    """Section 2c's diagnosis runs: IPC-IF variants with the same final desired pose."""
    v = r.get("step_combined_variants")
    if not v:
        return []
    L = ["**Variants** (IPC-IF, diagnosis runs; the same final desired pose, the goal's "
         "figures at the end):\n",
         "| variant | position error [mm] | orientation error [mrad] | every contact kept | "
         "frame motion over the last 0.5 s [mm] | saturated ticks |",
         "|---|---|---|---|---|---|"]
    for d in v.values():
        L.append(f"| {d['label']} | {d['final_position_error_m'] * 1e3:.2f} | "
                 f"{d['final_orientation_error_rad'] * 1e3:.2f} | {d['contacts_kept']} | "
                 f"{d['tail_motion_m'] * 1e3:.2f} | {d['saturated_ticks']} |")
    L.append("")
    return L


def _combined_text(results: dict[str, Any]) -> str:
    d = results["ipc_if"]["step_combined"]
    st = results["ipc_if"].get("step_combined_steps")
    spike = ("" if st is None else
             f" (peak abs(f_o) {d['peak_impedance_force_N']:.0f} N against "
             f"{st['peak_impedance_force_N']:.0f} N for the steps, which lose contact for "
             f"{st['ticks_without_all_contacts']} ticks)")
    head = ("The goal is not met. For IPC-IF the minimum-jerk path removes the "
            f"impedance-force spike of a step{spike} and keeps every fingertip in contact, "
            "but the pose is out of this grasp's reach.\n\n")
    reach, end = d.get("reachability"), d.get("end_contacts")
    if reach is None or end is None:
        return head
    goal = reach["path"][-1]
    mat, sf = goal["material"], goal["surface"]
    res = max(max(p["material"]["residual"]) for p in reach["path"])
    margin = min(min(p["material"]["limit_margin"]) for p in reach["path"])
    bad = [i for i, ok in enumerate(mat["reachable"]) if not ok]
    names = " and ".join(f"finger {i + 1}" for i in bad)
    inside = " and ".join(f"{mat['penetration'][i] * 1e3:.1f} mm" for i in bad)
    rolled = " and ".join(f"{np.degrees(sf['rolling'][i]):.1f} deg" for i in bad)
    sig = " and ".join(f"{sf['sigma_min'][i]:.2f}" for i in bad)
    up_to = reach["material_reachable_up_to"] * 0.40
    coupled = reach["goal_with_coupling"]
    worst = bad[int(np.argmax([mat["penetration"][i] for i in bad]))] if bad else 0
    first = " and ".join(f"finger {i + 1}" for i in reach["first_unreachable_fingers"])
    branch_note = (
        "the only one within the limits: with theta_3 = theta_4 a finger has as many joints "
        "as its fingertip has coordinates, and a search from 5 x 5 x 5 starts finds no other"
        if all(mat["branches"][i] == 1 for i in bad) else
        "of " + ", ".join(f"{mat['branches'][i]}" for i in bad) + " IK solutions found, "
        "none a fingertip contact")
    reached = [c for c in coupled if c["site_reached"][worst]]
    least = min(c["penetration"][worst] for c in reached)
    alphas = ", ".join(f"{c['coupling']:g}" for c in reached)
    kin = (
        "**Kinematics.** Every fingertip site reaches its moved material contact at every "
        f"path point within the joint limits (residual <= {res:.0e}, every joint at least "
        f"{margin:.2f} rad inside its limits), but that is not a fingertip contact for the "
        f"whole path: beyond a translation of {up_to:.2f} (a scan in steps of "
        f"{reach['scan_step'] * 0.40:.2f}) {first} would have a link inside the object, and "
        f"at the goal the solution of {names} ({branch_note}) would put the side of the "
        f"distal link {inside} inside the sphere. So the combined pose is not reachable "
        "with the grasp's material contacts. It is, finger by finger, with rolling: "
        "fingertip-sphere contacts "
        f"exist for every finger, but {names} must roll {rolled} over the object, which "
        "moves the contact points the virtual frame is built from, and leaves sigma "
        f"{sig}. A null-space posture term cannot remove the link from the object: the null "
        "space of a 4-joint finger (theta_3 and theta_4 traded, the fingertip fixed) keeps "
        f"finger {worst + 1}'s link at least {least * 1e3:.1f} mm inside for every coupling "
        f"alpha tried at which its fingertip still reaches the contact ({alphas}); the "
        "finger's "
        "plane is set by its abduction, which the fingertip position fixes, and the flexions "
        "only turn the distal link within that plane.\n\n")
    fo = np.array(end["force_on_object_N"])
    fc = np.array(end["commanded_tip_force_N"])
    side = [i for i, a in enumerate(end["along_distal_link_m"]) if a < -1e-3]
    extra = " and ".join(f"{np.linalg.norm(fo[i] - fc[i]):.1f} N" for i in side)
    side_names = " and ".join(f"finger {i + 1}" for i in side)
    where = " and ".join(f"{-end['along_distal_link_m'][i] * 1e3:.0f} mm" for i in side)
    loop = (
        f"**The closed loop.** At the end {side_names} touches the object with the side of "
        f"its distal link, {where} behind the fingertip site. The controller takes every "
        "contact at the fingertip site minus the radius along the normal: it builds its "
        "frame from that point and commands the finger's force with the tip site's lever "
        "arms, and a contact nearer the joints carries more force for the same torques: "
        f"{extra} more than the torques produce at the tip site, which is the impedance "
        f"force the object never feels (abs(f_o) {d['final_impedance_force_N']:.1f} N; the "
        f"forces on the object sum to {np.linalg.norm(end['resultant_on_object_N']):.2f} "
        f"N). Friction is not what stops it: every contact uses at most "
        f"{max(end['friction_use']):.3f} of mu = {end['friction_coefficient']:g}; no joint "
        f"limit is active ({end['active_joint_limits']} limit constraints), no torque "
        f"saturates ({d['saturated_ticks']} ticks), the frame is "
        f"{d['final_position_error_m'] * 1e3:.1f} mm off and still moves "
        f"{d['tail_motion_m'] * 1e3:.1f} mm over the last 0.5 s.\n\n")
    v = results["ipc_if"].get("step_combined_variants")
    variants = ""
    if v:
        # the variants that measure the virtual frame (object feedback measures the object)
        v = {k: x for k, x in v.items() if "loop" not in combined_variants()[k][1]}
        met = [k for k, x in v.items()
               if x["contacts_kept"]
               and x["final_position_error_m"] <= COMBINED_GOALS["position_m"]
               and x["final_orientation_error_rad"] <= COMBINED_GOALS["orientation_rad"]]
        best = min(v.values(), key=lambda x: x["final_position_error_m"])
        variants = (
            f"None of the {len(v)} variants within the controller's options meets the goal"
            if not met else f"{len(met)} of the {len(v)} variants meet the goal") + (
            f" (the closest, {best['label']}: {best['final_position_error_m'] * 1e3:.1f} mm, "
            f"{best['final_orientation_error_rad'] * 1e3:.1f} mrad). ")
    return (head + kin + loop + variants
            + "Reaching the pose needs another grasp for fingers 2 and 3 (a regrasp, or "
            "initial contacts placed for this pose), or contact kinematics that know where on "
            "the finger the contact is: regulating the object's own pose (object-pose "
            "feedback, a variant above) does not remove the link contact.")



def _cylinder_lines(results: dict[str, Any]) -> list[str]:
    """Section 3b: gravity on the cylinder of Figure 4.37, beside the sphere."""
    if "gravity_cylinder" not in results["ipc"]:
        return []
    cyl = results["ipc"]["gravity_cylinder"]["object"]
    L = ["### 3b. Gravity on the cylinder of Figure 4.37\n",
         f"Section 4.5 of the thesis runs this experiment on a cylinder (Figure 4.37) and gives "
         f"no dimensions; the cylinder here keeps the sphere's radius and mass (radius "
         f"{cyl['size'][0]}, half-height {cyl['size'][1]}, mass {cyl['mass']}, axis vertical), "
         f"so the shape is the only change. Same schedule (gravity at 0.3 s, compensation at "
         f"1.3 s) and metrics as above; the thesis reports the recovery qualitatively "
         f"(Figures 4.37-4.41).\n",
         "| | IPC sphere | IPC cylinder | IPC-IF sphere | IPC-IF cylinder | goal |",
         "|---|---|---|---|---|---|"]
    for label, key, scale, goal in (
            ("object sag before compensation [mm]", "error_before_compensation_m", 1e3, ""),
            ("object tilt before compensation [mrad]", "tilt_before_compensation_rad", 1e3, ""),
            ("object sag after compensation [mm]", "error_after_compensation_m", 1e3, "<= 0.5"),
            ("object tilt after compensation [mrad]", "tilt_after_compensation_rad", 1e3,
             "<= 1"),
            ("virtual frame sag after [mm]", "frame_error_after_compensation_m", 1e3, ""),
            ("virtual frame tilt after [mrad]", "frame_tilt_after_compensation_rad", 1e3, ""),
            ("object creep relative to the frame [mm/s]", "object_creep_rate_mps", 1e3, "")):
        cells = []
        for mode in CONTROLLERS:
            cells += [_f(results[mode]["gravity"][key] * scale, 3),
                      _f(results[mode]["gravity_cylinder"][key] * scale, 3)]
        L.append(f"| {label} | " + " | ".join(cells) + f" | {goal} |")
    L.append("")
    return L


def _goals_text(results: dict[str, Any]) -> str:
    iff, ipc = results["ipc_if"], results["ipc"]
    lines = ["The goals are stated for IPC-IF (the thesis's improved controller); IPC is shown "
             "for comparison.\n", "| goal | IPC-IF | met | IPC (comparison) |",
             "|---|---|---|---|"]

    def vals(r: dict[str, Any]) -> dict[str, float]:
        return {
            "de_t": max(abs(v) for v in r["diagonal_error_translational"]),
            "de_r": max(abs(v) for v in r["diagonal_error_rotational"]),
            "c": max(r["coupling_translational"], r["coupling_rotational"]),
            "fe": max(r["step_rotz"]["impedance_force_error"],
                      r["step_tranx"]["impedance_force_error"]),
            "sag": r["gravity"]["error_after_compensation_m"],
            "tilt": r["gravity"]["tilt_after_compensation_rad"]}

    v, w = vals(iff), vals(ipc)
    items = [
        ("diagonal stiffness within 1 % of commanded (translational, virtual frame)", "de_t",
         100, "%", 0.01),
        ("diagonal stiffness within 1 % of commanded (rotational, virtual frame)", "de_r",
         100, "%", 0.01),
        ("off-diagonal coupling < 1 % (virtual frame)", "c", 100, "%", 0.01),
        ("steady-state impedance force error < 0.5 N (rotz, tranx)", "fe", 1, "N", 0.5),
        ("gravity: object sag after compensation <= 0.5 mm", "sag", 1e3, "mm", 0.5e-3),
        ("gravity: object tilt after compensation <= 1 mrad", "tilt", 1e3, "mrad", 1e-3),
    ]
    for label, key, scale, unit, lim in items:
        ok = v[key] <= lim
        lines.append(f"| {label} | {v[key] * scale:.3f} {unit} | {'yes' if ok else '**no**'} | "
                     f"{w[key] * scale:.3f} {unit} |")
    lines += _object_goal_rows(results)
    return "\n".join(lines) + "\n\n" + EXPLANATION + "\n"


def object_goal_values(r: dict[str, Any]) -> dict[str, float]:
    """The staircase-at-H_o figures the goals table states (one controller's results)."""
    d = r["staircase_ho"]
    return {
        "ho_de_t": max(abs(v) for v in d["diagonal_error_translational"]),
        "ho_de_r": max(abs(v) for v in d["diagonal_error_rotational"]),
        "ho_c": max(d["coupling_translational"], d["coupling_rotational"]),
        "obj_de_t": max(abs(v) for v in d["diagonal_error_translational_object"]),
        "obj_de_r": max(abs(v) for v in d["diagonal_error_rotational_object"]),
        "obj_c": max(d["coupling_translational_object"], d["coupling_rotational_object"]),
        **({} if "staircase_ho_object_feedback" not in r else {
            "fb_de_t": max(abs(v) for v in r["staircase_ho_object_feedback"][
                "diagonal_error_translational_object"]),
            "fb_de_r": max(abs(v) for v in r["staircase_ho_object_feedback"][
                "diagonal_error_rotational_object"]),
            "fb_c": max(r["staircase_ho_object_feedback"]["coupling_translational_object"],
                        r["staircase_ho_object_feedback"]["coupling_rotational_object"])}),
        "cyl_sag": r["gravity_cylinder"]["error_after_compensation_m"],
        "cyl_tilt": r["gravity_cylinder"]["tilt_after_compensation_rad"],
        "comb_pos": r["step_combined"]["final_position_error_m"],
        "comb_rot": r["step_combined"]["final_orientation_error_rad"],
        "comb_lost": float(r["step_combined"]["ticks_without_all_contacts"])}


def _object_goal_rows(results: dict[str, Any]) -> list[str]:
    if "staircase_ho" not in results["ipc_if"]:
        return []
    v, w = object_goal_values(results["ipc_if"]), object_goal_values(results["ipc"])
    og = OBJECT_GOALS
    items = [
        ("staircase at H_o: diagonal stiffness within 1 % (translational, virtual frame)",
         "ho_de_t", 100, "%", GOALS["stiffness_diag_rel"]),
        ("staircase at H_o: diagonal stiffness within 1 % (rotational, virtual frame)",
         "ho_de_r", 100, "%", GOALS["stiffness_diag_rel"]),
        ("staircase at H_o: coupling < 1 % (virtual frame)", "ho_c", 100, "%",
         GOALS["coupling"]),
        (f"object level, staircase at H_o: diagonal stiffness within "
         f"{100 * og['stiffness_translational_rel']:.1f} % (translational; the thesis's worst)",
         "obj_de_t", 100, "%", og["stiffness_translational_rel"]),
        (f"object level, staircase at H_o: diagonal stiffness within "
         f"{100 * og['stiffness_rotational_rel']:.1f} % (rotational; the thesis's worst)",
         "obj_de_r", 100, "%", og["stiffness_rotational_rel"]),
        (f"object level, staircase at H_o: coupling < {100 * og['coupling']:.0f} %", "obj_c",
         100, "%", og["coupling"]),
        *([] if "fb_de_t" not in v else [
            (f"object level with object-pose feedback (option): diagonal stiffness within "
             f"{100 * og['stiffness_translational_rel']:.1f} % (translational)", "fb_de_t", 100,
             "%", og["stiffness_translational_rel"]),
            (f"object level with object-pose feedback (option): diagonal stiffness within "
             f"{100 * og['stiffness_rotational_rel']:.1f} % (rotational)", "fb_de_r", 100, "%",
             og["stiffness_rotational_rel"]),
            (f"object level with object-pose feedback (option): coupling < "
             f"{100 * og['coupling']:.0f} %", "fb_c", 100, "%", og["coupling"])]),
        ("gravity on the cylinder: object sag after compensation <= 0.5 mm", "cyl_sag", 1e3,
         "mm", GOALS["sag_m"]),
        ("gravity on the cylinder: object tilt after compensation <= 1 mrad", "cyl_tilt", 1e3,
         "mrad", GOALS["tilt_rad"]),
        ("combined motion (min-jerk): final position error <= 1 mm", "comb_pos", 1e3, "mm",
         COMBINED_GOALS["position_m"]),
        ("combined motion (min-jerk): final orientation error <= 1 mrad", "comb_rot", 1e3,
         "mrad", COMBINED_GOALS["orientation_rad"]),
        ("combined motion (min-jerk): ticks with a fingertip out of contact = 0", "comb_lost",
         1, "", 0),
    ]
    return [f"| {label} | {v[key] * scale:.3f} {unit} | {'yes' if v[key] <= lim else '**no**'} "
            f"| {w[key] * scale:.3f} {unit} |" for label, key, scale, unit, lim in items]


EXPLANATION = """The object-level rows of the thesis's controller are not met: the object is
softer than the frame by the fingertips' rolling (section 2b measures it); with object-pose
feedback (an option, section 2b) IPC-IF meets them. The frame-level rows are met as equilibrium
makes them (section 2b says why); the object-level ones are the figures a user of the hand
would measure. The combined motion is not met either: with the grasp's material contacts the
pose would put the side of a distal link inside the object (section 2c).

Notes on the goals. The stiffness is measured at the virtual frame (the frame
the controller regulates; with contact-point kinematics, IPC-IF builds it from the contact
points on the fingertip surfaces) and, for information, at the object. In MuJoCo the contacts
are soft and the fingertips roll on the sphere, so the object moves relative to the
fingertips under load: the object-based stiffness is the controller's stiffness in series
with the contact compliance and rolling, and is lower (and more coupled) than the frame-based
one. IPC's frame-based rotational stiffness is about 10 % low because its virtual frame is
built from the fingertip centres, not from the contact points: the fingertips roll on the
sphere, so a rotation of the object and of the frame of the tip centres differ, and the
commanded moment reaches the object with the contact points' lever arms (0.27 instead of
0.29). IPC-IF, with contact-point kinematics, measures the commanded 200 N m/rad (it measured
179 with tip-centre kinematics too).
IPC-IF's steady-state impedance force after the steps is now close to zero: the internal
normal forces are projected on the null space of the grasp matrix built from the points and
normals the controller uses, and what the soft rank decision leaves as a resultant is taken
back through the virtual frame (see 'Internal forces'). The gravity goals are discussed in
section 3."""

GRAVITY_TEXT = """The residual sag and its cause. After compensation the virtual frame of IPC-IF is
back within a few micrometres of its pre-gravity pose, and its tilt within a few
micro-radians, because the compensation moment uses the lever arm from the contact-point frame
(with the lever arm from the tip sites, 0.085 instead of 0.079 per axis, a 0.06 N m moment
error remained and the frame stayed 0.32 mrad tilted). Whether the object follows the frame is
a property of the contact model: the fingertips carry the weight in friction, and MuJoCo's
friction constraint is soft (regularised), so a contact that carries a steady tangential load
slips at a speed proportional to that load -- the object creeps down between the fingertips
(the 'creep' column of the diagnosis rows, about 0.5 mm/s without the no-slip pass) and the sag
grows with the length of the run. The thesis's ODE solves friction as a hard LCP constraint;
the reproduction's contact model therefore runs MuJoCo's no-slip post-processor
(noslip_iterations = 10, `ipc_core.model.mjcf.ContactParams`), which makes static friction hard in
the same way, and the object then stays with the frame. IPC additionally keeps its virtual
frame about 0.5 mm low after compensation: its connection springs leave a steady resultant (the
steady-state impedance force of about 0.35 N on z / 700 N/m), which is the thesis's IPC
steady-state error."""

INTERNAL_TEXT = """Resultant on the object of the internal forces alone. IPC-IF: the projected
normal forces -n_i f_i (recorded magnitudes) at the contact points, with the normals and points the
controller used at that tick, moments about the virtual-frame origin (the reference of the
controller's grasp matrix); relative values are abs(sum f_i) / sum abs(f_i) and
abs(sum r_i x f_i) / sum abs(r_i) abs(f_i). IPC: the connection-spring forces at the
fingertips (they sum to zero by construction; their effect is that they are not normal to the
surface, so they load the contacts in friction). The projection uses a soft rank decision, so
the normal forces alone keep a small resultant, largest during the transients; the controller
subtracts that resultant from the wrench it sends through the virtual frame, so the applied
squeeze has none: the observable consequence is the steady-state impedance force f_o (last
column), which would otherwise balance it. 'peak': over the whole run (every 10th step);
'steady': mean over the last 0.3 s.
"""


# -- goals of another hand than the thesis's (--hand) ------------------------------------------
def _hand_text() -> str:
    from ipc_core.model.scales import hand_scales

    hand, cfg = _hand(), _controller_config("ipc_if")
    obj, sc = _object(), hand_scales(hand)
    return (f"Hand `{HAND}` (scales L = {sc.length:.5g}, M = {sc.mass:.5g}, G = {sc.gravity:.4g} "
            f"of the thesis hand's, T = {sc.time:.4g}), {obj.shape} of size {obj.size} "
            f"and mass {obj.mass:g}; the gains of section 4.2 carried over by docs/units.md: "
            f"K_t = {cfg.k_trans[0, 0]:.4g}, K_r = {cfg.k_rot[0, 0]:.4g}, l_des = "
            f"{cfg.l_rest[0]:.4g}, K_conn = {cfg.k_conn[0]:.4g} (IPC), K_N = "
            f"{cfg.null_stiffness:.4g}, D_N = {cfg.null_damping:.4g}, internal force "
            f"{cfg.f_internal[0]:.4g} N, tip force limit {cfg.tip_force_limit:g} N, torque "
            f"limit {cfg.torque_limit:.4g}; joint couplings "
            f"{[(c.joint, c.follows, c.ratio, c.mechanical) for c in hand.couplings]} "
            f"(joint = ratio follows, mechanical); physics step and "
            f"control period {hand.timestep * 1e6:g} us. Wrenches, translations scaled by the "
            f"hand's scales; times as the thesis's.\n")


def _saturated(rec: dict[str, np.ndarray], hand: Any) -> np.ndarray:
    """Per tick, some joint at its torque limit: the controller's own flag (in-process), or
    the command against the hand's limits (the node graph's bag has the command only)."""
    if "saturated" in rec:
        return np.asarray(rec["saturated"]) > 0
    from ipc_core.report.summary import saturated_ticks

    return saturated_ticks(rec["tau"], hand.effort_limits or hand.torque_limit)


def hand_goals(recs: dict[tuple[str, str], dict[str, np.ndarray]],
               results: dict[str, Any], hand: Any, tail: float = 0.3) -> dict[str, Any]:
    """The goals of a hand other than the thesis's, per controller: the object held for
    the hold run (every fingertip in contact at every tick), the rotz and tranx steps
    settled (a finite 2 % settling time), the frame stiffness within 1 % of commanded,
    gravity compensation at least tenfold, no torque saturation over the last ``tail`` s
    of every run."""
    out: dict[str, Any] = {}
    for mode in CONTROLLERS:
        r = results[mode]
        hold = recs[(mode, "hold_10s")]
        drift = np.linalg.norm(hold["object_pos"] - hold["object_pos"][0], axis=1)
        steady_sat = {}
        sat_any = {}
        for (m, name), rec in recs.items():
            if m != mode or name.startswith("diag_"):
                continue
            end = rec["t"] >= rec["t"][-1] - tail
            sat = _saturated(rec, hand)
            steady_sat[name] = float(np.mean(sat[end]))
            sat_any[name] = float(np.mean(sat))
        de_t = max(abs(v) for v in r["diagonal_error_translational"])
        de_r = max(abs(v) for v in r["diagonal_error_rotational"])
        g = r["gravity"]
        out[mode] = {
            # the steps played: the last state's stamp plus its step
            "hold_duration_s": float(hold["t"][-1] - 2 * hold["t"][0] + hold["t"][1]),
            "hold_contacts_kept": bool((hold["contact_count"] > 0).all()),
            "hold_object_displacement_max_m": float(drift.max()),
            "rotz_settling_time_s": r["step_rotz"]["settling_time_s"],
            "tranx_settling_time_s": r["step_tranx"]["settling_time_s"],
            "tranx_step_m": float(recs[(mode, "tranx")]["desired_pos"][-1, 0]
                                  - recs[(mode, "tranx")]["desired_pos"][0, 0]),
            "tranx_final_displacement_m": r["step_tranx"]["final_displacement"],
            "stiffness_diag_error_translational_max": de_t,
            "stiffness_diag_error_rotational_max": de_r,
            "gravity_reduction_factor": g["reduction_factor"],
            "saturated_fraction_steady": steady_sat,
            "saturated_fraction_run": sat_any,
            "met": {
                "held_10s": bool((hold["contact_count"] > 0).all()
                                 and hold["t"][-1] - 2 * hold["t"][0] + hold["t"][1]
                                 >= 10.0 - 1e-9),
                "rotz_settles": bool(np.isfinite(r["step_rotz"]["settling_time_s"])),
                "tranx_settles": bool(np.isfinite(r["step_tranx"]["settling_time_s"])),
                "stiffness_within_1pct": bool(de_t <= 0.01 and de_r <= 0.01),
                "gravity_tenfold": bool(g["reduction_factor"] >= 10.0),
                "no_steady_saturation": bool(max(steady_sat.values()) == 0.0),
            },
        }
    return out


def _hand_goals_text(results: dict[str, Any]) -> str:
    hg = results["hand_goals"]
    lines = [f"## Goals for `{results['hand']}`\n",
             "| goal | IPC | IPC-IF |", "|---|---|---|"]
    rows = (("held 10 s (every fingertip in contact every tick); max object displacement",
             lambda d: f"{d['met']['held_10s']}; "
                       f"{d['hold_object_displacement_max_m'] * 1e3:.3f} mm"),
            ("rotz 0.6 rad settles (2 % settling time)",
             lambda d: f"{d['met']['rotz_settles']}; {d['rotz_settling_time_s']:.3f} s"),
            ("tranx settles (step; final frame displacement; 2 % settling time)",
             lambda d: f"{d['met']['tranx_settles']}; {d['tranx_step_m'] * 1e3:.2f} mm; "
                       f"{d['tranx_final_displacement_m'] * 1e3:.2f} mm; "
                       f"{d['tranx_settling_time_s']:.3f} s"),
            ("frame stiffness within 1 % (max diagonal error transl. / rot.)",
             lambda d: f"{d['met']['stiffness_within_1pct']}; "
                       f"{100 * d['stiffness_diag_error_translational_max']:.3f} % / "
                       f"{100 * d['stiffness_diag_error_rotational_max']:.3f} %"),
            ("gravity compensation at least tenfold (sag reduction)",
             lambda d: f"{d['met']['gravity_tenfold']}; {d['gravity_reduction_factor']:.1f}"),
            ("no torque saturation in the last 0.3 s of any run (max fraction)",
             lambda d: f"{d['met']['no_steady_saturation']}; "
                       f"{max(d['saturated_fraction_steady'].values()):.3f}"))
    for label, cell in rows:
        lines.append(f"| {label} | {cell(hg['ipc'])} | {cell(hg['ipc_if'])} |")
    return "\n".join(lines) + "\n"


# -- main -----------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help="output folder: report.md, results.json, plots, renderings "
                             "(ros backend: the bags under DIR/bags)")
    parser.add_argument("--backend", choices=sorted(BACKENDS), default="inprocess",
                        help="; ".join(f"{k}: {v}" for k, v in sorted(BACKENDS.items()))
                             + " (default inprocess)")
    parser.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1), metavar="N",
                        help="in-process runs in parallel (worker processes; default "
                             "min(2, CPUs)); the ros backend runs its graphs one at a time")
    parser.add_argument("--no-render", action="store_true",
                        help="skip the offscreen MuJoCo renderings (no GL needed)")
    parser.add_argument("--workspace", action="store_true",
                        help="also map the workspace: offsets along each axis (in-process, "
                             "72 runs of 2.5 s)")
    parser.add_argument("--no-diagnosis", action="store_true",
                        help="skip the diagnosis runs (in-process): the gravity diagnosis "
                             "and the staircase at H_o with other contact models, the "
                             "combined motion as steps and its variants")
    parser.add_argument("--hand", default="thesis", type=hand_arg, metavar="NAME",
                        help=hand_help() + "; gains, object and scenarios at its scales "
                             "(docs/units.md), and for another hand than the thesis's a 10 s "
                             "hold and a goals table")
    parser.add_argument("--object", default=None, type=object_arg, metavar="SPEC",
                        help=OBJECT_SPEC_HELP + " (default: the hand's)")
    parser.add_argument("--tranx", type=float, default=None, metavar="SIZE",
                        help="the tranx step [the hand's lengths]; default 0.40 at the hand's "
                             "scale")
    args = parser.parse_args(argv)
    global HAND, OBJECT, TRANX
    HAND, TRANX = args.hand, args.tranx
    OBJECT = None if args.object is None else object_spec_text(args.object)
    obj = OBJECT
    log = PhaseLog("reproduce")
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    scen = experiments()
    start = time.perf_counter()
    recs: dict[tuple[str, str], dict[str, np.ndarray]] = {}
    plots: dict[tuple[str, str], list[str]] = {}
    overrides = {m: config_overrides_for(m) for m in CONTROLLERS}
    # longest runs first, so the workers finish together
    jobs = sorted(((m, n, s) for m in CONTROLLERS for n, s in scen.items()),
                  key=lambda j: -j[2].duration)
    diag = [] if args.no_diagnosis else [
        (m, f"diag_{d}", scen["gravity"]) for d in DIAGNOSIS for m in CONTROLLERS]
    # the thesis's own set-ups (cylinder, H_o staircase, combined motion): its hand only
    setups = setup_scenarios(scen) if args.hand == "thesis" and args.object is None else {}
    if args.no_diagnosis:  # the stiffer contact model is a diagnosis of the object's stiffness
        setups = {k: v for k, v in setups.items() if k[1] not in DIAGNOSTIC_SETUPS}
    extra = sorted(((m, n, s) for (m, n), s in setups.items()), key=lambda j: -j[2].duration)
    duration = {(m, n): s.duration for m, n, s in jobs + diag + extra}
    total = sum(duration.values())
    bar = tqdm(total=round(total, 2), unit="sim s", desc=f"reproduce ({args.backend})")

    def collect(mode: str, name: str, rec: dict[str, np.ndarray], paths: list[str]) -> None:
        recs[(mode, name)] = rec
        plots[(mode, name)] = paths
        bar.update(duration[(mode, name)])
        # a line per finished experiment (stderr, above the bar)
        tqdm.write(f"[reproduce {log.elapsed:7.1f} s] {name} {LABEL[mode]} done",
                   file=sys.stderr)

    if args.backend == "ros":
        # imported here: the in-process backend needs no ROS package
        from ipc_bringup.experiments import run_scenario_ros as run_ros

        # the nodes' default object is the thesis's sphere: give them the hand's
        ros_obj = obj or object_spec_text(_object())
        for mode, name, s in jobs:
            rec = run_ros(s, mode, out / "bags" / f"{name}_{mode}",
                          config_overrides=overrides[mode], hand=args.hand, obj=ros_obj)
            arrays = {k: np.asarray(v) for k, v in rec.items()}
            collect(mode, name, arrays, _plots(arrays, out, name, mode))
        jobs = []  # the gravity diagnosis (contact-model variants) runs in-process
    payload = [(m, n, s, str(out), overrides[m], args.hand, obj)
               for m, n, s in extra + jobs + diag]
    if args.jobs > 1 and len(payload) > 1:
        ctx = mp.get_context("fork" if sys.platform.startswith("linux") else "spawn")
        with ctx.Pool(args.jobs) as pool:
            for res in pool.imap_unordered(_job, payload):
                collect(*res)
    else:
        for p in payload:
            collect(*_job(p))
    bar.close()
    with log.phase("analysis and stiffness plots"):
        results = analyse(recs, scen, out)
        for mode, keys in (analyse_setups(recs, setups, out) if setups else {}).items():
            results[mode].update(keys)
        results["object_goals"] = OBJECT_GOALS
        results["combined_goals"] = COMBINED_GOALS
    if args.workspace:
        with log.phase("workspace map"):
            ws = run_workspace(args.jobs)
            ws["plot"] = workspace_plot(ws, out)
            results["workspace"] = ws
    renders: list[str] = []
    if not args.no_render:
        try:  # before the renderings: the video workers fork from a process without GL
            results["videos"] = render_videos(recs, out, args.jobs, args.hand, obj)
        except Exception as exc:  # noqa: BLE001 - a missing GL must not lose the numbers
            print(f"video rendering failed ({exc})", file=sys.stderr)
        try:
            with log.phase("renderings"):
                renders = render_all(recs, out, args.hand, obj) + (
                    render_cylinder(recs, out) if setups else [])
        except Exception as exc:  # noqa: BLE001 - a missing GL must not lose the numbers
            print(f"rendering failed ({exc}); report without renderings", file=sys.stderr)
    wall = time.perf_counter() - start
    results["backend"] = args.backend
    if HAND != "thesis":
        results["hand"] = HAND
        from ipc_core.model.hand_description import hand_by_name

        results["hand_goals"] = hand_goals(recs, results, hand_by_name(args.hand))
    results["wall_time_s"] = wall
    (out / "results.json").write_text(json.dumps(results, indent=2))
    write_report(results, out, args.backend, wall, scen, plots, renders)
    print(f"wrote {out / 'report.md'} and {out / 'results.json'} in {wall:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
