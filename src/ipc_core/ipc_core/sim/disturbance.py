"""External wrench profiles on the object (what the ``disturbance`` node publishes).

All profiles are pure functions of time, so a run is reproducible and the in-process runner
and the node produce the same wrench at the same simulated time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..validation import fail, finite_vector, positive

PROFILES = ("none", "step", "impulse", "sine", "staircase")


@dataclass(frozen=True)
class WrenchProfile:
    """A wrench [force (3) N, torque (3) N m] as a function of time, palm frame at the COM.

    Attributes:
        kind: 'none', 'step', 'impulse', 'sine' or 'staircase'.
        wrench: the 6-vector used by step / impulse / sine (amplitude).
        start: time the profile starts [s].
        duration: impulse length [s].
        frequency: sine frequency [Hz].
        force_step: staircase force increment [N] (thesis: 20).
        torque_step: staircase torque increment [N m] (thesis: 3).
        step_time: staircase step length [s] (thesis: 0.7).
        steps_per_axis: staircase increments per axis before it moves to the next axis.
        rest_time: zero-wrench time between axes (lets the grasp settle back) [s].
    """

    kind: str = "none"
    wrench: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    start: float = 0.0
    duration: float = 0.01
    frequency: float = 1.0
    force_step: float = 20.0
    torque_step: float = 3.0
    step_time: float = 0.7
    steps_per_axis: int = 3
    rest_time: float = 0.7

    def __post_init__(self) -> None:
        owner = "WrenchProfile"
        if self.kind not in PROFILES:
            raise fail(owner, "kind", self.kind, f"one of {PROFILES}")
        finite_vector(owner, "wrench", self.wrench, 6)
        positive(owner, "start", self.start, allow_zero=True)
        positive(owner, "duration", self.duration)
        positive(owner, "frequency", self.frequency)
        positive(owner, "force_step", self.force_step, allow_zero=True)
        positive(owner, "torque_step", self.torque_step, allow_zero=True)
        positive(owner, "step_time", self.step_time)
        if not isinstance(self.steps_per_axis, int) or self.steps_per_axis < 1:
            raise fail(owner, "steps_per_axis", self.steps_per_axis, "an integer >= 1")
        positive(owner, "rest_time", self.rest_time, allow_zero=True)

    @property
    def staircase_axis_time(self) -> float:
        return self.steps_per_axis * self.step_time + self.rest_time

    @property
    def end_time(self) -> float:
        """When the profile is back to zero for good."""
        if self.kind == "staircase":
            return self.start + 6 * self.staircase_axis_time
        if self.kind in ("step", "sine"):
            return math.inf
        if self.kind == "impulse":
            return self.start + self.duration
        return 0.0

    def staircase_segment(self, t: float) -> tuple[int, int]:
        """(axis 0..5 with 0-2 force and 3-5 torque, increment count) at time t; (-1, 0) off."""
        tau = t - self.start
        if tau < 0.0:
            return -1, 0
        axis = int(tau // self.staircase_axis_time)
        if axis >= 6:
            return -1, 0
        within = tau - axis * self.staircase_axis_time
        level = int(within // self.step_time) + 1
        if level > self.steps_per_axis:
            return axis, 0
        return axis, level

    def __call__(self, t: float) -> NDArray[np.float64]:
        """The wrench at time ``t`` [s], shape (6,)."""
        out = np.zeros(6)
        if self.kind == "none" or t < self.start:
            return out
        w = np.asarray(self.wrench, dtype=float)
        if self.kind == "step":
            return w.copy()
        if self.kind == "impulse":
            return w.copy() if t < self.start + self.duration else out
        if self.kind == "sine":
            return w * math.sin(2.0 * math.pi * self.frequency * (t - self.start))
        axis, level = self.staircase_segment(t)
        if axis >= 0:
            out[axis] = level * (self.force_step if axis < 3 else self.torque_step)
        return out
