"""The thesis reproduction (scripts/reproduce_thesis.py, in-process backend): its conclusions.

Runs the full reproduction once per module (about 70-95 s on 2 cores).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "reproduce_thesis.py"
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


def test_stiffness_is_a_stiff_linear_spring(reproduction: tuple[Path, dict[str, Any]]) -> None:
    _, res = reproduction
    for mode in ("ipc", "ipc_if"):
        kt = np.diag(res[mode]["stiffness_translational_measured"])
        kr = np.diag(res[mode]["stiffness_rotational_measured"])
        assert np.all(np.abs(kt / 700.0 - 1) < 0.2), (mode, kt)
        assert np.all(np.abs(kr / 200.0 - 1) < 0.2), (mode, kr)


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
