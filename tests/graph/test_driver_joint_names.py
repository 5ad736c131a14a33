"""The controller against a real driver's joint names (issue 11, item 6).

A driver lists the hand's joints in its own order, with joints of other devices beside
them, and its effort controller expects the command in its own ``joints`` order. The real
``ipc_controller`` process maps ``/joint_states`` by name and publishes in its ``joints``
parameter's order: (a) a stand-in driver stepping the simulation in real time is held; (b)
the commands equal the core loop's on the same states, permuted to ``joints``, bit for bit,
and a state without one of the hand's joints is refused naming it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers.controller_probe import HELD, CoreTwin, controller_cmd, exit_report, run_standin
from helpers.controller_probe import ControllerProbe as Probe
from helpers.graph_probe import start, stop

pytestmark = pytest.mark.graph
EXTRAS = ("arm_shoulder", "arm_elbow", "wrist_pitch")


@pytest.fixture()
def probe(ros_env):  # noqa: ANN001, ANN201
    pr = Probe()
    yield pr
    pr.close()


def _command_order(hand: Any) -> list[str]:
    """A driver's command order: not the hand's (each finger's joints reversed, the fingers
    rotated by one)."""
    fingers = [list(reversed(f.joint_names)) for f in hand.fingers]
    order = [j for f in fingers[1:] + fingers[:1] for j in f]
    assert sorted(order) == sorted(hand.joint_names) and order != list(hand.joint_names)
    return order


def _joints_arg(order: list[str]) -> str:
    return "joints:=[" + ",".join(order) + "]"


def test_standin_driver_with_other_order_and_extra_joints_is_held(
        ros_env: dict[str, str], tmp_path: Path) -> None:
    from ipc_core.model.hand_description import thesis_hand

    order = _command_order(thesis_hand())
    res, code = run_standin(
        ros_env, tmp_path, ("-p", "gravity_compensation:=true", "-p", _joints_arg(order)),
        ["--duration", "5", "--state-rate", "200", "--jitter", "0.3", "--normals-rate", "30",
         "--seed", "3", "--driver-names", "--command-order", ",".join(order),
         "--wall-limit", "40", "--start-timeout", "90"],
        timeout=180)
    fallbacks, _safe = exit_report(tmp_path / "ipc_controller.log")
    log = (tmp_path / "ipc_controller.log").read_text(encoding="utf-8", errors="replace")
    print(f"stand-in driver (other order, extra joints): {res}; controller exit {code}, "
          f"fallback activations {fallbacks}")
    assert "rejected /joint_states" not in log, log[-2000:]
    assert res["status"] == "done", res
    assert res["sim_time"] >= 5.0 and res["object_gravity"]
    assert res["commands"] > 0 and res["bad_commands"] == 0
    assert res["min_fingers_in_contact"] == 4, "a finger lost its contact"
    assert res["max_object_displacement"] < HELD
    assert code == 0


def _driver_state(hand: Any, ns: int, q: np.ndarray, qd: np.ndarray, perm: np.ndarray,
                  drop: str | None = None) -> Any:
    from sensor_msgs.msg import JointState

    names = list(hand.joint_names) + list(EXTRAS)
    pos = np.concatenate([q, [np.nan, 1e12, 0.3]])
    vel = np.concatenate([qd, [np.inf, 0.0, np.nan]])
    names, pos, vel = [names[i] for i in perm], pos[perm], vel[perm]
    if drop is not None:
        names[names.index(drop)] = "not_a_hand_joint"
    msg = JointState(name=names, position=pos.tolist(), velocity=vel.tolist(), effort=[])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
    return msg


def test_commands_in_joints_order_equal_the_core_loop(ros_env: dict[str, str], probe: Probe,
                                                      tmp_path: Path) -> None:
    from ipc_core.io.cloud_layout import NORMAL_FIELDS, pack_normals
    from ipc_ros_common.cdr import CloudCodec

    twin = CoreTwin(probe, sensor_max_age=10.0, normals_max_age=10.0, state_timeout=10.0)
    hand, cloud, loop = twin.hand, twin.cloud, twin.loop
    order = _command_order(hand)
    to_cmd = np.array([hand.joint_names.index(j) for j in order])
    log = tmp_path / "ipc_controller.log"
    ctl = start(controller_cmd(*twin.params, "-p", _joints_arg(order)), ros_env, log)
    rng = np.random.default_rng(11)
    perm = rng.permutation(hand.n_joints + len(EXTRAS))
    q0, qd0 = twin.q0, twin.qd0
    try:
        twin.wait_matched()
        twin.pub_n.publish(CloudCodec(NORMAL_FIELDS, "world").encode(0, pack_normals(*cloud)))
        loop.offer_normals(0, cloud)
        probe.spin_until(lambda: False, 0.3)
        for k in range(10):
            ns = 10_000_000 * k
            q, qd = twin.perturbed(rng)
            tag, tau, want = twin.answer(k, ns, q, qd, _driver_state(hand, ns, q, qd, perm))
            assert tag == ns and tau.size == hand.n_joints
            assert np.all(np.isfinite(tau))
            assert np.array_equal(tau, want.tau[to_cmd]), f"state {k}: not the core's, " \
                "in the joints order"
        # a state without one of the hand's joints: refused, naming it; no answer
        gone = hand.joint_names[6]
        n = len(probe.commands)
        twin.pub_js.publish(_driver_state(hand, 10_000_000 * 10, q0, qd0, perm, drop=gone))
        probe.spin_until(lambda: False, 1.0)
        assert len(probe.commands) == n, "a state without a hand joint was answered"
    finally:
        code = stop(ctl)
    text = log.read_text(encoding="utf-8", errors="replace")
    assert code == 0
    assert "missing joint name" in text and gone in text, text[-2000:]
