"""The simulator's per-step policy, message-free: one :meth:`SimulationLoop.step` per step.

The in-process runner and the ``hand_sim`` node run this same object around a
:class:`~ipc_core.sim.simulation.HandSimulation`:

* **Scenario events** due at the state's time: object gravity switching on
  (``gravity_on_at``) and, when the loop plays the scenario's wrench (the runner; the graph's
  disturbance node publishes it instead), the external wrench profile.
* **Command watchdog**: a step without a command (``None``) holds the joints where they
  were when the watchdog tripped, with the core's one hold law
  (:func:`~ipc_core.control.safety.hold_torque`): MuJoCo's bias forces, the last command's
  grasp forces as a feed-forward (``watchdog_hold_command``: a held object stays squeezed)
  and a PD term, clipped to the torque limit. A command resumes normal operation.
* **Divergence recovery**: a non-finite state (or MuJoCo's bad-qacc reset) restores the
  last finite checkpoint (taken every ``checkpoint_every`` steps), else the initial grasp;
  time continues monotonically and the external wrench is cleared.
* **Pacing** (the node's timers call these): :meth:`SimulationLoop.command_wait` decides
  what a wait for the command of the latest state has come to (re-publish the state while
  no command ever came: the handshake, in both modes; in lockstep, a step with the
  watchdog's hold past ``command_timeout``); in real time, :meth:`SimulationLoop.advance_to`
  steps to the next state time of a :class:`~ipc_core.loop.state_schedule.StateSchedule`
  with the latest command (zero-order hold), or the hold once the command is older than
  ``command_timeout``. :func:`answer_matches` decides which tagged commands answer a state.

Transitions are counted in :attr:`SimulationLoop.health` and reported to an optional
``notify(level, key, text)`` callback. No clock is read: the watchdog's timing (wall time
in lockstep, command age in real time) is the caller's.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np
from numpy.typing import NDArray

from ..control.safety import hold_torque
from ..io.health import Health
from ..model.hand_description import HandDescription
from ..model.scales import hand_scales
from ..sim.disturbance import WrenchProfile
from ..sim.simulation import HandSimulation
from ..validation import fail, positive
from .scenario import Scenario
from .state_schedule import StateSchedule

__all__ = ["SimulationLoopConfig", "SimulationLoop", "stamp_ns_of", "answer_matches",
           "WAIT", "REPUBLISH", "HOLD"]

#: what :meth:`SimulationLoop.command_wait` decides: keep waiting, re-publish the state
#: (handshake), or step with the watchdog's hold
WAIT, REPUBLISH, HOLD = "wait", "republish", "hold"

Notify = Callable[[str, str, str], None]

_TIME_EPS = 1e-12  # an event at t fires at the state stamped t (float rounding of t)


def stamp_ns_of(t: float) -> int:
    """A sim time [s] as the integer-nanosecond stamp of the messages of its state."""
    return int(round(t * 1e9))


def answer_matches(ns: int, state_ns: int, lockstep: bool) -> bool:
    """Whether a command tagged with the state stamp ``ns`` is taken while the latest state
    out is stamped ``state_ns``.

    Lockstep: only the answer to that state (an earlier one answers a re-published state
    and is stale). Real time: an answer to an earlier state too (it is still the latest
    command: zero-order hold); only one from the future (a previous run) is dropped.
    """
    return ns == state_ns or (not lockstep and ns < state_ns)


@dataclass(frozen=True)
class SimulationLoopConfig:
    """The policy settings of :class:`SimulationLoop` (validated).

    Attributes:
        scenario: the events to play (gravity switch; the wrench if ``scenario_wrench``).
        scenario_wrench: apply the scenario's wrench profile (else the wrench given with
            :meth:`SimulationLoop.set_external_wrench`).
        watchdog_kp: hold stiffness [N m/rad], >= 0.
        watchdog_kd: hold damping [N m s/rad], >= 0.
        watchdog_hold_command: keep the last command's grasp forces (tau - bias) while
            holding.
        checkpoint_every: steps between two checkpoints of the divergence recovery, >= 1.
        command_max_age: real time: the oldest command still applied [sim s], > 0; an older
            one trips the watchdog's hold (:meth:`SimulationLoop.command_fresh`). A command
            held without feedback is open-loop torque on a free hand: with the thesis
            hand's object under gravity, the grasp slips about 0.2 s (sim) after the
            controller stops, so the default keeps a margin of four.
    """

    scenario: Scenario = field(default_factory=lambda: Scenario("topic", 1.0))
    scenario_wrench: bool = True
    watchdog_kp: float = 1000.0
    watchdog_kd: float = 20.0
    watchdog_hold_command: bool = True
    checkpoint_every: int = 200
    command_max_age: float = 0.05

    def __post_init__(self) -> None:
        o = "SimulationLoopConfig"
        positive(o, "command_max_age", self.command_max_age)
        if not isinstance(self.scenario, Scenario):
            raise fail(o, "scenario", self.scenario, "a Scenario")
        positive(o, "watchdog_kp", self.watchdog_kp, allow_zero=True)
        positive(o, "watchdog_kd", self.watchdog_kd, allow_zero=True)
        if not (isinstance(self.checkpoint_every, int) and self.checkpoint_every >= 1):
            raise fail(o, "checkpoint_every", self.checkpoint_every, "an int >= 1")

    @classmethod
    def for_hand(cls, hand: HandDescription, **changes: object) -> SimulationLoopConfig:
        """The defaults for ``hand``, with ``changes``: the hold gains and the command's
        age carried over by the hand's scales (``docs/units.md``), as the controller's
        hold (:meth:`~ipc_core.loop.controller_loop.ControllerLoopConfig.for_hand`); a
        thesis-hand kp on a hand of 0.1 kg links would make the sampled hold unstable."""
        scales = hand_scales(hand)
        base: dict[str, object] = {
            "watchdog_kp": scales.torque * cls.watchdog_kp,
            "watchdog_kd": scales.damping_rotational * cls.watchdog_kd,
            "command_max_age": scales.time * cls.command_max_age,
        }
        base.update(changes)
        return cls(**base)  # type: ignore[arg-type]


class SimulationLoop:
    """The simulator's policy around :class:`HandSimulation` (see the module docstring).

    Args:
        sim: the simulation.
        config: the policy settings.
        health: the counters to report to (default: a new one).
        notify: ``notify(level, key, text)`` for errors and infos; None = silent.
    """

    def __init__(self, sim: HandSimulation, config: SimulationLoopConfig | None = None,
                 health: Health | None = None, notify: Notify | None = None) -> None:
        self.sim = sim
        self.config = config or SimulationLoopConfig()
        self.health = health or Health("hand_sim")
        self.notify = notify
        self.nj = sim.hand.n_joints
        self.initial_gravity = bool(sim.object_gravity)
        self.watchdog_trips = 0
        self.wrench = np.zeros(6)
        # MuJoCo resets the data itself on a non-finite qpos, qvel or qacc (and warns)
        w = mujoco.mjtWarning
        self._bad = [sim.data.warning[k] for k in (w.mjWARN_BADQPOS, w.mjWARN_BADQVEL,
                                                   w.mjWARN_BADQACC)]
        self._qpos, self._qvel = sim.data.qpos, sim.data.qvel  # views of the live state
        self.reset(restart=False)

    def set_config(self, config: SimulationLoopConfig) -> None:
        self.config = config
        self._set_scenario()

    def _set_scenario(self) -> None:
        sc = self.config.scenario
        w = sc.wrench
        # a 'none' profile is zeros at every t: one array, evaluated once
        self._no_wrench = (np.asarray(w(0.0), dtype=float)
                           if type(w) is WrenchProfile and w.kind == "none" else None)

    def reset(self, restart: bool = True) -> None:
        """Back to the initial grasp (``restart``: the simulation too), no wrench, no hold."""
        sim = self.sim
        if restart:
            sim.reset()
            sim.set_object_gravity(self.initial_gravity)
        self._set_scenario()
        self.wrench[:] = 0.0
        self._applied: bytes | None = None  # the wrench in the simulation (bytes: -0.0 too)
        self._events_at = -1.0
        self.steps = 0
        self.good_state = sim.get_state()
        self._bad_seen = self._bad_count()
        self.watchdog_active = False
        self.health.set_fallback("watchdog_hold", False)
        self.ever_commanded = False
        self.last_tau = np.zeros(self.nj)
        self.q_hold = sim.q.copy()
        self.hold_ff = np.zeros(self.nj)

    def forget_applied(self) -> None:
        """Re-apply gravity and wrench at the next step (the simulation was changed from
        outside the loop)."""
        self._applied = None
        self._events_at = -1.0

    # -- inputs ------------------------------------------------------------------------------
    def set_external_wrench(self, wrench: NDArray[np.float64]) -> None:
        """The external wrench (force, torque; palm frame) from the next step on."""
        self.wrench = np.array(wrench, dtype=float)

    def command(self, tau: NDArray[np.float64]) -> bool:
        """A command arrived (kept as ``last_tau``); True when it ends a watchdog hold."""
        self.last_tau = np.array(tau, dtype=float)
        self.ever_commanded = True
        if self.watchdog_active:
            self.watchdog_active = False
            self.health.set_fallback("watchdog_hold", False)
            if self.notify is not None:
                self.notify("info", "watchdog", "command watchdog: commands are back, "
                                                "control resumed")
            return True
        return False

    def trip(self, why: str) -> None:
        """Start holding the joints where they are (no-op while holding)."""
        if self.watchdog_active:
            return
        sim = self.sim
        self.health.set_fallback("watchdog_hold", True, why)
        self.watchdog_active = True
        self.watchdog_trips += 1
        self.q_hold = sim.q.copy()
        # keep squeezing: the last command's part beyond the bias forces (its grasp
        # forces) is held as a feed-forward, so a held object is not dropped
        self.hold_ff = (self.last_tau - sim.data.qfrc_bias[: self.nj]
                        if self.ever_commanded and self.config.watchdog_hold_command
                        else np.zeros(self.nj))
        if self.notify is not None:
            c = self.config
            self.notify("error", "watchdog",
                        f"command watchdog: {why}; holding the joints (PD "
                        f"kp={c.watchdog_kp}, kd={c.watchdog_kd} + gravity/bias forces)")

    def hold_torque(self) -> NDArray[np.float64]:
        """The watchdog's command at the current state."""
        sim = self.sim
        c = self.config
        return hold_torque(sim.q, sim.qd, self.q_hold, sim.data.qfrc_bias[: self.nj],
                           c.watchdog_kp, c.watchdog_kd, sim.hand.torque_limit, self.hold_ff)

    # -- pacing ------------------------------------------------------------------------------
    def command_fresh(self, age: float, timeout: float, speed: float) -> bool:
        """Real time: whether the latest command, received ``age`` wall seconds ago, is
        still applied: younger than ``timeout`` [wall s] and than ``command_max_age`` [sim
        s] at ``speed`` (sim s per wall s). Else the caller steps with the hold."""
        return age <= timeout and age * speed <= self.config.command_max_age

    def command_wait(self, waited: float, handshake: float, timeout: float) -> str:
        """What a wait of ``waited`` wall seconds for the command of the latest state has
        come to: :data:`REPUBLISH` it every ``handshake`` s until a command ever came (a
        late subscriber), then :data:`HOLD` (lockstep: a step with the watchdog's hold)
        once ``timeout`` passed without one, else :data:`WAIT`."""
        if not self.ever_commanded:
            return REPUBLISH if waited >= handshake else WAIT
        return HOLD if waited >= timeout else WAIT

    def advance_to(self, target: float, fresh: bool, schedule: StateSchedule, wall: float,
                   step_limit: int = -1, why: str = "no command") -> int:
        """Real time: step until the sim time reaches ``target`` (a
        :meth:`~ipc_core.loop.state_schedule.StateSchedule.next_state`).

        Each step holds the latest command (zero-order hold) while ``fresh``, else the
        watchdog's hold (``why`` names the cause when it trips). At most the schedule's
        ``max_steps_per_wake`` steps (a target of ``next_state`` is always within them: the
        schedule slips rather than ask for more), and none after ``steps`` reached
        ``step_limit`` (>= 0; -1: no limit). The steps that run after their due time at
        ``wall`` are counted in the schedule's ``late_steps``.

        Returns:
            the number of steps run.
        """
        sim = self.sim
        cap = schedule.config.max_steps_per_wake
        n = 0
        while sim.time < target and n < cap:
            if schedule.step_late(wall, sim.time):
                schedule.late_steps += 1
            self.step(self.last_tau if fresh else None, why)
            n += 1
            if 0 <= step_limit <= self.steps:
                break
        return n

    # -- the step ---------------------------------------------------------------------------
    def events(self) -> NDArray[np.float64]:
        """Apply the scenario events due at the current state; returns the external wrench
        of the coming step (called by :meth:`step` if not called for this state)."""
        sim = self.sim
        t = sim.time
        self._events_at = t
        sc = self.config.scenario
        if sc.gravity_on_at is not None and not sim.object_gravity \
                and t >= sc.gravity_on_at - _TIME_EPS:
            sim.set_object_gravity(True)
        if self.config.scenario_wrench:
            nw = self._no_wrench
            wrench = nw if nw is not None else np.asarray(sc.wrench(t), dtype=float)
        else:
            wrench = self.wrench
        key = wrench.tobytes()
        if key != self._applied:  # mostly constant: set only when it changes
            sim.set_external_wrench(wrench[:3], wrench[3:])
            self._applied = key
        return wrench

    def step(self, tau: NDArray[np.float64] | None, why: str = "no command") -> bool:
        """One physics step with the command ``tau`` (4N,), or the watchdog hold (None;
        ``why`` names the cause when this trips it). Returns False when the step diverged
        (and the state was restored)."""
        sim = self.sim
        t_before = sim.data.time
        if self._events_at != t_before:
            self.events()
        self._events_at = -1.0
        if tau is None:
            self.trip(why)
            tau = self.hold_torque()
        sim.step(tau)
        steps = self.steps = self.steps + 1
        # -1: a non-finite state; else MuJoCo's bad-state warning count (a new one: MuJoCo
        # reset the data itself)
        bad = sim.bad_state()
        if bad != self._bad_seen:
            self._bad_seen = bad if bad >= 0 else self._bad_count()
            self._diverged(t_before)
            return False
        if steps % self.config.checkpoint_every == 0:
            self.good_state = sim.get_state()
        return True

    def _bad_count(self) -> int:
        b = self._bad
        return b[0].number + b[1].number + b[2].number

    def _diverged(self, t_before: float) -> None:
        """Non-finite state: back to the last finite checkpoint (else the initial grasp)."""
        sim = self.sim
        self.health.event("divergence")
        t_next = t_before + sim.hand.timestep  # keep the stamps monotonic
        restored = "the initial grasp"
        if np.all(np.isfinite(self.good_state)):
            sim.set_state(self.good_state)
            restored = f"the checkpoint at t={sim.time:.6f}s"
        if not sim.is_finite():
            sim.reset()
            restored = "the initial grasp"
        self.wrench[:] = 0.0
        self._applied = None
        sim.data.time = max(sim.time, t_next)
        if self.notify is not None:
            self.notify("error", "divergence",
                        f"simulation diverged (non-finite state); restored {restored} (time "
                        f"continues at {sim.time:.6f}s), external wrench cleared")
