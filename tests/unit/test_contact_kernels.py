"""The compiled contacts-cloud kernels (ipc_core.sim.contact_kernels) against their numpy
references, on random clouds: the cloud checks (the same verdict as check_contacts /
check_normals), the per-finger sums, the normals of a cloud (bit for bit)."""

from __future__ import annotations

import numpy as np
import pytest

from ipc_core.control.safety import friction_margin, margin_from_sums
from ipc_core.io.cloud_layout import (
    CONTACT_FIELDS,
    CONTACT_FINGER,
    CONTACT_FORCE_NORMAL,
    unpack_contacts,
)
from ipc_core.io.input_checks import InputBounds, check_contacts
from ipc_core.jit import jit_disabled

kern = pytest.importorskip("ipc_core.sim.contact_kernels")
# the extractor runs its reference only with IPC_CORE_NO_JIT: no compiled path to compare
needs_jit = pytest.mark.skipif(jit_disabled(), reason="IPC_CORE_NO_JIT is set")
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


@needs_jit
def test_fused_normals_equal_the_node_path_bit_for_bit() -> None:
    """normals_from_rows = check + from_contacts + pack_normals + force sums, over a run of
    clouds where fingers come and go (held normals, then invalid), on read-only bytes; the
    extractor state it updates stays equal to the reference extractor's."""
    from ipc_core.io.cloud_layout import pack_normals
    from ipc_core.sim.normals import NormalExtractor, NormalsConfig

    rng = np.random.default_rng(2)
    cfg = NormalsConfig(n_fingers=N, hold_time=0.003)
    ref, fast = NormalExtractor(cfg), NormalExtractor(cfg)
    state = fast.compiled_state()
    assert state is not None
    out, sn, st = np.empty((N, 7)), np.empty(N), np.empty(N)
    n_valid = set()
    for step in range(300):
        rows = _cloud(rng, int(rng.integers(0, 6)))
        ro = np.frombuffer(rows.tobytes(), dtype="<f8").reshape(-1, len(CONTACT_FIELDS))
        stamp = step * 0.00065625
        res = ref.from_contacts_reference(unpack_contacts(rows.tobytes(), rows.shape[0]), stamp)
        status, rmax = kern.normals_from_rows(ro, N, B.coordinate, B.unit_tol, B.force, stamp,
                                              cfg.hold_time, *state, out, sn, st, 0.8)
        assert status == kern.FUSED_OK
        assert out.tobytes() == pack_normals(res.points, res.normals, res.valid), step
        want_n, want_t = kern.finger_force_sums(rows, N)
        assert np.array_equal(sn, want_n) and np.array_equal(st, want_t)
        assert rmax == margin_from_sums(want_n, want_t, 0.8).ratio.max()
        for a, b in zip(state, (ref._normals, ref._points, ref._seen), strict=True):
            assert np.array_equal(a, b)
        n_valid.add(int(res.valid.sum()))
    assert len(n_valid) > 2  # some fingers held or lapsed, not only all or none valid


@pytest.mark.parametrize("col, value", [(0, np.nan), (3, 2.0), (6, -1.0), (9, 1.5)])
def test_fused_normals_refuse_a_bad_cloud_and_change_nothing(col: int, value: float) -> None:
    rng = np.random.default_rng(3)
    rows = _cloud(rng, 5)
    rows[:, 9] = np.arange(5) % N
    rows[1, col] = value
    state = (np.ones((N, 3)), np.ones((N, 3)), np.full(N, 0.5))
    before = tuple(a.copy() for a in state)
    out, sn, st = np.full((N, 7), 7.0), np.full(N, 7.0), np.full(N, 7.0)
    status, _ = kern.normals_from_rows(rows, N, B.coordinate, B.unit_tol, B.force, 1.0, 0.05,
                                       *state, out, sn, st, 0.8)
    assert status == kern.FUSED_BAD_CLOUD
    for a, b in zip(state, before, strict=True):
        assert np.array_equal(a, b)
    assert (out == 7.0).all() and (sn == 7.0).all() and (st == 7.0).all()


def test_fused_normals_leave_a_zero_normal_sum_to_the_reference() -> None:
    """Two opposite normals of one finger sum to zero: the reference raises there."""
    rows = np.zeros((2, len(CONTACT_FIELDS)))
    rows[0, 3], rows[1, 3] = 1.0, -1.0
    rows[:, 6] = 5.0
    state = (np.ones((N, 3)), np.ones((N, 3)), np.full(N, 0.5))
    before = tuple(a.copy() for a in state)
    status, _ = kern.normals_from_rows(rows, N, B.coordinate, B.unit_tol, B.force, 1.0, 0.05,
                                       *state, np.empty((N, 7)), np.empty(N), np.empty(N), 0.8)
    assert status == kern.FUSED_DEGENERATE
    for a, b in zip(state, before, strict=True):
        assert np.array_equal(a, b)


def _normals_rows(rng: np.random.Generator) -> np.ndarray:
    rows = np.zeros((N, 7))
    rows[:, 0:3] = rng.uniform(-0.3, 0.3, (N, 3))
    nrm = rng.standard_normal((N, 3))
    rows[:, 3:6] = nrm / np.linalg.norm(nrm, axis=1, keepdims=True)
    rows[:, 6] = rng.integers(0, 2, N)
    return rows


def test_normals_cloud_equals_unpack_and_check() -> None:
    from ipc_core.io.cloud_layout import unpack_normals
    from ipc_core.io.input_checks import check_normals

    rng = np.random.default_rng(4)
    for _ in range(50):
        rows = _normals_rows(rng)
        ro = np.frombuffer(rows.tobytes(), dtype="<f8").reshape(N, 7)
        ok, pts, nrm, valid = kern.normals_cloud(ro, B.coordinate, B.unit_tol)
        want = unpack_normals(rows.tobytes(), N)
        assert ok and check_normals(*want, B).ok
        for got, ref in zip((pts, nrm, valid), want, strict=True):
            assert got.dtype == ref.dtype and np.array_equal(got, ref)
        assert pts.flags.writeable and not np.shares_memory(pts, ro)


@pytest.mark.parametrize("col, value", [(0, np.nan), (2, 1e9), (4, 3.0), (6, np.inf)])
def test_normals_cloud_leaves_a_bad_cloud_to_the_reference(col: int, value: float) -> None:
    from ipc_core.io.cloud_layout import CloudLayoutError, unpack_normals
    from ipc_core.io.input_checks import check_normals

    rows = _normals_rows(np.random.default_rng(5))
    rows[:, 6] = 1.0
    rows[1, col] = value
    assert not kern.normals_cloud(rows, B.coordinate, B.unit_tol)[0]
    try:
        assert not check_normals(*unpack_normals(rows.tobytes(), N), B).ok
    except CloudLayoutError:
        pass  # non-finite: refused by the unpacking


def test_normals_cloud_ignores_the_normal_of_an_invalid_finger() -> None:
    """As check_normals: an invalid finger's normal need not be a unit vector."""
    from ipc_core.io.cloud_layout import unpack_normals
    from ipc_core.io.input_checks import check_normals

    rows = _normals_rows(np.random.default_rng(6))
    rows[2, 6] = 0.0
    rows[2, 3:6] = 0.0
    assert kern.normals_cloud(rows, B.coordinate, B.unit_tol)[0]
    assert check_normals(*unpack_normals(rows.tobytes(), N), B).ok


def _ragged_cloud(rng: np.random.Generator, k: int) -> np.ndarray:
    """A cloud with fingers outside [0, N) too, and zero, negative and tiny forces."""
    rows = _cloud(rng, k)
    rows[:, CONTACT_FINGER] = rng.integers(-2, N + 2, k)
    fn = rows[:, CONTACT_FORCE_NORMAL]
    fn[rng.random(k) < 0.2] = 0.0
    fn[rng.random(k) < 0.1] = -1e-3
    fn[rng.random(k) < 0.1] = 1e-12
    return rows


def test_finger_sums_kernel_equals_reference_bit_for_bit() -> None:
    """contact_kernels.finger_sums == normals.finger_sums (np.bincount), bytes equal."""
    from ipc_core.sim.normals import SUM_ROWS, finger_sums

    rng = np.random.default_rng(7)
    for k in (0, 1, 3, 8, 20):
        for _ in range(30):
            rows = _ragged_cloud(rng, k)
            got = np.full((SUM_ROWS, N), 7.0)
            kern.finger_sums(rows, got)
            want = finger_sums(rows, N)
            assert got.tobytes() == want.tobytes(), (k, got, want)
            # the node's pair: the rows friction_margin sums
            sn, st = kern.finger_force_sums(rows, N)
            assert sn.tobytes() == want[2].tobytes() and st.tobytes() == want[3].tobytes()


@needs_jit
def test_from_rows_kernel_equals_reference_bit_for_bit() -> None:
    """NormalExtractor.from_rows (the compiled normals_and_sums) == its reference path
    (from_contacts_reference of the unpacked cloud, normals.finger_sums), over a run of
    random clouds: results, sums and the extractor state."""
    from ipc_core.sim.normals import SUM_ROWS, NormalExtractor, NormalsConfig

    rng = np.random.default_rng(8)
    cfg = NormalsConfig(n_fingers=N, hold_time=0.002)
    fast, ref = NormalExtractor(cfg), NormalExtractor(cfg)
    assert fast._kernel is not None
    ref._kernel = None
    s_fast, s_ref = np.empty((SUM_ROWS, N)), np.empty((SUM_ROWS, N))
    for step in range(300):
        rows = _ragged_cloud(rng, int(rng.integers(0, 8)))
        stamp = step * 0.001
        a = fast.from_rows(rows, stamp, s_fast)
        b = ref.from_rows(rows, stamp, s_ref)
        for name in ("points", "normals", "valid"):
            x, y = getattr(a, name), getattr(b, name)
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), (step, name)
        assert s_fast.tobytes() == s_ref.tobytes(), step
    for attr in ("_normals", "_points", "_seen"):
        assert getattr(fast, attr).tobytes() == getattr(ref, attr).tobytes(), attr
