"""Surface normals per finger: from simulated contacts or from the object's pose and shape.

The extractor is what the ``surface_normals`` node runs. It keeps the last normal of a finger
whose contact flickers (up to ``hold_time``), marks each finger valid or not, and can add seeded
angular noise to emulate a sensor.

:meth:`NormalExtractor.from_contacts_reference` (numpy) is the specification of the
contacts -> per-finger normals step and :func:`finger_sums` that of the per-finger force
sums; ``contact_kernels.finger_normals`` and ``contact_kernels.finger_sums`` are their
compiled kernels, bit-identical (``tests/unit/test_loop_kernel.py``,
``test_contact_kernels.py``). :meth:`NormalExtractor.from_contacts` and
:meth:`NormalExtractor.from_rows` run the kernel when it is loaded and the input has the
types it is compiled for (checked first), the reference otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..io.cloud_layout import (
    CONTACT_FINGER,
    CONTACT_FORCE_NORMAL,
    CONTACT_FORCE_T1,
    CONTACT_FORCE_T2,
    CONTACT_WIDTH,
    contacts_from_rows,
)
from ..io.contacts import Contacts
from ..jit import load_kernel
from ..model.objects import ObjectSpec
from ..model.rotations import quat_to_mat
from ..validation import fail, positive

if TYPE_CHECKING:
    from .simulation import HandSimulation

SOURCES = ("contacts", "geometry")

# rows of the per-finger force sums (:func:`finger_sums`), each (n_fingers,)
SUM_NORMAL = 0  # sum of f_n
SUM_COUNT = 1  # number of contacts
SUM_ABS_NORMAL = 2  # sum of |f_n|
SUM_TANGENTIAL = 3  # sum of hypot(f_t1, f_t2)
SUM_ROWS = 4


def finger_sums(rows: NDArray[np.float64], n_fingers: int) -> NDArray[np.float64]:
    """Per-finger sums of a contacts cloud (K, CONTACT_WIDTH), in contact order from 0.0.

    Returns:
        (SUM_ROWS, n_fingers): the SUM_NORMAL, SUM_COUNT, SUM_ABS_NORMAL and SUM_TANGENTIAL
        rows (the first two are what the runner records, the last two what
        ``safety.margin_from_sums`` takes); contacts of fingers outside [0, n) count for none.
    """
    finger = rows[:, CONTACT_FINGER].astype(np.int64)
    mine = (finger >= 0) & (finger < n_fingers)
    f = finger[mine]
    fn = rows[mine, CONTACT_FORCE_NORMAL]
    ft = np.hypot(rows[mine, CONTACT_FORCE_T1], rows[mine, CONTACT_FORCE_T2])
    out = np.empty((SUM_ROWS, n_fingers))
    for r, weights in ((SUM_NORMAL, fn), (SUM_COUNT, None), (SUM_ABS_NORMAL, np.abs(fn)),
                       (SUM_TANGENTIAL, ft)):
        out[r] = np.bincount(f, weights=weights, minlength=n_fingers)
    return out


@dataclass(frozen=True)
class NormalsConfig:
    """Settings of the normal extractor.

    Attributes:
        n_fingers: number of fingers.
        source: 'contacts' (from /hand_sim/contacts) or 'geometry' (object pose + shape).
        hold_time: how long a finger's last normal stays valid after its contact vanished [s].
        noise_std: standard deviation of the angular noise added to each normal [rad].
        seed: seed of the noise generator.
    """

    n_fingers: int = 4
    source: str = "contacts"
    hold_time: float = 0.05
    noise_std: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.n_fingers, int) or self.n_fingers < 1:
            raise fail("NormalsConfig", "n_fingers", self.n_fingers, "an integer >= 1")
        if self.source not in SOURCES:
            raise fail("NormalsConfig", "source", self.source, f"one of {SOURCES}")
        positive("NormalsConfig", "hold_time", self.hold_time, allow_zero=True)
        positive("NormalsConfig", "noise_std", self.noise_std, allow_zero=True)


@dataclass
class FingerNormals:
    """Per-finger result (palm frame).

    Attributes:
        points: contact position per finger (N, 3).
        normals: outward unit normal per finger (N, 3).
        valid: whether the finger has a current or held normal (N,).
        stamp: time of the contacts they were computed from [s].
    """

    points: NDArray[np.float64]
    normals: NDArray[np.float64]
    valid: NDArray[np.bool_]
    stamp: float


def _plain(x: object, shape: tuple[int, ...], dtype: type) -> bool:
    """x is a C-contiguous ndarray of this shape and dtype (what the kernels are compiled
    and warmed up for: any other typing would compile inside a call)."""
    return (type(x) is np.ndarray and x.shape == shape  # type: ignore[union-attr]
            and x.dtype == dtype and x.flags.c_contiguous)  # type: ignore[union-attr]


def _rows(x: object) -> bool:
    """x is a C-contiguous float64 contacts cloud (K, CONTACT_WIDTH)."""
    return (type(x) is np.ndarray and x.ndim == 2  # type: ignore[union-attr]
            and _plain(x, (x.shape[0], CONTACT_WIDTH), np.float64))  # type: ignore[union-attr]


class NormalExtractor:
    """Stateful per-finger normal extraction (hold-last-normal, optional noise)."""

    def __init__(self, config: NormalsConfig, obj: ObjectSpec | None = None,
                 tip_radius: tuple[float, ...] | None = None) -> None:
        if config.source == "geometry" and (obj is None or tip_radius is None):
            raise fail("NormalExtractor", "obj", obj,
                       "an ObjectSpec and the fingertip radii for the 'geometry' source")
        self.config = config
        self.obj = obj
        self.tip_radius = None if tip_radius is None else np.asarray(tip_radius, dtype=float)
        self.rng = np.random.default_rng(config.seed)
        n = config.n_fingers
        self._points = np.zeros((n, 3))
        self._normals = np.zeros((n, 3))
        self._seen = np.full(n, -np.inf)
        # the compiled extraction (None: the reference path); see contact_kernels.py
        self._kernel = (load_kernel("sim.contact_kernels") if config.source == "contacts"
                        else None)
        self._sums = np.empty((SUM_ROWS, n))
        self._sums_checked = self._sums  # the last sums array from_simulation checked
        self._hold_time = float(config.hold_time)
        if self._kernel is not None:
            # load (or compile) it now rather than in the first call; no contacts change
            # no state
            self.from_contacts(Contacts.empty(), 0.0)
            self.from_rows(np.empty((0, CONTACT_WIDTH)), 0.0, self._sums)

    def reset(self) -> None:
        self._seen[:] = -np.inf

    def compiled_state(self) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                      NDArray[np.float64]] | None:
        """(normals, points, seen): the state arrays a compiled caller updates in place the
        way :meth:`from_contacts` does (``contact_kernels.normals_from_rows``), or None when
        the extraction is not the plain compiled one (noise, the geometry source, no JIT)."""
        if self._kernel is None or self.config.noise_std > 0.0:
            return None
        return self._normals, self._points, self._seen

    def _noisy(self, normals: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.config.noise_std <= 0.0:
            return normals
        perturbed = normals + self.rng.normal(0.0, self.config.noise_std, normals.shape)
        return perturbed / np.linalg.norm(perturbed, axis=1, keepdims=True)

    def _result(self, stamp: float) -> FingerNormals:
        valid = (stamp - self._seen) <= self.config.hold_time
        return FingerNormals(self._points.copy(), self._normals.copy(), valid, stamp)

    def _compiled(self) -> ModuleType | None:
        """The kernel module when it applies (loaded, no noise), else None."""
        return self._kernel if self.config.noise_std <= 0.0 else None

    def from_contacts(self, contacts: Contacts, stamp: float) -> FingerNormals:
        """Force-weighted mean normal and point of each finger's fingertip contacts."""
        kern = self._compiled()
        finger, f_n = contacts.finger, contacts.force_normal
        k = f_n.shape[0] if type(f_n) is np.ndarray else -1
        if (kern is not None and k >= 0 and _plain(finger, (k,), np.int64)
                and _plain(f_n, (k,), np.float64)
                and _plain(contacts.normals, (k, 3), np.float64)
                and _plain(contacts.points, (k, 3), np.float64) and type(stamp) is float):
            ok, pts, nrm, valid = kern.finger_normals(
                finger, f_n, contacts.normals, contacts.points, stamp, self._hold_time,
                self._normals, self._points, self._seen)
            if ok:
                return FingerNormals(pts, nrm, valid, stamp)
        return self.from_contacts_reference(contacts, stamp)

    def from_rows(self, rows: NDArray[np.float64], stamp: float,
                  sums: NDArray[np.float64] | None = None) -> FingerNormals:
        """:meth:`from_contacts` of a contacts cloud (K, CONTACT_WIDTH) of valid rows (as
        ``HandSimulation.contact_rows`` makes them), and with ``sums`` (SUM_ROWS, n) also
        its :func:`finger_sums`, in one compiled call when the kernel applies."""
        kern = self._compiled()
        if (kern is not None and _rows(rows) and type(stamp) is float
                and (sums is None or _plain(sums, self._sums.shape, np.float64))):
            ok, pts, nrm, valid = kern.normals_and_sums(
                rows, stamp, self._hold_time, self._normals, self._points,
                self._seen, self._sums if sums is None else sums)
            if ok:
                return FingerNormals(pts, nrm, valid, stamp)
        res = self.from_contacts_reference(contacts_from_rows(rows), stamp)
        if sums is not None:
            sums[:] = finger_sums(rows, self.config.n_fingers)
        return res

    def from_simulation(self, sim: HandSimulation, sums: NDArray[np.float64] | None = None
                        ) -> FingerNormals:
        """``from_rows(sim.contact_rows(), sim.time, sums)``: the normals (and sums) of the
        simulation's current contacts, in one compiled call from MuJoCo's contact arrays
        when both kernels apply."""
        kern = self._kernel
        if sums is None:
            sums = self._sums
        # a caller's sums array is checked once (the kernel checks its shape every call)
        if kern is not None and self.config.noise_std <= 0.0 and (
                sums is self._sums or sums is self._sums_checked
                or _plain(sums, self._sums.shape, np.float64)):
            args = sim.contact_arrays()
            if args is not None:
                self._sums_checked = sums
                stamp = sim.time
                ok, pts, nrm, valid = kern.normals_from_contacts(
                    *args, stamp, self._hold_time, self._normals, self._points, self._seen,
                    sums)
                if ok:
                    return FingerNormals(pts, nrm, valid, stamp)
        return self.from_rows(sim.contact_rows(), sim.time, sums)

    def from_contacts_reference(self, contacts: Contacts, stamp: float) -> FingerNormals:
        """:meth:`from_contacts` in numpy: the specification the kernel is tested against
        (any input types, noise, and the error of a degenerate input).

        Raises:
            ZeroDivisionError: a finger's weighted normals sum to the zero vector (nothing
                is changed).
        """
        n = self.config.n_fingers
        finger = np.asarray(contacts.finger, dtype=np.int64)
        mine = (finger >= 0) & (finger < n)
        f = finger[mine]
        # weight max(f_n, 1e-9): a contact without force still counts; nan propagates
        w = np.maximum(np.asarray(contacts.force_normal, dtype=float)[mine], 1e-9)
        nrm = np.asarray(contacts.normals, dtype=float)[mine]
        pts = np.asarray(contacts.points, dtype=float)[mine]

        def per_finger(values: NDArray[np.float64]) -> NDArray[np.float64]:
            # sums in contact order from 0.0 (np.bincount adds its weights in input order)
            return np.bincount(f, weights=values, minlength=n)

        weight = per_finger(w)
        has = np.flatnonzero(weight > 0)
        if has.size:
            nsum = np.stack([per_finger(w * nrm[:, j]) for j in range(3)], axis=1)[has]
            psum = np.stack([per_finger(w * pts[:, j]) for j in range(3)], axis=1)[has]
            x, y, z = nsum[:, 0], nsum[:, 1], nsum[:, 2]
            norm = np.sqrt(x * x + y * y + z * z)
            if np.any(norm == 0.0):
                raise ZeroDivisionError(f"fingers {has[norm == 0.0].tolist()}: the contact "
                                        "normals sum to the zero vector")
            self._normals[has] = self._noisy(nsum / norm[:, None])
            self._points[has] = psum / weight[has][:, None]
            self._seen[has] = stamp
        return self._result(stamp)

    def from_geometry(self, object_pos: NDArray[np.float64], object_quat: NDArray[np.float64],
                      tips: NDArray[np.float64], stamp: float) -> FingerNormals:
        """Normals of the surface points closest to the fingertips (a vision stand-in)."""
        if self.obj is None or self.tip_radius is None:
            raise fail("NormalExtractor", "obj", self.obj, "set for the 'geometry' source")
        rot = quat_to_mat(object_quat)
        local = (tips - object_pos) @ rot
        normals = np.array([rot @ self.obj.closest_normal(p) for p in local])
        self._normals[:] = self._noisy(normals)
        self._points[:] = tips - self.tip_radius[:, None] * normals
        self._seen[:] = stamp
        return self._result(stamp)
