"""The normals stage's per-cloud policy, message-free: one cloud of normals per input state.

The in-process runner's normals stage and the ``surface_normals`` node run this same object
around a :class:`~ipc_core.sim.normals.NormalExtractor`:

* **Stamps** (:meth:`NormalsLoop.new_stamp`): an input stamp already answered is answered
  again with the cached output (no noise drawn twice: the caller re-sends it); a stamp going
  backwards (a simulator reset) resets the extractor.
* **Normals dropouts** (the scenario's, or configured): a finger's normal is reported
  invalid while a dropout covers the state's time (:func:`~ipc_core.loop.scenario.
  apply_dropout`), on every output path alike.
* **Contacts** (``source: contacts``): a contacts cloud is checked (the compiled check, or
  the reference :func:`~ipc_core.io.input_checks.check_contacts` that names the bad field)
  and turned into the normals, in one compiled call when it applies
  (:meth:`NormalsLoop.fused`: checks, normals and the friction sums; the same bits as the
  reference path) or with the extractor.
* **Geometry pairing** (``source: geometry``): a joint state pairs with the object pose of
  the same stamp (``exact``, lockstep) or with the latest pose not newer than it within
  ``sensor_max_age`` (``latest``: an object tracker at its own rate); the fingertips come
  from the joint angles (DH kinematics).
* **Near slip**: the friction-cone margin of each finger's contacts; a finger above
  ``slip_warn_ratio`` of its cone starts the ``near_slip`` fallback (a warning) and an event.

Fallbacks and events go to :attr:`NormalsLoop.health`, warnings to an optional
``notify(level, key, text)`` callback. No clock is read.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..control.safety import FrictionMargin, friction_margin, margin_from_sums
from ..io.cloud_layout import NORMAL_FIELDS, NORMAL_VALID
from ..io.contacts import Contacts
from ..io.health import Health
from ..io.input_checks import OK, CheckResult, InputBounds, check_contacts
from ..jit import load_kernel
from ..model.dh_kinematics import hand_tips_and_jacobian
from ..model.hand_description import FingerSpec
from ..sim.normals import NormalExtractor
from ..sim.simulation import HandSimulation
from ..validation import fail, positive
from .controller_loop import Normals
from .scenario import NormalsDropout, Scenario, apply_dropout
from .sensor_buffer import PAIRINGS, SensorBuffer

__all__ = ["NormalsLoopConfig", "NormalsLoop"]

Notify = Callable[[str, str, str], None]
Pose = tuple[NDArray[np.float64], NDArray[np.float64]]


@dataclass(frozen=True)
class NormalsLoopConfig:
    """The policy settings of :class:`NormalsLoop` (validated).

    Attributes:
        dropouts: the normals dropouts to play.
        friction: the friction coefficient mu of the friction-cone margin, > 0.
        slip_warn_ratio: a finger whose |f_t| / (mu f_n) exceeds this is near slip, (0, 1].
        sensor_pairing: geometry source: how an object pose pairs with a joint state, one
            of :data:`~ipc_core.loop.sensor_buffer.PAIRINGS`.
        sensor_max_age: ``latest``: the oldest object pose [s] still paired with a joint
            state, > 0.
    """

    dropouts: tuple[NormalsDropout, ...] = ()
    friction: float = 1.0
    slip_warn_ratio: float = 0.8
    sensor_pairing: str = "latest"
    sensor_max_age: float = 0.1

    def __post_init__(self) -> None:
        o = "NormalsLoopConfig"
        if not all(isinstance(d, NormalsDropout) for d in self.dropouts):
            raise fail(o, "dropouts", self.dropouts, "a tuple of NormalsDropout")
        positive(o, "friction", self.friction)
        if not (math.isfinite(self.slip_warn_ratio) and 0.0 < self.slip_warn_ratio <= 1.0):
            raise fail(o, "slip_warn_ratio", self.slip_warn_ratio, "in (0, 1]")
        if self.sensor_pairing not in PAIRINGS:
            raise fail(o, "sensor_pairing", self.sensor_pairing, f"one of {PAIRINGS}")
        positive(o, "sensor_max_age", self.sensor_max_age)


class NormalsLoop:
    """The normals stage's policy around a :class:`NormalExtractor` (see the module
    docstring).

    Args:
        extractor: the extractor (its source: contacts or geometry).
        fingers: the hand's fingers (the fingertips of the geometry source).
        config: the policy settings.
        bounds: the bounds of the contacts check.
        health: the counters to report to (default: a new one).
        notify: ``notify(level, key, text)`` for warnings; None = silent.
    """

    def __init__(self, extractor: NormalExtractor, fingers: tuple[FingerSpec, ...],
                 config: NormalsLoopConfig | None = None, bounds: InputBounds | None = None,
                 health: Health | None = None, notify: Notify | None = None) -> None:
        self.extractor = extractor
        self.fingers = fingers
        self.n_fingers = n = len(fingers)
        self.config = config or NormalsLoopConfig()
        self.bounds = bounds or InputBounds()
        self.health = health or Health("surface_normals")
        self.notify = notify
        self._dropouts = Scenario("normals", 1.0, normals_dropouts=self.config.dropouts)
        self.last_ns = -1  # the input stamp last answered
        self.max_ratio = 0.0  # the largest |f_t| / (mu f_n) since take_max_ratio()
        # compiled cloud check, normals and force sums (None: the numpy reference functions)
        self.kern = load_kernel("sim.contact_kernels")
        self._out_rows = np.empty((n, len(NORMAL_FIELDS)))  # the fused path's buffers
        self._sum_n = np.empty(n)
        self._sum_t = np.empty(n)
        self._rmax = 0.0
        self._exact = self.config.sensor_pairing == "exact"
        self._max_age_ns = int(round(self.config.sensor_max_age * 1e9))
        self._poses: SensorBuffer[Pose] = SensorBuffer(8)
        self._pose: tuple[int, NDArray[np.float64], NDArray[np.float64]] | None = None
        self._joints: tuple[int, NDArray[np.float64]] | None = None

    def warm_up(self) -> None:
        """Load (or compile) the compiled kernels now, not in the first cloud."""
        if self.kern is not None:
            self.kern.warm_up()

    # -- stamps and dropouts -----------------------------------------------------------------
    def new_stamp(self, ns: int) -> bool:
        """Whether the input stamped ``ns`` is to be turned into new normals: False when it
        was answered already (the caller re-sends the cached cloud); a stamp older than
        the last answered one (a simulator reset) resets the extractor."""
        if ns == self.last_ns:
            return False
        if ns < self.last_ns:
            self.extractor.reset()
        return True

    def dropped(self, ns: int, normals: Normals) -> Normals:
        """``normals`` of the state stamped ``ns`` with the dropouts covering it applied."""
        self.last_ns = ns
        if not self.config.dropouts:
            return normals
        fingers = self._dropouts.dropped_fingers(ns * 1e-9)
        return (normals[0], normals[1], apply_dropout(normals[2], fingers))

    def _dropped_rows(self, ns: int, rows: NDArray[np.float64]) -> bytes:
        """A packed normals cloud (rows of NORMAL_FIELDS) with the dropouts applied."""
        self.last_ns = ns
        if self.config.dropouts:
            fingers = self._dropouts.dropped_fingers(ns * 1e-9)
            if fingers:
                rows = rows.copy()
                rows[:, NORMAL_VALID] = apply_dropout(rows[:, NORMAL_VALID] > 0.5, fingers)
        return rows.tobytes()

    # -- contacts ----------------------------------------------------------------------------
    def from_contacts(self, ns: int, contacts: Contacts, t: float) -> Normals:
        """The normals of the contacts of the state stamped ``ns`` (``t``: the extractor's
        stamp [s]), dropouts applied."""
        res = self.extractor.from_contacts(contacts, t)
        return self.dropped(ns, (res.points, res.normals, res.valid))

    def from_simulation(self, ns: int, sim: HandSimulation, sums: NDArray[np.float64]
                        ) -> Normals:
        """The normals of the simulation's current contacts (stamped ``ns``) and their
        per-finger sums into ``sums`` (:meth:`NormalExtractor.from_simulation`), dropouts
        applied."""
        res = self.extractor.from_simulation(sim, sums)
        return self.dropped(ns, (res.points, res.normals, res.valid))

    def fused(self, ns: int, rows: NDArray[np.float64]) -> bytes | None:
        """The packed normals of a new state's contacts cloud ``rows`` (K, CONTACT_FIELDS)
        in one compiled call (``contact_kernels.normals_from_rows``: the checks, the
        normals, the friction sums for :meth:`fused_friction`). None, with nothing changed,
        when it does not apply (no kernel, noise, a stamp not newer than the last) or the
        cloud needs the reference path (a bad cloud's field and reason)."""
        state = self.extractor.compiled_state()
        if self.kern is None or state is None or ns <= self.last_ns:
            return None
        b = self.bounds
        status, rmax = self.kern.normals_from_rows(
            rows, self.n_fingers, b.coordinate, b.unit_tol, b.force, ns * 1e-9,
            float(self.extractor.config.hold_time), *state, self._out_rows, self._sum_n,
            self._sum_t, self.config.friction)
        if status != self.kern.FUSED_OK:
            return None
        self._rmax = rmax
        return self._dropped_rows(ns, self._out_rows)

    def check_contacts(self, contacts: Contacts, rows: NDArray[np.float64]) -> CheckResult:
        """The checks of a contacts cloud (its ``rows`` and unpacked ``contacts``): the
        compiled check, or the reference one when it fails (naming the field and reason)."""
        b, n = self.bounds, self.n_fingers
        if self.kern is not None and self.kern.cloud_fast_ok(rows, n, b.coordinate,
                                                             b.unit_tol, b.force):
            return OK
        return check_contacts(contacts.points, contacts.normals, contacts.force_normal,
                              np.concatenate([contacts.force_t1, contacts.force_t2]),
                              rows[:, -1], n, b)  # the finger before int()

    # -- near slip -----------------------------------------------------------------------------
    def fused_friction(self, watched: bool) -> FrictionMargin | None:
        """After :meth:`fused`: the friction margin in full (returned) when it is
        ``watched`` (published), a finger is near slip or a fallback is active; else only
        the largest ratio is kept (None)."""
        if watched or self._rmax > self.config.slip_warn_ratio or self.health.any_active:
            return self._margin(margin_from_sums(self._sum_n, self._sum_t,
                                                 self.config.friction))
        self.max_ratio = max(self.max_ratio, self._rmax)
        return None

    def friction(self, contacts: Contacts, rows: NDArray[np.float64]) -> FrictionMargin:
        """The friction margin of a checked contacts cloud, with the near-slip report."""
        n, mu = self.n_fingers, self.config.friction
        if self.kern is not None:
            fm = margin_from_sums(*self.kern.finger_force_sums(rows, n), mu)
        else:
            fm = friction_margin(contacts.force_normal, contacts.force_t1, contacts.force_t2,
                                 contacts.finger, n, mu)
        return self._margin(fm)

    def _margin(self, fm: FrictionMargin) -> FrictionMargin:
        self.max_ratio = max(self.max_ratio, float(fm.ratio.max()))
        warn = self.config.slip_warn_ratio
        near = fm.near_slip(warn)
        self.health.set_fallback("near_slip", bool(near), f"fingers {list(near)}")
        if near:
            self.health.event("near_slip")
            if self.notify is not None:
                self.notify("warning", "slip",
                            f"fingers {list(near)} near slip: |f_t|/(mu f_n) = "
                            f"{[round(float(fm.ratio[i]), 3) for i in near]} > {warn} "
                            f"(margin {[round(float(fm.margin[i]), 3) for i in near]} N)")
        return fm

    def take_max_ratio(self) -> float:
        """The largest |f_t| / (mu f_n) since the last call (then reset)."""
        r, self.max_ratio = self.max_ratio, 0.0
        return r

    # -- geometry --------------------------------------------------------------------------------
    def offer_pose(self, ns: int, pos: NDArray[np.float64], quat: NDArray[np.float64]
                   ) -> None:
        """A checked object pose stamped ``ns`` (position, quaternion w, x, y, z)."""
        self._pose = (ns, pos, quat)
        if not self._exact:
            newest = self._poses.newest
            if newest is not None and ns < newest - self._max_age_ns:
                self._poses.clear()  # the stamp went back (a simulator reset), not a reorder
            self._poses.offer(ns, (pos, quat))

    def offer_joints(self, ns: int, q: NDArray[np.float64]) -> None:
        """A checked joint state stamped ``ns`` (joint angles, hand order)."""
        self._joints = (ns, q)

    @property
    def pairs_on_pose(self) -> bool:
        """Whether a new pose may complete a pair (``exact``: the pose of the joint state's
        stamp may come after it; ``latest`` pairs on the joint states only)."""
        return self._exact

    def geometry_pair(self) -> tuple[int, NDArray[np.float64], Pose] | None:
        """(stamp, joint angles, pose) of the latest joint state and the object pose it
        pairs with, or None (no joint state, no pose of its stamp, or all poses stale: an
        ``object_pose_stale`` event)."""
        if self._joints is None:
            return None
        ns, q = self._joints
        if self._exact:
            if self._pose is None or self._pose[0] != ns:
                return None
            return ns, q, (self._pose[1], self._pose[2])
        got = self._poses.paired(ns, self._max_age_ns)
        if got is None:
            if self._poses:
                self.health.event("object_pose_stale")
            return None
        self._poses.forget_before(got[0])
        return ns, q, got[1]

    def from_joints(self, ns: int, q: NDArray[np.float64], pose: Pose) -> Normals:
        """The geometry normals of the joint state (q, stamped ``ns``) and the object
        ``pose`` (position, quaternion w, x, y, z), fingertips by DH kinematics."""
        tips, _ = hand_tips_and_jacobian(self.fingers, q)
        return self.from_geometry(ns, pose[0], pose[1], tips, ns * 1e-9)

    def from_geometry(self, ns: int, pos: NDArray[np.float64], quat: NDArray[np.float64],
                      tips: NDArray[np.float64], t: float) -> Normals:
        """The geometry normals of the state stamped ``ns`` (``t``: the extractor's stamp
        [s]) from the object pose and the fingertips, dropouts applied."""
        res = self.extractor.from_geometry(pos, quat, tips, t)
        return self.dropped(ns, (res.points, res.normals, res.valid))

