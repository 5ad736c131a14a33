"""Grasped objects: sphere, cylinder and box on a free joint, and their surface geometry.

The surface queries (:meth:`ObjectSpec.surface_point`, :meth:`ObjectSpec.closest_normal`) are
what the ``geometry`` normal source and the initial-grasp solver use: the stand-in for a vision
system that knows the object's shape and pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..validation import fail, positive

SHAPES = ("sphere", "cylinder", "box")


@dataclass(frozen=True)
class ObjectSpec:
    """A rigid object.

    Attributes:
        shape: 'sphere', 'cylinder' (axis along the object z) or 'box'.
        size: sphere (radius,), cylinder (radius, half_height), box (hx, hy, hz).
        mass: object mass.
        friction: sliding friction coefficient of the object's geom. MuJoCo gives a contact
            the larger of its two geoms' coefficients (at equal priority), so against the
            shipped fingertips (1.0) a value below 1 has no effect;
            ``HandSimulation.contact_friction`` is what the contacts use.
    """

    shape: str = "sphere"
    size: tuple[float, ...] = (0.27,)
    mass: float = 0.8
    friction: float = 1.0

    def __post_init__(self) -> None:
        owner = "ObjectSpec"
        if self.shape not in SHAPES:
            raise fail(owner, "shape", self.shape, f"one of {SHAPES}")
        expected = {"sphere": 1, "cylinder": 2, "box": 3}[self.shape]
        if len(self.size) != expected:
            raise fail(owner, "size", self.size, f"{expected} values for a {self.shape}")
        for v in self.size:
            positive(owner, "size", v)
        positive(owner, "mass", self.mass)
        positive(owner, "friction", self.friction)

    def scaled(self, factor: float) -> ObjectSpec:
        return ObjectSpec(self.shape, tuple(factor * s for s in self.size), self.mass,
                          self.friction)

    @property
    def inertia_diag(self) -> NDArray[np.float64]:
        """Principal moments of inertia about the centre of mass, object frame."""
        m = self.mass
        if self.shape == "sphere":
            r = self.size[0]
            return np.full(3, 0.4 * m * r * r)
        if self.shape == "cylinder":
            r, h = self.size[0], 2.0 * self.size[1]
            side = m * (3.0 * r * r + h * h) / 12.0
            return np.array([side, side, 0.5 * m * r * r])
        hx, hy, hz = self.size
        return m / 3.0 * np.array([hy * hy + hz * hz, hx * hx + hz * hz, hx * hx + hy * hy])

    def surface_point(self, direction_obj: NDArray[np.float64]
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Where the ray from the centre along ``direction_obj`` leaves the surface.

        Args:
            direction_obj: ray direction in the object frame, shape (3,).

        Returns:
            (point, outward unit normal), both in the object frame.
        """
        d = np.asarray(direction_obj, dtype=float)
        d = d / np.linalg.norm(d)
        if self.shape == "sphere":
            return self.size[0] * d, d.copy()
        if self.shape == "cylinder":
            r, hh = self.size
            radial = np.hypot(d[0], d[1])
            t_side = r / radial if radial > 1e-12 else np.inf
            t_cap = hh / abs(d[2]) if abs(d[2]) > 1e-12 else np.inf
            if t_side <= t_cap:
                p = t_side * d
                n = np.array([p[0], p[1], 0.0]) / r
            else:
                p = t_cap * d
                n = np.array([0.0, 0.0, np.sign(d[2])])
            return p, n
        half = np.asarray(self.size)
        with np.errstate(divide="ignore"):
            t = np.where(np.abs(d) > 1e-12, half / np.abs(d), np.inf)
        axis = int(np.argmin(t))
        n = np.zeros(3)
        n[axis] = np.sign(d[axis])
        return t[axis] * d, n

    def closest_normal(self, point_obj: NDArray[np.float64]) -> NDArray[np.float64]:
        """Outward unit normal of the surface point closest to ``point_obj`` (object frame)."""
        p = np.asarray(point_obj, dtype=float)
        if self.shape == "sphere":
            norm = np.linalg.norm(p)
            return p / norm if norm > 1e-12 else np.array([0.0, 0.0, 1.0])
        if self.shape == "cylinder":
            r, hh = self.size
            radial = np.hypot(p[0], p[1])
            side_gap = abs(radial - r)
            cap_gap = abs(abs(p[2]) - hh)
            if side_gap <= cap_gap and radial > 1e-12:
                return np.array([p[0] / radial, p[1] / radial, 0.0])
            return np.array([0.0, 0.0, 1.0 if p[2] >= 0 else -1.0])
        half = np.asarray(self.size)
        gaps = np.abs(np.abs(p) - half)
        axis = int(np.argmin(gaps))
        n = np.zeros(3)
        n[axis] = 1.0 if p[axis] >= 0 else -1.0
        return n
