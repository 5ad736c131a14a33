"""The contacts of the object with the hand: the simulator's output, the normals' input
(message-free; ``io.cloud_layout`` gives its ``/hand_sim/contacts`` layout)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass
class Contacts:
    """Contacts of the object with the hand, palm frame; K contacts.

    Attributes:
        points: contact positions (K, 3).
        normals: unit normals pointing out of the object (K, 3).
        force_normal: normal force magnitude (K,) [N], >= 0.
        force_t1: tangential force along the first tangent of the contact frame (K,).
        force_t2: tangential force along the second tangent (K,).
        finger: finger index (K,), -1 when the hand geom is not a fingertip.
    """

    points: NDArray[np.float64]
    normals: NDArray[np.float64]
    force_normal: NDArray[np.float64]
    force_t1: NDArray[np.float64]
    force_t2: NDArray[np.float64]
    finger: NDArray[np.int64]

    @staticmethod
    def empty() -> Contacts:
        z = np.zeros((0, 3))
        e = np.zeros(0)
        return Contacts(z, z.copy(), e, e.copy(), e.copy(), np.zeros(0, dtype=np.int64))

    def __len__(self) -> int:
        return int(self.force_normal.size)
