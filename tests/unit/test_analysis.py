"""Unit tests of ipc_core.report.analysis on synthetic data (fast, no simulation)."""

from __future__ import annotations

import numpy as np
import pytest

from ipc_core.model.rotations import axis_angle_to_mat, mat_to_quat
from ipc_core.report import analysis
from ipc_core.sim.disturbance import WrenchProfile


def test_rotvec_roundtrip() -> None:
    axis = np.array([0.3, -0.5, 0.81])
    axis /= np.linalg.norm(axis)
    for angle in (1e-6, 0.01, 0.6, 2.5):
        np.testing.assert_allclose(analysis.rotvec(axis_angle_to_mat(axis, angle)),
                                   axis * angle, atol=1e-9)


def test_fit_stiffness_recovers_full_matrix_and_offset(rng: np.random.Generator) -> None:
    k = np.array([[700.0, 5.0, -3.0], [2.0, 690.0, 1.0], [0.0, 4.0, 710.0]])
    b = np.array([0.5, -0.2, 3.8])
    dx = rng.normal(scale=0.05, size=(20, 3))
    f = dx @ k.T + b
    k_fit, b_fit, res = analysis.fit_stiffness(f, dx)
    np.testing.assert_allclose(k_fit, k, atol=1e-8)
    np.testing.assert_allclose(b_fit, b, atol=1e-9)
    assert np.max(np.abs(res)) < 1e-9
    assert analysis.coupling(k) == pytest.approx(5.0 / 700.0)
    np.testing.assert_allclose(analysis.diagonal_error(k, [700, 700, 700]),
                               [0.0, -10 / 700, 10 / 700])


def test_step_metrics_first_order_and_overshoot() -> None:
    t = np.linspace(0.0, 3.0, 3001)
    tau = 0.1
    y = np.where(t >= 0.1, 0.4 * (1 - np.exp(-(t - 0.1) / tau)), 0.0)
    m = analysis.step_metrics(t, y, 0.4, 0.1)
    assert m.settling_time_s == pytest.approx(tau * np.log(50.0), abs=2e-3)
    assert m.overshoot == 0.0
    y2 = y * (1 + 0.1 * np.exp(-(t - 0.1)) * (t > 0.3))
    assert analysis.step_metrics(t, y2, 0.4, 0.1).overshoot > 0.0


def test_staircase_fit_on_a_perfect_spring() -> None:
    """A synthetic recording obeying F = K dx exactly gives K back, zero fit error."""
    prof = WrenchProfile(kind="staircase", start=0.2)
    dt = 0.002
    t = np.arange(0.0, prof.end_time + 0.3, dt)
    w = np.array([prof(x) for x in t])
    kt, kr = np.diag([700.0, 690.0, 710.0]), np.diag([200.0, 195.0, 190.0])
    dx = w[:, :3] @ np.linalg.inv(kt).T
    dr = w[:, 3:] @ np.linalg.inv(kr).T
    quats = np.array([mat_to_quat(axis_angle_to_mat(r / np.linalg.norm(r), np.linalg.norm(r)))
                      if np.linalg.norm(r) > 0 else np.array([1.0, 0, 0, 0]) for r in dr])
    rec = {"t": t, "external_wrench": w, "frame_pos": dx, "object_pos": dx,
           "frame_quat": quats, "object_quat": quats}
    fits = analysis.stiffness_fits(analysis.staircase_samples(rec, prof))
    np.testing.assert_allclose(fits["translational"].stiffness, kt, atol=1e-6)
    np.testing.assert_allclose(fits["rotational"].stiffness, kr, atol=1e-4)
    assert fits["translational"].rms_relative_residual < 1e-9
    assert np.all(fits["translational"].mse_per_axis < 1e-6)


def _reference_as_the_callers_computed(t: np.ndarray, start: float, width: float
                                       ) -> np.ndarray:
    """staircase_samples' and contact_point_motion's own reference window, as each wrote it."""
    ref = analysis.window(t, start - min(width, start), start)
    if not ref.any():
        ref = np.zeros_like(t, dtype=bool)
        ref[0] = True
    return ref


@pytest.mark.parametrize(("start", "width", "expected"), [
    (0.5, 0.1, np.arange(40, 50)),   # the last width before start, start excluded
    (0.05, 0.1, np.arange(0, 5)),    # clipped at t = 0
    (0.0, 0.1, np.array([0])),       # a staircase from t = 0: the first sample
    (2.0, 0.1, np.array([0])),       # no sample before the start: the first sample
])
def test_reference_window_is_the_callers_window(start: float, width: float,
                                                expected: np.ndarray) -> None:
    t = np.arange(100) * 0.01
    got = analysis._reference_window(t, start, width)
    np.testing.assert_array_equal(np.nonzero(got)[0], expected)
    np.testing.assert_array_equal(got, _reference_as_the_callers_computed(t, start, width))


def test_reference_window_of_the_staircase_profiles() -> None:
    """The built-in scenario's staircase (from 0.2 s, shorter than its window) and one from
    t = 0, on a 1 kHz and a jittered time base."""
    from ipc_core.loop.scenario import scenario_by_name

    rng = np.random.default_rng(3)
    bases = [np.arange(0.0, 3.0, 1e-3),
             np.cumsum(np.r_[0.0, rng.uniform(0.5e-3, 1.5e-3, 3000)])]
    shipped = scenario_by_name("staircase").wrench
    assert shipped is not None and shipped.start == 0.2
    for prof in (shipped, WrenchProfile(kind="staircase", start=0.0)):
        w = 0.3 * prof.step_time  # the callers' default settle_fraction
        for t in bases:
            got = analysis._reference_window(t, prof.start, w)
            np.testing.assert_array_equal(
                got, _reference_as_the_callers_computed(t, prof.start, w))
            assert got.any()


def test_internal_resultant_of_balanced_forces_is_zero() -> None:
    normals = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0]])
    points = normals * 0.27
    w = analysis.internal_resultant(normals, points, np.full(4, 150.0), np.zeros(3))
    np.testing.assert_allclose(w, 0.0, atol=1e-12)
