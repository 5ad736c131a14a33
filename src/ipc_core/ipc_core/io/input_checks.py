"""Message-free checks of the arrays the nodes receive (numpy only).

Every check returns a :class:`CheckResult`; a rejected input names the field, the offending
value (shortened) and the rule, so a node can log ``"rejected <topic>: <result.message>"``
and keep its last good state. Nothing here raises for bad *input*: bad data is an expected
event at a system boundary, not a programming error.

Bounds are configurable (:class:`InputBounds`); the defaults are "absurd" limits that no
sane sensor or controller produces for the thesis hand (units: rad, rad/s, N m, N, length
unit of the hand), so that they catch garbage without clipping real data.

:func:`check_contacts` and :func:`check_normals` are the references of the compiled cloud
checks ``contact_kernels.cloud_fast_ok`` and ``contact_kernels.normals_cloud``, which the
nodes run first: a kernel only answers "valid" (the same verdict as the reference on every
cloud of ``tests/unit/test_contact_kernels.py``); for anything else the node runs the
reference here, which names the field and the reason.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from ..validation import fail

__all__ = [
    "CheckResult", "InputBounds", "StampTracker", "OK", "check_vector", "check_joint_state",
    "reorder_by_name", "check_pose", "check_command", "check_wrench", "check_contacts",
    "check_normals", "check_stamp_age", "short",
]


def short(value: object, limit: int = 80) -> str:
    """A printable, bounded representation of ``value`` for a warning."""
    if isinstance(value, np.ndarray):
        with np.printoptions(precision=4, threshold=8, edgeitems=3):
            text = np.array2string(value, separator=", ")
    elif isinstance(value, str):
        text = value
    else:
        text = repr(value)
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


@dataclass(frozen=True)
class CheckResult:
    """Outcome of one check.

    Attributes:
        ok: True when the input is accepted.
        field: the offending field (message field path), '' when ok.
        value: printable offending value, '' when ok.
        reason: the rule that was broken, '' when ok.
    """

    ok: bool
    field: str = ""
    value: str = ""
    reason: str = ""

    @property
    def message(self) -> str:
        if self.ok:
            return "ok"
        return f"field {self.field} = {self.value}: {self.reason}"

    @staticmethod
    def bad(field: str, value: object, reason: str) -> CheckResult:
        return CheckResult(False, field, short(value), reason)


OK = CheckResult(True)


@dataclass(frozen=True)
class InputBounds:
    """Absurd-magnitude bounds of the inputs (all > 0, finite).

    Attributes:
        position: |q| [rad].
        velocity: |qd| [rad/s].
        torque: |tau| of a command [N m] (the simulator clamps to its limit anyway; larger
            values are taken as garbage, not as a request to saturate).
        force: |f| of a wrench or contact force [N].
        moment: |m| of a wrench [N m].
        coordinate: |x| of a point or pose position [length unit].
        unit_tol: tolerance of | |n| - 1 | for unit normals and quaternions.
    """

    position: float = 100.0
    velocity: float = 1.0e4
    torque: float = 1.0e5
    force: float = 1.0e6
    moment: float = 1.0e6
    coordinate: float = 1.0e3
    unit_tol: float = 1.0e-3

    def __post_init__(self) -> None:
        for name in ("position", "velocity", "torque", "force", "moment", "coordinate",
                     "unit_tol"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and np.isfinite(v) and v > 0):
                raise fail("InputBounds", name, v, "finite and > 0")


def check_vector(field: str, values: NDArray[np.float64], size: int | None,
                 max_abs: float) -> CheckResult:
    """Finite, of ``size`` values (None = any), every |value| <= max_abs."""
    arr = np.asarray(values, dtype=float).reshape(-1)
    if size is not None and arr.size != size:
        return CheckResult.bad(field, f"{arr.size} values", f"must have {size} values")
    if not arr.size or np.abs(arr).max() <= max_abs:  # fast path; NaN compares False
        return OK
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        return CheckResult.bad(f"{field}[{bad}]", float(arr[bad]), "must be finite")
    if arr.size:
        k = int(np.argmax(np.abs(arr)))
        if abs(arr[k]) > max_abs:
            return CheckResult.bad(f"{field}[{k}]", float(arr[k]),
                                   f"|value| must be <= {max_abs:g} (absurd magnitude)")
    return OK


def reorder_by_name(names: Sequence[str], expected: Sequence[str]
                    ) -> tuple[NDArray[np.intp] | None, CheckResult]:
    """Index array idx with ``msg_values[idx]`` the values of the ``expected`` joints, in
    that order: a driver's message maps by name, in any order, with extra joints.

    Names not in ``expected`` are another device's joints (a wrist, an arm, a passive
    joint the hand model does not have): they are ignored, neither their names nor their
    values are inspected. Returns (None, OK) when the names are the expected ones in the
    expected order (no copy needed), (idx, OK) otherwise, (None, rejection) when a name is
    missing or an expected name appears twice (which of the values is meant is unknown).
    The mapping of a name list is cached: a driver sends the same names in every message.
    """
    return _name_index(tuple(names), tuple(expected))


@lru_cache(maxsize=16)
def _name_index(names: tuple[str, ...], expected: tuple[str, ...]
                ) -> tuple[NDArray[np.intp] | None, CheckResult]:
    if names == expected:
        return None, OK
    if not names:
        return None, CheckResult.bad("name", list(names),
                                     f"must list the joints {list(expected)}")
    pos: dict[str, int] = {}
    exp_set = set(expected)
    for i, n in enumerate(names):
        if n in pos and n in exp_set:
            return None, CheckResult.bad("name", n, f"duplicate joint name (name[{pos[n]}] "
                                         f"and name[{i}])")
        pos.setdefault(n, i)
    missing = [n for n in expected if n not in pos]
    if missing:
        return None, CheckResult.bad("name", missing, f"missing joint name(s): every one "
                                     f"of the hand's {len(expected)} joints is needed")
    idx = np.array([pos[n] for n in expected], dtype=np.intp)
    idx.flags.writeable = False  # shared by every caller of the cache
    return idx, OK


def check_joint_state(names: Sequence[str], position: NDArray[np.float64],
                      velocity: NDArray[np.float64], expected: Sequence[str],
                      bounds: InputBounds
                      ) -> tuple[CheckResult, NDArray[np.float64], NDArray[np.float64]]:
    """Validate a JointState's arrays; returns (result, q, qd) in the expected order.

    The message maps by name (:func:`reorder_by_name`): any order, extra joints ignored, a
    missing joint rejected naming it. ``position`` and ``velocity`` need one value per name
    (the controller needs both). A bound violation names the message index and the joint.
    q and qd are only meaningful when the result is ok.
    """
    q = np.asarray(position, dtype=float).reshape(-1)
    qd = np.asarray(velocity, dtype=float).reshape(-1)
    n = len(expected)
    if (q.size == n and qd.size == n and np.abs(q).max() <= bounds.position
            and np.abs(qd).max() <= bounds.velocity
            and (names is expected or list(names) == list(expected))):
        return OK, q, qd  # fast path of the expected message
    m = len(names)
    for field, arr in (("position", q), ("velocity", qd)):
        if m and arr.size != m:
            return (CheckResult.bad(field, f"{arr.size} values",
                                    f"must have one value per name ({m})"), q, qd)
    idx, res = reorder_by_name(names, expected)  # no names: rejected here
    if not res.ok:
        return res, q, qd
    if idx is not None:
        q, qd = q[idx], qd[idx]
    for field, arr, lim in (("position", q, bounds.position),
                            ("velocity", qd, bounds.velocity)):
        res = check_vector(field, arr, n, lim)
        if not res.ok:
            if idx is not None:  # name the message's index and the joint
                k = int(res.field.split("[")[1].rstrip("]"))
                res = CheckResult(False, f"{field}[{int(idx[k])}]", res.value,
                                  f"{res.reason} (joint {expected[k]})")
            return res, q, qd
    return OK, q, qd


def _unit_rows(field: str, rows: NDArray[np.float64], tol: float) -> CheckResult:
    if rows.size == 0:
        return OK
    norms = np.linalg.norm(rows, axis=1)
    bad = np.flatnonzero(~(np.abs(norms - 1.0) <= tol))  # NaN is bad too
    if bad.size:
        k = int(bad[0])
        return CheckResult.bad(f"{field}[{k}]", rows[k], f"must be a unit vector (|n| = "
                               f"{norms[k]:.6g})")
    return OK


def check_pose(position: NDArray[np.float64], quat_wxyz: NDArray[np.float64],
               bounds: InputBounds, field: str = "pose") -> CheckResult:
    """Finite position within bounds and a unit quaternion."""
    res = check_vector(f"{field}.position", position, 3, bounds.coordinate)
    if not res.ok:
        return res
    res = check_vector(f"{field}.orientation", quat_wxyz, 4, 2.0)
    if not res.ok:
        return res
    return _unit_rows(f"{field}.orientation", np.asarray(quat_wxyz, float).reshape(1, 4),
                      bounds.unit_tol)


def check_command(data: NDArray[np.float64], n: int, bounds: InputBounds) -> CheckResult:
    """An effort command: n finite values, |tau| <= bounds.torque."""
    return check_vector("data", data, n, bounds.torque)


def check_wrench(wrench: NDArray[np.float64], bounds: InputBounds) -> CheckResult:
    """A wrench (fx, fy, fz, mx, my, mz)."""
    w = np.asarray(wrench, dtype=float).reshape(-1)
    res = check_vector("wrench.force", w[:3], 3, bounds.force)
    if not res.ok:
        return res
    return check_vector("wrench.torque", w[3:], 3, bounds.moment)


def check_contacts(points: NDArray[np.float64], normals: NDArray[np.float64],
                   force_normal: NDArray[np.float64], force_t: NDArray[np.float64],
                   finger: NDArray[np.float64], n_fingers: int,
                   bounds: InputBounds) -> CheckResult:
    """Contact arrays (K points): coordinates, unit normals, forces, finger indices."""
    k = np.asarray(force_normal).size
    if k == 0:
        return OK
    nr = np.asarray(normals, dtype=float).reshape(k, 3)
    fn = np.asarray(force_normal, dtype=float)
    fg = np.asarray(finger, dtype=float)
    ft = np.asarray(force_t, dtype=float)
    if (np.asarray(points).size == 3 * k and np.abs(points).max() <= bounds.coordinate
            and np.abs(np.einsum("ij,ij->i", nr, nr) - 1.0).max() <= bounds.unit_tol
            and fn.min() >= 0.0 and max(fn.max(), np.abs(ft).max()) <= bounds.force
            and fg.min() >= -1 and fg.max() < n_fingers and np.array_equal(fg, np.round(fg))):
        return OK  # fast path of a valid cloud (one vectorised pass)
    res = check_vector("points", points, 3 * k, bounds.coordinate)
    if res.ok:
        res = check_vector("normals", normals, 3 * k, 2.0)
    if res.ok:
        res = _unit_rows("normals", np.asarray(normals, float).reshape(k, 3), bounds.unit_tol)
    if res.ok:
        res = check_vector("force_normal", force_normal, k, bounds.force)
    if res.ok:
        res = check_vector("force_t", force_t, None, bounds.force)
    if not res.ok:
        return res
    fn = np.asarray(force_normal, dtype=float)
    if k and fn.min() < -1e-6 * max(1.0, float(np.abs(fn).max())):
        i = int(np.argmin(fn))
        return CheckResult.bad(f"force_normal[{i}]", float(fn[i]), "must be >= 0")
    fg = np.asarray(finger, dtype=float)
    bad = np.flatnonzero((fg != np.round(fg)) | (fg < -1) | (fg >= n_fingers))
    if bad.size:
        i = int(bad[0])
        return CheckResult.bad(f"finger[{i}]", float(fg[i]),
                               f"must be an integer in [-1, {n_fingers - 1}]")
    return OK


def check_normals(points: NDArray[np.float64], normals: NDArray[np.float64],
                  valid: NDArray[np.bool_], bounds: InputBounds) -> CheckResult:
    """Per-finger normals cloud: coordinates within bounds, valid normals of unit length."""
    n = np.asarray(valid).size
    nr = np.asarray(normals, dtype=float).reshape(n, 3)
    v = np.asarray(valid, dtype=bool)
    if np.abs(points).max() <= bounds.coordinate and (np.abs(
            np.einsum("ij,ij->i", nr, nr) - 1.0) * v).max() <= bounds.unit_tol:
        return OK  # fast path (squared norm: |n|^2 - 1 ~ 2 (|n| - 1))
    res = check_vector("points", points, 3 * n, bounds.coordinate)
    if not res.ok:
        return res
    nr = np.asarray(normals, dtype=float).reshape(n, 3)
    v = np.asarray(valid, dtype=bool)
    if not v.any():
        return OK
    rows = nr[v]
    res = _unit_rows("normals", rows, bounds.unit_tol)
    if not res.ok:
        k = int(np.flatnonzero(v)[int(res.field.split("[")[1].rstrip("]"))])
        return CheckResult(False, f"normals[{k}]", res.value, res.reason)
    return OK


def check_stamp_age(field: str, stamp_ns: int, now_ns: int, max_age_s: float) -> CheckResult:
    """Reject a stamp older than ``max_age_s`` against ``now_ns`` (skipped when now_ns <= 0
    or the stamp is 0, i.e. 'now' by ROS convention)."""
    if now_ns <= 0 or stamp_ns == 0:
        return OK
    age = (now_ns - stamp_ns) * 1e-9
    if age > max_age_s:
        return CheckResult.bad(field, f"{stamp_ns * 1e-9:.6f}s",
                               f"stale: {age:.3f}s older than now (max {max_age_s:g}s)")
    return OK


class StampTracker:
    """Monotonicity of the stamps of one input.

    :meth:`classify` answers 'new' (later than the last accepted), 'repeat' (equal) or
    'backwards' (earlier). What 'backwards' means is the node's decision: a simulator reset
    for the state stream, a stale message for everything else.
    """

    def __init__(self) -> None:
        self.last_ns = -1

    def classify(self, stamp_ns: int) -> str:
        if stamp_ns == self.last_ns:
            return "repeat"
        return "new" if stamp_ns > self.last_ns else "backwards"

    def accept(self, stamp_ns: int) -> None:
        self.last_ns = stamp_ns

    def reset(self) -> None:
        self.last_ns = -1

    def check_monotonic(self, field: str, stamp_ns: int) -> CheckResult:
        """OK for new or repeated stamps, a rejection naming the field for a backwards one."""
        if self.classify(stamp_ns) == "backwards":
            return CheckResult.bad(field, f"{stamp_ns * 1e-9:.9f}s",
                                   f"non-monotonic: earlier than the last accepted "
                                   f"{self.last_ns * 1e-9:.9f}s")
        return OK
