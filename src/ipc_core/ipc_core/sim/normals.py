"""Surface normals per finger: from simulated contacts or from the object's pose and shape.

The extractor is what the ``surface_normals`` node runs. It keeps the last normal of a finger
whose contact flickers (up to ``hold_time``), marks each finger valid or not, and can add seeded
angular noise to emulate a sensor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..io.contacts import Contacts
from ..jit import load_kernel
from ..model.objects import ObjectSpec
from ..model.rotations import quat_to_mat
from ..validation import fail, positive

SOURCES = ("contacts", "geometry")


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
    """x is a C-contiguous ndarray of this shape and dtype (one compiled specialization)."""
    return (type(x) is np.ndarray and x.shape == shape  # type: ignore[union-attr]
            and x.dtype == dtype and x.flags.c_contiguous)  # type: ignore[union-attr]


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
        # the compiled extraction (None: the reference path); see loop_kernel.py
        self._kernel = load_kernel("sim.loop_kernel") if config.source == "contacts" else None
        if self._kernel is not None:
            # load (or compile) it now rather than in the first from_contacts call; no
            # contacts change no state
            self.from_contacts(Contacts.empty(), 0.0)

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

    def from_contacts(self, contacts: Contacts, stamp: float) -> FingerNormals:
        """Force-weighted mean normal and point of each finger's fingertip contacts."""
        kern = self._kernel
        if kern is not None and self.config.noise_std <= 0.0:
            # the compiled equivalent of from_contacts_reference (bit-identical), for the
            # arrays HandSimulation.contacts makes; anything else takes the reference path
            finger, f_n = contacts.finger, contacts.force_normal
            nrm, pts = contacts.normals, contacts.points
            k = f_n.shape[0] if type(f_n) is np.ndarray else -1
            if (k >= 0 and _plain(finger, (k,), np.int64) and _plain(f_n, (k,), np.float64)
                    and _plain(nrm, (k, 3), np.float64) and _plain(pts, (k, 3), np.float64)
                    and type(stamp) is float):
                ok, p_out, n_out, valid = kern.finger_normals(
                    finger, f_n, nrm, pts, stamp, float(self.config.hold_time),
                    self._normals, self._points, self._seen)
                if ok:
                    return FingerNormals(p_out, n_out, valid, stamp)
        return self.from_contacts_reference(contacts, stamp)

    def from_contacts_reference(self, contacts: Contacts, stamp: float) -> FingerNormals:
        """:meth:`from_contacts` in Python floats (any input types, noise, and the errors
        of degenerate input; the reference the compiled path is tested against)."""
        n = self.config.n_fingers
        # per-finger sums in contact order (the same additions np.bincount makes)
        sums: dict[int, list[float]] = {}
        for f, fn, (nx, ny, nz), (px, py, pz) in zip(
                contacts.finger.tolist(), contacts.force_normal.tolist(),
                contacts.normals.tolist(), contacts.points.tolist(), strict=True):
            if 0 <= f < n:
                w = max(fn, 1e-9)  # np.maximum(fn, 1e-9), nan-propagating like it
                acc = sums.get(f)
                if acc is None:
                    acc = sums[f] = [0.0] * 7
                acc[0] += w
                acc[1] += w * nx
                acc[2] += w * ny
                acc[3] += w * nz
                acc[4] += w * px
                acc[5] += w * py
                acc[6] += w * pz
        has = sorted(f for f, acc in sums.items() if acc[0] > 0)
        if has:
            nrm = []
            pts = []
            for f in has:
                ws, nx, ny, nz, px, py, pz = sums[f]
                norm = math.sqrt(nx * nx + ny * ny + nz * nz)
                nrm.append([nx / norm, ny / norm, nz / norm])
                pts.append([px / ws, py / ws, pz / ws])
            if len(has) == n:
                self._normals[:] = self._noisy(np.array(nrm))
                self._points[:] = pts
                self._seen[:] = stamp
            else:
                self._normals[has] = self._noisy(np.array(nrm))
                self._points[has] = pts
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
