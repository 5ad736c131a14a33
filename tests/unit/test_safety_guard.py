"""safety.tick_guard (the controller loop's per-tick checks in one compiled call) against
its numpy specification, and the typings the kernel does not take."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ipc_core.control import safety
from ipc_core.control.safety import limit_tip_forces, tick_guard
from ipc_core.errors import ConfigError


def _block_jacobian(rng: np.random.Generator, n: int, nj: int) -> np.ndarray:
    jac = np.zeros((3 * n, n * nj))
    for i in range(n):
        jac[3 * i:3 * i + 3, nj * i:nj * i + nj] = rng.standard_normal((3, nj))
    return jac


def _cases(rng: np.random.Generator):  # type: ignore[no-untyped-def]
    for n, nj in ((4, 4), (3, 4), (2, 5), (1, 3)):
        for _ in range(25):
            jac = _block_jacobian(rng, n, nj)
            tau_u = rng.standard_normal(n * nj) * 20.0
            yield tau_u, np.clip(tau_u, -5.0, 5.0), jac, n, rng.standard_normal(n * nj)


def test_kernel_equals_the_specification_bit_for_bit() -> None:
    """Tolerance: exact. The kernel's peak is _tip_force_norms_kernel's, the one
    tip_force_peak runs (within 1e-9 relative of the numpy solve: test_input_checks.py)."""
    rng = np.random.default_rng(11)
    for tau_u, tau, jac, n, bias in _cases(rng):
        finite, peak = tick_guard(tau_u, tau, jac, n, bias)
        ref_finite, ref_peak = safety._tick_guard_numpy(tau_u, tau, jac, n, bias)
        assert finite is ref_finite is True
        assert peak == ref_peak
        if safety._USE_KERNEL:  # these typings are the kernel's: tick_guard ran it
            ranges = safety.FingerJoints.equal(n, tau.size).ranges
            assert safety._tick_guard_kernel(tau_u, tau, jac, ranges, bias) == (1, peak)
        # the layout as the hand's ranges or as N equal fingers: the same
        layout = safety.FingerJoints.equal(n, tau.size)
        assert tick_guard(tau_u, tau, jac, layout, bias) == (finite, peak)
        assert tick_guard(tau_u, tau, jac, layout.ranges.tolist(), bias) == (finite, peak)
        np.testing.assert_allclose(peak, limit_tip_forces(tau, jac, n, math.inf, bias)
                                   .force.max(), rtol=1e-9)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_torque_is_reported(bad: float) -> None:
    rng = np.random.default_rng(12)
    tau_u, tau, jac, n, bias = next(_cases(rng))
    for i in (0, tau_u.size - 1):
        t = tau_u.copy()
        t[i] = bad
        finite, peak = tick_guard(t, tau, jac, n, bias)
        assert (finite, math.isnan(peak)) == (False, True)
        assert safety._tick_guard_numpy(t, tau, jac, n, bias)[0] is False


def test_singular_finger_gives_the_kernels_nan_peak() -> None:
    rng = np.random.default_rng(13)
    tau_u, tau, jac, n, bias = next(_cases(rng))
    jac[0:3, :] = 0.0
    finite, peak = tick_guard(tau_u, tau, jac, n, bias)
    assert finite
    assert math.isnan(peak) == safety._USE_KERNEL  # the numpy path: least squares
    assert (peak == safety.tip_force_peak(tau, jac, n, bias)) != math.isnan(peak)


def test_other_typings_and_shapes_take_the_specification() -> None:
    """Non-contiguous, float32, list and mis-shaped inputs give the specification's
    result (the kernel's signature refuses them, or its shape check does)."""
    rng = np.random.default_rng(14)
    tau_u, tau, jac, n, bias = next(_cases(rng))
    ref = safety._tick_guard_numpy(tau_u, tau, jac, n, bias)
    wide = np.zeros((2 * tau.size,))
    wide[::2] = tau
    for args in ((tau_u, wide[::2], jac, n, bias),
                 (tau_u.astype(np.float32), tau, jac, n, bias),
                 (list(tau_u), tau, jac, n, bias),
                 (tau_u, tau, np.asfortranarray(jac), n, bias)):
        finite, peak = tick_guard(*args)  # type: ignore[arg-type]
        assert finite == ref[0]
        np.testing.assert_allclose(peak, ref[1], rtol=1e-9)
    if safety._USE_KERNEL:  # a wrong layout: the kernel declines (no out-of-bounds)
        ranges = safety.FingerJoints.equal(n, tau.size).ranges
        nj = int(ranges[0, 1])
        for bad in (safety.FingerJoints.equal(1, tau.size).ranges,  # another finger count
                    ranges + 1, ranges - 1,  # past the joints / before them
                    np.array([[0, nj], [nj + 1, 2 * nj]] + ranges[2:].tolist()),  # a gap
                    np.array([[0, nj], [nj, nj]] + ranges[2:].tolist()),  # an empty finger
                    np.zeros((n, 3), dtype=np.int64)):
            status, _ = safety._tick_guard_kernel(tau_u, tau, jac, np.ascontiguousarray(bad),
                                                  bias)
            assert status == -1
        status, _ = safety._tick_guard_kernel(tau_u[:-1], tau, jac, ranges, bias)
        assert status == -1


@pytest.mark.skipif(not safety._USE_KERNEL, reason="no numba")
def test_a_type_error_with_the_kernels_typing_is_raised(monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    """A TypeError at the kernel's call with inputs of its own typing (a wrong argument
    list) is raised, not hidden behind the specification; with another typing it is not."""
    rng = np.random.default_rng(17)
    tau_u, tau, jac, n, bias = next(_cases(rng))

    def wrong_call(*args: object) -> tuple[int, float]:
        raise TypeError("no matching definition")

    monkeypatch.setattr(safety, "_tick_guard_kernel", wrong_call)
    with pytest.raises(TypeError, match="no matching definition"):
        tick_guard(tau_u, tau, jac, safety.FingerJoints.equal(n, tau.size), bias)
    ref = safety._tick_guard_numpy(tau_u, tau, jac, n, bias)
    assert tick_guard(tau_u.astype(np.float32), tau, jac, n, bias) == ref


def test_a_layout_that_does_not_fit_is_refused_with_its_reason() -> None:
    """Ranges that do not partition the joints, or N not dividing them, raise a
    ConfigError naming the reason (in the kernel path and the specification alike)."""
    rng = np.random.default_rng(16)
    tau_u, tau, jac, n, bias = next(_cases(rng))
    for fingers, reason in ((3, "dividing the 16 joints"),
                            (((0, 4), (4, 8), (8, 12), (12, 15)), "covering the 16 joints"),
                            (((0, 4), (5, 8), (8, 12), (12, 16)), "covering the 16 joints"),
                            (((0, 4), (4, 4), (4, 12), (12, 16)), "at least one joint"),
                            (((0, 4.5), (4.5, 16)), "integers"),
                            ("four", "pairs")):
        with pytest.raises(ConfigError, match=reason):
            tick_guard(tau_u, tau, jac, fingers, bias)  # type: ignore[arg-type]
        with pytest.raises(ConfigError, match=reason):
            limit_tip_forces(tau, jac, fingers, 1.0, bias)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="n_joints"):
        limit_tip_forces(tau[:-1], jac[:, :-1], safety.FingerJoints.equal(n, tau.size), 1.0)


@pytest.mark.skipif(not safety._USE_KERNEL, reason="no numba")
def test_inertia_condition_kernel_equals_its_parts_and_lapack() -> None:
    """The one-call kernel = _sym_eigvals' max / min exactly, and LAPACK's eigenvalues'
    ratio within 1e-9 relative; inf for a non-finite or not positive definite matrix."""
    rng = np.random.default_rng(15)
    for n in (1, 2, 4, 16):
        for _ in range(30):
            a = rng.normal(size=(n, n))
            m = a @ a.T + rng.uniform(1e-6, 1.0) * np.eye(n)
            ev = safety._sym_eigvals(m)
            assert safety.inertia_condition(m) == float(ev.max()) / float(ev.min())
            lapack = np.linalg.eigvalsh(m)
            assert safety.inertia_condition(m) == pytest.approx(lapack[-1] / lapack[0],
                                                                rel=1e-9)
    m = np.eye(4)
    for bad in (np.nan, np.inf):
        m[1, 2] = bad
        assert safety.inertia_condition(m) == math.inf
    assert safety.inertia_condition(-np.eye(3)) == math.inf
    assert safety.inertia_condition(np.asfortranarray(np.diag([1.0, 4.0]))) == 4.0
