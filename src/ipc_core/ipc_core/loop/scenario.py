"""Scenarios: what happens when during a run (desired-pose steps, wrenches, gravity switches,
normals dropouts).

A scenario is data, shared by the in-process runner and the ROS launcher, so both backends run
exactly the same experiment. Pose steps are absolute offsets from the initial virtual frame
pose, in the palm frame: position ``x_des = x_o(0) + translation`` and orientation
``R_des = Rot(rotation) R_o(0)`` with ``rotation`` a rotation vector [rad].
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..model.rotations import axis_angle_to_mat, mat_to_quat
from ..model.scales import HandScales, hand_scales
from ..sim.disturbance import WrenchProfile
from ..validation import fail, finite_vector, positive

if TYPE_CHECKING:
    from ..model.hand_description import HandDescription

#: how a pose step moves the desired pose: 'step' jumps at ``time``; 'min_jerk' moves from
#: the previous offset to this one over ``duration`` along a minimum-jerk path (the thesis's
#: object-level path planning: zero velocity and acceleration at both ends)
POSE_PROFILES = ("step", "min_jerk")


@dataclass(frozen=True)
class PoseStep:
    """From ``time`` on, the desired pose is offset by ``translation`` and ``rotation``.

    ``profile`` 'min_jerk' reaches the offset at ``time + duration`` instead, from the offset
    in force at ``time`` (see :func:`min_jerk`); 'step' (the default, the thesis's
    experiments) jumps to it at ``time``.
    """

    time: float
    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    profile: str = "step"
    duration: float = 0.0

    def __post_init__(self) -> None:
        positive("PoseStep", "time", self.time, allow_zero=True)
        finite_vector("PoseStep", "translation", self.translation, 3)
        finite_vector("PoseStep", "rotation", self.rotation, 3)
        if self.profile not in POSE_PROFILES:
            raise fail("PoseStep", "profile", self.profile, f"one of {POSE_PROFILES}")
        positive("PoseStep", "duration", self.duration, allow_zero=self.profile == "step")


def min_jerk(tau: float) -> float:
    """The minimum-jerk blend s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5, tau clipped to [0, 1]:
    s(0) = 0, s(1) = 1, and s', s'' vanish at both ends."""
    x = min(max(tau, 0.0), 1.0)
    return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))


def _rotvec_of(rot: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation vector of a rotation matrix (via its quaternion, w >= 0)."""
    q = mat_to_quat(rot)
    s = float(np.linalg.norm(q[1:]))
    if s < 1e-15:
        return 2.0 * q[1:]
    return q[1:] * (2.0 * np.arctan2(s, q[0]) / s)


def _rot_of(rotvec: NDArray[np.float64]) -> NDArray[np.float64]:
    angle = float(np.linalg.norm(rotvec))
    return np.eye(3) if angle == 0.0 else axis_angle_to_mat(rotvec / angle, angle)


def blend_offset(start: tuple[NDArray[np.float64], NDArray[np.float64]],
                 target: tuple[NDArray[np.float64], NDArray[np.float64]], s: float
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The offset a fraction ``s`` of the way from ``start`` to ``target`` ((translation,
    rotation vector) each): translation on the line, orientation on the geodesic of SO(3)
    (``Rot(r) = Rot(s w) Rot(r_start)`` with ``Rot(w) = Rot(r_target) Rot(r_start)^T``)."""
    t0, r0 = start
    t1, r1 = target
    r_start = _rot_of(r0)
    w = _rotvec_of(_rot_of(r1) @ r_start.T)
    return t0 + s * (t1 - t0), _rotvec_of(_rot_of(s * w) @ r_start)


@dataclass(frozen=True)
class NormalsDropout:
    """From ``start`` for ``duration`` seconds, finger ``finger``'s normal is reported invalid.

    A sensor failure played by the normals stage (the runner's extractor step and the
    ``surface_normals`` node alike), so the controller's degradation (normals held, then the
    IPC springs) is exercised identically in both backends.
    """

    finger: int
    start: float
    duration: float

    def __post_init__(self) -> None:
        if not (isinstance(self.finger, int) and self.finger >= 0):
            raise fail("NormalsDropout", "finger", self.finger, "an int >= 0")
        positive("NormalsDropout", "start", self.start, allow_zero=True)
        positive("NormalsDropout", "duration", self.duration)

    def covers(self, t: float) -> bool:
        """Whether the normals of the state at time ``t`` are dropped."""
        return self.start <= t < self.start + self.duration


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
        normals_dropouts: fingers whose normal the normals stage reports invalid, and when.
    """

    name: str
    duration: float
    pose_steps: tuple[PoseStep, ...] = ()
    wrench: WrenchProfile = field(default_factory=WrenchProfile)
    gravity_on_at: float | None = None
    compensation_on_at: float | None = None
    normals_dropouts: tuple[NormalsDropout, ...] = ()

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
                target = np.asarray(s.translation), np.asarray(s.rotation)
                if s.profile == "min_jerk" and t < s.time + s.duration:
                    translation, rotation = blend_offset(
                        (translation, rotation), target, min_jerk((t - s.time) / s.duration))
                else:
                    translation, rotation = target
        return translation, rotation

    @property
    def smooth_pose(self) -> bool:
        """Whether a pose step moves the desired pose between step times (the controller
        loop then evaluates :meth:`pose_offset` every tick)."""
        return any(s.profile != "step" for s in self.pose_steps)

    def dropped_fingers(self, t: float) -> tuple[int, ...]:
        """The fingers whose normal is dropped at time ``t`` (usually none)."""
        if not self.normals_dropouts:
            return ()
        return tuple(sorted({d.finger for d in self.normals_dropouts if d.covers(t)}))

    def event_times(self) -> list[float]:
        times = [s.time for s in self.pose_steps]
        times += [t for t in (self.gravity_on_at, self.compensation_on_at) if t is not None]
        for d in self.normals_dropouts:
            times += [d.start, d.start + d.duration]
        return sorted(times)


def apply_dropout(valid: NDArray[np.bool_], fingers: tuple[int, ...]) -> NDArray[np.bool_]:
    """``valid`` with the ``fingers`` cleared (a new array; ``valid`` itself when none)."""
    if not fingers:
        return valid
    out = np.array(valid, dtype=bool)
    out[[f for f in fingers if f < out.shape[0]]] = False
    return out


def parse_dropouts(flat: list[float]) -> tuple[NormalsDropout, ...]:
    """[finger, start, duration] * k -> NormalsDropouts (a ROS parameter's flat layout)."""
    if len(flat) % 3:
        raise fail("normals_dropouts", "length", len(flat),
                   "a multiple of 3 (finger, start, duration)")
    return tuple(NormalsDropout(int(flat[i]), float(flat[i + 1]), float(flat[i + 2]))
                 for i in range(0, len(flat), 3))


def parse_pose_steps(flat: list[float]) -> tuple[PoseStep, ...]:
    """[t, tx, ty, tz, rx, ry, rz] * k -> PoseSteps (a ROS parameter's flat layout)."""
    if len(flat) % 7:
        raise fail("pose_steps", "length", len(flat),
                   "a multiple of 7 (t, tx, ty, tz, rx, ry, rz)")
    return tuple(PoseStep(float(flat[i]), tuple(float(v) for v in flat[i + 1:i + 4]),
                          tuple(float(v) for v in flat[i + 4:i + 7]))
                 for i in range(0, len(flat), 7))


def node_parameters(scenario: Scenario) -> dict[str, dict[str, object]]:
    """The scenario as the explicit parameters of the nodes that play it (ROS-free).

    The inverse of what the nodes parse (``parse_pose_steps``, ``parse_dropouts``, the
    wrench profile's fields): the launcher hands a :class:`Scenario` that is not a built-in
    to the graph this way. Each node plays its own part: hand_sim the gravity switch, the
    controller the pose steps and the compensation switch, surface_normals the normals
    dropouts, disturbance the wrench.

    Returns:
        Node name -> parameter name -> value (floats, lists of floats, strings, bools).
    """
    from dataclasses import fields as dc_fields

    per: dict[str, dict[str, object]] = {
        "hand_sim": {}, "ipc_controller": {}, "surface_normals": {}, "disturbance": {}}
    if scenario.gravity_on_at is not None:
        per["hand_sim"]["gravity_on_at"] = float(scenario.gravity_on_at)
    for st in scenario.pose_steps:
        if st.profile != "step":  # the node's pose_steps layout carries steps only
            raise fail("Scenario", "pose_steps.profile", st.profile,
                       "'step' for the node graph (min_jerk plays in-process)")
    flat = [float(v) for st in scenario.pose_steps
            for v in (st.time, *st.translation, *st.rotation)]
    if flat:
        per["ipc_controller"]["pose_steps"] = flat
    if scenario.compensation_on_at is not None:
        per["ipc_controller"]["compensation_on_at"] = float(scenario.compensation_on_at)
    drops = [float(v) for d in scenario.normals_dropouts
             for v in (d.finger, d.start, d.duration)]
    if drops:
        per["surface_normals"]["normals_dropouts"] = drops
    for f in dc_fields(scenario.wrench):
        value = getattr(scenario.wrench, f.name)
        per["disturbance"][f.name] = ([float(v) for v in value]
                                      if isinstance(value, tuple) else value)
    return per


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
        # the fallbacks: finger 0's normal dropped for 50 steps of the thesis hand (the
        # start lies between two steps, so exactly 50 states are hit), then a pose step
        # large enough to saturate the joint torques
        "fallbacks": Scenario(
            "fallbacks", 0.5, (PoseStep(0.3, translation=(2.5 * tr, 0.0, 0.0)),),
            normals_dropouts=(NormalsDropout(0, 0.1001, 50 * 0.65625e-3),)),
    }


def scenario_by_name(name: str, length_unit: float = 1.0) -> Scenario:
    table = builtin_scenarios(length_unit)
    if name not in table:
        raise fail("scenario", "name", name, f"one of {sorted(table)}")
    return table[name]


# -- scenarios at a hand's scales ----------------------------------------------------------------
def scale_scenario(scenario: Scenario, scales: HandScales, times: bool = False) -> Scenario:
    """``scenario`` in the units of a hand with ``scales`` (``docs/units.md``).

    Translations scale with L, forces with M G, torques with M L G; rotations are angles
    and stay. Times stay too unless ``times``: the hand's own dynamics are faster by
    T = sqrt(L / G), so the thesis's event times and durations give it at least as long to
    settle, and every analysis window (the last 0.3 s of a step, the 0.2 s before
    compensation, the staircase's steady-state fractions) keeps its meaning. ``times``
    also scales every time by T (and the wrench frequency by 1 / T): the experiment of a
    dynamically similar hand, step for step.
    """
    if scales == HandScales():
        return scenario
    k = scales.time if times else 1.0
    steps = tuple(replace(s, time=k * s.time, duration=k * s.duration,
                          translation=tuple(scales.length * v for v in s.translation))
                  for s in scenario.pose_steps)
    w = scenario.wrench
    force, torque = scales.force, scales.torque
    wrench = replace(w, wrench=(*(force * v for v in w.wrench[:3]),
                                *(torque * v for v in w.wrench[3:])),
                     force_step=force * w.force_step, torque_step=torque * w.torque_step,
                     start=k * w.start, duration=k * w.duration, frequency=w.frequency / k,
                     step_time=k * w.step_time, rest_time=k * w.rest_time)

    def at(t: float | None) -> float | None:
        return None if t is None else k * t

    drops = tuple(replace(d, start=k * d.start, duration=k * d.duration)
                  for d in scenario.normals_dropouts)
    return replace(scenario, duration=k * scenario.duration, pose_steps=steps, wrench=wrench,
                   gravity_on_at=at(scenario.gravity_on_at),
                   compensation_on_at=at(scenario.compensation_on_at), normals_dropouts=drops)


def scenarios_for_hand(hand: HandDescription) -> dict[str, Scenario]:
    """The built-in scenarios (:func:`builtin_scenarios`, thesis units) at ``hand``'s
    scales (:func:`scale_scenario`); the thesis hand's are the built-in ones."""
    scales = hand_scales(hand)
    return {name: scale_scenario(s, scales) for name, s in builtin_scenarios().items()}
