"""A real driver's ``/joint_states``: mapped to the hand's joints by name.

Any order, extra joints (another device's) ignored, a missing or doubled joint refused with
a reason naming it, arrays whose sizes do not match the names refused; the controller's
decoder takes a driver's layout on the compiled path from its second message on.
"""

from __future__ import annotations

import numpy as np
import pytest

from ipc_core.io.input_checks import InputBounds, check_joint_state, reorder_by_name
from ipc_core.model.hand_description import HandDescription

B = InputBounds()
EXTRAS = ("wrist_pitch", "arm_elbow", "gripper_passive")


def _driver(hand: HandDescription, rng: np.random.Generator
            ) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A driver's message: the hand's joints shuffled, extras interleaved, with values that
    a check of theirs would reject (so ignoring them is visible); and the expected q, qd."""
    n = hand.n_joints
    q = rng.uniform(-1.0, 1.0, n)
    qd = rng.uniform(-1.0, 1.0, n)
    names = list(hand.joint_names) + list(EXTRAS)
    pos = np.concatenate([q, [np.nan, 1e12, -np.inf]])
    vel = np.concatenate([qd, [np.inf, np.nan, 1e12]])
    perm = rng.permutation(len(names))
    return [names[i] for i in perm], pos[perm], vel[perm], q, qd


def test_any_order_with_extra_joints_maps_to_the_hand_order(
        hand: HandDescription, rng: np.random.Generator) -> None:
    for _ in range(5):
        names, pos, vel, q, qd = _driver(hand, rng)
        res, q2, qd2 = check_joint_state(names, pos, vel, hand.joint_names, B)
        assert res.ok, res.message
        assert np.array_equal(q2, q) and np.array_equal(qd2, qd)


def test_reorder_index_selects_the_expected_joints(hand: HandDescription,
                                                   rng: np.random.Generator) -> None:
    names, pos, _vel, q, _qd = _driver(hand, rng)
    idx, res = reorder_by_name(names, hand.joint_names)
    assert res.ok and idx is not None and idx.size == hand.n_joints
    assert [names[i] for i in idx] == list(hand.joint_names)
    assert np.array_equal(pos[idx], q)
    assert not idx.flags.writeable  # cached and shared: nobody may change it
    idx2, _ = reorder_by_name(list(names), list(hand.joint_names))
    assert idx2 is not None and np.array_equal(idx2, idx)
    assert reorder_by_name(list(hand.joint_names), hand.joint_names) == (None, res)


def test_a_missing_joint_is_refused_naming_it(hand: HandDescription,
                                              rng: np.random.Generator) -> None:
    names, pos, vel, _q, _qd = _driver(hand, rng)
    gone = hand.joint_names[5]
    k = names.index(gone)
    names[k] = "something_else"  # same count: only the name tells
    res, _, _ = check_joint_state(names, pos, vel, hand.joint_names, B)
    assert not res.ok and res.field == "name" and "missing" in res.reason
    assert gone in res.value and gone in res.message
    # without the extras, the missing joint is still named
    keep = [i for i, nm in enumerate(names) if nm in hand.joint_names]
    res, _, _ = check_joint_state([names[i] for i in keep], pos[keep], vel[keep],
                                  hand.joint_names, B)
    assert not res.ok and "missing" in res.reason and gone in res.value


def test_duplicates(hand: HandDescription, rng: np.random.Generator) -> None:
    names, pos, vel, q, qd = _driver(hand, rng)
    # a controlled joint twice: which value is meant is unknown
    j = hand.joint_names[2]
    i = next(k for k, nm in enumerate(names) if nm in EXTRAS)
    dup = list(names)
    dup[i] = j
    res, _, _ = check_joint_state(dup, pos, vel, hand.joint_names, B)
    assert not res.ok and res.field == "name" and "duplicate" in res.reason
    assert res.value == j
    # an extra joint twice is not this controller's business
    i2 = next(k for k, nm in enumerate(names) if nm in EXTRAS and k != i)
    dup = list(names)
    dup[i2] = names[i]
    res, q2, qd2 = check_joint_state(dup, pos, vel, hand.joint_names, B)
    assert res.ok, res.message
    assert np.array_equal(q2, q) and np.array_equal(qd2, qd)


@pytest.mark.parametrize("d_pos,d_vel,field", [
    (-1, 0, "position"), (1, 0, "position"), (0, -1, "velocity"), (0, 2, "velocity"),
])
def test_sizes_mismatched_with_the_names(hand: HandDescription, rng: np.random.Generator,
                                         d_pos: int, d_vel: int, field: str) -> None:
    names, pos, vel, _q, _qd = _driver(hand, rng)
    m = len(names)
    pos = np.resize(pos, m + d_pos)
    vel = np.resize(vel, m + d_vel)
    res, _, _ = check_joint_state(names, pos, vel, hand.joint_names, B)
    assert not res.ok and res.field == field
    assert f"one value per name ({m})" in res.reason, res.message


def test_no_velocity_is_refused(hand: HandDescription, rng: np.random.Generator) -> None:
    """ROS lets a driver leave velocity empty; the control law's damping needs it."""
    names, pos, _vel, _q, _qd = _driver(hand, rng)
    res, _, _ = check_joint_state(names, pos, np.zeros(0), hand.joint_names, B)
    assert not res.ok and res.field == "velocity" and "one value per name" in res.reason


def test_a_bad_value_names_the_message_index_and_the_joint(
        hand: HandDescription, rng: np.random.Generator) -> None:
    names, pos, vel, _q, _qd = _driver(hand, rng)
    j = hand.joint_names[7]
    k = names.index(j)
    pos = pos.copy()
    pos[k] = np.nan
    res, _, _ = check_joint_state(names, pos, vel, hand.joint_names, B)
    assert not res.ok and res.field == f"position[{k}]" and "finite" in res.reason
    assert f"joint {j}" in res.reason


def test_the_controller_decoder_learns_a_driver_layout(hand: HandDescription,
                                                       rng: np.random.Generator) -> None:
    """First message through rclpy, the next ones on the CDR path; same arrays either way,
    and the expected q, qd once checked by name."""
    serialization = pytest.importorskip("rclpy.serialization")
    from sensor_msgs.msg import JointState

    from ipc_controller_pkg.inputs import JointStateDecoder

    dec = JointStateDecoder(tuple(hand.joint_names))
    names, pos, vel, _q, _qd = _driver(hand, rng)
    got = []
    for k in range(3):
        msg = JointState(name=names, position=list(pos + k), velocity=list(vel - k),
                         effort=[])
        msg.header.stamp.sec, msg.header.stamp.nanosec = 1, 1000 * k
        out = dec.decode(serialization.serialize_message(msg))
        assert isinstance(out, tuple), out
        ns, (nm, p, v) = out
        assert ns == 1_000_000_000 + 1000 * k and list(nm) == names
        assert np.array_equal(p, pos + k, equal_nan=True)
        assert np.array_equal(v, vel - k, equal_nan=True)
        assert dec.driver is not None and dec.driver[0] == tuple(names)
        got.append(nm)
        res, q2, qd2 = check_joint_state(nm, p, v, hand.joint_names, B)
        idx, _ = reorder_by_name(names, hand.joint_names)
        assert res.ok and idx is not None
        assert np.array_equal(q2, (pos + k)[idx]) and np.array_equal(qd2, (vel - k)[idx])
    assert got[1] is got[2] is dec.driver[0]  # the CDR path of the learned layout
    # the hand's own layout still takes its path
    from ipc_ros_common.cdr import JointStateCodec

    raw = JointStateCodec(tuple(hand.joint_names)).encode(5, _q, _qd, np.zeros(_q.size))
    out = dec.decode(raw)
    assert isinstance(out, tuple) and out[1][0] is dec.names
