"""The controller's per-tick policy, message-free: one :meth:`ControllerLoop.step` per state.

The in-process runner and the ``ipc_controller`` node run this same object, so the two
backends agree by construction, fallbacks included. One tick, for the joint state stamped
``ns`` (sim time in integer nanoseconds, the stamp a ROS message carries):

1. **Reset detection**: a stamp older than the last answered one means the simulator was
   reset: the normals, the initial frame and the desired pose are forgotten.
2. **Normals pairing** (:class:`~ipc_core.loop.sensor_buffer.SensorBuffer`), offered with
   :meth:`ControllerLoop.offer_normals`: ``sensor_pairing = "exact"`` (lockstep): the
   normals of the previous state (the state's own at the first tick); the latest earlier
   cloud if that one is missing. ``"latest"`` (real time): the latest cloud not newer than
   the state, paired if at most ``sensor_max_age`` older; an older one is stale (the
   degradation below). In ``latest`` the initial frame captured before any paired normals
   is captured again at the first tick that has them (the normals move the contact points
   the frame is built from).
3. **Scenario playback** at ``t = ns * 1e-9``: the desired pose (initial virtual frame +
   the scenario's offset, until :meth:`ControllerLoop.set_desired` overrides it) and the
   gravity-compensation switch. With ``object_feedback``
   (:mod:`~ipc_core.loop.object_feedback`), the desired pose is then shifted by the filtered
   offset of the virtual frame from the frame the tracked object carries (the object poses
   offered with :meth:`ControllerLoop.offer_object_pose`, paired as the normals are).
4. **Normals degradation** (IPC-IF): fresh normals; else the last valid ones
   (``normals_held``, ``contact_lost`` naming the invalid fingers) for ``normals_max_age``;
   then the IPC springs (``ipc_springs``: the controller forgets the held normals).
5. **The control law** (:class:`~ipc_core.control.controller.IpcController`).
6. **Safety**: the hold fallback (:func:`~ipc_core.control.safety.hold_torque`) when the
   law raises, its output is not finite, the virtual frame is near-singular or cond(M) is
   too large; the torque saturation report; the fingertip-force limit.

**Waiting for the normals** (``exact`` pairing): a state whose normals have not arrived is
held back (:meth:`ControllerLoop.wait_for_normals`) for ``normals_timeout`` wall seconds
while a normals publisher exists; at the first state of a run, whose normals decide the
initial frame, :meth:`ControllerLoop.wait_expired` keeps waiting ``NORMALS_DISCOVERY_WAIT``
for a normals node to be discovered, and up to ``first_normals_timeout`` once one is. Then
the tick takes the latest earlier normals.

Between ticks, :meth:`ControllerLoop.state_timed_out` (the age of the last state, measured
by the caller: wall seconds in real time; :meth:`ControllerLoop.safe_stop_due` from the
wall time of the last new state) starts the ``state_timeout`` fallback (an ERROR on
``/diagnostics``) and :meth:`ControllerLoop.safe_command` gives the command that makes the
hand safe (``safe_command``): the next state ends the fallback.

:meth:`ControllerLoop.after_tick` does the work that may wait until the command is out
(the cond(M) check every ``inertia_check_every`` ticks, whose hold applies from the next
tick). Fallback transitions and warnings go to :attr:`ControllerLoop.health` and to an
optional ``notify(level, key, text)`` callback (the node's logger); no clock is read.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import mujoco
import numpy as np
from numpy.typing import NDArray

from ..control.controller import ControlOutput, IpcController
from ..control.controller_config import ControllerConfig
from ..control.safety import (
    FingerJoints,
    hold_torque,
    inertia_condition,
    limit_tip_forces,
    saturate_torques,
    tick_guard,
)
from ..errors import IpcError
from ..io.health import ERROR_FALLBACKS, Health
from ..io.input_checks import OK, CheckResult
from ..model.hand_description import HandDescription
from ..model.rotations import mat_to_quat
from ..model.scales import hand_scales
from ..validation import fail, positive
from .object_feedback import ObjectPoseFeedback
from .scenario import Scenario, desired_pose
from .sensor_buffer import PAIRINGS, SensorBuffer

__all__ = ["ControllerLoopConfig", "ControllerLoop", "TickResult", "Normals",
           "default_tip_force_limit", "SAFE_COMMANDS", "NORMALS_DISCOVERY_WAIT"]

#: (points (N, 3), outward normals (N, 3), valid (N,)) of one normals cloud
Normals = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]
Notify = Callable[[str, str, str], None]

_TIME_EPS = 1e-12  # an event at t fires at the state stamped t (float rounding of t)

#: what :meth:`ControllerLoop.safe_command` commands: the hold law at the last state (its
#: gravity torques), zero torques, or nothing (no safe stop: a lockstep simulator steps only
#: on the controller's answers)
SAFE_COMMANDS = ("gravity_hold", "zero", "none")

#: [wall s] at the first state, how long a normals node that is not discovered yet is waited
#: for (without one, the run starts on the IPC springs after this)
NORMALS_DISCOVERY_WAIT = 1.0
PUBLISHER_CHECK_PERIOD = 1.0  # [wall s] between two counts of the normals publishers


def default_tip_force_limit(hand: HandDescription) -> float:
    """The fingertip force limit [N] of a hand: its ``tip_force_limit`` (the DLR Hand II's
    30 N), else 1000 thesis force units carried over by its scales (far above any grasp
    force: a guard against absurd commands)."""
    if hand.tip_force_limit is not None:
        return hand.tip_force_limit
    return 1000.0 * hand_scales(hand).force


@dataclass(frozen=True)
class ControllerLoopConfig:
    """The policy settings of :class:`ControllerLoop` (validated).

    Attributes:
        scenario: the pose steps and the compensation switch to play (the rest of a
            scenario belongs to the simulation and the normals stage).
        normals_max_age: IPC-IF: hold the last valid normals at most this long [sim s],
            then fall back to the IPC springs, > 0.
        hold_kp: hold-fallback stiffness [N m/rad], >= 0.
        hold_kd: hold-fallback damping [N m s/rad], >= 0.
        tip_force_limit: fingertip force limit [N], > 0 (inf = off).
        min_frame_conditioning: hold when the virtual frame's conditioning is below, [0, 1).
        max_inertia_condition: hold when cond(M) exceeds this, > 1.
        inertia_check_every: ticks between two cond(M) checks, >= 1 (an eigen-decomposition
            of the 4N x 4N mass matrix costs about as much as a control tick; M changes
            with the posture, slowly at the tick rate: 50 ticks are 33 ms of the thesis
            hand).
        sensor_pairing: how the normals pair with a state, one of :data:`~ipc_core.loop.
            sensor_buffer.PAIRINGS`: ``exact`` (lockstep, deterministic) or ``latest``
            (real time: the latest not newer than the state within ``sensor_max_age``).
        sensor_max_age: ``latest``: the oldest normals [s of the stamps' clock] that still
            pair with a state, > 0 (the default 0.1 s: three frames of a 30 Hz tracker).
        state_timeout: the age of the last state [s, as the caller measures it: wall time
            in real time] beyond which the hand is put in the safe command, > 0 (the
            default 0.5 s, the simulator's command timeout: a stopped driver is caught, a
            scheduling stall of a loaded machine is not taken for one).
        safe_command: one of :data:`SAFE_COMMANDS`.
        normals_timeout: ``exact``: how long [wall s] a state waits for its normals, >= 0
            (0: never).
        first_normals_timeout: ``exact``: how long [wall s] the first state of a run waits
            for its normals once a normals publisher is discovered, >= 0 (the normals
            node's subscriptions may still be matching; a lockstep simulator re-publishes
            the state meanwhile).
        max_desired_offset: the farthest a desired pose from outside may be from the
            initial virtual frame [length unit], > 0 (inf = any).
        object_feedback: correct the desired pose by the tracked object's rolling offset
            from the virtual frame (:mod:`~ipc_core.loop.object_feedback`; the object poses
            come with :meth:`ControllerLoop.offer_object_pose`, paired with the state as the
            normals are). Off by default: the thesis's controller.
        object_feedback_time_constant: the offset's low-pass time constant [sim s], > 0.
        object_feedback_max_translation: the largest position correction [length unit], > 0.
        object_feedback_max_rotation: the largest orientation correction [rad], > 0.
    """

    scenario: Scenario = field(default_factory=lambda: Scenario("topic", 1.0))
    normals_max_age: float = 0.5
    hold_kp: float = 50.0
    hold_kd: float = 2.0
    tip_force_limit: float = 1000.0
    min_frame_conditioning: float = 0.02
    max_inertia_condition: float = 1.0e6
    inertia_check_every: int = 50
    sensor_pairing: str = "exact"
    sensor_max_age: float = 0.1
    state_timeout: float = 0.5
    safe_command: str = "gravity_hold"
    normals_timeout: float = 0.05
    first_normals_timeout: float = 5.0
    max_desired_offset: float = math.inf
    object_feedback: bool = False
    object_feedback_time_constant: float = 0.02
    object_feedback_max_translation: float = 0.05
    object_feedback_max_rotation: float = 0.1

    def __post_init__(self) -> None:
        o = "ControllerLoopConfig"
        if not isinstance(self.scenario, Scenario):
            raise fail(o, "scenario", self.scenario, "a Scenario")
        positive(o, "normals_max_age", self.normals_max_age)
        positive(o, "hold_kp", self.hold_kp, allow_zero=True)
        positive(o, "hold_kd", self.hold_kd, allow_zero=True)
        if not self.tip_force_limit > 0:
            raise fail(o, "tip_force_limit", self.tip_force_limit, "> 0 (inf = off)")
        if not 0.0 <= self.min_frame_conditioning < 1.0:
            raise fail(o, "min_frame_conditioning", self.min_frame_conditioning, "in [0, 1)")
        if not (math.isfinite(self.max_inertia_condition) and self.max_inertia_condition > 1):
            raise fail(o, "max_inertia_condition", self.max_inertia_condition, "finite, > 1")
        if not (isinstance(self.inertia_check_every, int) and self.inertia_check_every >= 1):
            raise fail(o, "inertia_check_every", self.inertia_check_every, "an int >= 1")
        if self.sensor_pairing not in PAIRINGS:
            raise fail(o, "sensor_pairing", self.sensor_pairing, f"one of {PAIRINGS}")
        positive(o, "sensor_max_age", self.sensor_max_age)
        positive(o, "state_timeout", self.state_timeout)
        if self.safe_command not in SAFE_COMMANDS:
            raise fail(o, "safe_command", self.safe_command, f"one of {SAFE_COMMANDS}")
        positive(o, "normals_timeout", self.normals_timeout, allow_zero=True)
        positive(o, "first_normals_timeout", self.first_normals_timeout, allow_zero=True)
        if not self.max_desired_offset > 0:
            raise fail(o, "max_desired_offset", self.max_desired_offset, "> 0 (inf = any)")
        if not isinstance(self.object_feedback, bool):
            raise fail(o, "object_feedback", self.object_feedback, "a bool")
        positive(o, "object_feedback_time_constant", self.object_feedback_time_constant)
        positive(o, "object_feedback_max_translation", self.object_feedback_max_translation)
        positive(o, "object_feedback_max_rotation", self.object_feedback_max_rotation)

    @classmethod
    def for_hand(cls, hand: HandDescription, **changes: object) -> ControllerLoopConfig:
        """The defaults for ``hand``, with ``changes``: its fingertip force limit, and the
        hold gains and the normals' hold time carried over by its scales (``docs/units.md``;
        the sensor and driver times stay: they belong to the sensors and the driver)."""
        scales = hand_scales(hand)
        base: dict[str, object] = {
            "tip_force_limit": default_tip_force_limit(hand),
            "hold_kp": scales.torque * cls.hold_kp,
            "hold_kd": scales.damping_rotational * cls.hold_kd,
            "normals_max_age": scales.time * cls.normals_max_age,
            "object_feedback_time_constant": scales.time * cls.object_feedback_time_constant,
            "object_feedback_max_translation": (scales.length
                                                * cls.object_feedback_max_translation),
        }
        base.update(changes)
        return cls(**base)  # type: ignore[arg-type]


class TickResult(NamedTuple):
    """What one :meth:`ControllerLoop.step` commanded and why (a tuple: made every tick).

    Attributes:
        tau: the command, hand order (4N,).
        output: the control law's output (None when the law raised: the hold commanded).
        hold: the hold fallback commanded ``tau``.
        saturated: the control law's torques hit the torque limit.
        tip_force_limited: the fingertip-force limit scaled a finger's torques.
        normals: the normals cloud the tick used (None: none available).
    """

    tau: NDArray[np.float64]
    output: ControlOutput | None
    hold: bool
    saturated: bool
    tip_force_limited: bool
    normals: Normals | None


class ControllerLoop:
    """The controller's policy around :class:`IpcController` (see the module docstring).

    Args:
        hand: the hand.
        config: the control law's configuration (gains, mode, limits).
        loop_config: the policy settings.
        controller: the controller to drive (default: a new one for ``config``).
        health: the counters to report fallbacks and events to (default: a new one).
        notify: ``notify(level, key, text)`` for warnings ("warning"), the start of an
            :data:`~ipc_core.io.health.ERROR_FALLBACKS` fallback ("error") and fallback ends
            ("info"); ``key`` names the throttling class. None = silent.
    """

    def __init__(self, hand: HandDescription, config: ControllerConfig,
                 loop_config: ControllerLoopConfig | None = None,
                 controller: IpcController | None = None, health: Health | None = None,
                 notify: Notify | None = None) -> None:
        self.hand = hand
        self.loop_config = loop_config or ControllerLoopConfig.for_hand(hand)
        self.base_config = config
        self.config = config
        self.controller = controller or IpcController(hand, config)
        self.controller.set_config(config)
        self.health = health or Health("ipc_controller")
        self.notify = notify
        self.ticks = 0
        self.last_conditioning = math.nan
        self.last_tip_force = 0.0
        self._peak_of: NDArray[np.float64] | None = None
        self._mass = np.zeros((hand.n_joints, hand.n_joints))
        self._zeros = np.zeros(hand.n_joints)
        self._finger_joints = FingerJoints.of(hand)  # the tip-force checks' layout
        self._normals: SensorBuffer[Normals] = SensorBuffer(8)
        self._poses: SensorBuffer[tuple[NDArray[np.float64], NDArray[np.float64]]] = \
            SensorBuffer(8)
        self.feedback: ObjectPoseFeedback | None = None
        self._set_scenario(self.loop_config.scenario)
        self._need = -1
        self._state_wall: float | None = None  # wall time of the last new state (expect)
        self._pub_check = -math.inf  # wall time of the last count of normals publishers
        self._has_publisher = False
        self.reset()

    # -- configuration -------------------------------------------------------------------
    def _set_scenario(self, scenario: Scenario) -> None:
        lc = self.loop_config
        self._latest = lc.sensor_pairing == "latest"
        # latest: states may come late behind their sensors (a relay, a loaded machine);
        # the clouds newer than the state must not push out the ones it pairs with
        self._normals.capacity = 64 if self._latest else 8
        self._max_age_ns = int(round(lc.sensor_max_age * 1e9))
        self._poses.capacity = self._normals.capacity
        fb = self.feedback
        if lc.object_feedback:
            if fb is None or (fb.max_translation, fb.max_rotation, fb.time_constant) != (
                    lc.object_feedback_max_translation, lc.object_feedback_max_rotation,
                    lc.object_feedback_time_constant):
                # latest: a tracker's pose meets the frame of its instant, up to
                # sensor_max_age back (a history of the answered ticks' frames)
                self.feedback = ObjectPoseFeedback(
                    lc.object_feedback_max_translation, lc.object_feedback_max_rotation,
                    lc.object_feedback_time_constant, 512 if self._latest else 8)
                if fb is not None and fb.captured:
                    self.health.event("object_feedback_restarted")
        elif fb is not None:
            self.feedback = None
            nominal = getattr(self, "_nominal", None)
            if nominal is not None:  # the set-point without the correction
                self.controller.pos_des, self.controller.rot_des = nominal
        self._scenario = scenario
        self._pose_times = sorted(s.time for s in scenario.pose_steps)
        # a Scenario subclass or a min-jerk step varies the offset between steps: evaluate
        # it every tick
        self._pose_every_tick = (type(scenario).pose_offset is not Scenario.pose_offset
                                 or scenario.smooth_pose)

    def set_config(self, config: ControllerConfig) -> None:
        """New gains (validated by the controller); raises IpcError if refused. A reset
        restores the gravity-compensation switch of the configuration the loop began with
        (the scenario switches it on during a run)."""
        self.controller.set_config(config)
        self.config = config

    def set_loop_config(self, loop_config: ControllerLoopConfig) -> None:
        """New policy settings (e.g. a fingertip force limit changed at run time)."""
        self.loop_config = loop_config
        self._set_scenario(loop_config.scenario)

    # -- run state ---------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the run: normals, initial frame, desired pose, holds (a simulator reset)."""
        self._reset(clear_normals=True)

    def _reset(self, clear_normals: bool) -> None:
        self.controller.reset()
        self.frame0: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
        self._frame0_provisional = False  # latest pairing: captured without paired normals
        self._q_last: NDArray[np.float64] | None = None
        self._last_offset: tuple[float, ...] | None = None
        self._pose_index = -2
        self.topic_desired = False
        self._compensation = False
        if clear_normals:
            self._normals.clear()
            self._poses.clear()
        self._nominal: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
        if self.feedback is not None:
            self.feedback.reset()
        self._q_hold: NDArray[np.float64] | None = None
        self._normals_ok_ns = -1
        self.last_answered = -1
        self._prev_ns = -1
        self._expected = -1
        # wall time the first state of the run began waiting (read only before the first
        # tick: reset with the run)
        self._first_wait: float | None = None
        base = self.base_config.gravity_compensation
        if self.config.gravity_compensation != base:
            self.config = self.config.with_changes(gravity_compensation=base)
            self.controller.set_config(self.config)

    def _fallback(self, name: str, active: bool, reason: str = "") -> None:
        if self.health.set_fallback(name, active, reason) and self.notify is not None:
            if active:
                n = self.health.fallbacks[name].activations
                self.notify("error" if name in ERROR_FALLBACKS else "warning", f"fb:{name}",
                            f"fallback {name} active: {reason} (activation {n})")
            else:
                self.notify("info", f"fb_end:{name}", f"fallback {name} ended")

    def _warn(self, key: str, text: str) -> None:
        if self.notify is not None:
            self.notify("warning", key, text)

    # -- inputs ------------------------------------------------------------------------------
    def offer_normals(self, ns: int, normals: Normals) -> None:
        """The normals cloud stamped ``ns`` (points, normals, valid)."""
        self._normals.offer(ns, normals)

    def has_normals(self, ns: int) -> bool:
        return ns in self._normals

    def has_inputs(self, ns: int) -> bool:
        """The sensor samples stamped ``ns`` a tick waits for are all here: the normals, and
        the object pose with ``object_feedback``."""
        return ns in self._normals and (self.feedback is None or ns in self._poses)

    def offer_object_pose(self, ns: int, pos: NDArray[np.float64],
                          rot: NDArray[np.float64]) -> None:
        """The tracked object pose stamped ``ns`` (position (3,), rotation matrix (3, 3), in
        the frame of the joint states' kinematics); kept only with ``object_feedback``."""
        if self.feedback is not None:
            self._poses.offer(ns, (pos, rot))

    @property
    def waits_for_normals(self) -> bool:
        """Whether a state is worth holding back for its normals (``exact`` pairing only:
        ``latest`` never waits)."""
        return not self._latest

    def check_desired(self, pos: NDArray[np.float64]) -> CheckResult:
        """Whether a desired position from outside is within ``max_desired_offset`` of the
        initial virtual frame (any before the frame is known: no state yet)."""
        limit = self.loop_config.max_desired_offset
        if self.frame0 is None or math.isinf(limit):
            return OK
        off = float(np.linalg.norm(pos - self.frame0[0]))
        if off > limit:
            return CheckResult.bad("pose.position", pos, f"is {off:.4g} from the initial "
                                   f"frame: must be <= max_desired_offset {limit:g}")
        return OK

    def set_desired(self, pos: NDArray[np.float64], quat: NDArray[np.float64]) -> None:
        """A desired pose from outside: it overrides the scenario's pose steps from now on."""
        self.controller.set_desired(pos, quat)
        self._nominal = (self.controller.pos_des, self.controller.rot_des)
        self.topic_desired = True

    def expect(self, ns: int, wall: float | None = None) -> tuple[int, bool]:
        """Register the state stamped ``ns`` before its tick (``wall``: when it arrived, the
        wall time :meth:`safe_stop_due` measures the age of the states from).

        Returns:
            (the stamp of the normals its tick uses, whether a simulator reset was
            detected: ``ns`` older than the last answered state).
        """
        was_reset = False
        if 0 <= ns < self.last_answered:
            self._normals.keep_not_newer(ns)  # the new run's
            self._poses.keep_not_newer(ns)
            self.health.event("sim_reset_detected")
            self._reset(clear_normals=False)
            was_reset = True
        prev = self._prev_ns
        self._need = ns if prev < 0 or prev > ns or self._latest else prev
        self._prev_ns = ns
        self._expected = ns
        if wall is not None:
            self._state_wall = wall
        return self._need, was_reset

    def wait_for_normals(self, wall: float, publishers: Callable[[], int]) -> bool:
        """Whether the state registered by :meth:`expect` is held back for its normals, at
        ``wall`` [s]: ``exact`` pairing, ``normals_timeout`` > 0, the normals not here yet,
        and a normals publisher exists (``publishers()`` counts them; checked at most every
        second) or it is the first state of the run (:meth:`wait_expired` gives discovery
        its time). The caller wakes up after ``normals_timeout`` (:meth:`wait_expired`)
        or when the normals arrive."""
        if (self._latest or self.loop_config.normals_timeout <= 0
                or self.has_inputs(self._need)):
            return False
        if self.last_answered < 0:
            if self._first_wait is None:
                self._first_wait = wall
            return True
        if wall - self._pub_check > PUBLISHER_CHECK_PERIOD:
            self._pub_check = wall
            self._has_publisher = publishers() > 0
        return self._has_publisher

    def wait_expired(self, wall: float, publishers: Callable[[], int]) -> bool:
        """``normals_timeout`` passed for a state held back by :meth:`wait_for_normals`:
        True to tick now (with the latest earlier normals), False to wait another
        ``normals_timeout``: the first state of a run waits ``NORMALS_DISCOVERY_WAIT`` for
        a normals node to be discovered, up to ``first_normals_timeout`` once one is (the
        run would otherwise start on fallback normals and differ from the runner's)."""
        if self.last_answered < 0 and self._first_wait is not None:
            waited = wall - self._first_wait
            if waited < NORMALS_DISCOVERY_WAIT or (
                    waited < self.loop_config.first_normals_timeout and publishers() > 0):
                return False
        return True

    # -- the tick ------------------------------------------------------------------------------
    def step(self, ns: int, q: NDArray[np.float64], qd: NDArray[np.float64]) -> TickResult:
        """One tick for the joint state (q, qd) stamped ``ns`` [sim ns]; see the module
        docstring. Calls :meth:`expect` if it was not called for ``ns``."""
        if self._expected != ns:
            self.expect(ns)
        self._expected = -1
        ctl = self.controller
        t = ns * 1e-9
        need = self._need
        store = self._normals
        nrm = store.get(need)
        used = need
        if nrm is None and store:
            got = store.latest(need)
            used, nrm = got if got is not None else (-1, None)
        # exact: the cloud asked for; latest: one at most sensor_max_age older than the state
        paired = nrm is not None and (ns - used <= self._max_age_ns if self._latest
                                      else used == need)
        fresh = nrm is not None and False not in nrm[2].tolist()
        if self.frame0 is None:
            self.frame0 = ctl.current_frame(
                q.copy(), nrm[1] if nrm is not None and nrm[2].all() else None)
            self._frame0_provisional = self._latest and not (fresh and paired)
            if self.feedback is not None:
                self.feedback.offer_frame(ns, *self.frame0)
        elif self._frame0_provisional and fresh and paired:
            # the first paired normals of a real-time run: the frame of the contact points
            # the control law will use (the springs ran on the fingertip centres until now)
            self.frame0 = ctl.current_frame(q.copy(), nrm[1])
            self._frame0_provisional = False
            self._pose_index = -2
            self._last_offset = None
            if self.feedback is not None:  # fix the new frame to the object
                self.feedback.reset()
                self.feedback.offer_frame(ns, *self.frame0)
        if not self.topic_desired:
            self._play_pose(t)
        if self.feedback is not None:
            self._feed_back(ns, need)
        sc = self._scenario
        if (sc.compensation_on_at is not None and not self._compensation
                and t >= sc.compensation_on_at - _TIME_EPS):
            self._compensation = True
            self.config = self.config.with_changes(gravity_compensation=True)
            ctl.set_config(self.config)
        if self.health.any_active:
            fb = self.health.fallbacks.get("state_timeout")
            if fb is not None and fb.active:
                self._fallback("state_timeout", False)
        if self.config.mode == "ipc_if":
            if fresh and paired and not self.health.any_active:
                self._normals_ok_ns = used  # the usual tick (what _degrade does for it)
            else:
                fresh = self._degrade(ns, nrm, fresh, used, paired)
        out = None
        why = ""
        try:
            out = ctl.compute(q, qd, nrm[1], nrm[0]) if fresh else ctl.compute(q, qd, None, None)
        except (FloatingPointError, np.linalg.LinAlgError, IpcError, ValueError) as exc:
            why = f"control law undefined ({type(exc).__name__}: {exc})"
        result = self._safe(q, qd, out, why, nrm)
        if self.feedback is not None and out is not None and not result.hold:
            self.feedback.offer_frame(ns, out.frame_pos, out.frame_rot)
        self.last_answered = ns
        self._q_last = q  # not copied: read only by safe_command, before the next state
        self.ticks += 1
        if self._latest:
            # keep the latest cloud not newer than this state: it pairs with the next one
            # until a newer cloud comes (or it is too old)
            got = store.latest(ns)
            if got is not None:
                store.forget_before(got[0])
        else:
            store.forget_before(ns)
        if self.feedback is not None:
            poses = self._poses
            got_pose = poses.latest(ns) if self._latest else None
            poses.forget_before(got_pose[0] if got_pose is not None else ns)
        return result

    def _feed_back(self, ns: int, need: int) -> None:
        """Object-pose feedback: the pose paired with this state (``exact``: the one stamped
        ``need``, whose frame is the last tick's; ``latest``: the newest within
        ``sensor_max_age``, against the frame of its own stamp) updates the correction once,
        then the corrected desired pose. Without a usable pose the correction is held
        (``object_pose_stale``: none; ``object_feedback_skipped``: no frame of its instant,
        or not finite; ``object_feedback_clamped``: at the limit)."""
        fb = self.feedback
        assert fb is not None
        if self._nominal is None:
            self._nominal = (self.controller.pos_des, self.controller.rot_des)
        if self._latest:
            got = self._poses.paired(ns, self._max_age_ns)
            max_frame_age = self._max_age_ns
        else:
            pose_exact = self._poses.get(need)
            got = None if pose_exact is None else (need, pose_exact)
            max_frame_age = 0
        if got is None:
            self.health.event("object_pose_stale")
        else:
            stamp, (pos, rot) = got
            res = fb.update(stamp, pos, rot, max_frame_age)
            if res in ("no_frame", "non_finite"):
                self.health.event("object_feedback_skipped")
            elif res == "clamped":
                self.health.event("object_feedback_clamped")
        pos_d, rot_d = fb.apply(*self._nominal)
        self.controller.pos_des, self.controller.rot_des = pos_d, rot_d

    def missing_inputs(self, ns: int) -> list[str]:
        """The inputs stamped ``ns`` a tick waits for that are not here (for a warning)."""
        out = [] if ns in self._normals else ["/surface_normals"]
        if self.feedback is not None and ns not in self._poses:
            out.append("the object pose")
        return out

    def _play_pose(self, t: float) -> None:
        """The scenario's desired pose at t (evaluated when t crosses a pose step)."""
        index = bisect.bisect_right(self._pose_times, t)
        if index == self._pose_index and not self._pose_every_tick:
            return
        self._pose_index = index
        translation, rotation = self._scenario.pose_offset(t)
        offset = (*translation, *rotation)
        if offset != self._last_offset:
            assert self.frame0 is not None
            pos_d, rot_d = desired_pose(self.frame0[0], self.frame0[1], translation, rotation)
            self.controller.set_desired(pos_d, mat_to_quat(rot_d))
            self._nominal = (self.controller.pos_des, self.controller.rot_des)
            self._last_offset = offset

    def _degrade(self, ns: int, nrm: Normals | None, valid: bool, used: int, paired: bool
                 ) -> bool:
        """IPC-IF degradation: fresh normals; else the last ones (lost contact, missing or
        stale normals) for normals_max_age; then the IPC springs (the controller forgets
        them).

        ``used`` is the stamp of the cloud ``nrm``, ``paired`` whether it is the one the
        pairing rule wants; the age that counts is that of the last valid cloud used.
        Returns whether ``nrm`` is to be passed to the control law."""
        if valid and self._latest and not paired:
            # a stale cloud: held like missing normals, it ends no fallback
            self._normals_ok_ns = max(self._normals_ok_ns, used)
        elif valid:
            self._normals_ok_ns = used
            if self.health.any_active:
                self._fallback("ipc_springs", False)
                self._fallback("contact_lost", False)
                if paired:
                    self._fallback("normals_held", False)
            if paired:
                return True
        if nrm is not None and not nrm[2].all():
            lost = [int(i) for i in np.flatnonzero(~nrm[2])]
            self._fallback("contact_lost", True, f"no valid normal for fingers {lost}")
        if self._normals_ok_ns < 0:
            if not valid:
                self._fallback("ipc_springs", True, "no valid normals received yet")
            return valid
        max_age_ns = int(self.loop_config.normals_max_age * 1e9)
        if ns - self._normals_ok_ns > max_age_ns:
            self.controller.reset()
            self._fallback("normals_held", False)
            self._fallback("ipc_springs", True, f"no fresh normals for more than "
                           f"{max_age_ns * 1e-9:g}s")
            return False
        self._fallback("normals_held", True, f"using normals of "
                       f"t={self._normals_ok_ns * 1e-9:.6f}s or older")
        return valid

    def _safe(self, q: NDArray[np.float64], qd: NDArray[np.float64],
              out: ControlOutput | None, why: str, nrm: Normals | None) -> TickResult:
        """Limits and fallbacks on the control law's output (hand order)."""
        ctl = self.controller
        lc = self.loop_config
        health = self.health
        degraded = health.any_active
        peak = math.nan
        if out is not None:
            cond = out.conditioning
            self.last_conditioning = cond
            model = ctl.model
            # the torques' finiteness and the command's tip-force peak in one call
            finite, peak = tick_guard(out.tau_unsaturated, out.tau, model.jac,
                                      self._finger_joints, model.gravity)
            if cond < lc.min_frame_conditioning:
                why = (f"virtual frame near-singular (conditioning {cond:.3g} < "
                       f"{lc.min_frame_conditioning:g})")
            elif not finite:
                why = "control law output not finite"
        if not why and degraded:
            fb = health.fallbacks.get("inertia_ill_conditioned")
            if fb is not None and fb.active:
                why = "inertia matrix badly conditioned"
        if why or out is None:
            limit = self.config.torque_limit
            if self._q_hold is None:
                self._q_hold = q.copy()
            self._fallback("hold", True, why)
            try:
                ctl.model.update(q)
                grav = ctl.model.gravity
            except (FloatingPointError, ValueError, IpcError):
                grav = np.zeros_like(q)
            tau = hold_torque(q, qd, self._q_hold, grav, lc.hold_kp, lc.hold_kd, limit)
            self._peak_of = tau
            return TickResult(tau, out, True, False, False, nrm)
        if degraded or self._q_hold is not None:
            self._q_hold = None
            self._fallback("hold", False)
        tau = out.tau
        self._peak_of = out.tau_unsaturated
        saturated = out.saturated
        if saturated:
            health.event("torque_saturated")
            if self.notify is not None:  # the report only names the joints of the warning
                limit = self.config.torque_limit
                rep = saturate_torques(out.tau_unsaturated, limit)
                self._warn("sat", f"torque saturated at {limit:g} on joints "
                           f"{[self.hand.joint_names[j] for j in rep.joints]} (peak "
                           f"{rep.peak:.4g})")
        limited = False
        tip_limit = lc.tip_force_limit
        if math.isfinite(tip_limit):
            self.last_tip_force = peak
            if not peak <= tip_limit:
                model = ctl.model
                rep_f = limit_tip_forces(tau, model.jac, self._finger_joints, tip_limit,
                                         model.gravity)
                self.last_tip_force = float(rep_f.force.max())
                if rep_f.tau is not tau:  # limited (untouched returns the same array)
                    tau = rep_f.tau
                    limited = True
                    health.event("tip_force_limited")
                    self._warn("tip", f"fingertip force limited to {tip_limit:g} N on "
                               f"fingers {list(rep_f.limited)} (asked "
                               f"{float(rep_f.force.max()):.4g} N)")
        return TickResult(tau, out, False, bool(saturated), limited, nrm)

    def after_tick(self, result: TickResult) -> None:
        """The work that may follow the command: cond(M) every ``inertia_check_every``
        ticks of a computed output (its hold applies from the next tick)."""
        if result.output is None or self.ticks % self.loop_config.inertia_check_every:
            return
        model = self.controller.model
        mujoco.mj_fullM(model.model, model.data, self._mass)
        cond = inertia_condition(self._mass)
        limit = self.loop_config.max_inertia_condition
        self._fallback("inertia_ill_conditioned", cond > limit,
                       f"cond(M) = {cond:.3g} > {limit:g}")

    # -- safe stop -----------------------------------------------------------------------------
    def safe_stop_due(self, wall: float) -> bool:
        """The state watchdog at ``wall`` [s]: :meth:`state_timed_out` for the age of the
        last new state (:meth:`expect`'s ``wall``); never before one, nor while a state is
        being answered (waiting for its normals)."""
        if self._state_wall is None or self._expected >= 0:
            return False
        return self.state_timed_out(wall - self._state_wall)

    def state_timed_out(self, age: float) -> bool:
        """Whether the hand must be put in the safe command: a state was answered, the
        last one is older than ``state_timeout`` and ``safe_command`` is not ``none``.

        Starts the ``state_timeout`` fallback (reported at ERROR; the next state ends it).

        Args:
            age: the time since the last state [s] as the caller measures it (wall time in
                real time: the sim clock of a stopped simulator stands still too).
        """
        lc = self.loop_config
        if self._q_last is None or lc.safe_command == "none" or not age > lc.state_timeout:
            return False
        self._fallback("state_timeout", True, f"no joint state for {age:.3g} s (> "
                       f"state_timeout {lc.state_timeout:g} s): safe command "
                       f"{lc.safe_command}")
        return True

    def shutdown(self, reason: str) -> NDArray[np.float64] | None:
        """The node is stopping (``reason``, e.g. the signal): :meth:`safe_command`, with
        the ``shutdown`` fallback (ERROR) started when there is one to send."""
        tau = self.safe_command()
        if tau is not None:
            self._fallback("shutdown", True, f"{reason}: safe command "
                           f"{self.loop_config.safe_command}")
        return tau

    def safe_command(self) -> NDArray[np.float64] | None:
        """The command that makes the hand safe, hand order (4N,), or None (no state
        answered yet, or ``safe_command`` is ``none``).

        ``gravity_hold``: the hold law (:func:`~ipc_core.control.safety.hold_torque`) at
        the last state, holding its configuration. A driver applies a command until the
        next one, with no new state to feed back, so the law is evaluated at ``q = q_hold``
        and zero velocity: its PD terms vanish and the hand carries its own weight (the
        model's gravity torques, clipped to the torque limit). ``zero``: zero torques.
        """
        q = self._q_last
        kind = self.loop_config.safe_command
        if q is None or kind == "none":
            return None
        if kind == "zero":
            return np.zeros(self.hand.n_joints)
        model = self.controller.model
        try:
            model.update(q)
            grav = model.gravity
        except (FloatingPointError, ValueError, IpcError):
            grav = np.zeros_like(q)
        lc = self.loop_config
        return hold_torque(q, self._zeros, q, grav, lc.hold_kp, lc.hold_kd,
                           self.config.torque_limit)

    @property
    def torque_peak(self) -> float:
        """max |tau| the last tick asked for (before saturation; the hold's command)."""
        return 0.0 if self._peak_of is None else float(np.abs(self._peak_of).max())

    @property
    def compensation_switched(self) -> bool:
        """The scenario switched gravity compensation on in this run."""
        return self._compensation

    @property
    def fallbacks_active(self) -> list[str]:
        return self.health.active_fallbacks
