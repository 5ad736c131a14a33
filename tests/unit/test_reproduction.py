"""The thesis reproduction (scripts/reproduce_thesis.py, in-process backend): its conclusions.

Runs the full reproduction once per module (the script as a user runs it, without the
contact-model diagnosis runs), asserts the goals its report states, and that the run
reproduces the committed docs/reproduction/results.json.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "reproduce_thesis.py"
COMMITTED = ROOT / "docs" / "reproduction" / "results.json"
#: keys of results.json a --no-diagnosis run does not make (the contact-model diagnosis;
#: the workspace map, opt-in with --workspace), or that are the machine's (wall time, the
#: encoder's video sizes)
#: noise-floor figures: the frame's residual motion in a window where it should rest (about
#: 3e-6 rad on the cylinder) and the sag ratios built from them. They amplify rounding
#: about 1e11-fold: the compiled tick against the numpy specification (torques 4e-15
#: apart) moves the cylinder's residual rotation by 2e-4 relative, and an AMD EPYC
#: (AVX-512) against the machine that committed the report by 3.1e-3 (MuJoCo's and
#: numpy's code paths are the CPU's). Every other figure agrees to 1e-9 on both.
NOISE_FLOOR_RTOL = 1e-2


def _noise_floor(key: str) -> bool:
    return "residual_" in key or key.endswith("reduction_factor")


NOT_REPRODUCED = ("gravity_diagnosis", "staircase_ho_stiff_contact", "step_combined_steps",
                  "step_combined_variants", "workspace", "wall_time_s", "videos")
PER_CONTROLLER = (
    "stiffness_translational_commanded", "stiffness_rotational_commanded",
    "stiffness_translational_measured", "stiffness_rotational_measured",
    "stiffness_translational_measured_object", "stiffness_rotational_measured_object",
    "fit_error_translational", "fit_error_rotational", "step_rotz", "step_tranx", "gravity")
STEP_KEYS = ("steady_state_error", "overshoot", "settling_time_s", "impedance_force_error")
GRAVITY_KEYS = ("error_before_compensation_m", "error_after_compensation_m",
                "tilt_before_compensation_rad", "tilt_after_compensation_rad")


@pytest.fixture(scope="module")
def reproduction(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    out = tmp_path_factory.mktemp("reproduction")
    # the script as a user runs it; the gravity diagnosis (contact-model variants) is for
    # the report, not for the tests
    proc = subprocess.run([sys.executable, str(SCRIPT), "--out", str(out), "--backend",
                           "inprocess", "--no-diagnosis"], capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    return out, json.loads((out / "results.json").read_text())


def test_outputs_and_documented_keys(reproduction: tuple[Path, dict[str, Any]]) -> None:
    out, res = reproduction
    report = (out / "report.md").read_text()
    for mode in ("ipc", "ipc_if"):
        for key in PER_CONTROLLER:
            assert key in res[mode], (mode, key)
        for exp in ("step_rotz", "step_tranx"):
            for key in STEP_KEYS:
                assert key in res[mode][exp], (mode, exp, key)
        for key in GRAVITY_KEYS:
            assert np.isfinite(res[mode]["gravity"][key])
        assert np.array(res[mode]["stiffness_translational_measured"]).shape == (3, 3)
        assert np.array(res[mode]["stiffness_rotational_measured_object"]).shape == (3, 3)
    # every image the report links exists
    import re
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report)
    assert len(links) > 40
    for link in links:
        assert (out / link).is_file(), link
    assert "697.9" in report and "1.29" in report  # thesis values beside ours
    # one small video per experiment and controller, listed with its size
    videos = {f"video_{exp}_{mode}.mp4" for exp in ("rotz", "tranx", "staircase", "gravity")
              for mode in ("ipc", "ipc_if")}
    assert set(res["videos"]) == videos
    for name, size in res["videos"].items():
        assert (out / name).stat().st_size == size < 500_000, name


def test_ipc_stiffness_is_a_stiff_linear_spring(reproduction: tuple[Path, dict[str, Any]]
                                                ) -> None:
    """IPC (the comparison; no goal): within 20 % of commanded, linear (fit error < 1 %)."""
    _, res = reproduction
    for key in ("", "staircase_ho"):
        r = res["ipc"][key] if key else res["ipc"]
        kt = np.diag(r["stiffness_translational_measured"])
        kr = np.diag(r["stiffness_rotational_measured"])
        assert np.all(np.abs(kt / 700.0 - 1) < 0.2), (key, kt)
        assert np.all(np.abs(kr / 200.0 - 1) < 0.2), (key, kr)
        assert r["fit_error_translational"] < 0.01 and r["fit_error_rotational"] < 0.01


@pytest.mark.parametrize("setup", ["palm axes at the COM", "H_o"])
def test_ipc_if_frame_stiffness_goals(reproduction: tuple[Path, dict[str, Any]],
                                      setup: str) -> None:
    """The report's goals: diagonal within 1 % of commanded, coupling < 1 % (virtual frame),
    for the staircase at the COM along the palm axes and at H_o along H_o's axes."""
    _, res = reproduction
    goals = res["goals"]
    r = res["ipc_if"]["staircase_ho"] if setup == "H_o" else res["ipc_if"]
    for kind in ("translational", "rotational"):
        de = np.abs(r[f"diagonal_error_{kind}"])
        assert np.all(de <= goals["stiffness_diag_rel"]), (setup, kind, de)
        assert r[f"coupling_{kind}"] <= goals["coupling"], (setup, kind)
    # cross-check of the stored errors against the stored matrices
    k = np.array(r["stiffness_translational_measured"])
    np.testing.assert_allclose(np.diag(k) / 700.0 - 1, r["diagonal_error_translational"],
                               atol=1e-12)


def test_ipc_if_step_and_gravity_goals(reproduction: tuple[Path, dict[str, Any]]) -> None:
    """The report's goals: impedance force error < 0.5 N after the steps; object sag
    <= 0.5 mm and tilt <= 1 mrad after compensation, on the sphere and on the cylinder."""
    _, res = reproduction
    goals, r = res["goals"], res["ipc_if"]
    for exp in ("step_rotz", "step_tranx"):
        assert r[exp]["impedance_force_error"] < goals["ipc_if_force_error_N"], exp
    for key in ("gravity", "gravity_cylinder"):
        g = r[key]
        assert g["error_after_compensation_m"] <= goals["sag_m"], (key, g)
        assert g["tilt_after_compensation_rad"] <= goals["tilt_rad"], (key, g)
        assert g["error_after_compensation_m"] * 10 <= g["error_before_compensation_m"], key
    assert r["gravity_cylinder"]["object"]["shape"] == "cylinder"


def test_object_softer_than_frame_by_rolling(reproduction: tuple[Path, dict[str, Any]]
                                             ) -> None:
    """Section 2b's conclusion: at H_o the object is softer than the frame, and the contact
    points' tangential motion (rolling) predicts that difference within a tenth of it (or
    0.01 % of the commanded compliance), the penetration change within 0.1 %."""
    _, res = reproduction
    for mode in ("ipc", "ipc_if"):
        d = res[mode]["staircase_ho"]
        for kind, cmd in (("translational", 700.0), ("rotational", 200.0)):
            sp = d["compliance_split"][kind]
            rel = np.array(sp["object_minus_frame"]) * cmd
            np.testing.assert_allclose(rel, (np.array(sp["object"]) - sp["frame"]) * cmd,
                                       atol=2e-3)  # two measurements of the same difference
            assert np.all(rel > 0.0), (mode, kind, rel)
            assert np.all(np.abs(np.array(sp["rolling"]) * cmd - rel) <= 0.1 * rel + 1e-4), (
                mode, kind, sp)
            assert np.all(np.abs(np.array(sp["penetration"]) * cmd) < 1e-3), (mode, kind, sp)
        assert d["contacts_kept"]


def _assert_object_goals(d: dict[str, Any], og: dict[str, float]) -> None:
    """A staircase-at-H_o result ``d`` meets the object-level goals ``og``."""
    assert np.all(np.abs(d["diagonal_error_translational_object"])
                  <= og["stiffness_translational_rel"])
    assert np.all(np.abs(d["diagonal_error_rotational_object"])
                  <= og["stiffness_rotational_rel"])
    assert max(d["coupling_translational_object"], d["coupling_rotational_object"]) \
        <= og["coupling"]


@pytest.mark.xfail(strict=True, reason="the fingertips roll on the object: at H_o the object "
                   "is 1.7-2.5 % soft in translation and 9.3-10.4 % in rotation (section 2b); "
                   "the object_feedback option meets the goals (the test below)")
def test_ipc_if_object_level_goals(reproduction: tuple[Path, dict[str, Any]]) -> None:
    """The object-level goals of the report (the thesis's own worst deviations)."""
    _, res = reproduction
    og, d = res["object_goals"], res["ipc_if"]["staircase_ho"]
    _assert_object_goals(d, og)


def test_ipc_if_object_level_goals_with_object_pose_feedback(
        reproduction: tuple[Path, dict[str, Any]]) -> None:
    """The object-level goals, met by IPC-IF with object-pose feedback (the option that
    puts the impedance on the frame the object carries), every contact kept; the frame then
    measures stiffer than commanded by the rolling (section 2b)."""
    _, res = reproduction
    og = res["object_goals"]
    d = res["ipc_if"]["staircase_ho_object_feedback"]
    plain = res["ipc_if"]["staircase_ho"]
    assert d["contacts_kept"]
    _assert_object_goals(d, og)
    # the feedback moved the frame past the object by the rolling the plain run measured
    for kind in ("translational", "rotational"):
        rolled = np.array(plain[f"diagonal_error_{kind}"]) - np.array(
            plain[f"diagonal_error_{kind}_object"])
        assert np.all(np.array(d[f"diagonal_error_{kind}"]) > 0.5 * rolled), (kind, d)


def test_combined_motion_min_jerk_keeps_every_contact(
        reproduction: tuple[Path, dict[str, Any]]) -> None:
    """The minimum-jerk path keeps every fingertip in contact at every tick (both
    controllers) and is smooth: its impedance force stays below the 280 N a step commands
    (0.4 x 700)."""
    _, res = reproduction
    for mode in ("ipc", "ipc_if"):
        d = res[mode]["step_combined"]
        assert d["contacts_kept"] and d["ticks_without_all_contacts"] == 0, (mode, d)
        assert d["peak_impedance_force_N"] < 0.5 * 0.40 * 700.0, (mode, d)
        assert d["saturated_ticks"] == 0


@pytest.mark.xfail(strict=True, reason="with the grasp's material contacts the goal would put "
                   "the side of finger 2's distal link inside the object; the loop ends with "
                   "that side touching, about 26 mm / 5 mrad off (section 2c)")
def test_ipc_if_combined_motion_goal(reproduction: tuple[Path, dict[str, Any]]) -> None:
    _, res = reproduction
    g, d = res["combined_goals"], res["ipc_if"]["step_combined"]
    assert d["contacts_kept"]
    assert d["final_position_error_m"] <= g["position_m"]
    assert d["final_orientation_error_rad"] <= g["orientation_rad"]


def test_combined_pose_is_out_of_the_grasps_reach(
        reproduction: tuple[Path, dict[str, Any]]) -> None:
    """Section 2c's answer: every fingertip site reaches its moved material contact within
    the limits all along the path, but at the goal a finger's links would be more than 1 mm
    inside the object, also for the couplings its fingertip still reaches the contact with;
    rolled, every finger has a fingertip contact; the loop ends with a contact behind a
    fingertip, far inside the friction cone, no joint limit active."""
    _, res = reproduction
    d = res["ipc_if"]["step_combined"]
    reach, end = d["reachability"], d["end_contacts"]
    for p in reach["path"]:
        assert max(p["material"]["residual"]) < 1e-9 and min(p["material"]["limit_margin"]) > 0
    assert all(reach["path"][0]["material"]["reachable"])
    goal = reach["path"][-1]
    worst = int(np.argmax(goal["material"]["penetration"]))
    assert goal["material"]["penetration"][worst] > 1e-3
    assert all(goal["surface"]["reachable"])
    for c in reach["goal_with_coupling"]:
        assert not c["site_reached"][worst] or c["penetration"][worst] > 1e-3, c
    assert 0.0 < reach["material_reachable_up_to"] < 1.0
    assert min(end["along_distal_link_m"]) < -1e-3
    assert max(end["friction_use"]) < 0.5 * end["friction_coefficient"]
    assert end["active_joint_limits"] == 0
    assert np.linalg.norm(end["resultant_on_object_N"]) < 0.1 * d["final_impedance_force_N"]


def test_fresh_run_reproduces_committed_results(reproduction: tuple[Path, dict[str, Any]]
                                                ) -> None:
    """Every number of docs/reproduction/results.json but the NOT_REPRODUCED keys equals the
    fresh run's within 1e-9 (relative, absolute below 1), the noise-floor figures within
    NOISE_FLOOR_RTOL: the committed report is the code's."""
    _, res = reproduction
    committed = json.loads(COMMITTED.read_text())
    diffs: list[str] = []

    def walk(a: Any, b: Any, path: str) -> None:
        if isinstance(a, dict):
            if not isinstance(b, dict):
                diffs.append(f"{path}: {type(b).__name__}")
                return
            for key in a:
                if key in NOT_REPRODUCED:
                    continue
                if key not in b:
                    diffs.append(f"{path}/{key}: missing in the fresh run")
                else:
                    walk(a[key], b[key], f"{path}/{key}")
        elif isinstance(a, list):
            if not isinstance(b, list) or len(a) != len(b):
                diffs.append(f"{path}: length")
                return
            for i, (u, v) in enumerate(zip(a, b, strict=True)):
                walk(u, v, f"{path}[{i}]")
        elif isinstance(a, float) and isinstance(b, (int, float)):
            tol = (NOISE_FLOOR_RTOL * abs(a) if _noise_floor(path.rsplit("/", 1)[-1])
                   else 1e-9 * max(1.0, abs(a)))
            same = (np.isnan(a) and np.isnan(b)) or abs(a - b) <= tol
            if not same:
                diffs.append(f"{path}: committed {a!r}, fresh {b!r}")
        elif a != b:
            diffs.append(f"{path}: committed {a!r}, fresh {b!r}")

    walk(committed, res, "")
    assert not diffs, f"{len(diffs)} differences (regenerate docs/reproduction with " \
                      f"scripts/reproduce_thesis.py --out docs/reproduction): {diffs[:20]}"


def test_ipc_if_stiffness_closer_to_commanded_than_ipc(
        reproduction: tuple[Path, dict[str, Any]]) -> None:
    _, res = reproduction

    def err(mode: str) -> float:
        kt = np.array(res[mode]["stiffness_translational_measured"])
        kr = np.array(res[mode]["stiffness_rotational_measured"])
        return float(np.linalg.norm(kt / 700.0 - np.eye(3))
                     + np.linalg.norm(kr / 200.0 - np.eye(3)))

    assert err("ipc_if") < err("ipc")


def test_ipc_if_internal_forces_have_no_resultant(
        reproduction: tuple[Path, dict[str, Any]]) -> None:
    """The projected normal forces alone keep a small resultant (soft rank decision), which
    the controller takes back through the virtual frame: at steady state it is below 1 % of
    the squeeze, and what IPC-IF applies leaves no impedance force to balance (< 0.5 N)."""
    _, res = reproduction
    for name in ("rotz", "tranx"):
        d = res["ipc_if"]["internal_forces"][name]
        assert d["steady_internal_force_per_finger_N"] > 50.0, (name, d)  # it does squeeze
        assert d["steady_relative_resultant_force"] < 0.01, (name, d)
        assert d["steady_relative_resultant_moment"] < 0.01, (name, d)
        assert d["steady_impedance_force_N"] < 0.5, (name, d)
        assert res["ipc_if"][f"step_{name}"]["impedance_force_error"] < 0.5, name


@pytest.mark.parametrize("mode", ["ipc_if", "ipc"])
def test_compensation_reduces_gravity_error_tenfold(
        reproduction: tuple[Path, dict[str, Any]], mode: str) -> None:
    _, res = reproduction
    g = res[mode]["gravity"]
    assert g["error_after_compensation_m"] * 10 <= g["error_before_compensation_m"], (mode, g)


def test_compensation_returns_the_virtual_frame(
        reproduction: tuple[Path, dict[str, Any]]) -> None:
    """IPC-IF's compensation is exact at the frame it controls (lever arm from the contact
    points): < 0.05 mm and < 0.1 mrad after compensation; the object's residual is creep."""
    _, res = reproduction
    g = res["ipc_if"]["gravity"]
    assert g["frame_error_after_compensation_m"] < 5e-5, g
    assert g["frame_tilt_after_compensation_rad"] < 1e-4, g


def test_step_responses_reach_the_target(reproduction: tuple[Path, dict[str, Any]]) -> None:
    _, res = reproduction
    for mode in ("ipc", "ipc_if"):
        for exp in ("step_rotz", "step_tranx"):
            s = res[mode][exp]
            assert s["settling_time_s"] < 2.0 and s["overshoot"] < 0.2, (mode, exp, s)
            assert s["steady_state_error"] < 0.01, (mode, exp, s)
