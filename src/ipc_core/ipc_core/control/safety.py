"""Output limits and safety monitors of the controller (message-free; numpy, one numba kernel).

* :func:`saturate_torques`: per-joint torque saturation with a report of which joints hit
  the limit and by how much.
* :func:`limit_tip_forces`: scale each finger's joint torques so that the Cartesian
  fingertip force it commands, ``F_i = (J_i^T)^+ tau_i`` (the least-squares force whose
  Jacobian-transpose map is tau_i), stays below ``tip_force_limit`` (DLR Hand II: 30 N).
  Finger i's torques and Jacobian columns are its joint range (:class:`FingerJoints`, the
  hand's ``finger_joints``), so fingers may have different joint counts.
  The hand's own gravity torques (``bias``) are excluded from the force and kept unscaled.
  Its reference is a batched numpy solve; the one kernel (numba, a 3x3 Cholesky per finger)
  agrees within 1e-9 relative and :func:`tip_force_peak` is its one-call form for every
  tick. The kernel runs when the inputs have its compiled typing (checked first).
* :func:`friction_margin`: per finger, the friction-cone margin ``mu |f_n| - |f_t|`` of the
  measured contact forces and the utilisation ratio ``|f_t| / (mu |f_n|)`` (>= 1: slipping).
* :func:`hold_torque`: the command that holds the joints (gravity + PD), of the
  controller's hold fallback and of the simulator's command watchdog.
* :func:`inertia_condition`: condition number of a symmetric inertia matrix.
"""

from __future__ import annotations

import functools
import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, TypeAlias

import numpy as np
from numpy.typing import NDArray

from ..jit import jit_disabled
from ..validation import fail

if TYPE_CHECKING:
    from ..model.hand_description import HandDescription

try:  # the kernels are optional: without numba the numpy references run
    import numba
except ImportError:  # pragma: no cover - depends on the environment
    numba = None


def _njit(func):  # type: ignore[no-untyped-def]
    """numba.njit with the core's options, or the function itself without numba."""
    if numba is None:
        return func
    return numba.njit(cache=True, nogil=True, error_model="numpy")(func)


__all__ = ["SafetyConfig", "SaturationReport", "TipForceReport", "FrictionMargin",
           "FingerJoints", "Fingers", "finger_joints", "saturate_torques", "limit_tip_forces",
           "tip_force_peak", "tick_guard", "warm_up", "margin_from_sums",
           "friction_margin", "hold_torque", "inertia_condition"]


@dataclass(frozen=True)
class SafetyConfig:
    """Thresholds of the safety monitors.

    Attributes:
        torque_limit: per-joint saturation [N m], > 0.
        tip_force_limit: Cartesian fingertip force limit [N], > 0 (inf = off).
        friction: Coulomb friction coefficient mu assumed for the margin, > 0.
        slip_warn_ratio: warn when |f_t| / (mu |f_n|) exceeds this, in (0, 1].
        min_conditioning: fall back (hold) when the virtual-frame conditioning is below, [0, 1).
        max_inertia_condition: warn/fall back when cond(M) exceeds this, > 1.
    """

    torque_limit: float = 500.0
    tip_force_limit: float = float("inf")
    friction: float = 1.0
    slip_warn_ratio: float = 0.8
    min_conditioning: float = 1e-3
    max_inertia_condition: float = 1e8

    def __post_init__(self) -> None:
        o = "SafetyConfig"
        if not (np.isfinite(self.torque_limit) and self.torque_limit > 0):
            raise fail(o, "torque_limit", self.torque_limit, "finite and > 0")
        if not (self.tip_force_limit > 0):
            raise fail(o, "tip_force_limit", self.tip_force_limit, "> 0 (inf = off)")
        if not (np.isfinite(self.friction) and self.friction > 0):
            raise fail(o, "friction", self.friction, "finite and > 0")
        if not 0.0 < self.slip_warn_ratio <= 1.0:
            raise fail(o, "slip_warn_ratio", self.slip_warn_ratio, "in (0, 1]")
        if not 0.0 <= self.min_conditioning < 1.0:
            raise fail(o, "min_conditioning", self.min_conditioning, "in [0, 1)")
        if not (np.isfinite(self.max_inertia_condition) and self.max_inertia_condition > 1):
            raise fail(o, "max_inertia_condition", self.max_inertia_condition, "finite, > 1")


@dataclass(frozen=True)
class SaturationReport:
    """Result of :func:`saturate_torques`.

    Attributes:
        tau: saturated torques.
        joints: indices of the joints that hit the limit.
        peak: largest |tau| before saturation.
    """

    tau: NDArray[np.float64]
    joints: tuple[int, ...]
    peak: float

    @property
    def saturated(self) -> bool:
        return bool(self.joints)


def saturate_torques(tau: NDArray[np.float64], limit: float | NDArray[np.float64]
                     ) -> SaturationReport:
    """Clip each joint torque to [-limit, limit] (scalar or per joint)."""
    t = np.asarray(tau, dtype=float)
    lim = np.broadcast_to(np.asarray(limit, dtype=float), t.shape)
    out = np.clip(t, -lim, lim)
    joints = tuple(int(i) for i in np.flatnonzero(np.abs(t) > lim))
    return SaturationReport(out, joints, float(np.max(np.abs(t))) if t.size else 0.0)


@dataclass(frozen=True)
class TipForceReport:
    """Result of :func:`limit_tip_forces`.

    Attributes:
        tau: torques after scaling.
        force: |F_i| per finger before scaling [N].
        scale: factor applied to each finger's (tau_i - bias_i), in (0, 1].
    """

    tau: NDArray[np.float64]
    force: NDArray[np.float64]
    scale: NDArray[np.float64]

    @property
    def limited(self) -> tuple[int, ...]:
        return tuple(int(i) for i in np.flatnonzero(self.scale < 1.0))


@dataclass(frozen=True, eq=False)
class FingerJoints:
    """Each finger's joint index range ``[start, stop)`` in the hand's joint order: which
    torques are the finger's and which columns of the fingertip Jacobian its block has.

    The ranges are those of :attr:`HandDescription.finger_joints`: consecutive, in finger
    order, covering the hand's joints, at least one joint each (fingers of different joint
    counts, e.g. a 3-joint thumb and 4-joint fingers). Checked at construction.

    Attributes:
        ranges: ``(start_i, stop_i)`` per finger, converted to a read-only C-contiguous
            int64 array (N, 2) (the typing the kernels take).
        n_joints: the hand's joint count (the torques' length).
    """

    ranges: NDArray[np.int64]
    n_joints: int
    counts: NDArray[np.int64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        o = "FingerJoints"
        nv = self.n_joints
        if isinstance(nv, bool) or not isinstance(nv, (int, np.integer)) or nv < 1:
            raise fail(o, "n_joints", nv, "an integer >= 1")
        try:
            r = np.array(self.ranges, dtype=np.int64)
            exact = np.array_equal(r, np.asarray(self.ranges, dtype=float))
        except (TypeError, ValueError) as exc:
            raise fail(o, "ranges", self.ranges, "pairs (start, stop) of integers") from exc
        if r.ndim != 2 or r.shape[0] < 1 or r.shape[1] != 2 or not exact:
            raise fail(o, "ranges", self.ranges, "one pair (start, stop) of integers per "
                       "finger, at least one finger")
        if not (r[0, 0] == 0 and r[-1, 1] == nv and np.all(r[1:, 0] == r[:-1, 1])
                and np.all(r[:, 1] > r[:, 0])):
            raise fail(o, "ranges", r.tolist(), f"consecutive [start, stop) ranges of at "
                       f"least one joint covering the {int(nv)} joints, in order")
        r.flags.writeable = False
        counts = r[:, 1] - r[:, 0]
        counts.flags.writeable = False
        object.__setattr__(self, "ranges", r)
        object.__setattr__(self, "n_joints", int(nv))
        object.__setattr__(self, "counts", counts)

    @property
    def n_fingers(self) -> int:
        return int(self.ranges.shape[0])

    @classmethod
    def of(cls, hand: HandDescription) -> FingerJoints:
        """The joint ranges of a hand description."""
        return cls(np.array(hand.finger_joints, dtype=np.int64), hand.n_joints)

    @classmethod
    def equal(cls, n_fingers: int, n_joints: int) -> FingerJoints:
        """``n_fingers`` fingers of ``n_joints / n_fingers`` joints each (finger i owns
        joints ``i nj .. (i + 1) nj - 1``): the layout of the uniform hands."""
        if (isinstance(n_fingers, bool) or not isinstance(n_fingers, (int, np.integer))
                or n_fingers < 1 or n_joints % n_fingers):
            raise fail("FingerJoints", "n_fingers", n_fingers,
                       f"an integer >= 1 dividing the {n_joints} joints (fingers of "
                       "different joint counts need their ranges)")
        nj = int(n_joints) // int(n_fingers)
        starts = np.arange(int(n_fingers), dtype=np.int64) * nj
        return cls(np.stack([starts, starts + nj], axis=1), int(n_joints))


#: what the tip-force functions take as the fingers' layout: the ranges (a
#: :class:`FingerJoints`, or pairs ``(start, stop)`` as ``HandDescription.finger_joints``),
#: or a number N of fingers of equal joint counts
Fingers: TypeAlias = FingerJoints | Sequence[tuple[int, int]] | int


@functools.lru_cache(maxsize=64)
def _cached_layout(key: int | tuple[tuple[int, int], ...], n_joints: int) -> FingerJoints:
    if isinstance(key, int):
        return FingerJoints.equal(key, n_joints)
    return FingerJoints(np.array(key, dtype=np.int64).reshape(-1, 2), n_joints)


def finger_joints(fingers: Fingers, n_joints: int) -> FingerJoints:
    """``fingers`` as the checked :class:`FingerJoints` of a hand of ``n_joints`` joints
    (the same instance when it is one; ConfigError naming the reason otherwise)."""
    if type(fingers) is FingerJoints:
        if fingers.n_joints != n_joints:
            raise fail("FingerJoints", "n_joints", fingers.n_joints,
                       f"the torques' length {n_joints}")
        return fingers
    if isinstance(fingers, (int, np.integer)) and not isinstance(fingers, bool):
        return _cached_layout(int(fingers), int(n_joints))
    try:
        key = tuple((operator.index(a), operator.index(b))
                    for a, b in fingers)  # type: ignore[union-attr]
    except (TypeError, ValueError) as exc:
        raise fail("FingerJoints", "ranges", fingers,
                   "pairs (start, stop) of integers, or a number of fingers") from exc
    return _cached_layout(key, int(n_joints))


# The fingertip-force limit: _tip_forces_numpy (a batched solve, lstsq for a singular
# finger) is the reference; _tip_force_norms_kernel (a 3x3 Cholesky per finger, built on
# _tip_forces_kernel) the kernel, equal to it within 1e-9 relative
# (tests/unit/test_input_checks.py; fingers of 3, 4, 5 joints:
# tests/unit/test_tip_force_layout.py). Finger i's block of the Jacobian is its rows
# 3i..3i+2 and its joints' columns ``ranges[i]``. The kernel returns NaN for a singular
# finger, where the reference's least-squares force is used instead.


@_njit
def _tip_forces_kernel(active: NDArray[np.float64], jac: NDArray[np.float64],
                       ranges: NDArray[np.int64]) -> NDArray[np.float64]:
    """F_i = (J_i J_i^T)^-1 J_i active_i per finger (3x3 Cholesky); NaN row if singular.
    ``active`` (n_joints,) in hand order, finger i's joints ``ranges[i]``."""
    n = ranges.shape[0]
    out = np.empty((n, 3))
    a = np.empty((3, 3))
    b = np.empty(3)
    for i in range(n):
        r0, c0, c1 = 3 * i, ranges[i, 0], ranges[i, 1]
        for r in range(3):
            acc = 0.0
            for k in range(c0, c1):
                acc += jac[r0 + r, k] * active[k]
            b[r] = acc
            for c in range(r + 1):
                acc = 0.0
                for k in range(c0, c1):
                    acc += jac[r0 + r, k] * jac[r0 + c, k]
                a[r, c] = acc
        # Cholesky of the SPD 3x3 J J^T; a non-positive pivot = singular finger
        l00 = a[0, 0]
        if not l00 > 0.0:
            out[i, :] = np.nan
            continue
        l00 = np.sqrt(l00)
        l10 = a[1, 0] / l00
        l20 = a[2, 0] / l00
        d1 = a[1, 1] - l10 * l10
        if not d1 > 1e-300:
            out[i, :] = np.nan
            continue
        l11 = np.sqrt(d1)
        l21 = (a[2, 1] - l20 * l10) / l11
        d2 = a[2, 2] - l20 * l20 - l21 * l21
        if not d2 > 1e-300:
            out[i, :] = np.nan
            continue
        l22 = np.sqrt(d2)
        y0 = b[0] / l00
        y1 = (b[1] - l10 * y0) / l11
        y2 = (b[2] - l20 * y0 - l21 * y1) / l22
        x2 = y2 / l22
        x1 = (y1 - l21 * x2) / l11
        x0 = (y0 - l10 * x1 - l20 * x2) / l00
        out[i, 0], out[i, 1], out[i, 2] = x0, x1, x2
    return out


@_njit
def _tip_force_norms_kernel(tau: NDArray[np.float64], bias: NDArray[np.float64],
                            jac: NDArray[np.float64], ranges: NDArray[np.int64],
                            out: NDArray[np.float64]) -> float:
    """|F_i| of ``tau - bias`` split per finger (joints ``ranges[i]``) into ``out`` (N,),
    NaN for a singular finger; returns their largest, NaN if any is NaN (as numpy's max)."""
    n = ranges.shape[0]
    active = np.empty(tau.shape[0])
    for k in range(tau.shape[0]):
        active[k] = tau[k] - bias[k]
    f = _tip_forces_kernel(active, jac, ranges)
    peak = -math.inf
    for i in range(n):
        out[i] = np.sqrt(f[i, 0] * f[i, 0] + f[i, 1] * f[i, 1] + f[i, 2] * f[i, 2])
        if math.isnan(out[i]) or math.isnan(peak):
            peak = math.nan
        elif out[i] > peak:
            peak = out[i]
    return peak


@_njit
def _ranges_partition(ranges: NDArray[np.int64], n_joints: int) -> bool:
    """The ranges are (N, 2), N >= 1, consecutive, non-empty and cover 0..n_joints (what
    :class:`FingerJoints` checks; for the kernel that takes a bare array)."""
    n = ranges.shape[0]
    if n < 1 or ranges.shape[1] != 2 or ranges[0, 0] != 0 or ranges[n - 1, 1] != n_joints:
        return False
    for i in range(n):
        if ranges[i, 1] <= ranges[i, 0] or (i > 0 and ranges[i, 0] != ranges[i - 1, 1]):
            return False
    return True


def _tip_forces_numpy(active: NDArray[np.float64], jac: NDArray[np.float64],
                      fingers: FingerJoints) -> NDArray[np.float64]:
    """F_i = (J_i^T)^+ active_i per finger: (J J^T)^-1 J active_i for a full-rank 3 x nj_i
    block, the least-squares solution when a finger is singular (the reference).

    The blocks are solved in one batch, zero-padded to the widest finger (zero columns
    change neither J J^T nor J active)."""
    n, width = fingers.n_fingers, int(fingers.counts.max())
    blocks = np.zeros((n, 3, width))
    act = np.zeros((n, width))
    spans = fingers.ranges.tolist()
    for i, (c0, c1) in enumerate(spans):
        blocks[i, :, :c1 - c0] = jac[3 * i:3 * i + 3, c0:c1]
        act[i, :c1 - c0] = active[c0:c1]
    try:
        return np.linalg.solve(blocks @ blocks.transpose(0, 2, 1),
                               blocks @ act[..., None])[..., 0]
    except np.linalg.LinAlgError:
        return np.stack([np.linalg.lstsq(jac[3 * i:3 * i + 3, c0:c1].T, active[c0:c1],
                                         rcond=1e-9)[0]
                         for i, (c0, c1) in enumerate(spans)])


_USE_KERNEL = numba is not None and not jit_disabled()


def _kernel_applies(tau: object, bias: object, jac: object, fingers: FingerJoints) -> bool:
    """The kernel is on and the arrays have the typing it is compiled for (float64
    ndarrays, jac C-contiguous (3N, n_joints) for the N fingers of ``fingers``, a checked
    layout), checked before the call (every tick: plain comparisons, no generator)."""
    nd = np.ndarray
    if not (_USE_KERNEL and type(tau) is nd and type(bias) is nd and type(jac) is nd):
        return False
    f64 = _F64
    if not (tau.dtype is f64 and bias.dtype is f64  # type: ignore[union-attr]
            and jac.dtype is f64):  # type: ignore[union-attr]
        return False
    n = tau.shape[0]  # type: ignore[union-attr]
    return (tau.ndim == 1 and bias.shape == (n,)  # type: ignore[union-attr]
            and fingers.n_joints == n
            and jac.shape == (3 * fingers.ranges.shape[0], n)  # type: ignore[union-attr]
            and jac.flags.c_contiguous)  # type: ignore[union-attr]


_F64 = np.dtype(np.float64)


def warm_up() -> None:
    """Load (or compile, the first time on a machine) the tip-force kernel, so that the
    first controller tick does not pay it inside hand_sim's command timeout."""
    if _USE_KERNEL:
        one = FingerJoints.equal(1, 3).ranges
        _tip_force_norms_kernel(np.ones(3), np.zeros(3), np.eye(3), one, np.empty(1))
        _tick_guard_kernel(np.ones(3), np.ones(3), np.eye(3), one, np.zeros(3))
        _sym_eigvals(np.eye(2))
        _inertia_condition_kernel(np.eye(2))


def tip_force_peak(tau: NDArray[np.float64], jac: NDArray[np.float64], fingers: Fingers,
                   bias: NDArray[np.float64]) -> float:
    """max_i |(J_i^T)^+ (tau_i - bias_i)|: the ``force.max()`` of :func:`limit_tip_forces`
    (NaN when a finger's Jacobian is singular for the compiled kernel), in one call.

    For the controller node's every tick: when the peak is within the limit (the usual
    case) the torques are untouched and the report is not needed; otherwise it calls
    :func:`limit_tip_forces`. Without the kernel it is that function's ``force.max()``."""
    layout = finger_joints(fingers, np.shape(tau)[0])
    if _kernel_applies(tau, bias, jac, layout):
        return _tip_force_norms_kernel(tau, bias, jac, layout.ranges,
                                       np.empty(layout.n_fingers))
    return float(limit_tip_forces(tau, jac, layout, math.inf, bias).force.max())


# The per-tick guard of the controller loop: the finiteness of the control law's torques
# and the tip-force peak of its command in one compiled call. _tick_guard_numpy is the
# specification; the kernel is bit-identical to it (the same _tip_force_norms_kernel for the
# peak; tests/unit/test_safety_guard.py). The kernel has one explicit signature (float64
# C-contiguous arrays, the controller's own, and the fingers' int64 (N, 2) joint ranges):
# any other typing raises TypeError at the call, not a compilation, and tick_guard then
# runs the specification.
def _tick_guard(tau_unsaturated: NDArray[np.float64], tau: NDArray[np.float64],
                jac: NDArray[np.float64], ranges: NDArray[np.int64],
                bias: NDArray[np.float64]) -> tuple[int, float]:
    """(status, peak): status 1 when every component of ``tau_unsaturated`` is finite, 0
    when one is not (peak NaN), -1 when the shapes are not (n_joints,), (3N, n_joints),
    (n_joints,) or the ranges not N consecutive ranges covering the joints (the
    specification decides); peak is :func:`tip_force_peak` of ``tau``."""
    nv = tau.shape[0]
    n = ranges.shape[0]
    if not (tau_unsaturated.shape[0] == nv and bias.shape[0] == nv
            and jac.shape[0] == 3 * n and jac.shape[1] == nv and _ranges_partition(ranges, nv)):
        return -1, math.nan
    for i in range(nv):
        if not math.isfinite(tau_unsaturated[i]):
            return 0, math.nan
    return 1, _tip_force_norms_kernel(tau, bias, jac, ranges, np.empty(n))


if _USE_KERNEL:  # compiled (or loaded from numba's cache) at import
    _F8_C1 = numba.types.Array(numba.types.float64, 1, "C")
    _tick_guard_kernel = numba.njit(
        numba.types.Tuple((numba.types.int64, numba.types.float64))(
            _F8_C1, _F8_C1, numba.types.Array(numba.types.float64, 2, "C"),
            # read-only: FingerJoints' ranges are (a writeable array converts to it)
            numba.types.Array(numba.types.int64, 2, "C", readonly=True), _F8_C1),
        cache=True, nogil=True, error_model="numpy")(_tick_guard)
else:
    _tick_guard_kernel = None


def _tick_guard_numpy(tau_unsaturated: NDArray[np.float64], tau: NDArray[np.float64],
                      jac: NDArray[np.float64], fingers: Fingers, bias: NDArray[np.float64]
                      ) -> tuple[bool, float]:
    """:func:`tick_guard` in numpy (the specification)."""
    if not np.isfinite(np.asarray(tau_unsaturated, dtype=float)).all():
        return False, math.nan
    return True, tip_force_peak(tau, jac, fingers, bias)


def tick_guard(tau_unsaturated: NDArray[np.float64], tau: NDArray[np.float64],
               jac: NDArray[np.float64], fingers: Fingers, bias: NDArray[np.float64]
               ) -> tuple[bool, float]:
    """The controller loop's checks of a computed tick, in one call: (every component of
    the law's torques ``tau_unsaturated`` is finite, :func:`tip_force_peak` of the command
    ``tau``); the peak is NaN when the torques are not finite (then they are not sent).

    Args:
        tau_unsaturated: the control law's torques before saturation (n_joints,).
        tau: the command (n_joints,).
        jac: fingertip position Jacobian (3N, n_joints), block-diagonal over the fingers'
            joint ranges.
        fingers: the fingers' joint ranges (:class:`FingerJoints`, made once per hand: the
            per-tick form; or their pairs, or N for fingers of equal joint counts).
        bias: the hand's gravity torques, excluded from the tip force (n_joints,).
    """
    if _USE_KERNEL:
        ranges = (fingers.ranges if type(fingers) is FingerJoints
                  else finger_joints(fingers, np.shape(tau)[0]).ranges)
        try:
            status, peak = _tick_guard_kernel(tau_unsaturated, tau, jac, ranges, bias)
        except TypeError:  # another typing than the kernel's one signature
            if all(type(a) is np.ndarray and a.dtype == np.float64 and a.flags.c_contiguous
                   for a in (tau_unsaturated, tau, jac, bias)) and jac.ndim == 2 \
                    and tau.ndim == tau_unsaturated.ndim == bias.ndim == 1:
                raise  # the kernel's own typing: the call is wrong, not the inputs
            status, peak = -1, math.nan
        if status >= 0:
            return status == 1, peak
    return _tick_guard_numpy(tau_unsaturated, tau, jac, fingers, bias)


def limit_tip_forces(tau: NDArray[np.float64], jac: NDArray[np.float64], fingers: Fingers,
                     limit: float, bias: NDArray[np.float64] | None = None) -> TipForceReport:
    """Scale finger torques so that |(J_i^T)^+ (tau_i - bias_i)| <= limit.

    Args:
        tau: joint torques (n_joints,) in hand order (finger i owns the joints of its
            range, ``fingers``).
        jac: fingertip position Jacobian (3N, n_joints), block-diagonal over the fingers'
            joint ranges (finger i's block: rows 3i..3i+2, its joints' columns).
        fingers: the fingers' joint ranges (:class:`FingerJoints`, or their pairs as
            ``HandDescription.finger_joints``, or N for fingers of equal joint counts).
        limit: fingertip force limit [N] (inf = report only).
        bias: torques excluded from the force and not scaled (the hand's gravity),
            (n_joints,).
    """
    t = np.asarray(tau, dtype=float)
    b = np.zeros_like(t) if bias is None else np.asarray(bias, dtype=float)
    jac = np.ascontiguousarray(jac, dtype=float)
    layout = finger_joints(fingers, t.shape[0])
    n_fingers = layout.n_fingers
    mag = None
    if _kernel_applies(t, b, jac, layout):
        mag = np.empty(n_fingers)
        if _tip_force_norms_kernel(t, b, jac, layout.ranges, mag) <= limit:
            return TipForceReport(t, mag, np.ones(n_fingers))  # untouched (bit-exact)
        if np.isnan(mag).any():
            mag = None  # a singular finger: the reference's least-squares force
    active = t - b
    if mag is None:
        force = _tip_forces_numpy(active, jac, layout)
        mag = np.sqrt((force * force).sum(axis=1))
    scale = np.ones(n_fingers)
    over = ~(mag <= limit)  # NaN (singular finger) counts as over: that finger is zeroed
    if not over.any():
        return TipForceReport(t, mag, scale)  # untouched (bit-exact)
    scale[over] = np.where(np.isfinite(mag[over]), limit / mag[over], 0.0)
    out = b + active * np.repeat(scale, layout.counts)
    return TipForceReport(out, mag, scale)


@dataclass(frozen=True)
class FrictionMargin:
    """Per-finger friction-cone state from measured contact forces.

    Attributes:
        margin: mu |f_n| - |f_t| summed over the finger's contacts [N] (0 without contact).
        ratio: |f_t| / (mu |f_n|) (0 without contact; >= 1 slipping or about to).
        in_contact: whether the finger has a contact with a positive normal force.
    """

    margin: NDArray[np.float64]
    ratio: NDArray[np.float64]
    in_contact: NDArray[np.bool_]

    def near_slip(self, warn_ratio: float) -> tuple[int, ...]:
        return tuple(int(i) for i in np.flatnonzero(self.in_contact & (self.ratio > warn_ratio)))


def friction_margin(force_normal: NDArray[np.float64], force_t1: NDArray[np.float64],
                    force_t2: NDArray[np.float64], finger: NDArray[np.int64], n_fingers: int,
                    mu: float) -> FrictionMargin:
    """Friction-cone margin per finger (contacts of one finger are summed)."""
    fn = np.abs(np.asarray(force_normal, dtype=float))
    ft = np.hypot(np.asarray(force_t1, dtype=float), np.asarray(force_t2, dtype=float))
    fg = np.asarray(finger, dtype=np.int64)
    sel = (fg >= 0) & (fg < n_fingers)
    sum_n = np.bincount(fg[sel], weights=fn[sel], minlength=n_fingers)[:n_fingers]
    sum_t = np.bincount(fg[sel], weights=ft[sel], minlength=n_fingers)[:n_fingers]
    return margin_from_sums(sum_n, sum_t, mu)


def margin_from_sums(sum_n: NDArray[np.float64], sum_t: NDArray[np.float64], mu: float
                     ) -> FrictionMargin:
    """:func:`friction_margin` from the per-finger sums of |f_n| and |f_t| (e.g. those of
    ``contact_kernels.finger_force_sums``)."""
    n_fingers = sum_n.shape[0]
    in_contact = sum_n > 0.0
    margin = mu * sum_n - sum_t
    ratio = np.zeros(n_fingers)
    ratio[in_contact] = sum_t[in_contact] / (mu * sum_n[in_contact])
    margin[~in_contact] = 0.0
    return FrictionMargin(margin, ratio, in_contact)


def hold_torque(q: NDArray[np.float64], qd: NDArray[np.float64], q_hold: NDArray[np.float64],
                gravity: NDArray[np.float64], kp: float, kd: float,
                limit: float, feedforward: NDArray[np.float64] | None = None
                ) -> NDArray[np.float64]:
    """The hold law: ``tau = g(q) [+ tau_ff] + kp (q_hold - q) - kd qd``, clipped.

    The one law of both holds: the controller's fallback (``gravity`` the hand model's
    gravity torques, no feed-forward) and the simulator's command watchdog (``gravity``
    MuJoCo's bias forces, ``feedforward`` the last command's grasp forces, so a held
    object stays squeezed). Non-finite components are zeroed before the clip.

    Args:
        q: joint angles (4N,).
        qd: joint velocities (4N,).
        q_hold: the joint angles to hold (4N,).
        gravity: gravity (or bias) torques at q (4N,).
        kp: stiffness [N m/rad].
        kd: damping [N m s/rad].
        limit: torque limit [N m].
        feedforward: torques added unchanged before the PD terms (4N,), or None.
    """
    base = np.asarray(gravity, float)
    if feedforward is not None:
        base = base + np.asarray(feedforward, float)
    tau = base + kp * (np.asarray(q_hold) - q) - kd * np.asarray(qd)
    tau = np.where(np.isfinite(tau), tau, 0.0)
    return np.clip(tau, -limit, limit)


@_njit
def _sym_eigvals(m: NDArray[np.float64]) -> NDArray[np.float64]:
    """Eigenvalues of a symmetric matrix by cyclic Jacobi rotations (unsorted).

    For :func:`inertia_condition` on the control path: LAPACK's eigvalsh wakes OpenBLAS's
    threads for a 16 x 16 matrix, which costs far more than the arithmetic when it runs
    once in a while between other work. Rotations skip exact zeros, so a block-diagonal
    matrix (a hand's fingers on a fixed palm) costs only its blocks' rotations.
    """
    n = m.shape[0]
    a = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            a[i, j] = 0.5 * (m[i, j] + m[j, i])
    for _ in range(100):
        off = 0.0
        diag = 0.0
        for p in range(n):
            diag += a[p, p] * a[p, p]
            for q in range(p + 1, n):
                off += a[p, q] * a[p, q]
        if off <= 1e-36 * diag:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):  # A P
                    akp, akq = a[k, p], a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(n):  # P^T (A P)
                    apk, aqk = a[p, k], a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk
    out = np.empty(n)
    for i in range(n):
        out[i] = a[i, i]
    return out


@_njit
def _inertia_condition_kernel(m: NDArray[np.float64]) -> float:
    """:func:`inertia_condition` of a square matrix in one call: the finiteness check,
    :func:`_sym_eigvals` and the ratio (the numpy calls around the eigenvalues cost more
    than them when the check runs once in a while between other work)."""
    n = m.shape[0]
    for i in range(n):
        for j in range(n):
            if not math.isfinite(m[i, j]):
                return math.inf
    ev = _sym_eigvals(m)
    lo = ev[0]
    hi = ev[0]
    for i in range(1, n):
        lo = min(lo, ev[i])
        hi = max(hi, ev[i])
    if lo <= 0.0:
        return math.inf
    return hi / lo


def inertia_condition(mass: NDArray[np.float64]) -> float:
    """cond(M) = lambda_max / lambda_min of a symmetric matrix (inf if not positive definite
    or not finite)."""
    m = np.asarray(mass, dtype=float)
    if (_USE_KERNEL and m.ndim == 2 and m.shape[0] == m.shape[1] and m.shape[0] > 0
            and m.flags.c_contiguous):
        return _inertia_condition_kernel(m)
    if not np.all(np.isfinite(m)):
        return float("inf")
    if _USE_KERNEL and m.ndim == 2 and m.shape[0] == m.shape[1]:
        ev = _sym_eigvals(np.ascontiguousarray(m))
        lo, hi = float(ev.min()), float(ev.max())
    else:
        ev = np.linalg.eigvalsh(0.5 * (m + m.T))
        lo, hi = float(ev[0]), float(ev[-1])
    if lo <= 0.0:
        return float("inf")
    return hi / lo
