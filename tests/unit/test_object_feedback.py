"""Object-pose feedback (``ipc_core.loop.object_feedback``, ``ControllerLoopConfig.
object_feedback``): the correction's algebra, its filter and clamp, its place in the loop,
and the closed loop it is for: the object as stiff as commanded."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ipc_core.errors import ConfigError
from ipc_core.loop.controller_loop import ControllerLoop, ControllerLoopConfig
from ipc_core.loop.object_feedback import (
    ObjectPoseFeedback,
    rotation_from_vector,
    rotation_vector,
)
from ipc_core.loop.runner import InProcessRunner
from ipc_core.loop.scenario import Scenario
from ipc_core.model.hand_description import thesis_hand
from ipc_core.model.rotations import quat_to_mat
from ipc_core.report.analysis import rotvec
from ipc_core.sim.disturbance import WrenchProfile


def _random_rotation(rng: np.random.Generator, scale: float = math.pi) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return rotation_from_vector(axis * rng.uniform(0.0, scale))


def test_rotation_vector_is_the_log_of_the_exp_and_agrees_with_the_reports() -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        rot = _random_rotation(rng, 3.0)
        vec = rotation_vector(rot)
        np.testing.assert_allclose(rotation_from_vector(vec), rot, atol=1e-12)
        # the report's log map (arccos of the trace), another way to the same vector
        np.testing.assert_allclose(vec, rotvec(rot), atol=1e-9)
    # small angles, where the arccos form loses digits: the vector stays exact
    tiny = np.array([3e-9, -1e-9, 2e-9])
    np.testing.assert_allclose(rotation_vector(rotation_from_vector(tiny)), tiny, rtol=1e-6,
                               atol=1e-22)


def test_rotation_vector_is_accurate_near_pi() -> None:
    rng = np.random.default_rng(4)
    for gap in (1e-3, 1e-6, 1e-9, 1e-11, 1e-12, 0.0):
        for _ in range(20):
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            vec = axis * (math.pi - gap)
            rot = rotation_from_vector(vec)
            got = rotation_vector(rot)
            np.testing.assert_allclose(rotation_from_vector(got), rot, atol=1e-12)
            if gap > 0.0:  # at pi itself a and -a are the same rotation
                np.testing.assert_allclose(got, vec, atol=1e-9)


def _feedback(tau: float = 0.02) -> ObjectPoseFeedback:
    return ObjectPoseFeedback(10.0, 3.0, tau)


def test_the_corrected_set_point_puts_the_springs_error_on_the_tracked_frame() -> None:
    """With a filter that passes the measurement (tau far below dt): p_d + c_p - p_o =
    p_d - p_t and R_o^T (R_c R_d) = R_t^T R_d, for random grasps and motions."""
    rng = np.random.default_rng(2)
    for _ in range(50):
        fb = _feedback(1e-6)
        p_o0, r_o0 = rng.normal(size=3), _random_rotation(rng)
        p_b0, r_b0 = rng.normal(size=3), _random_rotation(rng)
        fb.offer_frame(0, p_o0, r_o0)
        assert fb.update(0, p_b0, r_b0) == "captured"
        assert np.all(fb.correction_pos == 0.0)
        # the object moves, the frame moves with it and rolls away by a small offset
        p_b, r_b = p_b0 + rng.normal(size=3), _random_rotation(rng) @ r_b0
        carried_p = p_b + r_b @ r_b0.T @ (p_o0 - p_b0)
        carried_r = r_b @ r_b0.T @ r_o0
        p_o = carried_p + 0.01 * rng.normal(size=3)
        r_o = _random_rotation(rng, 0.05) @ carried_r
        fb.offer_frame(1_000_000, p_o, r_o)
        assert fb.update(1_000_000, p_b, r_b) == "updated"
        p_t, r_t = fb.tracked(p_b, r_b)
        np.testing.assert_allclose(p_t, carried_p, atol=1e-12)
        np.testing.assert_allclose(r_t, carried_r, atol=1e-12)
        p_d, r_d = rng.normal(size=3), _random_rotation(rng)
        p_c, r_c = fb.apply(p_d, r_d)
        np.testing.assert_allclose(p_c - p_o, p_d - p_t, atol=1e-12)
        np.testing.assert_allclose(r_o.T @ r_c, r_t.T @ r_d, atol=1e-12)


def test_a_rigid_motion_needs_no_correction() -> None:
    rng = np.random.default_rng(3)
    fb = _feedback(1e-6)
    p_o, r_o, p_b, r_b = rng.normal(size=3), _random_rotation(rng), rng.normal(size=3), \
        _random_rotation(rng)
    fb.offer_frame(0, p_o, r_o)
    fb.update(0, p_b, r_b)
    move_r, move_p = _random_rotation(rng), rng.normal(size=3)
    fb.offer_frame(5, move_r @ p_o + move_p, move_r @ r_o)
    assert fb.update(5, move_r @ p_b + move_p, move_r @ r_b) == "updated"
    np.testing.assert_allclose(fb.correction_pos, 0.0, atol=1e-12)
    np.testing.assert_allclose(fb.correction_rotvec, 0.0, atol=1e-12)


def test_a_slow_tracker_meets_the_frame_of_its_own_instant() -> None:
    """A 30 Hz tracker whose poses arrive 20 ms late beside 1 kHz frames, the object turning
    at 1 rad/s and moving at 0.2 /s with the frame rigidly (no rolling): the correction stays
    zero. Pairing each pose with the newest frame instead reads the motion since the pose's
    stamp as rolling (about 20 mrad here)."""
    fb = _feedback()
    ms = 1_000_000
    body_p, body_r = np.array([0.1, -0.05, 0.02]), rotation_from_vector(np.array([0.2, 0, 0]))

    def obj(t: float) -> tuple[np.ndarray, np.ndarray]:
        return (np.array([0.2 * t, 0.0, 1.0]),
                rotation_from_vector(np.array([0.0, 0.0, 1.0 * t])))

    naive = _feedback()  # each tick the newest pose against the newest frame
    latency, period = 20, 33
    for k in range(400):
        p, r = obj(k * 1e-3)
        frame = (p + r @ body_p, r @ body_r)
        fb.offer_frame(k * ms, *frame)
        naive.offer_frame(k * ms, *frame)
        stamp = ((k - latency) // period) * period  # the newest pose that has arrived
        if stamp < 0:
            continue
        po, ro = obj(stamp * 1e-3)
        fb.update(stamp * ms, po, ro, 100 * ms)
        naive.update(k * ms, po, ro)  # the pose against the newest frame, every tick
    assert fb.updates >= 10
    np.testing.assert_allclose(fb.correction_pos, 0.0, atol=1e-12)
    np.testing.assert_allclose(fb.correction_rotvec, 0.0, atol=1e-12)
    assert np.linalg.norm(naive.correction_rotvec) > 0.01  # what the pairing avoids


def test_poses_without_a_frame_of_their_instant_or_not_finite_change_nothing() -> None:
    fb = _feedback()
    eye = np.eye(3)
    assert fb.update(0, np.zeros(3), eye) == "no_frame"  # no frame yet
    fb.offer_frame(10, np.zeros(3), eye)
    assert fb.update(5, np.zeros(3), eye) == "no_frame"  # older than every frame
    assert fb.update(20, np.zeros(3), eye, 5) == "no_frame"  # the frame is 10 ns older
    assert fb.update(10, np.array([np.nan, 0.0, 0.0]), eye) == "non_finite"
    assert not fb.captured
    assert fb.update(20, np.zeros(3), eye, 10) == "captured"
    assert fb.update(20, np.ones(3), eye, 10) == "held"  # a pose already used
    fb.offer_frame(30, np.array([np.inf, 0.0, 0.0]), eye)
    assert fb.update(30, np.zeros(3), eye) == "non_finite"
    np.testing.assert_array_equal(fb.correction_pos, 0.0)


def test_the_filter_approaches_a_constant_offset_by_its_weights_and_the_clamp_holds() -> None:
    tau = 0.01
    fb = ObjectPoseFeedback(0.05, 0.02, tau)
    eye = np.eye(3)
    ms = 1_000_000
    fb.offer_frame(0, np.zeros(3), eye)
    fb.update(0, np.zeros(3), eye)
    offset = np.array([0.01, -0.02, 0.005])
    turn = np.array([0.0, 0.004, 0.0])
    alpha = -math.expm1(-1e-3 / tau)
    for k in range(1, 31):
        fb.offer_frame(k * ms, offset, rotation_from_vector(turn))
        assert fb.update(k * ms, np.zeros(3), eye) == "updated"
        share = 1.0 - (1.0 - alpha) ** k
        np.testing.assert_allclose(fb.correction_pos, share * offset, rtol=1e-12)
        np.testing.assert_allclose(fb.correction_rotvec, share * turn, rtol=1e-9)
    # the weight comes from the poses' stamps: a pose 10 ms after the last weighs more
    before = fb.correction_pos.copy()
    fb.offer_frame(40 * ms, 2 * offset, eye)
    fb.update(40 * ms, np.zeros(3), eye)
    a10 = -math.expm1(-10e-3 / tau)
    np.testing.assert_allclose(fb.correction_pos, before + a10 * (2 * offset - before),
                               rtol=1e-12)
    # a tracker glitch: clamped to the limits
    fb.offer_frame(50 * ms, np.array([5.0, 0.0, 0.0]),
                   rotation_from_vector(np.array([0.0, 0.0, 1.0])))
    assert fb.update(50 * ms, np.zeros(3), eye) == "clamped"
    assert np.linalg.norm(fb.correction_pos) == pytest.approx(0.05)
    assert np.linalg.norm(fb.correction_rotvec) == pytest.approx(0.02)


@pytest.mark.parametrize(("field", "value"), [
    ("object_feedback", 1), ("object_feedback_time_constant", 0.0),
    ("object_feedback_max_translation", -1.0), ("object_feedback_max_rotation", math.nan)])
def test_bad_feedback_settings_are_refused_naming_the_field(field: str, value: object) -> None:
    with pytest.raises(ConfigError, match=field):
        ControllerLoopConfig(**{field: value})  # type: ignore[arg-type]


def test_the_option_scales_with_the_hand_and_is_off_by_default() -> None:
    from ipc_core.model.hand_description import hand_by_name
    from ipc_core.model.scales import hand_scales

    dlr = hand_by_name("dlr_hand2")
    s = hand_scales(dlr)
    lc = ControllerLoopConfig.for_hand(dlr)
    assert lc.object_feedback is False
    assert lc.object_feedback_time_constant == pytest.approx(0.02 * s.time)
    assert lc.object_feedback_max_translation == pytest.approx(0.05 * s.length)


def _runner(feedback: bool) -> InProcessRunner:
    hand = thesis_hand()
    return InProcessRunner(hand, config_overrides={"mode": "ipc_if"},
                           loop_config=ControllerLoopConfig.for_hand(
                               hand, object_feedback=feedback))


def test_without_poses_the_loop_waits_then_holds_and_counts_them_stale() -> None:
    runner = _runner(True)
    loop = ControllerLoop(runner.hand, runner.config, runner.loop_config)
    sim = runner.sim
    sim.reset()
    loop.offer_normals(0, (np.zeros((4, 3)), np.tile([1.0, 0.0, 0.0], (4, 1)),
                           np.zeros(4, dtype=bool)))
    loop.expect(0)
    assert loop.has_normals(0) and not loop.has_inputs(0)
    assert loop.missing_inputs(0) == ["the object pose"]
    assert loop.wait_for_normals(0.0, lambda: 1)  # exact pairing waits for the pose too
    loop.step(0, sim.q, sim.qd)
    assert loop.health.events.get("object_pose_stale", 0) == 1
    # with no pose ever, the set-point is the scenario's (no correction): the initial frame
    assert loop.feedback is not None and not loop.feedback.captured
    assert loop.frame0 is not None
    np.testing.assert_array_equal(loop.controller.pos_des, loop.frame0[0])
    loop.offer_object_pose(0, sim.object_pos.copy(), quat_to_mat(sim.object_quat))
    assert loop.has_inputs(0)


def test_off_the_loop_ignores_offered_poses() -> None:
    """With the option off, poses offered to the loop change nothing: two loops on the same
    states, one offered a (deliberately wrong) object pose every state, command the same
    torques bit for bit; with the option on, the same poses change them."""
    from ipc_core.loop.scenario import PoseStep

    hand = thesis_hand()
    runner = _runner(False)
    scen = Scenario("rotz_short", 0.2, (PoseStep(0.02, rotation=(0.0, 0.0, 0.3)),))
    sim = runner.sim
    sim.reset()

    def loop_of(feedback: bool) -> ControllerLoop:
        return ControllerLoop(hand, runner.config, ControllerLoopConfig.for_hand(
            hand, scenario=scen, object_feedback=feedback))

    plain, offered, on = loop_of(False), loop_of(False), loop_of(True)
    shift = np.array([1e-3, 0.0, 0.0])
    differs = False
    for k in range(200):
        ns = int(round(sim.time * 1e9))
        for loop in (offered, on):
            loop.offer_object_pose(ns, sim.object_pos + shift * k,
                                   quat_to_mat(sim.object_quat))
        tau = plain.step(ns, sim.q, sim.qd).tau
        np.testing.assert_array_equal(offered.step(ns, sim.q, sim.qd).tau, tau)
        differs |= bool(np.any(on.step(ns, sim.q, sim.qd).tau != tau))
        sim.step(tau)
    assert offered.feedback is None and differs


def _object_turn(rec: dict[str, np.ndarray], t0: float, t1: float) -> float:
    t = rec["t"]
    r0 = quat_to_mat(rec["object_quat"][np.searchsorted(t, t0)])
    r1 = quat_to_mat(rec["object_quat"][np.searchsorted(t, t1)])
    return float(rotation_vector(r1 @ r0.T)[2])


@pytest.mark.parametrize("hand_name", ["thesis", "dlr_hand2", "tripod"])
def test_with_feedback_the_object_turns_as_the_commanded_stiffness_says(hand_name: str
                                                                        ) -> None:
    """A torque about z on the object (3 N m at the thesis hand's scale) from 0.2 s (scaled
    times): at rest the object turns by M / K_r with the feedback (within 1 %), at least 5 %
    more without it (the fingertips roll; docs/reproduction section 2b). Measured: thesis
    200.1 / 179.3 against 200, DLR Hand II 1.138 / 1.011 against 1.131 N m/rad, the tripod
    141.9 / 112.1 against 141.8."""
    from ipc_core.model.hand_description import hand_by_name
    from ipc_core.model.scales import hand_scales

    hand = hand_by_name(hand_name)
    scales = hand_scales(hand)
    torque, tt = 3.0 * scales.torque, scales.time
    scenario = Scenario("torque_z", 1.4 * tt, wrench=WrenchProfile(
        kind="step", wrench=(0.0, 0.0, 0.0, 0.0, 0.0, torque), start=0.2 * tt))
    turns = {}
    k_r = math.nan
    for feedback in (False, True):
        runner = InProcessRunner(hand, config_overrides={"mode": "ipc_if"},
                                 loop_config=ControllerLoopConfig.for_hand(
                                     hand, object_feedback=feedback))
        k_r = float(np.asarray(runner.config.stiffness_rotational).reshape(-1)[-1])
        rec = runner.run(scenario).arrays
        assert np.all(rec["contact_count"] >= 1)
        turns[feedback] = _object_turn(rec, 0.19 * tt, 1.39 * tt)
        # settled: the last 0.2 s move it by under 0.2 % of the turn
        assert abs(_object_turn(rec, 1.19 * tt, 1.39 * tt)) < 2e-3 * abs(turns[feedback])
    stiff = {f: torque / turns[f] for f in turns}
    assert stiff[True] == pytest.approx(k_r, rel=0.01), stiff
    assert stiff[False] < 0.95 * k_r, stiff


def test_latest_pairing_takes_the_newest_pose_within_the_sensor_age() -> None:
    """Real time: the pose paired with a state is the newest not newer than it and at most
    ``sensor_max_age`` older; an older one is stale and the correction is held."""
    hand = thesis_hand()
    runner = InProcessRunner(hand, config_overrides={"mode": "ipc_if"})
    loop = ControllerLoop(hand, runner.config, ControllerLoopConfig.for_hand(
        hand, object_feedback=True, sensor_pairing="latest", sensor_max_age=0.01))
    sim = runner.sim
    sim.reset()
    pos, rot = sim.object_pos.copy(), quat_to_mat(sim.object_quat)
    ms = 1_000_000
    loop.offer_object_pose(0, pos, rot)
    loop.step(0, sim.q, sim.qd)  # captures the grasp
    fb = loop.feedback
    assert fb is not None and fb.captured and fb.updates == 0
    # a pose stamped 1 ms pairs with the state at 6 ms (5 ms old) and meets the frame of
    # its instant (tick 0's): the object 1e-3 along x, the frame where it was
    loop.offer_object_pose(ms, pos + np.array([1e-3, 0.0, 0.0]), rot)
    loop.step(6 * ms, sim.q, sim.qd)
    assert fb.updates == 1 and loop.health.events.get("object_pose_stale", 0) == 0
    held = fb.correction_pos.copy()
    alpha = -math.expm1(-1e-3 / loop.loop_config.object_feedback_time_constant)
    np.testing.assert_allclose(held, [-alpha * 1e-3, 0.0, 0.0], atol=1e-12)
    # 20 ms later with no newer pose: stale, the correction held
    loop.step(26 * ms, sim.q, sim.qd)
    assert fb.updates == 1 and loop.health.events["object_pose_stale"] == 1
    np.testing.assert_array_equal(fb.correction_pos, held)
    assert loop.frame0 is not None  # the nominal set-point: the initial frame (no steps)
    np.testing.assert_allclose(loop.controller.pos_des - loop.frame0[0], held, atol=1e-15)
