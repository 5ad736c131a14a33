"""Real-time pacing of a simulator that streams its state like a hand driver (message-free).

A ros2_control hand publishes its joint state at a fixed rate and applies the last effort
command until the next one arrives. :class:`StateSchedule` gives a real-time simulator the
same behaviour:

* **States on an absolute schedule.** State j is due at the wall time
  ``wall0 + j * period / speed`` (``period`` = ``1 / state_rate``, or the physics timestep
  when ``state_rate`` is 0: a state at every step). Due times are computed from ``wall0``,
  never from the previous wake-up, so a late wake-up does not shift the states after it
  (no drift).
* **The physics stepped in between.** For state j the simulator steps (with the latest
  command held: zero-order hold) until its time reaches the state's sim time
  ``sim0 + j * period``, then publishes the state it reached (stamped with its own time,
  less than one timestep after the nominal one).
* **A late wake-up publishes the latest due state only**: the states skipped on the way
  are counted (``skipped``); a state published more than one period after its due time
  is counted late.

* **Fallen behind**: a wake-up steps at most ``max_steps_per_wake`` physics steps. When
  the latest due state is further away in sim time, the schedule steps to the furthest
  state it can reach and moves ``wall0`` forward by the rest (``slipped``, in sim
  seconds): the sim falls behind the wall clock, the states stay on their grid
  ``sim0 + j * period`` and none is published off it.
* **Late steps**: a physics step is due when the wall clock reaches its end time
  (:meth:`StateSchedule.step_late`); the steps run after that are counted
  (``late_steps``).
* **Answers**: each paced state waits for its command (:meth:`StateSchedule.state_out`,
  :meth:`StateSchedule.answer`): the latency of the first answer to a state, and whether it
  came before the next state went out (``answered``).

No clock is read: the caller passes the wall time (``time.monotonic()`` in the node).
:class:`TimingStats` keeps the figures the node reports (publication interval error, the
latency of the answers) in bounded ring buffers; :meth:`StateSchedule.figures` sums them up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..validation import fail, positive

__all__ = ["StateScheduleConfig", "StateSchedule", "TimingStats", "summary_us"]

# a wake-up this fraction of a period before a due time counts as that state's: timers
# fire with a phase of their own, and a state a little early is better than one period late
EARLY_FRACTION = 0.25
TIME_SLACK = 1e-6  # [timesteps]: a sim time this close below a state time has reached it
UNANSWERED_KEPT = 1024  # recent states whose answer latency can still be taken


@dataclass(frozen=True)
class StateScheduleConfig:
    """Settings of :class:`StateSchedule` (validated).

    Attributes:
        timestep: physics step [s], > 0.
        state_rate: states per sim second [Hz], >= 0; 0 = a state at every physics step.
        speed: sim seconds per wall second, > 0.
        max_steps_per_wake: physics steps one wake-up may run (>= 1, and enough for one
            state period); a state further away is not caught up: the schedule slips.
    """

    timestep: float
    state_rate: float = 0.0
    speed: float = 1.0
    max_steps_per_wake: int = 50

    def __post_init__(self) -> None:
        o = "StateScheduleConfig"
        positive(o, "timestep", self.timestep)
        positive(o, "state_rate", self.state_rate, allow_zero=True)
        positive(o, "speed", self.speed)
        if self.state_rate * self.timestep > 1.0 + 1e-9:
            raise fail(o, "state_rate", self.state_rate,
                       f"<= the physics rate 1/timestep = {1.0 / self.timestep:.6g} Hz "
                       "(a state needs a step of its own), or 0")
        if not (isinstance(self.max_steps_per_wake, int) and self.max_steps_per_wake >= 1):
            raise fail(o, "max_steps_per_wake", self.max_steps_per_wake, "an int >= 1")
        if self.max_steps_per_wake * self.timestep < self.period * (1.0 - 1e-9):
            raise fail(o, "max_steps_per_wake", self.max_steps_per_wake,
                       f">= one state period in steps ({self.period / self.timestep:.6g})")

    @property
    def period(self) -> float:
        """Sim time between two states [s]."""
        return 1.0 / self.state_rate if self.state_rate > 0 else self.timestep

    @property
    def wall_period(self) -> float:
        """Wall time between two states [s]."""
        return self.period / self.speed

    @property
    def max_states_per_wake(self) -> int:
        """The most state periods one wake-up can step over in ``max_steps_per_wake``
        steps (each state is the first step at or past its time: at most
        ``ceil(j * period / timestep)`` steps for j periods)."""
        return max(1, int(math.floor(self.max_steps_per_wake * self.timestep / self.period
                                     + 1e-9)))


class StateSchedule:
    """When to step and when to publish (see the module docstring).

    Args:
        config: the settings.
    """

    def __init__(self, config: StateScheduleConfig) -> None:
        self.config = config
        self.wall0 = 0.0
        self.sim0 = 0.0
        self.index = 0  # the last state published (0: the one at sim0)
        self.skipped = 0
        self.late = 0
        self.published = 0
        self._skipping = 0  # skipped on the way to the state being stepped to
        self._slipping = False  # the state being stepped to is one the schedule slipped to
        self.slipped = 0.0  # sim seconds the schedule fell behind the wall clock
        self.slips = 0  # wake-ups that could not catch up
        self.late_steps = 0  # physics steps run after their due wall time
        self.interval_error = TimingStats()  # |publication interval - period| [s]
        self.answer_latency = TimingStats()  # state published -> its command received [s]
        self.answered = 0  # paced states whose command arrived before the next state
        self._unanswered: dict[int, float] = {}  # stamp -> publication of recent states
        self._last_out = -math.inf  # publication wall time of the latest paced state

    def set_config(self, config: StateScheduleConfig, wall: float, sim_time: float) -> None:
        """New settings (speed, rate) from now on: the schedule restarts at (wall, sim_time)."""
        self.config = config
        self.restart(wall, sim_time)

    def restart(self, wall: float, sim_time: float) -> None:
        """State 0 is the one at ``sim_time``, due (and taken as published) at ``wall``."""
        self.wall0 = float(wall)
        self.sim0 = float(sim_time)
        self.index = 0
        self._skipping = 0
        self._slipping = False

    def due_index(self, wall: float) -> int:
        """The latest state due at ``wall`` (a wake-up a little early counts)."""
        c = self.config
        return int(math.floor((wall - self.wall0) / c.wall_period + EARLY_FRACTION))

    def due_wall(self, index: int) -> float:
        """The wall time state ``index`` is due."""
        return self.wall0 + index * self.config.wall_period

    def state_time(self, index: int) -> float:
        """The nominal sim time of state ``index``."""
        return self.sim0 + index * self.config.period

    def next_state(self, wall: float) -> float | None:
        """The sim time to step to for the state due at ``wall``, or None when no new
        state is due yet. Call :meth:`published_at` after publishing it: the states skipped
        on the way are counted then (not when the run ended before the state went out).
        """
        j = self.due_index(wall)
        if j <= self.index:
            return None
        reach = self.index + self.config.max_states_per_wake
        self._slipping = j > reach
        if self._slipping:  # too far behind to catch up: fall behind the wall clock
            behind = j - reach
            self.wall0 += behind * self.config.wall_period
            self.slipped += behind * self.config.period
            self.slips += 1
            j = reach
        self._skipping = j - self.index - 1
        self.index = j
        # the first step time at or past the nominal time (slack for the float sum of steps)
        return self.state_time(j) - TIME_SLACK * self.config.timestep

    def published_at(self, wall: float) -> None:
        """The state of the last :meth:`next_state` went out at ``wall``."""
        self.published += 1
        self.skipped += self._skipping
        self._skipping = 0
        if self._slipping or wall - self.due_wall(self.index) > self.config.wall_period:
            self.late += 1
        self._slipping = False

    def step_late(self, wall: float, sim_time: float) -> bool:
        """Whether the physics step starting at ``sim_time`` runs late at ``wall``: a step
        is due when the wall clock reaches its end time."""
        c = self.config
        step_wall = c.timestep / c.speed
        due0 = self.wall0 + step_wall - self.sim0 / c.speed
        return wall - (due0 + sim_time / c.speed) > step_wall

    # -- the answers -------------------------------------------------------------------------
    def state_out(self, ns: int, wall: float) -> None:
        """The state of the last :meth:`next_state`, stamped ``ns``, went out at ``wall``:
        :meth:`published_at`, its publication interval, and it awaits its answer."""
        self.published_at(wall)
        pending = self._unanswered
        pending[ns] = wall
        if len(pending) > UNANSWERED_KEPT:
            del pending[next(iter(pending))]  # the oldest: never answered
        if self._last_out > -math.inf:
            self.interval_error.add(abs(wall - self._last_out - self.config.wall_period))
        self._last_out = wall

    def answer(self, ns: int, latest_ns: int, wall: float) -> None:
        """A command answering the state stamped ``ns`` arrived at ``wall`` while the latest
        state out is stamped ``latest_ns``: the first answer to a paced state gives its
        latency; it counts as answered when it came before the next state went out."""
        t_pub = self._unanswered.pop(ns, None)
        if t_pub is not None:
            self.answer_latency.add(wall - t_pub)
            if ns == latest_ns:
                self.answered += 1

    def figures(self, elapsed: float, window: int | None = None) -> dict[str, Any]:
        """State rate (over ``elapsed`` wall s), late and skipped states, the publication
        interval error and the answers.

        Args:
            elapsed: the wall time the states were published over [s] (0: no rate).
            window: summarize only the latest ``window`` samples (None: all kept).
        """
        c = self.config
        n = self.published
        return {"state_rate_set_hz": c.state_rate, "state_period_s": c.period,
                "states": n, "state_rate_hz": n / elapsed if elapsed > 0 else 0.0,
                "late_states": self.late, "skipped_states": self.skipped,
                "slipped_s": self.slipped, "slips": self.slips,
                "interval_error_us": self.interval_error.summary_us(window),
                "answered": self.answered,
                "answered_fraction": self.answered / n if n else 0.0,
                "latency_us": self.answer_latency.summary_us(window)}

    def diagnostics(self, elapsed: float, window: int = 4096) -> dict[str, Any]:
        """:meth:`figures` of the latest ``window`` samples as /diagnostics values (a
        bounded window: cheap every period)."""
        st = self.figures(elapsed, window)
        ie, lat = st["interval_error_us"], st["latency_us"]
        return {"state_rate_hz": f"{st['state_rate_hz']:.1f}",
                "late_states": st["late_states"], "skipped_states": st["skipped_states"],
                "slipped_s": f"{st['slipped_s']:.4f}",
                "jitter_median_us": ie["median"], "jitter_p99_us": ie["p99"],
                "jitter_max_us": ie["max"],
                "answered_fraction": f"{st['answered_fraction']:.4f}",
                "latency_median_us": lat["median"], "latency_p99_us": lat["p99"],
                "latency_max_us": lat["max"]}


def summary_us(values: np.ndarray) -> dict[str, float]:
    """median, p99 and max of ``values`` [s] in microseconds (NaN when empty)."""
    if values.size == 0:
        return {"median": math.nan, "p99": math.nan, "max": math.nan, "n": 0}
    us = values * 1e6
    return {"median": round(float(np.median(us)), 1),
            "p99": round(float(np.percentile(us, 99)), 1),
            "max": round(float(us.max()), 1), "n": int(values.size)}


class TimingStats:
    """The most recent ``capacity`` samples of a duration [s] (a ring buffer).

    Args:
        capacity: samples kept (the summary covers the latest ones).
    """

    def __init__(self, capacity: int = 1 << 17) -> None:
        if capacity < 1:
            raise fail("TimingStats", "capacity", capacity, ">= 1")
        self._buf = np.empty(capacity)
        self.count = 0  # samples ever added

    def add(self, seconds: float) -> None:
        self._buf[self.count % self._buf.size] = seconds
        self.count += 1

    def clear(self) -> None:
        self.count = 0

    def values(self, window: int | None = None) -> np.ndarray:
        """The kept samples, or the latest ``window`` of them (in no particular order)."""
        size = self._buf.size
        kept = min(self.count, size)
        if window is None or window >= kept:
            return self._buf[:kept].copy()
        end = self.count % size
        idx = np.arange(end - window, end) % size
        return self._buf[idx]

    def summary_us(self, window: int | None = None) -> dict[str, float]:
        """median, p99, max [us] and n of the kept samples (or the latest ``window``)."""
        return summary_us(self.values(window))
