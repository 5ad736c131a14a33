"""``report.summary.run_summary`` (``scripts/demo.py --json`` and ``OUT/summary.json``) on
short in-process runs: its keys and plausible values, per-tick contact flags (a lifted
finger makes ``contacts_kept`` False), the saturation fraction against the controller's own
flag, the conversion to metres, and the demo's output."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from ipc_core.loop.runner import InProcessRunner, Recording
from ipc_core.loop.scenario import PoseStep, Scenario
from ipc_core.model.hand_description import dlr_hand2, thesis_hand
from ipc_core.report.summary import (
    SUMMARY_KEYS,
    length_text,
    metres_per_length_unit,
    run_summary,
    saturated_ticks,
)

REPO = Path(__file__).resolve().parents[2]
# a small rotation step early in a short run
SHORT = Scenario("short", 0.25, (PoseStep(0.05, rotation=(0.0, 0.0, 0.05)),))
LIFT_AT = 100  # tick at which finger 1 is lifted off the object


@pytest.fixture(scope="module")
def short_run() -> tuple[InProcessRunner, Recording]:
    runner = InProcessRunner()
    return runner, runner.run(SHORT)


def _summary(runner: InProcessRunner, rec: Recording, **kw: Any) -> dict[str, Any]:
    return run_summary(rec.arrays, runner.hand, runner.obj, hand_name="thesis",
                       scenario=SHORT.name, mode=runner.config.mode,
                       torque_limit=runner.config.torque_limit, **kw)


def test_keys_and_plausible_values(short_run: tuple[InProcessRunner, Recording]) -> None:
    runner, rec = short_run
    s = _summary(runner, rec)
    assert set(SUMMARY_KEYS) <= set(s)
    assert json.loads(json.dumps(s)) == s  # JSON as it is
    assert s["hand"] == "thesis" and s["scenario"] == "short" and s["mode"] == "ipc_if"
    assert s["object"] == "sphere:0.54:0.8"  # the default sphere, radius 0.27
    assert s["contacts_kept"] is True and s["contact_lost_ticks"] == 0
    assert s["fingers_lost"] == []
    assert s["ticks"] == rec["t"].size
    # held: the object moves a fraction of its 0.54 diameter (the 0.05 rad step moves the
    # centre by about 0.05 times its distance from the frame)
    assert 0.0 < s["object_displacement_max_m"] < 0.05
    # the frame follows the step: well below the step itself at the end
    assert 0.0 <= s["frame_orientation_error_final_rad"] < 0.5 * 0.05
    assert 0.0 <= s["frame_position_error_final_m"] < 0.01
    assert s["saturated_fraction"] == 0.0  # 500 N m is far above the grasp's torques
    assert s["length_unit_m"] == runner.hand.length_unit


def test_a_lifted_finger_is_not_kept(short_run: tuple[InProcessRunner, Recording]) -> None:
    """Finger 1 opened away from the object at one tick (its joints moved in the
    simulation): contacts_kept comes from the per-tick contact flags of that run."""
    runner = InProcessRunner()
    sim = runner.sim
    qadr = [int(sim.model.jnt_qposadr[sim.model.joint(j).id])
            for j in runner.hand.joint_names[:4]]

    def lift(k: int, _steps: int) -> None:
        if k == LIFT_AT:
            sim.data.qpos[qadr[1]] -= 0.4  # the proximal flexion joint opens the finger
            sim.data.qvel[:] = 0.0
            mujoco.mj_forward(sim.model, sim.data)

    rec = runner.run(SHORT, progress=lift)
    cc = rec["contact_count"]
    # the callback runs after the step of tick k: the contacts of tick k+1 see the lift
    assert cc[LIFT_AT + 1, 0] == 0, "the lifted finger still touches"
    s = _summary(runner, rec)
    assert s["contacts_kept"] is False
    assert 0 in s["fingers_lost"] and s["contact_lost_ticks"] >= 1
    # up to the lift, the same run kept every contact
    before = Recording({k: v[:LIFT_AT + 1] for k, v in rec.arrays.items()})
    assert _summary(runner, before)["contacts_kept"] is True
    # the unlifted run of the same scenario kept them: the flag is the lift's
    _, ref = short_run
    assert _summary(runner, ref)["contacts_kept"] is True


def test_saturated_fraction_equals_the_controllers_flag() -> None:
    """A torque limit the grasp needs more than: the fraction of ticks with a command at
    the limit (from tau) equals the fraction the controller flagged saturated."""
    runner = InProcessRunner(config_overrides={"torque_limit": 20.0})
    rec = runner.run(replace(SHORT, duration=0.1))
    s = _summary(runner, rec)
    flagged = rec["saturated"] > 0.5
    assert 0.0 < s["saturated_fraction"] <= 1.0
    assert np.array_equal(saturated_ticks(rec["tau"], 20.0), flagged)
    assert s["saturated_fraction"] == pytest.approx(flagged.mean(), abs=0.0)
    assert s["torque_limit"] == 20.0


def test_lengths_in_metres_by_the_hand_length_unit(
        short_run: tuple[InProcessRunner, Recording]) -> None:
    runner, rec = short_run
    base = _summary(runner, rec)
    hand = replace(runner.hand, length_unit=0.075)
    s = run_summary(rec.arrays, hand, runner.obj, hand_name="x", scenario="short",
                    mode="ipc_if")
    for key in ("object_displacement_max_m", "frame_position_error_final_m",
                "object_displacement_final_m"):
        assert s[key] == pytest.approx(0.075 * base[key], rel=1e-12)
    assert s["object_size_m"] == pytest.approx([0.075 * 0.54])
    assert s["frame_orientation_error_final_rad"] == base["frame_orientation_error_final_rad"]
    assert s["saturated_fraction"] == base["saturated_fraction"]


def test_an_si_hand_is_in_metres_whatever_its_scale() -> None:
    """dlr_hand2's length_unit (0.075) is its scale against the thesis hand; its model is in
    metres. A hand in another unit converts by its length_unit."""
    assert dlr_hand2().length_unit == 0.075 and dlr_hand2().length_unit_name == "m"
    assert metres_per_length_unit(dlr_hand2()) == 1.0
    assert metres_per_length_unit(thesis_hand()) == 1.0
    mm_hand = replace(thesis_hand(), length_unit=1e-3, length_unit_name="mm")
    assert metres_per_length_unit(mm_hand) == 1e-3


def test_dlr_hand2_summary_in_metres() -> None:
    runner = InProcessRunner(dlr_hand2())
    rec = runner.run(Scenario("short", 0.02))
    s = run_summary(rec.arrays, runner.hand, runner.obj, hand_name="dlr_hand2",
                    scenario="short", mode="ipc_if")
    assert s["length_unit_m"] == 1.0
    assert s["object_size_m"] == pytest.approx([0.0405], rel=1e-12)  # the 40.5 mm sphere
    moved = np.linalg.norm(rec["object_pos"] - rec["object_pos"][0], axis=1).max()
    assert s["object_displacement_max_m"] == pytest.approx(moved, rel=1e-12)
    err = np.linalg.norm(rec["frame_pos"][-1] - rec["desired_pos"][-1])
    assert s["frame_position_error_final_m"] == pytest.approx(err, rel=1e-12)


def test_length_text_in_the_hands_unit() -> None:
    assert length_text(0.0505, thesis_hand()) == "0.050500 thesis length unit"
    assert length_text([0.25, -0.001, 1e-7], thesis_hand()) == \
        "[0.25, -0.001, 0.0] thesis length unit"
    assert length_text(0.0015, dlr_hand2()) == "1.500 mm"
    assert length_text([0.0015, -2e-6, 0.0], dlr_hand2()) == "[1.5, -0.002, 0.0] mm"
    mm_hand = replace(thesis_hand(), length_unit=1e-3, length_unit_name="mm")
    assert length_text(0.0015, mm_hand) == "1.500000 mm"


def _demo(argv: list[str]) -> tuple[int, str]:
    """scripts/demo.py's main on ``argv``: its exit code and its stdout."""
    spec = importlib.util.spec_from_file_location("_demo", REPO / "scripts" / "demo.py")
    assert spec is not None and spec.loader is not None
    demo = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(demo)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = demo.main(argv)
    return code, out.getvalue()


@pytest.mark.parametrize(("hand", "unit", "scale", "digits"),
                         [("thesis", "thesis length unit", 1.0, 6), ("dlr_hand2", "mm", 1e3, 3)])
def test_demo_console_lengths_in_the_hands_unit(tmp_path: Path, hand: str, unit: str,
                                                scale: float, digits: int) -> None:
    code, out = _demo(["--backend", "inprocess", "--scenario", "tranx", "--duration", "0.1",
                       "--hand", hand, "--out", str(tmp_path), "--no-video"])
    assert code == 0
    s = json.loads((tmp_path / "summary.json").read_text(encoding="utf-8"))
    rec = np.load(tmp_path / "recording.npz")
    # the summary's figures are the recording's lengths as they are (1 m per length unit)
    err = np.linalg.norm(rec["frame_pos"][-1] - rec["desired_pos"][-1])
    assert s["frame_position_error_final_m"] == pytest.approx(err, rel=1e-12)
    lines = out.splitlines()
    want = f"final virtual-frame position error: {err * scale:.{digits}f} {unit}"
    assert want in lines, out
    moved = [ln for ln in lines if ln.startswith("object moved ")]
    assert len(moved) == 1 and moved[0].count(f" {unit}") == 2, out
    if unit != "mm":
        assert " mm" not in out, out


def test_demo_json_is_the_last_line_and_summary_json(tmp_path: Path) -> None:
    code, out = _demo(["--backend", "inprocess", "--scenario", "rotz", "--duration", "0.1",
                       "--object", "sphere:0.5:0.7", "--out", str(tmp_path), "--json",
                       "--no-video"])
    assert code == 0
    last = json.loads(out.strip().splitlines()[-1])
    assert last == json.loads((tmp_path / "summary.json").read_text(encoding="utf-8"))
    assert set(SUMMARY_KEYS) <= set(last)
    assert last["object"] == "sphere:0.5:0.7" and last["scenario"] == "rotz"
    assert last["hand"] == "thesis" and last["backend"] == "inprocess"
    assert last["contacts_kept"] is True
