"""Gains by units (docs/units.md): the dimensional law, the sampled-loop check, the scaled
scenarios and the DLR Hand II in SI with its coupled distal joints."""

from __future__ import annotations

import math
from dataclasses import fields, replace

import mujoco
import numpy as np
import pytest

from ipc_core.control.controller_config import (
    ControllerConfig,
    finger_loop_inertia,
    sampled_loop_report,
    stability_limit,
)
from ipc_core.errors import ConfigError
from ipc_core.loop.controller_loop import ControllerLoopConfig
from ipc_core.loop.runner import InProcessRunner
from ipc_core.loop.scenario import (
    Scenario,
    builtin_scenarios,
    scale_scenario,
    scenarios_for_hand,
)
from ipc_core.model.grasp import solve_initial_grasp
from ipc_core.model.hand_description import (
    Coupling,
    HandDescription,
    dlr_hand2,
    thesis_hand,
)
from ipc_core.model.hand_model import HandModel
from ipc_core.model.mjcf import ContactParams
from ipc_core.model.objects import ObjectSpec
from ipc_core.model.scales import HandScales, default_object, hand_scales
from ipc_core.sim.simulation import HandSimulation


def _scaled_thesis_hand(length: float, mass: float) -> HandDescription:
    """The thesis hand with every length times ``length``, every mass times ``mass`` and
    the time step times sqrt(length) (same gravity): dynamically similar by construction."""
    h = thesis_hand()
    fingers = tuple(replace(
        f, base_pos=tuple(length * c for c in f.base_pos),
        link_lengths=tuple(length * c for c in f.link_lengths),
        link_masses=tuple(mass * c for c in f.link_masses),
        link_radii=tuple(length * c for c in f.link_radii), base_mass=mass * f.base_mass)
        for f in h.fingers)
    return replace(h, name="thesis_scaled", fingers=fingers,
                   timestep=h.timestep * math.sqrt(length),
                   torque_limit=h.torque_limit * mass * length, length_unit=length)


# -- the thesis hand is unchanged ---------------------------------------------------------
@pytest.mark.parametrize("n_fingers", [4, 3])
def test_thesis_hand_scales_are_exactly_one(n_fingers: int) -> None:
    assert hand_scales(thesis_hand(n_fingers)) == HandScales(1.0, 1.0, 1.0)


def test_thesis_hand_defaults_are_the_section_4_2_gains_exactly() -> None:
    hand = thesis_hand()
    cfg = ControllerConfig.for_hand(hand)
    ref = ControllerConfig()
    for f in fields(ControllerConfig):
        if f.init and f.name not in ("control_period", "loop_inertia"):
            assert getattr(cfg, f.name) == getattr(ref, f.name), f.name
    assert ControllerLoopConfig.for_hand(hand) == ControllerLoopConfig(tip_force_limit=1000.0)
    assert scenarios_for_hand(hand) == builtin_scenarios()
    assert default_object(hand) == ObjectSpec()


# -- the law, checked by simulation -------------------------------------------------------
@pytest.mark.parametrize("mode", ["ipc", "ipc_if"])
def test_a_scaled_hand_with_scaled_gains_repeats_the_thesis_run(mode: str) -> None:
    """The law's prediction: a hand L times smaller and M times lighter, with the gains,
    object, contact model and scenario carried over by the law (times by sqrt(L)), moves as
    the thesis hand scaled by L, step for step. M != L, so translational stiffness scales
    as M / L here."""
    length, mass = 0.5, 0.2
    h0, h1 = thesis_hand(), _scaled_thesis_hand(length, mass)
    sc = hand_scales(h1)
    assert sc.length == pytest.approx(length, rel=1e-12)
    assert sc.mass == pytest.approx(mass, rel=1e-12)
    c0 = ContactParams()
    c1 = ContactParams(solref=(c0.solref[0] * sc.time, c0.solref[1]),
                       solimp=(c0.solimp[0], c0.solimp[1], c0.solimp[2] * sc.length))
    s0 = replace(builtin_scenarios()["rotz"], duration=0.4)  # the step at 0.1 s and after
    s1 = scale_scenario(s0, sc, times=True)
    r0 = InProcessRunner(h0, config_overrides={"mode": mode}).run(s0).arrays
    r1 = InProcessRunner(h1, default_object(h1), config_overrides={"mode": mode},
                         contact=c1).run(s1).arrays
    assert r0["t"].size == r1["t"].size
    turned = np.abs(r0["frame_quat"] - r0["frame_quat"][0]).max()
    assert turned > 0.2  # the step turned the grasp (0.6 rad about z)
    np.testing.assert_allclose(r1["t"] / sc.time, r0["t"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(r1["frame_pos"] / sc.length, r0["frame_pos"], rtol=0,
                               atol=1e-5)
    np.testing.assert_allclose(r1["frame_quat"], r0["frame_quat"], rtol=0, atol=1e-4)
    np.testing.assert_allclose(r1["object_pos"] / sc.length, r0["object_pos"], rtol=0,
                               atol=1e-4)


def test_scaled_gains_follow_their_units() -> None:
    sc = hand_scales(dlr_hand2())
    cfg = ControllerConfig.for_hand(dlr_hand2())
    ref = ControllerConfig()
    assert np.allclose(cfg.k_trans, ref.k_trans * sc.mass / sc.length)  # M G / L
    assert np.allclose(cfg.k_rot, ref.k_rot * sc.mass * sc.length)  # M L G
    assert np.allclose(cfg.f_internal, ref.f_internal * sc.mass)  # M G
    assert np.allclose(cfg.l_rest, ref.l_rest * sc.length)
    assert cfg.null_stiffness == pytest.approx(ref.null_stiffness * sc.mass * sc.length)
    # M L^2 / T with T = sqrt(L)
    assert cfg.null_damping == pytest.approx(ref.null_damping * sc.mass * sc.length ** 1.5)
    assert cfg.damping_ratio == ref.damping_ratio and cfg.coupling == ref.coupling


# -- the sampled-loop check ----------------------------------------------------------------
@pytest.mark.parametrize("zeta", [0.0, 0.3, 0.9, 1.0])
def test_stability_limit_is_the_edge_of_the_sampled_recursion(zeta: float) -> None:
    """The semi-implicit Euler step with the force held over the step (v += h a(x, v);
    x += h v), iterated: bounded just below the limit, growing just above it."""
    def grows(w: float) -> bool:
        x, v = 1.0, 0.0  # units of h = 1
        for _ in range(3000):
            v += -w * w * x - 2.0 * zeta * w * v
            x += v
        return not abs(x) + abs(v) < 1.0e3  # (NaN after an overflow: grew)

    w_max = stability_limit(zeta)
    assert not grows(0.99 * w_max)
    assert grows(1.01 * w_max)


@pytest.mark.parametrize("name", ["thesis", "thesis3", "dlr_hand2"])
def test_shipped_hands_pass_the_check_with_margin(name: str) -> None:
    from ipc_core.model.hand_description import hand_by_name

    hand = hand_by_name(name)
    assert hand.timestep <= 1.0e-3  # a realistic joint-loop rate: 1 kHz or faster
    for mode in ("ipc", "ipc_if"):
        runner = InProcessRunner(hand, config_overrides={"mode": mode})
        loops = sampled_loop_report(runner.config)
        gains = {lp.gain for lp in loops}
        assert {"stiffness_translational", "stiffness_rotational", "null_stiffness"} <= gains
        assert ("connection_stiffness" in gains) == (mode == "ipc")
        for lp in loops:
            # the bound already halves the stability limit; the defaults keep 1.5x more
            assert lp.margin >= 1.5, lp


def test_a_too_stiff_gain_is_refused_naming_it_and_the_bound() -> None:
    hand = dlr_hand2()
    obj = default_object(hand)
    q = solve_initial_grasp(hand, obj).q
    base = {"object_mass": obj.mass, "object_inertia": float(np.mean(obj.inertia_diag))}
    ControllerConfig.for_hand(hand, q, **base)  # the scaled defaults pass
    with pytest.raises(ConfigError, match=r"stiffness_rotational.*bound 0\.445"):
        ControllerConfig.for_hand(hand, q, **base, stiffness_rotational=(200.0,) * 3)
    with pytest.raises(ConfigError, match="null_stiffness"):
        ControllerConfig.for_hand(hand, q, **base, null_stiffness=50.0)
    cfg = ControllerConfig.for_hand(hand, q, **base)
    with pytest.raises(ConfigError, match="stiffness_translational"):
        cfg.with_changes(stiffness_translational=(5.0e5,) * 3)
    # without a control period nothing is checked (a configuration not tied to a hand)
    ControllerConfig(stiffness_rotational=(1.0e9,) * 3)


def test_finger_loop_inertia_matches_the_dense_mass_matrix() -> None:
    hand = dlr_hand2()
    q = solve_initial_grasp(hand, default_object(hand)).q
    got = finger_loop_inertia(hand, q, 1.0)
    model = HandModel(hand)
    model.update(q)
    minv = np.linalg.inv(model.mass_matrix())
    null = np.zeros((4, 16))
    for i in range(4):
        null[i, 4 * i + 2], null[i, 4 * i + 3] = 1.0, -1.0
    expected = 1.0 / np.einsum("ij,jk,ik->i", null, minv, null).max()
    assert got[3] == pytest.approx(expected, rel=1e-9)
    assert all(v > 0 for v in got)


def test_finger_loop_inertia_of_a_hand_without_couplings_is_its_single_joints() -> None:
    from ipc_core.model.hand_description import hand_by_name

    hand = hand_by_name("tripod")  # three joints per finger, no couplings
    assert not hand.couplings
    q = solve_initial_grasp(hand, default_object(hand)).q
    model = HandModel(hand)
    model.update(q)
    minv = np.linalg.inv(model.mass_matrix())
    got = finger_loop_inertia(hand, q, 1.0)
    assert got[3] == pytest.approx(1.0 / np.diag(minv).max(), rel=1e-9)


# -- scenarios --------------------------------------------------------------------------------
def test_scenarios_scale_amplitudes_and_keep_times() -> None:
    hand = dlr_hand2()
    sc = hand_scales(hand)
    ref, got = builtin_scenarios(), scenarios_for_hand(hand)
    assert got["tranx"].pose_steps[0].translation[0] == pytest.approx(0.40 * sc.length)
    assert got["rotz"].pose_steps[0].rotation == ref["rotz"].pose_steps[0].rotation
    assert got["staircase"].wrench.force_step == pytest.approx(20.0 * sc.mass)
    assert got["staircase"].wrench.torque_step == pytest.approx(3.0 * sc.mass * sc.length)
    for name in ref:
        assert got[name].duration == ref[name].duration
        assert got[name].event_times() == ref[name].event_times()
    timed = scale_scenario(ref["gravity"], sc, times=True)
    assert timed.compensation_on_at == pytest.approx(1.3 * sc.time)


# -- the DLR Hand II in SI ---------------------------------------------------------------------
def test_dlr_hand2_description() -> None:
    hand = dlr_hand2()
    assert hand.tip_force_limit == 30.0
    assert hand.default_object == ObjectSpec("sphere", (0.02025,), 0.060)
    assert hand.gravity == (0.0, 0.0, -9.81)
    # the belt theta_3 = theta_4: q[joint] = ratio q[follows], enforced by the simulator
    assert [(c.joint, c.follows, c.ratio, c.mechanical) for c in hand.couplings] == [
        (f"finger{k}_joint3", f"finger{k}_joint4", 1.0, True) for k in range(1, 5)]
    cfg = ControllerConfig.for_hand(hand)
    assert cfg.tip_force_limit == 30.0 and cfg.torque_limit == pytest.approx(4.65)
    assert ControllerLoopConfig.for_hand(hand).tip_force_limit == 30.0
    # the null-space subtask is the belt's 1:1, and may not pull against it
    assert cfg.coupling == 1.0
    with pytest.raises(ConfigError, match="coupling"):
        ControllerConfig.for_hand(hand, coupling=0.5)
    # the subtask's target is q[joint] = alpha ratio q[follows]: along a mechanism of any
    # ratio only with alpha = 1
    belt2 = replace(hand, couplings=tuple(replace(c, ratio=2.0) for c in hand.couplings))
    assert ControllerConfig.for_hand(belt2).coupling == 1.0
    with pytest.raises(ConfigError, match="coupling"):
        ControllerConfig.for_hand(belt2, coupling=0.5)
    # the thesis hand's couplings are the controller's alone: alpha is free
    assert not any(c.mechanical for c in thesis_hand().couplings)
    assert ControllerConfig.for_hand(thesis_hand(), coupling=0.5).coupling == 0.5


def test_the_controller_refuses_an_alpha_against_the_mechanism() -> None:
    """The refusal holds wherever a configuration meets the hand (a node's parameters
    reach the controller by with_changes and set_config, not by for_hand)."""
    from ipc_core.control.controller import IpcController

    hand = dlr_hand2()
    cfg = ControllerConfig.for_hand(hand)
    ctl = IpcController(hand, cfg)
    with pytest.raises(ConfigError, match="coupling"):
        ctl.set_config(cfg.with_changes(coupling=0.5))
    with pytest.raises(ConfigError, match="coupling"):
        IpcController(hand, cfg.with_changes(coupling=0.5))
    assert ctl.config.coupling == 1.0


@pytest.mark.parametrize(("coupling", "key"), [
    (Coupling("finger1_joint9", "finger1_joint3", mechanical=True), "couplings.joint"),
    (Coupling("finger1_joint4", "finger2_joint3", mechanical=True), "same finger"),
])
def test_bad_couplings_are_refused(coupling: Coupling, key: str) -> None:
    with pytest.raises(ConfigError, match=key):
        replace(dlr_hand2(), couplings=(coupling,))
    with pytest.raises(ConfigError, match="follows"):
        Coupling("finger1_joint4", "finger1_joint4")


def test_dlr_hand2_simulation_keeps_the_distal_joints_coupled_and_holds_10_s() -> None:
    hand = dlr_hand2()
    sim = HandSimulation(hand, default_object(hand))
    assert sim.model.neq == 4
    assert all(int(t) == int(mujoco.mjtEq.mjEQ_JOINT) for t in sim.model.eq_type)
    runner = InProcessRunner(hand)
    rec = runner.run(Scenario("hold", 10.0)).arrays
    q = rec["q"].reshape(-1, 4, 4)
    assert np.abs(q[:, :, 3] - q[:, :, 2]).max() < 1e-3  # the belt: 1:1 within a mrad
    assert (rec["contact_count"] > 0).all()  # every fingertip on the sphere at every tick
    drift = np.linalg.norm(rec["object_pos"] - rec["object_pos"][0], axis=1).max()
    assert drift < 0.5e-3
    assert not rec["saturated"].any() and not rec["tip_force_limited"].any()


# -- reproduce_thesis.py --hand ---------------------------------------------------------------
def _reproduce_module():  # type: ignore[no-untyped-def]
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "scripts" / "reproduce_thesis.py"
    spec = importlib.util.spec_from_file_location("_reproduce_units", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_reproduction_experiments_at_the_hands_scales(monkeypatch: pytest.MonkeyPatch
                                                      ) -> None:
    rep = _reproduce_module()
    thesis = rep.experiments()
    assert set(thesis) == {"rotz", "tranx", "staircase", "gravity"}
    assert thesis["tranx"] == builtin_scenarios()["tranx"]
    monkeypatch.setattr(rep, "HAND", "dlr_hand2")
    dlr = rep.experiments()
    assert dlr["hold_10s"].duration == 10.0
    assert dlr["tranx"] == scenarios_for_hand(dlr_hand2())["tranx"]
    monkeypatch.setattr(rep, "TRANX", 0.015)
    assert rep.experiments()["tranx"].pose_steps[0].translation == (0.015, 0.0, 0.0)
    cfg = rep._controller_config("ipc_if")
    assert cfg.tip_force_limit == 30.0 and cfg.control_period == 1.0e-3
    # the runs' object is the hand's (the ROS backend's nodes get it as --object)
    assert rep._object() == default_object(dlr_hand2())
    monkeypatch.setattr(rep, "OBJECT", "sphere:0.05:0.1")
    assert rep._object() == ObjectSpec("sphere", (0.025,), 0.1)
    assert rep._controller_config("ipc_if").object_mass == 0.1
