"""The normals stage's policy in the core (:class:`ipc_core.loop.normals_loop.NormalsLoop`,
what the ``surface_normals`` node and the runner's normals stage run): stamps, dropouts, the
fused contacts path against the reference path, near slip, the geometry pairing."""

from __future__ import annotations

import numpy as np
import pytest

from ipc_core.control.safety import friction_margin
from ipc_core.errors import ConfigError
from ipc_core.io.cloud_layout import (
    CONTACT_FIELDS,
    contact_rows,
    contacts_from_rows,
    pack_normals,
)
from ipc_core.loop.normals_loop import NormalsLoop, NormalsLoopConfig
from ipc_core.loop.runner import InProcessRunner
from ipc_core.loop.scenario import NormalsDropout, apply_dropout
from ipc_core.model.dh_kinematics import hand_tips_and_jacobian
from ipc_core.model.objects import ObjectSpec
from ipc_core.sim.normals import NormalExtractor, NormalsConfig

DT_NS = 656_250


def _loop(runner: InProcessRunner, source: str = "contacts", **changes: object
          ) -> NormalsLoop:
    cfg = NormalsConfig(n_fingers=runner.hand.n_fingers, source=source)
    ext = NormalExtractor(cfg, ObjectSpec(), runner.hand.tip_radius)
    return NormalsLoop(ext, runner.hand.fingers, NormalsLoopConfig(**changes))  # type: ignore[arg-type]


def _rows(runner: InProcessRunner, k: int) -> np.ndarray:
    """The contacts cloud of the k-th state of a short run from the initial grasp."""
    sim = runner.sim
    if k == 0:
        sim.reset()
    else:
        sim.step(np.zeros(runner.hand.n_joints))
    return contact_rows(sim.contacts())


def test_a_repeated_stamp_is_not_answered_again_and_one_going_back_resets(
        runner: InProcessRunner) -> None:
    loop = _loop(runner)
    contacts = contacts_from_rows(_rows(runner, 0))
    assert loop.new_stamp(0)
    loop.from_contacts(0, contacts, 0.0)
    assert loop.last_ns == 0 and not loop.new_stamp(0)
    loop.from_contacts(5 * DT_NS, contacts, 5 * DT_NS * 1e-9)
    seen = loop.extractor._seen
    assert np.all(np.isfinite(seen))  # the fingers in contact were seen
    assert loop.new_stamp(6 * DT_NS) and np.all(np.isfinite(seen))  # newer: no reset
    assert loop.new_stamp(DT_NS)  # older than the last answered: a simulator reset
    assert np.all(seen == -np.inf)


def test_dropouts_clear_the_fingers_while_they_last_on_every_path(
        runner: InProcessRunner) -> None:
    drop = NormalsDropout(finger=2, start=0.001, duration=0.002)
    loop, ref = _loop(runner, dropouts=(drop,)), _loop(runner)
    for k in range(6):
        rows = _rows(runner, k)
        ns = k * DT_NS
        contacts = contacts_from_rows(rows)
        got = loop.from_contacts(ns, contacts, ns * 1e-9)
        want = ref.from_contacts(ns, contacts, ns * 1e-9)
        covered = drop.start <= ns * 1e-9 < drop.start + drop.duration
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])
        np.testing.assert_array_equal(got[2], apply_dropout(want[2], (2,) if covered else ()))
        assert want[2][2] and got[2][2] != covered
    assert any(drop.covers(k * DT_NS * 1e-9) for k in range(6))


def test_fused_path_gives_the_reference_paths_bytes(runner: InProcessRunner) -> None:
    pytest.importorskip("numba")
    drop = NormalsDropout(finger=1, start=0.0, duration=0.0015)
    fused, ref = _loop(runner, dropouts=(drop,)), _loop(runner, dropouts=(drop,))
    if fused.kern is None or fused.extractor.compiled_state() is None:
        pytest.skip("no compiled contact kernels")
    for k in range(5):
        rows = _rows(runner, k)
        ns = k * DT_NS
        packed = fused.fused(ns, rows)
        assert packed is not None
        contacts = contacts_from_rows(rows)
        assert ref.check_contacts(contacts, rows).ok and ref.new_stamp(ns)
        assert packed == pack_normals(*ref.from_contacts(ns, contacts, ns * 1e-9))
        assert fused.fused(ns, rows) is None  # not newer than the last: the reference path
        fm = fused.fused_friction(watched=True)
        assert fm is not None
        want = ref.friction(contacts, rows)
        np.testing.assert_allclose(fm.ratio, want.ratio, rtol=1e-12, atol=0)
    assert fused.last_ns == 4 * DT_NS


def test_bad_cloud_check_names_the_field(runner: InProcessRunner) -> None:
    loop = _loop(runner)
    rows = _rows(runner, 0).copy()
    rows[0, CONTACT_FIELDS.index("normal_x")] = 7.0  # not a unit normal
    res = loop.check_contacts(contacts_from_rows(rows), rows)
    assert not res.ok and "normal" in res.field
    assert loop.fused(0, rows) is None  # the fused call leaves a bad cloud to the checks


def test_near_slip_is_a_fallback_an_event_and_a_warning(runner: InProcessRunner) -> None:
    rows = _rows(runner, 0).copy()
    ft1 = CONTACT_FIELDS.index("force_t1")
    fn = CONTACT_FIELDS.index("force_normal")
    finger = CONTACT_FIELDS.index("finger")
    first = rows[:, finger] == 0
    rows[first, ft1] = 0.9 * rows[first, fn]  # finger 0 at 90 % of its cone (mu = 1)
    rows[~first, ft1] = 0.0
    rows[:, CONTACT_FIELDS.index("force_t2")] = 0.0
    warned: list[tuple[str, str, str]] = []
    loop = _loop(runner, friction=1.0, slip_warn_ratio=0.8)
    loop.notify = lambda *a: warned.append(a)
    contacts = contacts_from_rows(rows)
    fm = loop.friction(contacts, rows)
    want = friction_margin(contacts.force_normal, contacts.force_t1, contacts.force_t2,
                           contacts.finger, runner.hand.n_fingers, 1.0)
    np.testing.assert_allclose(fm.ratio, want.ratio, rtol=1e-12, atol=0)
    assert fm.ratio[0] == pytest.approx(0.9)
    assert loop.health.fallbacks["near_slip"].active
    assert loop.health.events["near_slip"] == 1
    assert warned and warned[0][:2] == ("warning", "slip") and "[0]" in warned[0][2]
    assert loop.take_max_ratio() == pytest.approx(0.9) and loop.max_ratio == 0.0
    rows[first, ft1] = 0.5 * rows[first, fn]
    loop.friction(contacts_from_rows(rows), rows)
    assert not loop.health.fallbacks["near_slip"].active


def test_geometry_pairs_exact_stamps_or_the_latest_pose_within_the_max_age(
        runner: InProcessRunner) -> None:
    runner.sim.reset()
    q = runner.sim.q.copy()
    pos, quat = runner.sim.object_pos.copy(), runner.sim.object_quat.copy()
    exact = _loop(runner, "geometry", sensor_pairing="exact")
    exact.offer_joints(10, q)
    assert exact.geometry_pair() is None  # no pose yet
    exact.offer_pose(9, pos, quat)
    assert exact.geometry_pair() is None  # not the state's stamp
    exact.offer_pose(10, pos, quat)
    ns, q_got, pose = exact.geometry_pair()  # type: ignore[misc]
    assert ns == 10 and q_got is q and pose[0] is pos
    got = exact.from_joints(ns, q_got, pose)
    want = exact.extractor.from_geometry(pos, quat, hand_tips_and_jacobian(
        runner.hand.fingers, q)[0], 10e-9)
    np.testing.assert_array_equal(got[1], want.normals)
    assert exact.last_ns == 10

    ms = 1_000_000
    latest = _loop(runner, "geometry", sensor_pairing="latest", sensor_max_age=0.05)
    for t in (0, 30, 60):  # a 33 Hz tracker
        latest.offer_pose(t * ms, pos + t * 1e-6, quat)
    latest.offer_joints(75 * ms, q)
    ns, _, pose = latest.geometry_pair()  # type: ignore[misc]
    assert ns == 75 * ms and pose[0][0] == pytest.approx(pos[0] + 60e-6)  # not newer, newest
    latest.offer_joints(200 * ms, q)
    assert latest.geometry_pair() is None  # 140 ms old: stale
    assert latest.health.events["object_pose_stale"] == 1
    latest.offer_pose(5 * ms, pos, quat)  # far behind the newest: a reset, the old go
    latest.offer_joints(6 * ms, q)
    ns, _, pose = latest.geometry_pair()  # type: ignore[misc]
    assert ns == 6 * ms and pose[0] is pos


def test_config_names_the_bad_field() -> None:
    with pytest.raises(ConfigError, match="sensor_pairing"):
        NormalsLoopConfig(sensor_pairing="nearest")
    with pytest.raises(ConfigError, match="friction"):
        NormalsLoopConfig(friction=0.0)
    with pytest.raises(ConfigError, match="slip_warn_ratio"):
        NormalsLoopConfig(slip_warn_ratio=1.5)
    with pytest.raises(ConfigError, match="sensor_max_age"):
        NormalsLoopConfig(sensor_max_age=-1.0)
    with pytest.raises(ConfigError, match="dropouts"):
        NormalsLoopConfig(dropouts=((2, 0.0, 1.0),))  # type: ignore[arg-type]
