"""The loop objects: the controller's policy (normals latency and degradation, hold fallback,
reset detection) and the simulator's (watchdog hold, divergence recovery), one hold law."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ipc_core.control.safety import hold_torque
from ipc_core.errors import IpcError
from ipc_core.io.health import ERROR_LEVEL, OK_LEVEL, WARN_LEVEL
from ipc_core.loop.controller_loop import ControllerLoopConfig
from ipc_core.loop.runner import InProcessRunner
from ipc_core.loop.scenario import (
    NormalsDropout,
    Scenario,
    apply_dropout,
    parse_dropouts,
    scenario_by_name,
)
from ipc_core.loop.simulation_loop import SimulationLoop, SimulationLoopConfig, stamp_ns_of

from .conftest import make_loop, valid_normals

DT_NS = 656_250




def test_hold_law_with_feedforward_is_the_watchdog_formula() -> None:
    rng = np.random.default_rng(3)
    q, qd, qh, bias, ff = (rng.normal(size=16) for _ in range(5))
    got = hold_torque(q, qd, qh, bias, 1000.0, 20.0, 5.0, ff)
    want = np.clip(bias + ff + 1000.0 * (qh - q) - 20.0 * qd, -5.0, 5.0)
    assert np.array_equal(got, want)
    assert np.array_equal(hold_torque(q, qd, qh, bias, 50.0, 2.0, 1e9),
                          bias + 50.0 * (qh - q) - 2.0 * qd)


def test_configs_are_validated() -> None:
    with pytest.raises(IpcError, match="normals_max_age"):
        ControllerLoopConfig(normals_max_age=0.0)
    with pytest.raises(IpcError, match="tip_force_limit"):
        ControllerLoopConfig(tip_force_limit=-1.0)
    with pytest.raises(IpcError, match="inertia_check_every"):
        ControllerLoopConfig(inertia_check_every=0)
    with pytest.raises(IpcError, match="checkpoint_every"):
        SimulationLoopConfig(checkpoint_every=0)
    with pytest.raises(IpcError, match="finger"):
        NormalsDropout(-1, 0.0, 1.0)


def test_scenario_dropouts() -> None:
    sc = Scenario("d", 1.0, normals_dropouts=parse_dropouts([2, 0.1, 0.05, 0, 0.12, 0.1]))
    assert sc.dropped_fingers(0.05) == ()
    assert sc.dropped_fingers(0.1) == (2,)
    assert sc.dropped_fingers(0.13) == (0, 2)
    assert sc.dropped_fingers(0.16) == (0,)  # finger 2's ended
    valid = np.ones(4, dtype=bool)
    assert apply_dropout(valid, ()) is valid
    assert apply_dropout(valid, (0, 2)).tolist() == [False, True, False, True]
    assert valid.all()
    with pytest.raises(IpcError):
        parse_dropouts([1.0, 2.0])
    # the built-in scenario hits exactly 50 states of the thesis hand
    fb = scenario_by_name("fallbacks")
    hit = [k for k in range(1000) if fb.dropped_fingers(stamp_ns_of(k * 656.25e-6) * 1e-9)]
    assert len(hit) == 50 and hit == list(range(hit[0], hit[0] + 50))


def test_tick_uses_the_previous_states_normals(runner: InProcessRunner) -> None:
    loop = make_loop(runner)
    first = valid_normals(runner)
    other = (first[0] + 1e-3, first[1], first[2].copy())
    q, qd = runner.sim.q.copy(), runner.sim.qd.copy()
    loop.offer_normals(0, first)
    assert loop.step(0, q, qd).normals is first  # the first state: its own
    loop.offer_normals(0, first)
    loop.offer_normals(DT_NS, other)
    assert loop.expect(DT_NS) == (0, False)
    assert loop.step(DT_NS, q, qd).normals is first  # state k: those of state k-1
    assert loop.step(2 * DT_NS, q, qd).normals is other
    # state 2's cloud never came: no normals (the answered ones are forgotten)
    assert loop.step(3 * DT_NS, q, qd).normals is None


def test_normals_held_then_ipc_springs_then_back(runner: InProcessRunner) -> None:
    max_age = 3 * DT_NS * 1e-9
    loop = make_loop(runner, normals_max_age=max_age)
    good = valid_normals(runner)
    lost = (good[0], good[1], np.array([False, True, True, True]))
    q, qd = runner.sim.q.copy(), runner.sim.qd.copy()
    states: list[tuple[bool, bool]] = []
    levels: list[int] = []
    for k in range(10):
        loop.offer_normals(k * DT_NS, good if k == 0 or k >= 8 else lost)
        loop.step(k * DT_NS, q, qd)
        levels.append(loop.health.status()[0])
        fbs = loop.health.fallbacks
        states.append((fbs["normals_held"].active if "normals_held" in fbs else False,
                       fbs["ipc_springs"].active if "ipc_springs" in fbs else False))
    # tick k uses state k-1's cloud: lost from tick 2, valid again at tick 9; the age is
    # that of the last valid cloud (state 0's): held while <= 3 steps, then the springs
    assert states[:2] == [(False, False)] * 2
    held = [k for k, s in enumerate(states) if s[0]]
    springs = [k for k, s in enumerate(states) if s[1]]
    assert held == [2, 3] and springs == [4, 5, 6, 7, 8], states
    assert states[9] == (False, False)
    # a degraded input is a warning on /diagnostics, never an error
    assert levels == [OK_LEVEL] * 2 + [WARN_LEVEL] * 7 + [OK_LEVEL], levels
    assert loop.health.fallbacks["contact_lost"].activations == 1
    assert not loop.health.fallbacks["contact_lost"].active


def test_hold_fallback_when_the_law_raises(runner: InProcessRunner,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    loop = make_loop(runner)
    q, qd = runner.sim.q.copy(), runner.sim.qd.copy()
    loop.offer_normals(0, valid_normals(runner))
    loop.step(0, q, qd)

    def broken(*_a: object, **_k: object) -> None:
        raise FloatingPointError("test")

    monkeypatch.setattr(loop.controller, "compute", broken)
    res = loop.step(DT_NS, q + 0.01, qd)
    assert res.hold and res.output is None
    loop.controller.model.update(q + 0.01)
    lc = loop.loop_config
    want = hold_torque(q + 0.01, qd, q + 0.01, loop.controller.model.gravity, lc.hold_kp,
                       lc.hold_kd, loop.config.torque_limit)
    assert np.array_equal(res.tau, want)
    assert loop.health.fallbacks["hold"].active
    assert loop.health.status()[0] == ERROR_LEVEL  # /diagnostics: the hand is held
    monkeypatch.undo()
    res = loop.step(2 * DT_NS, q, qd)
    assert not res.hold and not loop.health.fallbacks["hold"].active
    # no normals offered since tick 0: the controller runs on held normals, a warning
    assert loop.health.active_fallbacks == ["normals_held"]
    assert loop.health.status()[0] == WARN_LEVEL


def test_simulator_reset_is_detected(runner: InProcessRunner) -> None:
    loop = make_loop(runner)
    q, qd = runner.sim.q.copy(), runner.sim.qd.copy()
    nrm = valid_normals(runner)
    for k in range(3):
        loop.offer_normals(k * DT_NS, nrm)
        loop.step(k * DT_NS, q, qd)
    assert loop.frame0 is not None
    loop.offer_normals(0, nrm)
    need, was_reset = loop.expect(0)
    assert was_reset and need == 0 and loop.frame0 is None
    assert loop.health.events["sim_reset_detected"] == 1
    assert loop.step(0, q, qd).normals is nrm


def test_watchdog_holds_and_resumes(runner: InProcessRunner) -> None:
    sim = runner.sim
    sim.reset()
    loop = SimulationLoop(sim, SimulationLoopConfig())
    tau = np.full(16, 0.1)
    loop.command(tau)
    assert loop.step(loop.last_tau)
    q_trip = sim.q.copy()
    bias = sim.data.qfrc_bias[:16].copy()
    assert loop.step(None, "test timeout")
    assert loop.watchdog_active and loop.watchdog_trips == 1
    assert np.array_equal(loop.q_hold, q_trip)
    assert np.array_equal(loop.hold_ff, tau - bias)  # the grasp forces are kept
    assert loop.health.fallbacks["watchdog_hold"].active
    assert loop.health.status()[0] == ERROR_LEVEL
    loop.step(None)
    assert loop.watchdog_trips == 1  # still the same trip
    assert loop.command(tau) and not loop.watchdog_active
    assert not loop.health.fallbacks["watchdog_hold"].active
    assert loop.health.status()[0] == OK_LEVEL


def test_divergence_restores_the_checkpoint(runner: InProcessRunner) -> None:
    sim = runner.sim
    sim.reset()
    loop = SimulationLoop(sim, SimulationLoopConfig(checkpoint_every=5))
    for _ in range(7):
        assert loop.step(np.zeros(16))
    checkpoint = loop.good_state.copy()
    t_before = sim.time
    sim.data.qvel[0] = math.inf
    assert not loop.step(np.zeros(16))
    assert loop.health.events["divergence"] == 1
    assert loop.health.status()[0] == ERROR_LEVEL  # reported once, then recovered
    assert loop.health.status()[0] == OK_LEVEL
    assert sim.is_finite()
    assert sim.time >= t_before + sim.hand.timestep  # time goes on
    assert np.array_equal(sim.get_state(), checkpoint)


def test_inertia_condition_equals_the_lapack_eigenvalues() -> None:
    from ipc_core.control.safety import inertia_condition

    rng = np.random.default_rng(7)
    for n in (2, 4, 16):
        for _ in range(50):
            a = rng.normal(size=(n, n))
            m = a @ a.T + rng.uniform(1e-6, 1.0) * np.eye(n)
            ev = np.linalg.eigvalsh(m)
            assert inertia_condition(m) == pytest.approx(ev[-1] / ev[0], rel=1e-9)
    # block diagonal (a hand's fingers on a fixed palm), and not positive definite
    blocks = [rng.normal(size=(4, 4)) for _ in range(4)]
    m = np.zeros((16, 16))
    for i, b in enumerate(blocks):
        m[4 * i:4 * i + 4, 4 * i:4 * i + 4] = b @ b.T + 0.1 * np.eye(4)
    ev = np.linalg.eigvalsh(m)
    assert inertia_condition(m) == pytest.approx(ev[-1] / ev[0], rel=1e-9)
    assert inertia_condition(-m) == math.inf


def test_desired_pose_beyond_the_max_offset_from_the_initial_frame_is_refused(
        runner: InProcessRunner) -> None:
    loop = make_loop(runner, max_desired_offset=0.1)
    q, qd = runner.sim.q.copy(), runner.sim.qd.copy()
    far = np.array([5.0, 0.0, 0.0])
    assert loop.check_desired(far).ok  # no initial frame yet: nothing to compare with
    loop.offer_normals(0, valid_normals(runner))
    loop.step(0, q, qd)
    assert loop.frame0 is not None
    p0 = loop.frame0[0]
    assert loop.check_desired(p0 + np.array([0.0, 0.099, 0.0])).ok
    res = loop.check_desired(p0 + np.array([0.0, 0.0, 0.101]))
    assert not res.ok and res.field == "pose.position" and "max_desired_offset" in res.reason
    assert make_loop(runner).check_desired(far).ok  # the default: any
    with pytest.raises(IpcError, match="max_desired_offset"):
        ControllerLoopConfig(max_desired_offset=0.0)


def test_watchdog_hold_gains_and_command_age_follow_the_hand() -> None:
    """The watchdog's defaults carry over by the hand's scales (docs/units.md): the thesis
    hand keeps them; on the DLR Hand II in SI the hold of a grasp under gravity keeps the
    object within 0.1 mm for 1 s, where the thesis hand's kp = 1000 N m/rad (on 0.1 kg
    links, sampled at 1 kHz) throws it away: the test fails without the scaling."""
    from ipc_core.model.hand_description import hand_by_name

    assert SimulationLoopConfig.for_hand(hand_by_name("thesis")) == SimulationLoopConfig()
    hand = hand_by_name("dlr_hand2")
    runner = InProcessRunner(hand)
    runner.run(Scenario("g", 0.5, gravity_on_at=0.0, compensation_on_at=0.0))
    sim = runner.sim
    state = sim.get_state()
    moved = {}
    for name, cfg in (("hand", SimulationLoopConfig.for_hand(hand)),
                      ("thesis", SimulationLoopConfig())):
        sim.set_state(state)
        loop = SimulationLoop(sim, cfg)
        loop.command(sim.applied_torque[: loop.nj].copy())  # the controller's last command
        p0 = sim.object_pos.copy()
        worst = 0.0
        for _ in range(round(1.0 / hand.timestep)):
            assert loop.step(None, "test: controller gone")
            worst = max(worst, float(np.linalg.norm(sim.object_pos - p0)))
        assert loop.watchdog_trips == 1
        moved[name] = worst
    print("object moved under the hold [m]:", moved)
    assert moved["hand"] < 1e-4
    assert moved["thesis"] > 1e-2
    cfg = SimulationLoopConfig.for_hand(hand)
    assert cfg.command_max_age < SimulationLoopConfig().command_max_age  # T < 1 s per s


def test_command_fresh_is_the_younger_of_the_wall_timeout_and_the_sim_age(
        runner: InProcessRunner) -> None:
    loop = SimulationLoop(runner.sim, SimulationLoopConfig(command_max_age=0.05))
    # speed 0.1: 0.5 s wall is 0.05 s sim, both limits meet
    assert loop.command_fresh(0.5, 0.5, 0.1) and not loop.command_fresh(0.51, 0.5, 0.1)
    # speed 1.0: the sim age decides (a held command is open-loop torque for that long)
    assert loop.command_fresh(0.05, 0.5, 1.0) and not loop.command_fresh(0.06, 0.5, 1.0)
    # slowed far down: the wall timeout decides
    assert loop.command_fresh(0.4, 0.5, 0.01) and not loop.command_fresh(0.6, 0.5, 0.01)
    with pytest.raises(IpcError, match="command_max_age"):
        SimulationLoopConfig(command_max_age=0.0)
