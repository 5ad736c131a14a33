"""The real-time state schedule (ipc_core.loop.state_schedule) against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ipc_core.errors import ConfigError
from ipc_core.loop.state_schedule import (
    StateSchedule,
    StateScheduleConfig,
    TimingStats,
    summary_us,
)

DT = 656.25e-6  # the thesis hand's step


def _drive(sched: StateSchedule, wakes: list[float], t0: float = 0.0) -> list[float]:
    """Step a stand-in simulation of step DT as the node does; the sim time of each state."""
    t, n, out = t0, 0, []
    for w in wakes:
        target = sched.next_state(w)
        if target is None:
            continue
        while t < target:
            n += 1
            t = t0 + n * DT
        sched.published_at(w)
        out.append(t)
    return out


def test_state_at_every_step_when_rate_is_zero_and_no_drift_under_jitter() -> None:
    cfg = StateScheduleConfig(DT, 0.0, 1.0)
    sched = StateSchedule(cfg)
    sched.restart(10.0, 0.0)
    rng = np.random.default_rng(3)
    n = 5000
    # every wake-up late by up to half a period: a relative (wake-to-wake) schedule would
    # drift by the sum of the delays, the absolute one keeps state j at j * DT
    delays = rng.uniform(0.0, 0.5 * DT, n)
    wakes = [10.0 + (j + 1) * DT + d for j, d in enumerate(delays)]
    times = _drive(sched, wakes)
    assert len(times) == n
    np.testing.assert_allclose(times, DT * np.arange(1, n + 1), rtol=0, atol=1e-12)
    assert sched.skipped == 0 and sched.late == 0 and sched.published == n


def test_state_rate_publishes_the_first_step_past_each_state_time() -> None:
    rate = 1000.0
    sched = StateSchedule(StateScheduleConfig(DT, rate, 1.0))
    sched.restart(0.0, 0.0)
    wakes = [(j + 1) / rate + 1e-6 for j in range(3000)]
    times = np.array(_drive(sched, wakes))
    nominal = np.arange(1, 3001) / rate
    expected = np.ceil(nominal / DT - 1e-6) * DT  # the first step time at or past T
    np.testing.assert_allclose(times, expected, rtol=0, atol=1e-12)
    assert np.all(times - nominal >= -1e-12) and np.all(times - nominal < DT)
    assert sched.published == 3000


def test_late_wakeup_publishes_the_latest_state_and_counts_the_skipped() -> None:
    sched = StateSchedule(StateScheduleConfig(DT, 0.0, 0.5))  # half speed: wall period 2 DT
    sched.restart(0.0, 1.0)
    wp = sched.config.wall_period
    assert wp == pytest.approx(2 * DT)
    assert sched.next_state(0.5 * wp) is None  # nothing due yet
    target = sched.next_state(3.6 * wp)  # states 1, 2 skipped, 3 due
    assert target == pytest.approx(1.0 + 3 * DT)
    sched.published_at(3.6 * wp)
    assert sched.skipped == 2 and sched.late == 0
    assert sched.next_state(3.7 * wp) is None
    sched.next_state(5.5 * wp)  # state 4 skipped; state 5 due at 5 wp, out at 6 wp + a bit
    sched.published_at(6.0 * wp + 1e-6)
    assert sched.skipped == 3 and sched.late == 1
    # a wake-up a little early counts as the due state's
    assert sched.next_state(6.0 * wp - 0.1 * wp) is not None and sched.index == 6


def test_schedule_config_names_the_bad_field() -> None:
    with pytest.raises(ConfigError, match="timestep"):
        StateScheduleConfig(0.0)
    with pytest.raises(ConfigError, match="state_rate"):
        StateScheduleConfig(DT, -1.0)
    with pytest.raises(ConfigError, match="state_rate"):
        StateScheduleConfig(DT, 2000.0)  # above the 1524 Hz physics rate
    with pytest.raises(ConfigError, match="speed"):
        StateScheduleConfig(DT, 0.0, math.inf)
    with pytest.raises(ConfigError, match="max_steps_per_wake"):
        StateScheduleConfig(DT, 0.0, 1.0, 0)
    with pytest.raises(ConfigError, match="max_steps_per_wake"):  # 3.05 steps a state
        StateScheduleConfig(DT, 500.0, 1.0, 3)


def test_timing_stats_summary_is_numpy_percentiles_of_the_kept_window() -> None:
    rng = np.random.default_rng(5)
    x = rng.exponential(1e-4, 1000)
    ts = TimingStats(capacity=600)
    for v in x:
        ts.add(float(v))
    assert ts.count == 1000
    np.testing.assert_allclose(np.sort(ts.values()), np.sort(x[-600:]))
    np.testing.assert_allclose(np.sort(ts.values(window=250)), np.sort(x[-250:]))
    got = ts.summary_us(window=250)
    assert got["n"] == 250
    assert got["median"] == pytest.approx(1e6 * np.median(x[-250:]), abs=0.06)
    assert got["p99"] == pytest.approx(1e6 * np.percentile(x[-250:], 99), abs=0.06)
    assert got["max"] == pytest.approx(1e6 * x[-250:].max(), abs=0.06)
    assert math.isnan(summary_us(np.empty(0))["median"])
