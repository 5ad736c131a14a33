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
from ipc_core.report.summary import SUMMARY_KEYS, run_summary, saturated_ticks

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


def test_demo_json_is_the_last_line_and_summary_json(tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location("_demo", REPO / "scripts" / "demo.py")
    assert spec is not None and spec.loader is not None
    demo = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(demo)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = demo.main(["--backend", "inprocess", "--scenario", "rotz", "--duration", "0.1",
                          "--object", "sphere:0.5:0.7", "--out", str(tmp_path), "--json",
                          "--no-video"])
    assert code == 0
    last = json.loads(out.getvalue().strip().splitlines()[-1])
    assert last == json.loads((tmp_path / "summary.json").read_text(encoding="utf-8"))
    assert set(SUMMARY_KEYS) <= set(last)
    assert last["object"] == "sphere:0.5:0.7" and last["scenario"] == "rotz"
    assert last["hand"] == "thesis" and last["backend"] == "inprocess"
    assert last["contacts_kept"] is True
