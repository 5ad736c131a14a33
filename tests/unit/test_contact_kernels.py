"""The compiled contacts-cloud check and force sums against the numpy reference."""

from __future__ import annotations

import numpy as np
import pytest

from ipc_core.cloud_layout import CONTACT_FIELDS, unpack_contacts
from ipc_core.input_checks import InputBounds, check_contacts
from ipc_core.safety import friction_margin, margin_from_sums

kern = pytest.importorskip("ipc_core.contact_kernels")
B = InputBounds()
N = 4


def _cloud(rng: np.random.Generator, k: int) -> np.ndarray:
    rows = np.zeros((k, len(CONTACT_FIELDS)))
    rows[:, 0:3] = rng.uniform(-0.3, 0.3, (k, 3))
    nrm = rng.standard_normal((k, 3))
    rows[:, 3:6] = nrm / np.linalg.norm(nrm, axis=1, keepdims=True)
    rows[:, 6] = rng.uniform(0.0, 80.0, k)
    rows[:, 7:9] = rng.uniform(-30.0, 30.0, (k, 2))
    rows[:, 9] = rng.integers(-1, N, k)
    return rows


def _reference_ok(rows: np.ndarray) -> bool:
    try:
        c = unpack_contacts(rows.tobytes(), rows.shape[0])
    except Exception:  # noqa: BLE001 - non-finite data is refused by the unpacking
        return False
    return check_contacts(c.points, c.normals, c.force_normal,
                          np.concatenate([c.force_t1, c.force_t2]), rows[:, 9], N, B).ok


def test_valid_clouds_pass_and_sums_equal_friction_margin() -> None:
    rng = np.random.default_rng(0)
    for k in (0, 1, 4, 9):
        for _ in range(20):
            rows = _cloud(rng, k)
            assert kern.cloud_fast_ok(rows, N, B.coordinate, B.unit_tol, B.force)
            assert _reference_ok(rows)
            c = unpack_contacts(rows.tobytes(), k)
            ref = friction_margin(c.force_normal, c.force_t1, c.force_t2, c.finger, N, 0.8)
            got = margin_from_sums(*kern.finger_force_sums(rows, N), 0.8)
            for name in ("margin", "ratio", "in_contact"):
                assert np.array_equal(getattr(got, name), getattr(ref, name)), name


@pytest.mark.parametrize("col, value", [
    (0, np.nan), (1, np.inf), (2, 1e9), (3, 2.0), (5, 0.5), (6, -1.0), (6, 1e9),
    (7, -1e9), (8, np.nan), (9, 4.0), (9, -2.0), (9, 1.5)])
def test_a_bad_value_leaves_the_fast_path_and_the_reference_rejects_it(col: int,
                                                                        value: float) -> None:
    rng = np.random.default_rng(1)
    rows = _cloud(rng, 4)
    rows[2, col] = value
    assert not kern.cloud_fast_ok(rows, N, B.coordinate, B.unit_tol, B.force)
    assert not _reference_ok(rows)
