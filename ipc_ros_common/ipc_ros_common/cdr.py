"""Hand-rolled CDR for the few messages on the lockstep critical path.

Why: on this 2-core machine a Python message costs far more than its bytes. Converting a
``JointState`` or ``PointCloud2`` between Python objects and the middleware's C structs
runs a few hundred Python-level calls (one ``__init__`` per field, per ``PointField``, per
``Time``), and every one of them runs cold after the process slept waiting for the other
node: a ``JointState`` publish measured 77 us of CPU after a sleep, 42 us for the same
message pre-serialized, and a ``PointCloud2`` receive about as much again. So the hot
topics are published as serialized bytes (``Publisher.publish(bytes)``) and taken with
``raw=True`` subscriptions, encoded and decoded here with ``struct`` and numpy.

Scope and safety: only the layouts the project's own nodes produce are decoded here (fixed
joint names in hand order, the clouds of ``ipc_core.io.cloud_layout``). Every decoder returns
``None`` for anything else, and the node then deserializes the bytes with rclpy and takes
its general path (reordering by name, field checks, a warning naming the field), so a real
driver or a malformed message behaves exactly as before. Semantic checks (finite values,
bounds, stamps) are not done here; the nodes still run them on the decoded arrays.

Format: ROS 2's default ``CDR_LE`` (XCDR1, plain, little endian): a 4-byte encapsulation
header ``00 01 00 00``, then the fields with each primitive aligned to its own size
relative to the end of that header (doubles to 8), strings as a uint32 length counting the
terminating NUL, sequences as a uint32 count followed by the elements (no alignment for an
empty sequence). ``tests/unit/test_cdr.py`` checks every encoder and decoder against
``rclpy.serialization`` both ways.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

ENCAPSULATION = b"\x00\x01\x00\x00"
_HEAD = len(ENCAPSULATION)
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_EMPTY_DIMS_HEAD = struct.Struct("<III")
_DIM_HEAD = struct.Struct("<II")
_DIM_TAIL = struct.Struct("<IIII")
_F64 = np.dtype("<f8")


class _Builder:
    """Sequential CDR writer; offsets it returns are absolute (encapsulation included)."""

    def __init__(self) -> None:
        self.buf = bytearray(ENCAPSULATION)
        self.padding: list[int] = []  # offsets of alignment bytes (any value when read)

    def align(self, n: int) -> None:
        pad = (-(len(self.buf) - _HEAD)) % n
        self.padding.extend(range(len(self.buf), len(self.buf) + pad))
        self.buf += b"\x00" * pad

    def u32(self, value: int) -> int:
        self.align(4)
        off = len(self.buf)
        self.buf += _U32.pack(value)
        return off

    def u8(self, value: int) -> int:
        off = len(self.buf)
        self.buf.append(value)
        return off

    def stamp(self) -> int:
        self.align(4)
        off = len(self.buf)
        self.buf += _STAMP.pack(0, 0)
        return off

    def string(self, text: str) -> None:
        data = text.encode()
        self.u32(len(data) + 1)
        self.buf += data + b"\x00"

    def f64s(self, count: int) -> int:
        """A float64 sequence of ``count`` zeros; returns the offset of its first element."""
        self.u32(count)
        if count:
            self.align(8)
        off = len(self.buf)
        self.buf += bytes(8 * count)
        return off

    def f64(self, count: int) -> int:
        """``count`` float64 fields in a row (a fixed struct); offset of the first."""
        self.align(8)
        off = len(self.buf)
        self.buf += bytes(8 * count)
        return off


class _Reader:
    __slots__ = ("raw", "pos")

    def __init__(self, raw: bytes, pos: int = _HEAD) -> None:
        if not raw.startswith(b"\x00\x01"):  # only little-endian plain CDR
            raise ValueError("not CDR_LE")
        self.raw = raw
        self.pos = pos

    def align(self, n: int) -> None:
        self.pos += (-(self.pos - _HEAD)) % n

    def u32(self) -> int:
        self.align(4)
        (v,) = _U32.unpack_from(self.raw, self.pos)
        self.pos += 4
        return int(v)

    def stamp_ns(self) -> int:
        self.align(4)
        sec, nsec = _STAMP.unpack_from(self.raw, self.pos)
        self.pos += 8
        return int(sec) * 1_000_000_000 + int(nsec)

    def string(self) -> str:
        n = self.u32()
        if n == 0 or self.pos + n > len(self.raw):
            raise ValueError("bad string length")
        text = self.raw[self.pos:self.pos + n - 1].decode()
        self.pos += n
        return text

    def skip_block(self, block: _Block) -> bool:
        """Consume ``block`` (starting 4-aligned) if the bytes there equal it.

        Alignment bytes are not compared: other serializers leave them uninitialized.
        """
        self.align(4)
        n = len(block.data)
        if not self.raw.startswith(block.data, self.pos):
            if self.pos + n > len(self.raw):
                return False
            seg = np.frombuffer(self.raw, dtype=np.uint8, count=n, offset=self.pos)
            if not np.array_equal(seg & block.mask, block.masked):
                return False
        self.pos += n
        return True

    def f64s(self) -> NDArray[np.float64]:
        n = self.u32()
        if n:
            self.align(8)
        end = self.pos + 8 * n
        if end > len(self.raw):
            raise ValueError("sequence runs past the message")
        arr = np.frombuffer(self.raw, dtype=_F64, count=n, offset=self.pos)
        self.pos = end
        return arr


class _Block:
    """A constant run of serialized fields, starting 4-aligned, and its padding mask."""

    def __init__(self, b: _Builder) -> None:
        self.data = bytes(b.buf[_HEAD:])
        mask = np.full(len(self.data), 0xFF, dtype=np.uint8)
        mask[[i - _HEAD for i in b.padding]] = 0
        self.mask = mask
        self.masked = np.frombuffer(self.data, dtype=np.uint8) & mask


def _names_block(names: Sequence[str]) -> _Block:
    """A string sequence (count + strings)."""
    b = _Builder()
    b.u32(len(names))
    for s in names:
        b.string(s)
    return _Block(b)


def _set_stamp(buf: bytearray, off: int, ns: int) -> None:
    _STAMP.pack_into(buf, off, *divmod(ns, 1_000_000_000))


# -- sensor_msgs/JointState ---------------------------------------------------------------
class JointStateCodec:
    """JointState with a fixed name list (and every array of that length)."""

    def __init__(self, names: Sequence[str], frame_id: str = "") -> None:
        self.n = len(names)
        b = _Builder()
        self._stamp = b.stamp()
        b.string(frame_id)
        b.align(4)
        self._names = _names_block(names)
        b.buf += self._names.data
        self._pos = b.f64s(self.n)
        self._vel = b.f64s(self.n)
        self._eff = b.f64s(self.n)
        self._buf = b.buf
        nb = 8 * self.n
        self._views = [np.frombuffer(self._buf, dtype=_F64, count=self.n, offset=o)
                       for o in (self._pos, self._vel, self._eff)]
        assert len(self._buf) == self._eff + nb

    def encode(self, ns: int, position: NDArray[np.float64], velocity: NDArray[np.float64],
               effort: NDArray[np.float64]) -> bytes:
        _set_stamp(self._buf, self._stamp, ns)
        p, v, e = self._views
        p[:] = position
        v[:] = velocity
        e[:] = effort
        return bytes(self._buf)

    def decode(self, raw: bytes) -> tuple[int, NDArray[np.float64], NDArray[np.float64]] | None:
        """(stamp ns, position, velocity) for this codec's names in this order, else None.

        The arrays are read-only views of ``raw``.
        """
        try:
            r = _Reader(raw)
            ns = r.stamp_ns()
            r.string()
            if not r.skip_block(self._names):
                return None
            pos = r.f64s()
            vel = r.f64s()
        except (ValueError, struct.error, UnicodeDecodeError):
            return None
        return ns, pos, vel


# -- std_msgs/Float64MultiArray ------------------------------------------------------------
def encode_float64_array(data: NDArray[np.float64], label: str | None = None) -> bytes:
    """Float64MultiArray; with ``label``, one dimension (label, size = stride = len).

    Direct arithmetic rather than _Builder: this runs once per command.
    """
    n = int(data.shape[0])
    payload = np.ascontiguousarray(data, dtype=_F64).tobytes()
    if label is None:  # dim count 0, data_offset 0, count n at payload offset 8
        head = _EMPTY_DIMS_HEAD.pack(0, 0, n)
        pad = b"\x00\x00\x00\x00" if n else b""  # doubles start 8-aligned (offset 16)
        return ENCAPSULATION + head + pad + payload
    text = label.encode() + b"\x00"
    # 4 (dim count) + 4 (length) + text, padded to 4; then size, stride, data_offset, count
    pad1 = (-len(text)) % 4
    after = 8 + len(text) + pad1 + 16  # payload offset after the data count
    pad2 = (-after) % 8 if n else 0
    return b"".join((ENCAPSULATION, _DIM_HEAD.pack(1, len(text)), text, b"\x00" * pad1,
                     _DIM_TAIL.pack(n, n, 0, n), b"\x00" * pad2, payload))


def decode_float64_array(raw: bytes) -> tuple[list[str], int, NDArray[np.float64]] | None:
    """(dimension labels, data_offset, data) of a Float64MultiArray, or None if malformed."""
    fast = _decode_one_dim(raw)
    if fast is not None:
        return fast
    try:
        r = _Reader(raw)
        labels = []
        for _ in range(r.u32()):
            if len(labels) > 64:
                return None
            labels.append(r.string())
            r.u32()
            r.u32()
        data_offset = r.u32()
        data = r.f64s()
    except (ValueError, struct.error, UnicodeDecodeError):
        return None
    return labels, data_offset, data


def _decode_one_dim(raw: bytes) -> tuple[list[str], int, NDArray[np.float64]] | None:
    """The command's layout (one labelled dimension) in a few ``struct`` calls: the
    general reader costs ~60 us of Python per command when hand_sim wakes up cold."""
    if len(raw) < 32 or not raw.startswith(b"\x00\x01"):
        return None
    ndim, length = _DIM_HEAD.unpack_from(raw, 4)
    end = 12 + length  # label bytes incl. NUL
    if ndim != 1 or length == 0 or end + ((-end) % 4) + 16 > len(raw) or raw[end - 1] != 0:
        return None
    off = end + ((-(end - _HEAD)) % 4)
    _, _, data_offset, n = _DIM_TAIL.unpack_from(raw, off)
    off += 16
    if n:
        off += (-(off - _HEAD)) % 8
    if off + 8 * n > len(raw):
        return None
    try:
        label = raw[12:end - 1].decode()
    except UnicodeDecodeError:
        return None
    return [label], int(data_offset), np.frombuffer(raw, dtype=_F64, count=n, offset=off)


# -- sensor_msgs/PointCloud2 of float64 fields -------------------------------------------
class CloudCodec:
    """An unorganized (height 1) little-endian cloud of float64 fields, one per name."""

    FLOAT64 = 8  # sensor_msgs/PointField.FLOAT64

    def __init__(self, fields: Sequence[str], frame_id: str = "world") -> None:
        self.width_fields = len(fields)
        self.point_step = 8 * len(fields)
        b = _Builder()
        self._stamp = b.stamp()
        b.string(frame_id)
        b.u32(1)  # height
        self._width = b.u32(0)
        b.align(4)
        fb = _Builder()
        fb.u32(len(fields))
        for k, name in enumerate(fields):
            fb.string(name)
            fb.u32(8 * k)
            fb.u8(self.FLOAT64)
            fb.u32(1)
        self._fields = _Block(fb)
        b.buf += self._fields.data
        b.u8(0)  # is_bigendian
        b.u32(self.point_step)
        self._row_step = b.u32(0)
        self._count = b.u32(0)
        self._prefix = b.buf
        self._tail = len(self._prefix)

    def encode(self, ns: int, data: bytes) -> bytes:
        """Point data (width rows of little-endian float64 fields, as ``cloud_layout``
        packs them) -> a serialized cloud, is_dense = true."""
        width, rest = divmod(len(data), self.point_step)
        if rest:
            raise ValueError(f"cloud data of {len(data)} bytes is not whole points of "
                             f"{self.point_step} bytes")
        buf = self._prefix
        _set_stamp(buf, self._stamp, ns)
        _U32.pack_into(buf, self._width, width)
        _U32.pack_into(buf, self._row_step, len(data))
        _U32.pack_into(buf, self._count, len(data))
        return bytes(buf) + data + b"\x01"

    def decode(self, raw: bytes) -> tuple[int, bytes] | None:
        """(stamp ns, point data bytes) if ``raw`` has exactly this layout, else None."""
        try:
            r = _Reader(raw)
            ns = r.stamp_ns()
            r.string()
            height = r.u32()
            width = r.u32()
            if not r.skip_block(self._fields):
                return None
            bigendian = raw[r.pos]
            r.pos += 1
            step = r.u32()
            row_step = r.u32()
            count = r.u32()
        except (ValueError, struct.error, UnicodeDecodeError, IndexError):
            return None
        end = r.pos + count
        if (height != 1 or bigendian or step != self.point_step
                or row_step != width * step or count != row_step or end > len(raw)):
            return None
        return ns, raw[r.pos:end]


# -- stamped fixed structs ---------------------------------------------------------------
class StampedDoublesCodec:
    """A header followed by a fixed run of doubles: PoseStamped (7), WrenchStamped (6)."""

    def __init__(self, count: int, frame_id: str = "world") -> None:
        b = _Builder()
        self._stamp = b.stamp()
        b.string(frame_id)
        off = b.f64(count)
        self._buf = b.buf
        self._view = np.frombuffer(self._buf, dtype=_F64, count=count, offset=off)

    def encode(self, ns: int, values: NDArray[np.float64]) -> bytes:
        _set_stamp(self._buf, self._stamp, ns)
        self._view[:] = values
        return bytes(self._buf)


def encode_clock(ns: int) -> bytes:
    """rosgraph_msgs/Clock."""
    return ENCAPSULATION + _STAMP.pack(*divmod(ns, 1_000_000_000))
