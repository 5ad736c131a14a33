"""Initial grasp: object placement and the joint angles that put every fingertip on it.

Each fingertip is placed where the horizontal ray from the object's centre towards the finger's
base leaves the surface (raised by ``contact_elevation``), offset outwards by the fingertip's
capsule radius minus a small preload depth. The joint angles solve that position with the
finger's redundant DOF fixed by the null-space coupling theta_3 = alpha * theta_4, so the
controller's null-space spring starts relaxed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import ModelError
from ..validation import finite_vector, in_range
from .dh_kinematics import finger_tip_and_jacobian
from .hand_description import HandDescription
from .objects import ObjectSpec


@dataclass(frozen=True)
class GraspSpec:
    """Where the object is held and how the fingertips touch it.

    Attributes:
        object_pos: object centre in the palm frame; None = (0, 0, 1.3) * hand length unit
            scale (1.3 finger-link lengths above the palm).
        contact_elevation: elevation of the contact rays above the horizontal [rad].
        coupling: alpha of the null-space coupling theta_3 = alpha theta_4, in [0, 1].
        preload_fraction: how far the fingertip capsule starts inside the surface, as a
            fraction of its radius, so that every contact exists from the first step.
    """

    object_pos: tuple[float, float, float] | None = None
    contact_elevation: float = 0.0
    coupling: float = 1.0
    preload_fraction: float = 0.05

    def __post_init__(self) -> None:
        if self.object_pos is not None:
            finite_vector("GraspSpec", "object_pos", self.object_pos, 3)
        in_range("GraspSpec", "contact_elevation", self.contact_elevation, -1.2, 1.2)
        in_range("GraspSpec", "coupling", self.coupling, 0.0, 1.0)
        in_range("GraspSpec", "preload_fraction", self.preload_fraction, 0.0, 0.5)


@dataclass(frozen=True)
class InitialGrasp:
    """Result of :func:`solve_initial_grasp` (palm/world frame).

    Attributes:
        q: hand joint angles (4N,).
        object_pos: object centre (3,).
        object_quat: object orientation (w, x, y, z).
        tip_targets: fingertip site positions (N, 3).
        contact_normals: outward surface normals at the contacts (N, 3).
    """

    q: NDArray[np.float64]
    object_pos: NDArray[np.float64]
    object_quat: NDArray[np.float64]
    tip_targets: NDArray[np.float64]
    contact_normals: NDArray[np.float64]


def default_object_pos(hand: HandDescription) -> NDArray[np.float64]:
    reach = hand.fingers[0].link_lengths[0]
    return np.array([0.0, 0.0, 1.3 * reach])


def _solve_finger(hand: HandDescription, i: int, target: NDArray[np.float64], alpha: float
                  ) -> NDArray[np.float64]:
    finger = hand.fingers[i]
    # joint 1 points the finger plane at the target, the rest solves the planar problem
    q = np.array([0.0, 1.2, 0.6 * alpha, 0.6])
    # reduced coordinates (q1, q2, q4) with q3 = alpha q4
    select = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, alpha], [0, 0, 1.0]])
    z = np.array([q[0], q[1], q[3]])
    for _ in range(100):
        q = select @ z
        tip, jp, _ = finger_tip_and_jacobian(finger, q)
        err = target - tip
        if np.linalg.norm(err) < 1e-13 * max(1.0, finger.reach):
            break
        jr = jp @ select
        step = np.linalg.lstsq(jr, err, rcond=None)[0]
        z = z + np.clip(step, -0.3, 0.3)
    q = select @ z
    tip, _, _ = finger_tip_and_jacobian(finger, q)
    if np.linalg.norm(target - tip) > 1e-9 * max(1.0, finger.reach):
        raise ModelError(f"initial grasp: finger {finger.name} cannot reach {target.tolist()} "
                         f"(residual {np.linalg.norm(target - tip):.3g})")
    for k, (lo, hi) in enumerate(finger.joint_limits):
        if not lo <= q[k] <= hi:
            raise ModelError(f"initial grasp: {finger.joint_names[k]} = {q[k]:.3f} outside "
                             f"its range [{lo}, {hi}]")
    return q


def solve_initial_grasp(hand: HandDescription, obj: ObjectSpec,
                        spec: GraspSpec | None = None) -> InitialGrasp:
    """Place the object and solve the joint angles of a four-(N-)fingertip grasp."""
    spec = spec or GraspSpec()
    centre = (default_object_pos(hand) if spec.object_pos is None
              else np.asarray(spec.object_pos, dtype=float))
    n = hand.n_fingers
    q = np.zeros(4 * n)
    tips = np.zeros((n, 3))
    normals = np.zeros((n, 3))
    ce, se = np.cos(spec.contact_elevation), np.sin(spec.contact_elevation)
    for i, f in enumerate(hand.fingers):
        radial = np.asarray(f.base_pos[:2], dtype=float) - centre[:2]
        radial /= np.linalg.norm(radial)
        direction = np.array([ce * radial[0], ce * radial[1], se])
        point, normal = obj.surface_point(direction)
        target = centre + point + (1.0 - spec.preload_fraction) * f.link_radii[2] * normal
        q[4 * i:4 * i + 4] = _solve_finger(hand, i, target, spec.coupling)
        tips[i], normals[i] = target, normal
    return InitialGrasp(q=q, object_pos=centre, object_quat=np.array([1.0, 0, 0, 0]),
                        tip_targets=tips, contact_normals=normals)
