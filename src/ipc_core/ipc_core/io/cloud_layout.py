"""Point-cloud layouts of ``/hand_sim/contacts`` and ``/surface_normals`` (message-free).

Both topics are ``sensor_msgs/PointCloud2`` clouds with one point per contact (or per finger)
and named FLOAT64 fields, so that values cross DDS bit-exactly. This module fixes the field
order and packs/unpacks the raw little-endian bytes; the ROS nodes only copy the bytes into
and out of the message.

Contacts cloud fields: ``x y z normal_x normal_y normal_z force_normal force_t1 force_t2
finger`` (finger = -1 when the hand geom is not a fingertip).
Normals cloud fields: ``x y z normal_x normal_y normal_z valid`` (valid = 1.0 or 0.0), one
point per finger in finger order.

The functions here are the reference packing and unpacking. The compiled code that reads or
writes these rows (``ipc_core.sim.contact_kernels``) indexes them through the column
constants below, derived from the field tuples, so that the two cannot disagree.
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


def _first_of(fields: tuple[str, ...], names: tuple[str, ...]) -> int:
    """Column of names[0]; the names must be consecutive fields (a 3-vector's x y z)."""
    start = fields.index(names[0])
    if fields[start:start + len(names)] != names:
        raise ValueError(f"fields {names} must be consecutive in {fields}")
    return start


# columns of a contacts cloud row (a vector starts at its x and takes 3 columns)
CONTACT_WIDTH = len(CONTACT_FIELDS)
CONTACT_POINT = _first_of(CONTACT_FIELDS, ("x", "y", "z"))
CONTACT_NORMAL = _first_of(CONTACT_FIELDS, ("normal_x", "normal_y", "normal_z"))
CONTACT_FORCE_NORMAL = CONTACT_FIELDS.index("force_normal")
CONTACT_FORCE_T1 = CONTACT_FIELDS.index("force_t1")
CONTACT_FORCE_T2 = CONTACT_FIELDS.index("force_t2")
CONTACT_FINGER = CONTACT_FIELDS.index("finger")
# columns of a normals cloud row
NORMAL_WIDTH = len(NORMAL_FIELDS)
NORMAL_POINT = _first_of(NORMAL_FIELDS, ("x", "y", "z"))
NORMAL_NORMAL = _first_of(NORMAL_FIELDS, ("normal_x", "normal_y", "normal_z"))
NORMAL_VALID = NORMAL_FIELDS.index("valid")
_CP, _CN = slice(CONTACT_POINT, CONTACT_POINT + 3), slice(CONTACT_NORMAL, CONTACT_NORMAL + 3)
_NP, _NN = slice(NORMAL_POINT, NORMAL_POINT + 3), slice(NORMAL_NORMAL, NORMAL_NORMAL + 3)


class CloudLayoutError(IpcError, ValueError):
    """A cloud does not have the expected fields or size; the message names the field."""


def point_step(fields: tuple[str, ...]) -> int:
    return FIELD_SIZE * len(fields)


def field_offsets(fields: tuple[str, ...]) -> list[tuple[str, int]]:
    """(name, byte offset) of each FLOAT64 field."""
    return [(name, FIELD_SIZE * k) for k, name in enumerate(fields)]


def contact_rows(contacts: Contacts) -> NDArray[np.float64]:
    """Contacts -> (K, CONTACT_WIDTH) float64 rows in CONTACT_FIELDS order."""
    k = len(contacts)
    arr = np.empty((k, CONTACT_WIDTH), dtype="<f8")
    arr[:, _CP] = contacts.points
    arr[:, _CN] = contacts.normals
    arr[:, CONTACT_FORCE_NORMAL] = contacts.force_normal
    arr[:, CONTACT_FORCE_T1] = contacts.force_t1
    arr[:, CONTACT_FORCE_T2] = contacts.force_t2
    arr[:, CONTACT_FINGER] = contacts.finger
    return arr


def contacts_from_rows(rows: NDArray[np.float64]) -> Contacts:
    """(K, CONTACT_WIDTH) rows -> Contacts (contiguous copies; the finger column as int64,
    exact for the integer values a valid cloud holds). The inverse of :func:`contact_rows`."""
    return Contacts(points=rows[:, _CP].copy(), normals=rows[:, _CN].copy(),
                    force_normal=rows[:, CONTACT_FORCE_NORMAL].copy(),
                    force_t1=rows[:, CONTACT_FORCE_T1].copy(),
                    force_t2=rows[:, CONTACT_FORCE_T2].copy(),
                    finger=rows[:, CONTACT_FINGER].astype(np.int64))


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
    arr = _matrix(data, CONTACT_WIDTH, count, "contacts")
    if not np.all(np.isfinite(arr)):
        raise CloudLayoutError("contacts.data: must be finite")
    return contacts_from_rows(arr)


def pack_normals(points: NDArray[np.float64], normals: NDArray[np.float64],
                 valid: NDArray[np.bool_]) -> bytes:
    """Per-finger points (N,3), normals (N,3), valid (N,) -> raw cloud bytes."""
    n = points.shape[0]
    arr = np.empty((n, NORMAL_WIDTH), dtype="<f8")
    arr[:, _NP] = points
    arr[:, _NN] = normals
    arr[:, NORMAL_VALID] = valid
    return arr.tobytes()


def unpack_normals(data: bytes | bytearray | memoryview, count: int
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Raw cloud bytes -> (points (N,3), normals (N,3), valid (N,))."""
    arr = _matrix(data, NORMAL_WIDTH, count, "surface_normals")
    if not np.all(np.isfinite(arr)):
        raise CloudLayoutError("surface_normals.data: must be finite")
    return arr[:, _NP].copy(), arr[:, _NN].copy(), arr[:, NORMAL_VALID] > 0.5
