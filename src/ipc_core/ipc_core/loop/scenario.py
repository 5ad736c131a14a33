"""Scenarios: what happens when during a run (desired-pose steps, wrenches, gravity switches).

A scenario is data, shared by the in-process runner and the ROS launcher, so both backends run
exactly the same experiment. Pose steps are absolute offsets from the initial virtual frame
pose, in the palm frame: position ``x_des = x_o(0) + translation`` and orientation
``R_des = Rot(rotation) R_o(0)`` with ``rotation`` a rotation vector [rad].
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..model.rotations import axis_angle_to_mat
from ..sim.disturbance import WrenchProfile
from ..validation import fail, finite_vector, positive


@dataclass(frozen=True)
class PoseStep:
    """From ``time`` on, the desired pose is offset by ``translation`` and ``rotation``."""

    time: float
    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        positive("PoseStep", "time", self.time, allow_zero=True)
        finite_vector("PoseStep", "translation", self.translation, 3)
        finite_vector("PoseStep", "rotation", self.rotation, 3)


@dataclass(frozen=True)
class Scenario:
    """One experiment.

    Attributes:
        name: identifier, used for output file names.
        duration: simulated time [s].
        pose_steps: desired-pose offsets, sorted by time.
        wrench: external wrench profile on the object.
        gravity_on_at: time object gravity is switched on [s], None = never.
        compensation_on_at: time gravity compensation is switched on [s], None = never.
    """

    name: str
    duration: float
    pose_steps: tuple[PoseStep, ...] = ()
    wrench: WrenchProfile = field(default_factory=WrenchProfile)
    gravity_on_at: float | None = None
    compensation_on_at: float | None = None

    def __post_init__(self) -> None:
        positive("Scenario", "duration", self.duration)
        times = [s.time for s in self.pose_steps]
        if times != sorted(times):
            raise fail("Scenario", "pose_steps", times, "sorted by time")
        for fld in ("gravity_on_at", "compensation_on_at"):
            value = getattr(self, fld)
            if value is not None:
                positive("Scenario", fld, value, allow_zero=True)

    def pose_offset(self, t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(translation, rotation vector) in force at time t."""
        translation, rotation = np.zeros(3), np.zeros(3)
        for s in self.pose_steps:
            if s.time <= t:
                translation, rotation = np.asarray(s.translation), np.asarray(s.rotation)
        return translation, rotation

    def event_times(self) -> list[float]:
        times = [s.time for s in self.pose_steps]
        times += [t for t in (self.gravity_on_at, self.compensation_on_at) if t is not None]
        return sorted(times)


def desired_pose(pos0: NDArray[np.float64], rot0: NDArray[np.float64],
                 translation: NDArray[np.float64], rotation: NDArray[np.float64]
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Offset the initial frame pose (pos0, rot0) by a translation and a rotation vector."""
    angle = float(np.linalg.norm(rotation))
    rot = rot0 if angle == 0.0 else axis_angle_to_mat(rotation / angle, angle) @ rot0
    return pos0 + translation, rot


def builtin_scenarios(length_unit: float = 1.0) -> dict[str, Scenario]:
    """The thesis's experiments (section 4.2-4.5) and the demo, scaled to the hand's units."""
    tr = 0.40 * length_unit
    steps_rotz = (PoseStep(0.1, rotation=(0.0, 0.0, 0.6)),)
    steps_tranx = (PoseStep(0.1, translation=(tr, 0.0, 0.0)),)
    staircase = WrenchProfile(kind="staircase", start=0.2, force_step=20.0 * length_unit,
                              torque_step=3.0 * length_unit ** 2)
    return {
        "hold": Scenario("hold", 10.0),
        "rotz": Scenario("rotz", 3.0, steps_rotz),
        "tranx": Scenario("tranx", 3.0, steps_tranx),
        # rotz(0.6) from the initial grasp, then tranx(0.40) from the initial grasp
        "demo": Scenario("demo", 6.0, (PoseStep(0.2, rotation=(0.0, 0.0, 0.6)),
                                       PoseStep(2.6, translation=(tr, 0.0, 0.0)))),
        "staircase": Scenario("staircase", 0.2 + 6 * staircase.staircase_axis_time + 0.3,
                              wrench=staircase),
        "gravity": Scenario("gravity", 2.5, gravity_on_at=0.3, compensation_on_at=1.3),
    }


def scenario_by_name(name: str, length_unit: float = 1.0) -> Scenario:
    table = builtin_scenarios(length_unit)
    if name not in table:
        raise fail("scenario", "name", name, f"one of {sorted(table)}")
    return table[name]
