"""Point-cloud layouts of ``/hand_sim/contacts`` and ``/surface_normals`` (message-free).

Both topics are ``sensor_msgs/PointCloud2`` clouds with one point per contact (or per finger)
and named FLOAT64 fields, so that values cross DDS bit-exactly. This module fixes the field
order and packs/unpacks the raw little-endian bytes with numpy structured dtypes; the ROS
nodes only copy the bytes into and out of the message.

Contacts cloud fields: ``x y z normal_x normal_y normal_z force_normal force_t1 force_t2
finger`` (finger = -1 when the hand geom is not a fingertip).
Normals cloud fields: ``x y z normal_x normal_y normal_z valid`` (valid = 1.0 or 0.0), one
point per finger in finger order.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..errors import IpcError
from .contacts import Contacts

CONTACT_FIELDS: tuple[str, ...] = ("x", "y", "z", "normal_x", "normal_y", "normal_z",
                                   "force_normal", "force_t1", "force_t2", "finger")
NORMAL_FIELDS: tuple[str, ...] = ("x", "y", "z", "normal_x", "normal_y", "normal_z", "valid")
FLOAT64_DATATYPE = 8  # sensor_msgs/PointField.FLOAT64
FIELD_SIZE = 8


class CloudLayoutError(IpcError, ValueError):
    """A cloud does not have the expected fields or size; the message names the field."""


def point_step(fields: tuple[str, ...]) -> int:
    return FIELD_SIZE * len(fields)


def field_offsets(fields: tuple[str, ...]) -> list[tuple[str, int]]:
    """(name, byte offset) of each FLOAT64 field."""
    return [(name, FIELD_SIZE * k) for k, name in enumerate(fields)]


def contact_rows(contacts: Contacts) -> NDArray[np.float64]:
    """Contacts -> (K, 10) float64 rows in CONTACT_FIELDS order."""
    k = len(contacts)
    arr = np.empty((k, len(CONTACT_FIELDS)), dtype="<f8")
    arr[:, 0:3] = contacts.points
    arr[:, 3:6] = contacts.normals
    arr[:, 6] = contacts.force_normal
    arr[:, 7] = contacts.force_t1
    arr[:, 8] = contacts.force_t2
    arr[:, 9] = contacts.finger
    return arr


def pack_contacts(contacts: Contacts) -> bytes:
    """Contacts -> raw cloud bytes (K points x 10 float64)."""
    return contact_rows(contacts).tobytes()


def _matrix(data: bytes | bytearray | memoryview, width: int, count: int,
            name: str) -> NDArray[np.float64]:
    buf = np.frombuffer(data, dtype="<f8")
    if buf.size != width * count:
        raise CloudLayoutError(f"{name}.data has {len(data)} bytes: must be "
                               f"{count} points x {width} float64 fields")
    return buf.reshape(count, width)


def check_fields(names: list[str], offsets: list[int], datatypes: list[int],
                 expected: tuple[str, ...], name: str) -> None:
    """Raise CloudLayoutError unless the cloud has exactly the expected float64 layout."""
    if tuple(names) != expected:
        raise CloudLayoutError(f"{name}.fields = {names}: must be {list(expected)}")
    for fname, off, dt, (_, want) in zip(names, offsets, datatypes, field_offsets(expected),
                                         strict=True):
        if off != want or dt != FLOAT64_DATATYPE:
            raise CloudLayoutError(f"{name}.fields[{fname}]: must be FLOAT64 at offset {want}")


def unpack_contacts(data: bytes | bytearray | memoryview, count: int) -> Contacts:
    """Raw cloud bytes -> Contacts (copies)."""
    arr = _matrix(data, len(CONTACT_FIELDS), count, "contacts")
    finger = arr[:, 9]
    if not np.all(np.isfinite(arr)):
        raise CloudLayoutError("contacts.data: must be finite")
    return Contacts(points=arr[:, 0:3].copy(), normals=arr[:, 3:6].copy(),
                    force_normal=arr[:, 6].copy(), force_t1=arr[:, 7].copy(),
                    force_t2=arr[:, 8].copy(), finger=finger.astype(np.int64))


def pack_normals(points: NDArray[np.float64], normals: NDArray[np.float64],
                 valid: NDArray[np.bool_]) -> bytes:
    """Per-finger points (N,3), normals (N,3), valid (N,) -> raw cloud bytes."""
    n = points.shape[0]
    arr = np.empty((n, len(NORMAL_FIELDS)), dtype="<f8")
    arr[:, 0:3] = points
    arr[:, 3:6] = normals
    arr[:, 6] = valid
    return arr.tobytes()


def unpack_normals(data: bytes | bytearray | memoryview, count: int
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Raw cloud bytes -> (points (N,3), normals (N,3), valid (N,))."""
    arr = _matrix(data, len(NORMAL_FIELDS), count, "surface_normals")
    if not np.all(np.isfinite(arr)):
        raise CloudLayoutError("surface_normals.data: must be finite")
    return arr[:, 0:3].copy(), arr[:, 3:6].copy(), arr[:, 6] > 0.5
