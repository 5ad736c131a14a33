"""Input checks, safety limits and health counters of the core (message-free)."""

from __future__ import annotations

import numpy as np
import pytest

from ipc_core.control.safety import (
    SafetyConfig,
    friction_margin,
    hold_torque,
    inertia_condition,
    limit_tip_forces,
    saturate_torques,
)
from ipc_core.errors import ConfigError
from ipc_core.io.health import ERROR_LEVEL, OK_LEVEL, WARN_LEVEL, Health
from ipc_core.io.input_checks import (
    InputBounds,
    StampTracker,
    check_command,
    check_contacts,
    check_joint_state,
    check_normals,
    check_pose,
    check_stamp_age,
    check_wrench,
    reorder_by_name,
)

NAMES = [f"j{i}" for i in range(4)]
B = InputBounds()


def test_joint_state_ok_and_reordered() -> None:
    q = np.arange(4.0)
    res, q2, qd2 = check_joint_state(NAMES, q, -q, NAMES, B)
    assert res.ok and np.array_equal(q2, q)
    perm = [2, 0, 3, 1]
    res, q2, qd2 = check_joint_state([NAMES[i] for i in perm], q[perm], -q[perm], NAMES, B)
    assert res.ok and np.array_equal(q2, q) and np.array_equal(qd2, -q)


@pytest.mark.parametrize("names,pos,vel,field,word", [
    (NAMES, [0, 0, np.nan, 0], [0] * 4, "position[2]", "finite"),
    (NAMES, [0] * 4, [0, np.inf, 0, 0], "velocity[1]", "finite"),
    (NAMES, [0] * 3, [0] * 3, "position", "one value per name"),
    (NAMES, [0] * 4, [0] * 5, "velocity", "one value per name"),
    (["j0", "j1", "j2", "x"], [0] * 4, [0] * 4, "name", "missing"),
    (["j0", "j1", "j2", "j2"], [0] * 4, [0] * 4, "name", "duplicate"),
    (["j0", "j1", "j2"], [0] * 4, [0] * 4, "position", "one value per name"),
    ([], [0] * 4, [0] * 4, "name", "must list"),
    (NAMES, [0, 1e9, 0, 0], [0] * 4, "position[1]", "absurd"),
])
def test_joint_state_rejections_name_field_and_value(names, pos, vel, field, word) -> None:
    res, _, _ = check_joint_state(names, np.array(pos, float), np.array(vel, float), NAMES, B)
    assert not res.ok
    assert res.field == field and word in res.reason, res.message
    assert res.field in res.message and res.value in res.message


def test_missing_names() -> None:
    idx, res = reorder_by_name(["j0", "j1", "j2"], NAMES)
    assert idx is None and not res.ok and "missing" in res.reason and "j3" in res.value


def test_pose_wrench_command() -> None:
    assert check_pose(np.zeros(3), np.array([1.0, 0, 0, 0]), B).ok
    bad = check_pose(np.zeros(3), np.array([1.0, 1.0, 0, 0]), B)
    assert not bad.ok and "unit" in bad.reason and bad.field == "pose.orientation[0]"
    assert not check_pose(np.array([0, 0, 1e6]), np.array([1.0, 0, 0, 0]), B).ok
    assert check_wrench(np.ones(6), B).ok
    assert check_wrench(np.array([0, 0, 0, 0, np.nan, 0]), B).field == "wrench.torque[1]"
    assert check_command(np.zeros(16), 16, B).ok
    assert "16 values" in check_command(np.zeros(15), 16, B).reason
    assert "absurd" in check_command(np.full(16, 1e9), 16, B).reason


def test_contacts_and_normals() -> None:
    pts = np.zeros((2, 3))
    nrm = np.array([[0, 0, 1.0], [1.0, 0, 0]])
    good = dict(points=pts, normals=nrm, force_normal=np.array([1.0, 2.0]),
                force_t=np.zeros(4), finger=np.array([0.0, -1.0]))
    assert check_contacts(**good, n_fingers=4, bounds=B).ok
    for key, val, field in (("finger", np.array([0.0, 7.0]), "finger[1]"),
                            ("finger", np.array([0.5, 1.0]), "finger[0]"),
                            ("force_normal", np.array([-5.0, 1.0]), "force_normal[0]"),
                            ("normals", np.array([[0, 0, 2.0], [1.0, 0, 0]]), "normals[0]")):
        res = check_contacts(**{**good, key: val}, n_fingers=4, bounds=B)
        assert not res.ok and res.field == field, res.message
    valid = np.array([True, False])
    assert check_normals(pts, np.array([[0, 0, 1.0], [0, 0, 0]]), valid, B).ok
    res = check_normals(pts, np.array([[0, 0, 1.0], [0, 0, 3.0]]), np.array([True, True]), B)
    assert not res.ok and res.field == "normals[1]"


def test_stamps() -> None:
    st = StampTracker()
    assert st.classify(5) == "new"
    st.accept(5)
    assert st.classify(5) == "repeat" and st.classify(3) == "backwards"
    assert not st.check_monotonic("header.stamp", 3).ok
    assert check_stamp_age("header.stamp", 0, 10**10, 0.1).ok  # 0 = now
    assert not check_stamp_age("header.stamp", 1, 10**10, 0.1).ok
    assert check_stamp_age("header.stamp", 10**10 - 10**7, 10**10, 0.1).ok


def test_bounds_validated() -> None:
    with pytest.raises(ConfigError, match="InputBounds.torque"):
        InputBounds(torque=-1.0)
    with pytest.raises(ConfigError, match="slip_warn_ratio"):
        SafetyConfig(slip_warn_ratio=2.0)


def test_saturation_reports_joints() -> None:
    rep = saturate_torques(np.array([1.0, -7.0, 3.0]), 5.0)
    assert rep.saturated and rep.joints == (1,) and rep.peak == 7.0
    assert np.array_equal(rep.tau, [1.0, -5.0, 3.0])
    assert not saturate_torques(np.zeros(3), 1.0).saturated


def test_tip_force_limit_scales_to_the_limit() -> None:
    rng = np.random.default_rng(1)
    n, nj = 2, 4
    jac = np.zeros((3 * n, n * nj))
    for i in range(n):
        jac[3 * i:3 * i + 3, nj * i:nj * i + nj] = rng.standard_normal((3, nj))
    forces = np.array([[100.0, 0, 0], [1.0, 2.0, 0]])
    tau = np.concatenate([jac[3 * i:3 * i + 3, nj * i:nj * i + nj].T @ forces[i]
                          for i in range(n)])
    bias = rng.standard_normal(n * nj)
    rep = limit_tip_forces(tau + bias, jac, n, 30.0, bias)
    np.testing.assert_allclose(rep.force, np.linalg.norm(forces, axis=1), rtol=1e-9)
    assert rep.limited == (0,)
    out = rep.tau - bias
    f0 = np.linalg.lstsq(jac[0:3, 0:4].T, out[:4], rcond=None)[0]
    np.testing.assert_allclose(np.linalg.norm(f0), 30.0, rtol=1e-9)
    np.testing.assert_allclose(out[4:], tau[4:], rtol=1e-12)  # finger 1 untouched
    assert limit_tip_forces(tau, jac, n, float("inf")).limited == ()


def test_friction_margin() -> None:
    fm = friction_margin(np.array([10.0, 5.0, 3.0]), np.array([3.0, 4.0, 0.0]),
                         np.array([4.0, 0.0, 0.0]), np.array([0, 0, 2]), 4, 0.5)
    # finger 0: sum fn 15, sum |ft| 5 + 4 = 9; margin 7.5 - 9 = -1.5, ratio 1.2
    np.testing.assert_allclose(fm.margin, [-1.5, 0.0, 1.5, 0.0])
    np.testing.assert_allclose(fm.ratio, [1.2, 0.0, 0.0, 0.0])
    assert fm.near_slip(0.8) == (0,)
    assert list(fm.in_contact) == [True, False, True, False]


def test_hold_torque_and_inertia_condition() -> None:
    tau = hold_torque(np.zeros(2), np.array([1.0, np.nan]), np.ones(2), np.zeros(2), 10.0,
                      1.0, 5.0)
    np.testing.assert_allclose(tau, [5.0, 0.0])
    assert inertia_condition(np.diag([1.0, 4.0])) == pytest.approx(4.0)
    assert inertia_condition(np.diag([1.0, -1.0])) == float("inf")
    assert inertia_condition(np.full((2, 2), np.nan)) == float("inf")


def test_health_counts_and_throttles() -> None:
    now = [0.0]
    h = Health("n", throttle_s=1.0, clock=lambda: now[0])
    res, _, _ = check_joint_state(NAMES, np.full(4, np.nan), np.zeros(4), NAMES, B)
    assert h.reject("/joint_states", res) is not None
    assert h.reject("/joint_states", res) is None  # throttled, still counted
    now[0] = 2.0
    text = h.reject("/joint_states", res)
    assert text is not None and "1 similar suppressed" in text and "position[0]" in text
    assert h.rejected_total == 3
    assert not h.any_active
    assert h.set_fallback("hold", True, "why") and not h.set_fallback("hold", True)
    assert h.any_active
    h.event("reset")
    level, msg, kv = h.status({"x": 1})
    d = dict(kv)
    assert level == ERROR_LEVEL and "hold" in msg  # the controller holds the joints
    assert d["rejected_total"] == "3" and d["rejected:/joint_states"] == "3"
    assert d["active_fallbacks"] == "1" and d["event:reset"] == "1" and d["x"] == "1"
    assert h.set_fallback("hold", False)
    assert h.status()[0] == 0 and not h.any_active


@pytest.mark.parametrize(("fallback", "level"), [
    ("watchdog_hold", ERROR_LEVEL), ("hold", ERROR_LEVEL),
    ("normals_held", WARN_LEVEL), ("ipc_springs", WARN_LEVEL), ("contact_lost", WARN_LEVEL),
    ("near_slip", WARN_LEVEL), ("inertia_ill_conditioned", WARN_LEVEL)])
def test_health_level_of_each_fallback_while_active(fallback: str, level: int) -> None:
    h = Health("n")
    assert h.status()[0] == OK_LEVEL
    h.set_fallback(fallback, True, "why")
    got, msg, _ = h.status()
    assert got == level and fallback in msg and "why" in msg
    assert h.status()[0] == level  # while it lasts
    h.set_fallback(fallback, False)
    assert h.status()[0] == OK_LEVEL


def test_health_error_fallback_outranks_a_warning() -> None:
    h = Health("n")
    h.set_fallback("normals_held", True)
    h.set_fallback("watchdog_hold", True)
    assert h.status()[0] == ERROR_LEVEL
    h.set_fallback("watchdog_hold", False)
    assert h.status()[0] == WARN_LEVEL


def test_health_divergence_and_rejection_raise_the_next_report_only() -> None:
    h = Health("n")
    h.event("torque_saturated")  # counted, not a level
    assert h.status()[0] == OK_LEVEL
    h.event("divergence")
    level, msg, kv = h.status()
    assert level == ERROR_LEVEL and "divergence" in msg and dict(kv)["event:divergence"] == "1"
    assert h.status()[0] == OK_LEVEL  # recovered: the next report is what is active now
    res, _, _ = check_joint_state(NAMES, np.full(4, np.nan), np.zeros(4), NAMES, B)
    h.reject("/joint_states", res)
    h.reject("/joint_states", res)
    level, msg, _ = h.status()
    assert level == WARN_LEVEL and "2 messages rejected" in msg
    assert h.status()[0] == OK_LEVEL


def test_tip_force_limit_untouched_is_bit_exact() -> None:
    rng = np.random.default_rng(2)
    jac = np.zeros((6, 8))
    jac[0:3, 0:4] = rng.standard_normal((3, 4))
    jac[3:6, 4:8] = rng.standard_normal((3, 4))
    tau = rng.standard_normal(8)
    rep = limit_tip_forces(tau, jac, 2, 1e6, rng.standard_normal(8))
    assert rep.limited == () and rep.tau is tau  # the same array: no rounding


def test_invalid_fingers_normals_are_not_checked() -> None:
    pts = np.zeros((2, 3))
    nrm = np.array([[0, 0, 1.0], [np.nan, 0, 0]])
    assert check_normals(pts, nrm, np.array([True, False]), B).ok
    assert not check_normals(pts, nrm, np.array([True, True]), B).ok


def test_tip_force_kernel_equals_numpy_reference() -> None:
    from ipc_core.control.safety import FingerJoints, _tip_forces_kernel, _tip_forces_numpy
    rng = np.random.default_rng(3)
    for n, nj in ((4, 4), (3, 4), (2, 5)):
        fingers = FingerJoints.equal(n, n * nj)
        for _ in range(50):
            jac = np.zeros((3 * n, n * nj))
            for i in range(n):
                jac[3 * i:3 * i + 3, nj * i:nj * i + nj] = rng.standard_normal((3, nj))
            active = rng.standard_normal(n * nj) * 10.0
            np.testing.assert_allclose(_tip_forces_kernel(active, jac, fingers.ranges),
                                       _tip_forces_numpy(active, jac, fingers),
                                       rtol=1e-9, atol=1e-12)
    jac = np.zeros((6, 8))
    jac[0:3, 0:4] = rng.standard_normal((3, 4))  # finger 1 has a zero (singular) block
    forces = _tip_forces_kernel(rng.standard_normal(8), jac, FingerJoints.equal(2, 8).ranges)
    assert np.isfinite(forces[0]).all() and np.isnan(forces[1]).all()
    rep = limit_tip_forces(rng.standard_normal(8), jac, 2, 30.0)  # numpy lstsq fallback
    assert np.isfinite(rep.force).all()


def _block_jacobian(rng: np.random.Generator, n: int, nj: int) -> np.ndarray:
    """A random fingertip Jacobian (3n, n nj), block-diagonal per finger."""
    jac = np.zeros((3 * n, n * nj))
    for i in range(n):
        jac[3 * i:3 * i + 3, nj * i:nj * i + nj] = rng.standard_normal((3, nj))
    return jac


def test_tip_force_limit_biased_kernel_path_equals_reference() -> None:
    from ipc_core.control import safety
    rng = np.random.default_rng(4)
    n, nj = 4, 4
    for _ in range(30):
        jac = _block_jacobian(rng, n, nj)
        tau, bias = rng.standard_normal((2, n * nj)) * 5.0
        ref = safety._tip_forces_numpy(tau - bias, jac, safety.FingerJoints.equal(n, n * nj))
        for limit in (1e6, 0.5):  # untouched (the biased kernel path) and limited
            rep = limit_tip_forces(tau, jac, n, limit, bias)
            np.testing.assert_allclose(rep.force, np.linalg.norm(ref, axis=1), rtol=1e-9)
            assert (rep.tau is tau) == (limit == 1e6)


def test_tip_force_peak_is_the_reports_largest_force() -> None:
    """tip_force_peak (one compiled call) = limit_tip_forces(...).force.max() on the kernel
    path; NaN for a singular finger, where limit_tip_forces falls back to numpy."""
    from ipc_core.control.safety import tip_force_peak
    rng = np.random.default_rng(5)
    n, nj = 4, 4
    for _ in range(30):
        jac = _block_jacobian(rng, n, nj)
        tau, bias = rng.standard_normal((2, n * nj)) * 5.0
        assert tip_force_peak(tau, jac, n, bias) == limit_tip_forces(
            tau, jac, n, 1e12, bias).force.max()
    jac[0:3, 0:4] = 0.0  # finger 0 singular
    from ipc_core.control import safety
    if safety._USE_KERNEL:
        assert np.isnan(tip_force_peak(tau, jac, n, bias))
    assert np.isfinite(limit_tip_forces(tau, jac, n, 1e12, bias).force).all()
