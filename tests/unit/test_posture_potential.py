"""The null-space posture potential (control.potentials.posture) is the potential of its
gradient: central finite differences on random postures, near and inside the limit bands."""

from __future__ import annotations

import numpy as np
import pytest

from ipc_core.control.potentials import posture


@pytest.mark.parametrize("seed", range(5))
def test_posture_gradient_matches_finite_differences(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 16
    lower, upper = np.full(n, -1.6), np.full(n, 1.6)
    q_ref = rng.uniform(-0.5, 0.5, n)
    k = rng.uniform(0.1, 2.0, n)
    # joints spread over the free range and both limit bands
    q = rng.uniform(-1.6, 1.6, n)
    q[:2] = rng.uniform(1.35, 1.6), rng.uniform(-1.6, -1.35)
    args = (q_ref, k, lower, upper, 0.3, 40.0)
    value, grad = posture(q, *args)
    assert np.any(q > 1.3) or np.any(q < -1.3), "no joint in a limit band"
    h = 1e-6
    fd = np.array([(posture(q + h * e, *args)[0] - posture(q - h * e, *args)[0]) / (2 * h)
                   for e in np.eye(n)])
    # the cubic's third derivative (2 b) bounds the truncation error: h^2 * 2b / 6 ~ 1e-11,
    # the rounding of V (~10) is 1e-15 * 10 / h ~ 1e-8
    np.testing.assert_allclose(grad, fd, atol=1e-7)
    assert value >= 0.0


def test_posture_is_zero_at_the_reference_inside_the_limits() -> None:
    q = np.array([0.1, -0.2, 0.3])
    value, grad = posture(q, q, np.ones(3), np.full(3, -1.0), np.full(3, 1.0), 0.2, 10.0)
    assert value == 0.0 and np.all(grad == 0.0)
    value, grad = posture(np.array([0.95, 0.0, 0.0]), np.zeros(3), np.zeros(3),
                          np.full(3, -1.0), np.full(3, 1.0), 0.2, 10.0)
    assert value == pytest.approx(10.0 / 3.0 * 0.15 ** 3) and grad[0] == pytest.approx(
        10.0 * 0.15 ** 2)
