"""ipc_ros_common.cdr against rclpy's own (de)serialization, both ways."""

from __future__ import annotations

import array

import numpy as np
import pytest

rclpy_serialization = pytest.importorskip("rclpy.serialization")
from geometry_msgs.msg import PoseStamped, WrenchStamped  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState, PointCloud2, PointField  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension  # noqa: E402

from ipc_core.io.cloud_layout import CONTACT_FIELDS, NORMAL_FIELDS  # noqa: E402
from ipc_ros_common import cdr  # noqa: E402

serialize = rclpy_serialization.serialize_message
deserialize = rclpy_serialization.deserialize_message
NAMES = [f"finger{i // 4}_joint{i % 4}" for i in range(16)]
RNG = np.random.default_rng(7)


def _stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


@pytest.mark.parametrize("frame_id", ["", "a", "ab", "abc", "abcd", "world"])
def test_joint_state_encode_is_what_rclpy_reads(frame_id: str) -> None:
    codec = cdr.JointStateCodec(NAMES, frame_id)
    q, qd, eff = RNG.standard_normal((3, 16))
    ns = 12_345_678_901_234
    msg = deserialize(codec.encode(ns, q, qd, eff), JointState)
    assert _stamp_ns(msg.header.stamp) == ns and msg.header.frame_id == frame_id
    assert list(msg.name) == NAMES
    assert np.array_equal(msg.position, q) and np.array_equal(msg.velocity, qd)
    assert np.array_equal(msg.effort, eff)


@pytest.mark.parametrize("frame_id", ["", "xy", "world"])
def test_joint_state_decode_reads_what_rclpy_writes(frame_id: str) -> None:
    codec = cdr.JointStateCodec(NAMES)
    msg = JointState(name=NAMES, position=array.array("d", RNG.standard_normal(16)),
                     velocity=array.array("d", RNG.standard_normal(16)))
    msg.header.frame_id = frame_id
    msg.header.stamp.sec, msg.header.stamp.nanosec = 3, 656_250
    out = codec.decode(serialize(msg))
    assert out is not None
    ns, q, qd = out
    assert ns == 3_000_656_250
    assert np.array_equal(q, msg.position) and np.array_equal(qd, msg.velocity)


def test_joint_state_decode_declines_other_layouts() -> None:
    codec = cdr.JointStateCodec(NAMES)
    msg = JointState(name=NAMES[::-1], position=[0.0] * 16, velocity=[0.0] * 16)
    assert codec.decode(serialize(msg)) is None  # other order: the node's general path
    msg = JointState(name=NAMES[:15], position=[0.0] * 15, velocity=[0.0] * 15)
    assert codec.decode(serialize(msg)) is None
    marked = codec.encode(1, np.zeros(16), np.ones(16), np.full(16, 2.0))
    vel_end = marked.index(np.ones(16).tobytes()) + 128
    for cut in range(len(marked)):
        out = codec.decode(marked[:cut])  # truncated: never raises, never a short array
        assert (out is None) == (cut < vel_end)
    assert codec.decode(b"\x00\x00" + marked[2:]) is None  # big-endian encapsulation


@pytest.mark.parametrize("label", [None, "joints", "joints@0", "joints@1234567890123"])
@pytest.mark.parametrize("n", [0, 1, 16])
def test_float64_array_both_ways(label: str | None, n: int) -> None:
    data = RNG.standard_normal(n)
    msg = deserialize(cdr.encode_float64_array(data, label), Float64MultiArray)
    assert np.array_equal(msg.data, data)
    if label is None:
        assert len(msg.layout.dim) == 0
    else:
        (dim,) = msg.layout.dim
        assert (dim.label, dim.size, dim.stride) == (label, n, n)
    ref = Float64MultiArray(data=array.array("d", data))
    ref.layout.dim = [MultiArrayDimension(label=lbl, size=3, stride=7)
                      for lbl in ([] if label is None else [label, "x"])]
    ref.layout.data_offset = 5
    labels, offset, got = cdr.decode_float64_array(serialize(ref))
    assert labels == [d.label for d in ref.layout.dim] and offset == 5
    assert np.array_equal(got, data)


def test_float64_array_decode_never_raises_on_garbage() -> None:
    good = cdr.encode_float64_array(np.arange(16.0), "joints@42")
    for cut in range(len(good)):
        cdr.decode_float64_array(good[:cut])
    for _ in range(300):
        raw = bytearray(good)
        raw[RNG.integers(4, len(raw))] = int(RNG.integers(0, 256))
        cdr.decode_float64_array(bytes(raw))


def _cloud(fields: tuple[str, ...], rows: np.ndarray, frame: str = "world") -> PointCloud2:
    msg = PointCloud2()
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = 7, 999
    msg.height, msg.width = 1, rows.shape[0]
    msg.fields = [PointField(name=n, offset=8 * k, datatype=PointField.FLOAT64, count=1)
                  for k, n in enumerate(fields)]
    msg.is_bigendian = False
    msg.point_step = 8 * len(fields)
    msg.row_step = msg.point_step * msg.width
    msg.data = array.array("B", rows.astype("<f8").tobytes())
    msg.is_dense = True
    return msg


@pytest.mark.parametrize("fields", [CONTACT_FIELDS, NORMAL_FIELDS])
@pytest.mark.parametrize("width", [0, 1, 4, 9])
def test_cloud_both_ways(fields: tuple[str, ...], width: int) -> None:
    codec = cdr.CloudCodec(fields)
    rows = RNG.standard_normal((width, len(fields)))
    msg = deserialize(codec.encode(7_000_000_999, rows.astype("<f8").tobytes()), PointCloud2)
    ref = _cloud(fields, rows)
    for name in ("height", "width", "is_bigendian", "point_step", "row_step", "is_dense"):
        assert getattr(msg, name) == getattr(ref, name), name
    assert [(f.name, f.offset, f.datatype, f.count) for f in msg.fields] == \
        [(f.name, f.offset, f.datatype, f.count) for f in ref.fields]
    assert bytes(msg.data) == bytes(ref.data) and msg.header == ref.header
    ns, data = codec.decode(serialize(ref))
    assert ns == 7_000_000_999 and data == bytes(ref.data)


def test_cloud_decode_declines_other_layouts() -> None:
    codec = cdr.CloudCodec(NORMAL_FIELDS)
    rows = np.ones((4, len(NORMAL_FIELDS)))
    assert codec.decode(serialize(_cloud(CONTACT_FIELDS, np.ones((4, len(CONTACT_FIELDS)))))) \
        is None
    odd = _cloud(NORMAL_FIELDS, rows)
    odd.fields[2].datatype = PointField.FLOAT32
    assert codec.decode(serialize(odd)) is None
    odd = _cloud(NORMAL_FIELDS, rows)
    odd.row_step += 8
    assert codec.decode(serialize(odd)) is None
    odd = _cloud(NORMAL_FIELDS, rows)
    odd.is_bigendian = True
    assert codec.decode(serialize(odd)) is None
    good = serialize(_cloud(NORMAL_FIELDS, rows))
    for cut in range(len(good) - 1):
        out = codec.decode(good[:cut])
        assert out is None  # the data block is cut: never a short read


def test_cloud_encode_refuses_partial_points() -> None:
    with pytest.raises(ValueError, match="whole points"):
        cdr.CloudCodec(NORMAL_FIELDS).encode(0, bytes(8 * len(NORMAL_FIELDS) + 8))


def test_stamped_doubles_and_clock() -> None:
    pose = cdr.StampedDoublesCodec(7)
    v = RNG.standard_normal(7)
    msg = deserialize(pose.encode(5_000_000_001, v), PoseStamped)
    p, o = msg.pose.position, msg.pose.orientation
    assert [p.x, p.y, p.z, o.x, o.y, o.z, o.w] == list(v)
    assert _stamp_ns(msg.header.stamp) == 5_000_000_001 and msg.header.frame_id == "world"
    wrench = cdr.StampedDoublesCodec(6, "")
    w = RNG.standard_normal(6)
    msg = deserialize(wrench.encode(9, w), WrenchStamped)
    f, m = msg.wrench.force, msg.wrench.torque
    assert [f.x, f.y, f.z, m.x, m.y, m.z] == list(w) and msg.header.frame_id == ""
    clk = deserialize(cdr.encode_clock(4_294_967_296_123), Clock)
    assert _stamp_ns(clk.clock) == 4_294_967_296_123
