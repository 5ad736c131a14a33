"""The fingertip-force limit and peak (control/safety.py) on a hand whose fingers have 3, 4,
5 and 4 joints (tests/unit/data/mixed_hand, as tests/unit/test_hand_layout.py), with the
hand model's own Jacobians at random configurations.

Each finger's force is computed here independently, by ``np.linalg.lstsq`` on that finger's
own 3 x nj_i Jacobian block (the rows of its fingertip, the columns of its joint range),
and compared within 1e-9 relative (the kernel/reference tolerance of safety.py):

* the compiled kernel, the numpy reference and the independent forces agree;
* limit_tip_forces leaves every finger's force <= the limit (the limited ones at it), the
  others' torques and the gravity torques untouched, on the kernel path and without it;
* tip_force_peak and tick_guard's peak equal the independent largest force;
* the controller loop (``_safe``) limits the mixed hand's command per finger.

An equal split of the 16 joints into 4 blocks of 4 (what the limiter did before the
layout) gives other forces on this hand: checked, so these tests can fail.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ipc_core.control import safety
from ipc_core.control.controller import IpcController
from ipc_core.control.safety import (
    FingerJoints,
    limit_tip_forces,
    tick_guard,
    tip_force_peak,
)
from ipc_core.loop.controller_loop import ControllerLoop, ControllerLoopConfig
from ipc_core.loop.runner import controller_config_for
from ipc_core.model.hand_description import HandDescription
from ipc_core.model.hand_file import load_hand_file
from ipc_core.model.hand_model import HandModel
from ipc_core.model.objects import ObjectSpec
from ipc_core.sim.simulation import HandSimulation

from .conftest import random_configurations

MIXED = Path(__file__).parent / "data" / "mixed_hand" / "mixed.yaml"
REL_TOL = 1e-9  # safety.py: the kernel agrees with the numpy reference within 1e-9 relative


@pytest.fixture(scope="module")
def mixed() -> HandDescription:
    hand = load_hand_file(MIXED)
    assert [b - a for a, b in hand.finger_joints] == [3, 4, 5, 4]
    return hand


def _independent_forces(tau: np.ndarray, bias: np.ndarray, jac: np.ndarray,
                        hand: HandDescription) -> np.ndarray:
    """F_i = (J_i^T)^+ (tau_i - bias_i) finger by finger, by least squares (N, 3)."""
    return np.array([np.linalg.lstsq(jac[3 * i:3 * i + 3, a:b].T, tau[a:b] - bias[a:b],
                                     rcond=None)[0]
                     for i, (a, b) in enumerate(hand.finger_joints)])


def _states(hand: HandDescription, count: int, seed: int):  # type: ignore[no-untyped-def]
    """(tau, bias, jac): the hand model's Jacobian and gravity at random configurations,
    random torques of tens of N m."""
    rng = np.random.default_rng(seed)
    model = HandModel(hand)
    for q in random_configurations(hand, rng, count):
        model.update(q)
        jac, bias = model.jac.copy(), model.gravity.copy()
        # the layout the limiter reads: each fingertip moves with its own joints only
        for i, (a, b) in enumerate(hand.finger_joints):
            rows = jac[3 * i:3 * i + 3]
            assert not rows[:, :a].any() and not rows[:, b:].any()
        yield bias + rng.normal(0.0, 30.0, hand.n_joints), bias, jac


def test_kernel_reference_and_independent_forces_agree(mixed: HandDescription) -> None:
    layout = FingerJoints.of(mixed)
    split_differs = 0
    for tau, bias, jac in _states(mixed, 40, 1):
        want = _independent_forces(tau, bias, jac, mixed)
        scale = float(np.abs(want).max())
        ref = safety._tip_forces_numpy(tau - bias, jac, layout)
        np.testing.assert_allclose(ref, want, rtol=REL_TOL, atol=REL_TOL * scale)
        if safety._USE_KERNEL:
            got = safety._tip_forces_kernel(tau - bias, jac, layout.ranges)
            np.testing.assert_allclose(got, want, rtol=REL_TOL, atol=REL_TOL * scale)
        equal = limit_tip_forces(tau, jac, FingerJoints.equal(4, 16), math.inf, bias).force
        split_differs += not np.allclose(equal, np.linalg.norm(want, axis=1), rtol=1e-3)
    assert split_differs == 40  # the equal split is wrong for this hand


@pytest.mark.parametrize("kernel", [True, False])
def test_limited_forces_are_within_the_limit(mixed: HandDescription, kernel: bool,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    """Every finger's force after the limit, computed independently, is <= the limit;
    the limited fingers' forces equal it, the others' torques and the bias are kept."""
    if kernel and not safety._USE_KERNEL:
        pytest.skip("no numba")
    monkeypatch.setattr(safety, "_USE_KERNEL", kernel and safety._USE_KERNEL)
    limited_fingers = set()
    for tau, bias, jac in _states(mixed, 40, 2):
        before = np.linalg.norm(_independent_forces(tau, bias, jac, mixed), axis=1)
        limit = float(np.median(before))  # about half of the fingers over it
        rep = limit_tip_forces(tau, jac, mixed.finger_joints, limit, bias)
        np.testing.assert_allclose(rep.force, before, rtol=REL_TOL)
        after = np.linalg.norm(_independent_forces(rep.tau, bias, jac, mixed), axis=1)
        over = before > limit
        assert rep.limited == tuple(np.flatnonzero(over))
        assert np.all(after <= limit * (1.0 + REL_TOL))
        np.testing.assert_allclose(after[over], limit, rtol=REL_TOL)
        np.testing.assert_allclose(after[~over], before[~over], rtol=REL_TOL)
        for i, (a, b) in enumerate(mixed.finger_joints):
            active, kept = rep.tau[a:b] - bias[a:b], tau[a:b] - bias[a:b]
            # the finger's active torques scaled by one factor, its own
            np.testing.assert_allclose(active, rep.scale[i] * kept, rtol=REL_TOL,
                                       atol=REL_TOL * float(np.abs(kept).max()))
        limited_fingers.update(rep.limited)
    assert limited_fingers == {0, 1, 2, 3}  # the fingers of 3, 4 and 5 joints are limited


def test_kernel_and_numpy_limit_agree(mixed: HandDescription,
                                      monkeypatch: pytest.MonkeyPatch) -> None:
    if not safety._USE_KERNEL:
        pytest.skip("no numba")
    for tau, bias, jac in _states(mixed, 20, 3):
        limit = 0.5 * float(tip_force_peak(tau, jac, mixed.finger_joints, bias))
        fast = limit_tip_forces(tau, jac, FingerJoints.of(mixed), limit, bias)
        with monkeypatch.context() as m:
            m.setattr(safety, "_USE_KERNEL", False)
            slow = limit_tip_forces(tau, jac, FingerJoints.of(mixed), limit, bias)
        np.testing.assert_allclose(fast.force, slow.force, rtol=REL_TOL)
        np.testing.assert_allclose(fast.tau, slow.tau, rtol=REL_TOL,
                                   atol=REL_TOL * float(np.abs(tau).max()))


def test_peak_is_the_independent_largest_force(mixed: HandDescription) -> None:
    layout = FingerJoints.of(mixed)
    for tau, bias, jac in _states(mixed, 40, 4):
        want = float(np.linalg.norm(_independent_forces(tau, bias, jac, mixed), axis=1).max())
        peak = tip_force_peak(tau, jac, layout, bias)
        assert peak == pytest.approx(want, rel=REL_TOL)
        assert tip_force_peak(tau, jac, mixed.finger_joints, bias) == peak
        tau_u = tau * 1.5  # (the law's torques before saturation: only their finiteness)
        assert tick_guard(tau_u, tau, jac, layout, bias) == (True, peak)
        assert safety._tick_guard_numpy(tau_u, tau, jac, layout, bias) == (True, peak)


def test_controller_loop_limits_the_mixed_hands_fingers(mixed: HandDescription) -> None:
    """The loop's ``_safe`` on the mixed hand: the command's fingertip forces (each from its
    own finger's block) are at most the limit, half the smallest force the law asks."""
    sim = HandSimulation(mixed, ObjectSpec())
    cfg = controller_config_for(mixed, ObjectSpec(), sim.initial, mode="ipc")
    q, qd = sim.initial.q.copy(), np.zeros(mixed.n_joints)

    def one_tick(limit: float):  # type: ignore[no-untyped-def]
        ctl = IpcController(mixed, cfg)
        loop = ControllerLoop(mixed, cfg, ControllerLoopConfig.for_hand(
            mixed, tip_force_limit=limit), ctl)
        res = loop.step(0, q, qd)
        assert not res.hold and res.output is not None
        return res, loop, ctl.model.jac.copy(), ctl.model.gravity.copy()

    res, _, jac, grav = one_tick(1e9)
    asked = np.linalg.norm(_independent_forces(res.output.tau, grav, jac, mixed), axis=1)
    assert not res.tip_force_limited and asked.min() > 0.0
    limit = 0.5 * float(asked.min())
    res, loop, jac, grav = one_tick(limit)
    before = np.linalg.norm(_independent_forces(res.output.tau, grav, jac, mixed), axis=1)
    np.testing.assert_allclose(before, asked, rtol=REL_TOL)
    after = np.linalg.norm(_independent_forces(res.tau, grav, jac, mixed), axis=1)
    print(f"asked {before.round(4)} N, limit {limit:.4g} N, commanded {after.round(4)} N")
    assert res.tip_force_limited
    np.testing.assert_allclose(after, limit, rtol=REL_TOL)
    assert loop.last_tip_force == pytest.approx(float(before.max()), rel=REL_TOL)


def test_tick_guard_runs_the_kernel_on_the_hands_layout(mixed: HandDescription,
                                                        monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    """The per-tick form (a FingerJoints, read-only ranges) has the kernel's typing: the
    specification is not run, and the kernel's result is the specification's."""
    if not safety._USE_KERNEL:
        pytest.skip("no numba")
    layout = FingerJoints.of(mixed)
    tau, bias, jac = next(_states(mixed, 1, 5))
    want = safety._tick_guard_numpy(tau, tau, jac, layout, bias)

    def not_run(*args: object) -> tuple[bool, float]:
        raise AssertionError("the specification ran")

    monkeypatch.setattr(safety, "_tick_guard_numpy", not_run)
    assert tick_guard(tau, tau, jac, layout, bias) == want
