#!/usr/bin/env python3
"""Reproduce the thesis's Chapter 4 experiments (sections 4.2-4.5) for IPC and IPC-IF.

    reproduce_thesis.py --out DIR [--backend inprocess|ros] [--jobs N]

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

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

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
from ipc_core.loop.scenario import Scenario, builtin_scenarios  # noqa: E402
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


def experiments() -> dict[str, Scenario]:
    table = builtin_scenarios()
    grav = table["gravity"]
    if grav.duration < GRAVITY_DURATION:
        grav = replace(grav, duration=GRAVITY_DURATION)
    return {"rotz": table["rotz"], "tranx": table["tranx"], "staircase": table["staircase"],
            "gravity": grav}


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
                           hand: str = "thesis", obj: str | None = None
                           ) -> dict[str, np.ndarray]:
    """One run with the in-process runner. Also records the normals and contact points the
    controller used (for the IPC-IF internal-force resultant), keys 'normals', 'points'.

    ``contact`` (an ``ipc_core.model.mjcf.ContactParams``) and ``model_options`` (MjModel.opt
    fields, e.g. ``noslip_iterations``) change the simulated contact model; they are for the
    gravity diagnosis only (the ROS backend's hand_sim does not take them). ``hand`` and
    ``obj`` (``sphere:D:M | ...``) are ``--hand`` and ``--object``."""
    from ipc_core.loop.runner import InProcessRunner
    from ipc_core.model.hand_description import hand_by_name
    from ipc_core.sim.simulation import HandSimulation

    runner = InProcessRunner(hand_by_name(hand), obj,
                             config_overrides=config_overrides or {"mode": mode})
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


# -- plots ----------------------------------------------------------------------------------
def _units() -> Any:
    """The plot units of the reproduction's hand (the thesis hand: the in-process runner's
    default and run_scenario_ros's)."""
    from ipc_core.model.hand_description import thesis_hand
    from ipc_core.report.plots import PlotUnits

    return PlotUnits.of(thesis_hand())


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
                    out: Path, mode: str) -> str:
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
        ax.set_title(f"{LABEL[mode]} {kind} stiffness (virtual frame)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    path = out / f"stiffness_fit_{mode}.png"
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
    from ipc_core.model.hand_description import thesis_hand

    hand = thesis_hand()
    n = hand.n_fingers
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
            tips = np.asarray(hand_tips_and_jacobian(hand.fingers, rec["q"][k])[0]).reshape(n, 3)
            center = rec["object_pos"][k]
            w = analysis.connection_resultant(tips, np.full(n, 800.0), np.full(n, 0.15), center)
            from ipc_core.control.potentials import connection
            forces = -connection(tips, np.full(n, 800.0), np.full(n, 0.15))[1]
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
        from ipc_core.loop.runner import InProcessRunner
        com = InProcessRunner(config_overrides={"mode": mode}).config.object_com_virtual
    return tuple(float(c) for c in com)


def analyse(recs: dict[tuple[str, str], dict[str, np.ndarray]], scen: dict[str, Scenario],
            out: Path) -> dict[str, Any]:
    results: dict[str, Any] = {}
    for mode in CONTROLLERS:
        r: dict[str, Any] = {"stiffness_translational_commanded": [700.0, 700.0, 700.0],
                             "stiffness_rotational_commanded": [200.0, 200.0, 200.0]}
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
        r["step_rotz"] = analysis.step_response(recs[(mode, "rotz")], "rot", 0.6,
                                                scen["rotz"].pose_steps[0].time, 2)
        r["step_tranx"] = analysis.step_response(recs[(mode, "tranx")], "trans", 0.40,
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


# -- renderings -----------------------------------------------------------------------------
def _simulation(hand: str, obj: str | None) -> Any:
    """The model the runs simulated (``--hand``, ``--object``; the runner's default object
    without one)."""
    from ipc_core.model.hand_description import hand_by_name
    from ipc_core.model.objects import ObjectSpec
    from ipc_core.sim.simulation import HandSimulation

    return HandSimulation(hand_by_name(hand), parse_object_spec(obj) if obj else ObjectSpec())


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
               for (mode, name), rec in sorted(recs.items()) if not name.startswith("diag_")]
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
    a("Thesis hand (4 fingers), sphere of section 4.2.1 (diameter 0.54, mass 0.8), gains of "
      "section 4.2: K_t = 700 N/m, K_r = 200 N m/rad (isotropic), xi = 0.9, l_des = 0.15, "
      "K_conn = 800 (IPC), K_N = 50, D_N = 0.13 sqrt(K_N); IPC-IF desired internal force "
      "150 N per finger, soft rank tolerance 0.01 (controller defaults). Physics step "
      "656.25 us.\n")
    for name, s in scen.items():
        a(f"- `{name}`: {s.duration:.2f} s simulated; "
          + {"rotz": "desired orientation steps by 0.6 rad about z at 0.1 s.",
             "tranx": "desired position steps by 0.40 along x at 0.1 s.",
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
    if renders:
        a("## Renderings (offscreen MuJoCo, cameras 'front' and 'top')\n")
        a("Initial grasp (Fig. 4.4), final poses after rotz (Fig. 4.5) and tranx (Fig. 4.6), "
          "gravity before compensation / final (Fig. 4.37).\n")
        a(" ".join(f"![{p}]({p})" for p in renders) + "\n")
    (out / "report.md").write_text("\n".join(L))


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
    return "\n".join(lines) + "\n\n" + EXPLANATION + "\n"


EXPLANATION = """Notes on the goals. The stiffness is measured at the virtual frame (the frame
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
    parser.add_argument("--no-diagnosis", action="store_true",
                        help="skip the gravity runs with other contact models (in-process)")
    parser.add_argument("--hand", default="thesis", type=hand_arg, metavar="NAME",
                        help=hand_help() + "; the runs and the renderings (the analysis "
                             "and the plot labels assume the thesis hand)")
    parser.add_argument("--object", default=None, type=object_arg, metavar="SPEC",
                        help=OBJECT_SPEC_HELP)
    args = parser.parse_args(argv)
    obj = None if args.object is None else object_spec_text(args.object)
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
    total = sum(s.duration for _, _, s in jobs + diag)
    bar = tqdm(total=round(total, 2), unit="sim s", desc=f"reproduce ({args.backend})")

    def collect(mode: str, name: str, rec: dict[str, np.ndarray], paths: list[str]) -> None:
        recs[(mode, name)] = rec
        plots[(mode, name)] = paths
        bar.update(scen[name].duration if name in scen else scen["gravity"].duration)
        # a line per finished experiment (stderr, above the bar)
        tqdm.write(f"[reproduce {log.elapsed:7.1f} s] {name} {LABEL[mode]} done",
                   file=sys.stderr)

    if args.backend == "ros":
        # imported here: the in-process backend needs no ROS package
        from ipc_bringup.experiments import run_scenario_ros as run_ros

        for mode, name, s in jobs:
            rec = run_ros(s, mode, out / "bags" / f"{name}_{mode}",
                          config_overrides=overrides[mode], hand=args.hand, obj=obj)
            arrays = {k: np.asarray(v) for k, v in rec.items()}
            collect(mode, name, arrays, _plots(arrays, out, name, mode))
        jobs = []  # the gravity diagnosis (contact-model variants) runs in-process
    payload = [(m, n, s, str(out), overrides[m], args.hand, obj) for m, n, s in jobs + diag]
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
    renders: list[str] = []
    if not args.no_render:
        try:  # before the renderings: the video workers fork from a process without GL
            results["videos"] = render_videos(recs, out, args.jobs, args.hand, obj)
        except Exception as exc:  # noqa: BLE001 - a missing GL must not lose the numbers
            print(f"video rendering failed ({exc})", file=sys.stderr)
        try:
            with log.phase("renderings"):
                renders = render_all(recs, out, args.hand, obj)
        except Exception as exc:  # noqa: BLE001 - a missing GL must not lose the numbers
            print(f"rendering failed ({exc}); report without renderings", file=sys.stderr)
    wall = time.perf_counter() - start
    results["backend"] = args.backend
    results["wall_time_s"] = wall
    (out / "results.json").write_text(json.dumps(results, indent=2))
    write_report(results, out, args.backend, wall, scen, plots, renders)
    print(f"wrote {out / 'report.md'} and {out / 'results.json'} in {wall:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
