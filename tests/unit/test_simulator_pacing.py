"""The simulator's pacing decisions in the core (what the ``hand_sim`` node's timers run):
the lockstep wait (handshake, watchdog), the real-time stepping to a state time
(:meth:`SimulationLoop.advance_to`), the answer bookkeeping of
:class:`~ipc_core.loop.state_schedule.StateSchedule` and which tagged commands are taken."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ipc_core.loop.runner import InProcessRunner
from ipc_core.loop.simulation_loop import (
    HOLD,
    REPUBLISH,
    WAIT,
    SimulationLoop,
    SimulationLoopConfig,
    answer_matches,
)
from ipc_core.loop.state_schedule import UNANSWERED_KEPT, StateSchedule, StateScheduleConfig

DT = 656.25e-6  # the thesis hand's step


def _sim_loop(runner: InProcessRunner) -> SimulationLoop:
    runner.sim.reset()
    return SimulationLoop(runner.sim, SimulationLoopConfig())


# -- lockstep ----------------------------------------------------------------------------------
def test_command_wait_republishes_until_a_command_then_holds_after_the_timeout(
        runner: InProcessRunner) -> None:
    loop = _sim_loop(runner)
    handshake, timeout = 0.2, 0.5
    # no command ever: the handshake every period, never the watchdog (however long)
    assert loop.command_wait(0.1, handshake, timeout) == WAIT
    assert loop.command_wait(0.2, handshake, timeout) == REPUBLISH
    assert loop.command_wait(10.0, handshake, timeout) == REPUBLISH
    loop.command(np.zeros(loop.nj))
    # commanded: no re-publish; the hold once the timeout passed
    assert loop.command_wait(0.3, handshake, timeout) == WAIT
    assert loop.command_wait(0.5, handshake, timeout) == HOLD


def test_answer_matches_the_state_in_lockstep_and_earlier_states_in_real_time() -> None:
    state = 5_000_000
    assert answer_matches(state, state, lockstep=True)
    assert not answer_matches(state - 1, state, lockstep=True)  # a re-published state's
    assert not answer_matches(state + 1, state, lockstep=True)
    assert answer_matches(state, state, lockstep=False)
    assert answer_matches(state - 1, state, lockstep=False)  # still the latest command
    assert not answer_matches(state + 1, state, lockstep=False)  # a previous run's


# -- real time: advance_to ----------------------------------------------------------------------
def test_advance_to_steps_to_the_first_step_time_past_the_target_with_the_latest_command(
        runner: InProcessRunner) -> None:
    loop = _sim_loop(runner)
    sim = runner.sim
    sched = StateSchedule(StateScheduleConfig(DT, 500.0, 1.0))
    sched.restart(100.0, sim.time)
    tau = np.full(loop.nj, 0.05)
    loop.command(tau)
    wall = 100.0 + sched.config.wall_period
    target = sched.next_state(wall)
    assert target is not None
    n = loop.advance_to(target, True, sched, wall)
    # the first step time at or past the state's time, 1/500 s = 3.05 steps: 4 steps
    assert n == math.ceil(sched.config.period / DT) == 4
    assert sim.time >= target and sim.time - DT < target
    assert loop.steps == n and not loop.watchdog_active
    np.testing.assert_array_equal(sim.applied_torque[: loop.nj], tau)  # zero-order hold


def test_advance_to_holds_when_the_command_is_stale_and_stops_at_the_cap_or_the_limit(
        runner: InProcessRunner) -> None:
    loop = _sim_loop(runner)
    sim = runner.sim
    cfg = StateScheduleConfig(DT, 0.0, 1.0, max_steps_per_wake=7)
    sched = StateSchedule(cfg)
    sched.restart(0.0, sim.time)
    loop.command(np.zeros(loop.nj))
    far = sim.time + 100 * DT
    n = loop.advance_to(far, False, sched, 0.0, why="test: command too old")
    assert n == 7  # the cap
    assert loop.watchdog_active and loop.watchdog_trips == 1
    assert "test: command too old" in loop.health.fallbacks["watchdog_hold"].reason
    n = loop.advance_to(far, True, sched, 0.0, step_limit=9)
    assert n == 2 and loop.steps == 9  # none after the step limit


def test_advance_to_counts_the_steps_that_run_after_their_due_time(
        runner: InProcessRunner) -> None:
    loop = _sim_loop(runner)
    sim = runner.sim
    speed = 0.5
    sched = StateSchedule(StateScheduleConfig(DT, 0.0, speed, max_steps_per_wake=50))
    wall0, t0 = 3.0, sim.time
    sched.restart(wall0, t0)
    loop.command(np.zeros(loop.nj))
    step_wall = DT / speed
    wall = wall0 + 12.3 * step_wall  # the wake-up: 12.3 step periods after the restart
    n = loop.advance_to(t0 + 20 * DT - 1e-6 * DT, True, sched, wall)
    assert n == 20
    # step j (from t0 + j DT) is due when the wall clock reaches its end, wall0 +
    # (j + 1) step_wall; it is late when it runs more than a step period after that
    due = wall0 + (np.arange(n) + 1) * step_wall
    expected = int(np.count_nonzero(wall - due > step_wall))
    assert expected == 11  # j = 0 .. 10
    assert sched.late_steps == expected


# -- real time: the answers ---------------------------------------------------------------------
def test_answers_give_the_latency_of_the_first_answer_and_count_the_ones_in_time() -> None:
    sched = StateSchedule(StateScheduleConfig(DT, 0.0, 1.0))
    sched.restart(0.0, 0.0)
    wp = sched.config.wall_period
    outs = [(1000, 1.0 * wp), (2000, 2.0 * wp + 3e-6), (3000, 3.0 * wp)]
    sched.next_state(outs[0][1])
    sched.state_out(*outs[0])
    sched.answer(1000, 1000, outs[0][1] + 40e-6)  # in time
    sched.answer(1000, 1000, outs[0][1] + 90e-6)  # a second answer: not counted
    sched.next_state(outs[1][1])
    sched.state_out(*outs[1])
    sched.next_state(outs[2][1])
    sched.state_out(*outs[2])
    sched.answer(2000, 3000, outs[2][1] + 10e-6)  # state 2000's, after 3000 went out: late
    sched.answer(4000, 3000, 0.0)  # not a paced state
    assert sched.answered == 1 and sched.answer_latency.count == 2
    np.testing.assert_allclose(np.sort(sched.answer_latency.values()),
                               np.sort([40e-6, outs[2][1] + 10e-6 - outs[1][1]]), atol=1e-15)
    np.testing.assert_allclose(np.sort(sched.interval_error.values()),
                               np.sort([3e-6, 3e-6]), atol=1e-12)
    st = sched.figures(elapsed=2.0)
    assert st["states"] == 3 and st["answered"] == 1
    assert st["answered_fraction"] == pytest.approx(1 / 3)
    assert st["state_rate_hz"] == pytest.approx(1.5)
    assert st["latency_us"]["n"] == 2
    assert sched.figures(elapsed=0.0)["state_rate_hz"] == 0.0


def test_unanswered_states_are_bounded_oldest_first() -> None:
    sched = StateSchedule(StateScheduleConfig(DT, 0.0, 1.0))
    sched.restart(0.0, 0.0)
    n = UNANSWERED_KEPT + 10
    for j in range(n):
        sched.next_state((j + 1) * DT)
        sched.state_out(j, (j + 1) * DT)
    for j in range(10):
        sched.answer(j, n - 1, n * DT)  # dropped: no latency
    assert sched.answer_latency.count == 0
    sched.answer(10, n - 1, n * DT)  # the oldest kept
    assert sched.answer_latency.count == 1


def test_a_stall_longer_than_a_wake_up_can_catch_up_slips_and_keeps_the_state_grid(
        runner: InProcessRunner) -> None:
    """A wake-up 300 state periods late (the CI machine stalled hand_sim for 0.33 s) steps
    to the furthest state within ``max_steps_per_wake`` and publishes it on the grid; the
    schedule's wall origin moves by the rest, so the next wake-up a period later is due
    exactly one state further, and the states skipped and slipped add up."""
    loop = _sim_loop(runner)
    sim = runner.sim
    rate, cap = 1000.0, 50
    sched = StateSchedule(StateScheduleConfig(DT, rate, 1.0, max_steps_per_wake=cap))
    sched.restart(0.0, sim.time)
    t0 = sim.time
    loop.command(np.zeros(loop.nj))
    period = 1.0 / rate
    reach = sched.config.max_states_per_wake
    assert reach == math.floor(cap * DT / period)  # 32 states of 1 ms in 50 steps of 656 us
    published = []
    wall = 300.4 * period
    for _ in range(3):
        target = sched.next_state(wall)
        assert target is not None
        n = loop.advance_to(target, True, sched, wall)
        assert n <= cap and sim.time >= target  # the state was reached, within the cap
        sched.published_at(wall)
        published.append(sim.time - t0)
        wall += period
    k = np.floor(np.array(published) / period + 1e-6)
    past = np.array(published) - k * period
    assert np.all(past >= -1e-9) and np.all(past < DT)  # each the first step past its time
    np.testing.assert_array_equal(k, [reach, reach + 1, reach + 2])
    assert sched.skipped == reach - 1 and sched.slips == 1
    assert sched.slipped == pytest.approx((300 - reach) * period)
    assert sched.late == 1  # the slipped state was late; the two after it are on time
