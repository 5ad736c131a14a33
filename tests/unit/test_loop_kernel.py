"""The compiled contact processing (ipc_core.sim.contact_kernels) equals the references exactly.

* HandSimulation.contacts (efc_force slices) == contacts_reference (one mj_contactForce per
  contact), bit for bit, on real MuJoCo contact states: grasps of a sphere (the object is
  MuJoCo's geom1), a box and a cylinder (the object is geom2: flipped normals and tangents),
  frictionless and torsional contacts (condim 1 and 6), and the pyramidal cone (the
  reference path);
* NormalExtractor.from_contacts == from_contacts_reference, bit for bit, on those contacts
  and on synthetic ones (fingers outside [0, n), zero and nan forces, held normals).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("numba")

from ipc_core.io.cloud_layout import pack_contacts  # noqa: E402
from ipc_core.io.contacts import Contacts
from ipc_core.loop.runner import InProcessRunner  # noqa: E402
from ipc_core.loop.scenario import PoseStep, Scenario  # noqa: E402
from ipc_core.model.hand_description import HandDescription  # noqa: E402
from ipc_core.model.mjcf import ContactParams  # noqa: E402
from ipc_core.model.objects import ObjectSpec  # noqa: E402
from ipc_core.sim.disturbance import WrenchProfile  # noqa: E402
from ipc_core.sim.normals import FingerNormals, NormalExtractor, NormalsConfig  # noqa: E402
from ipc_core.sim.simulation import HandSimulation  # noqa: E402

FIELDS = ("points", "normals", "force_normal", "force_t1", "force_t2", "finger")


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal dtype, shape and bytes (so -0.0 != 0.0 and nan payloads count)."""
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _assert_contacts_equal(fast: Contacts, ref: Contacts) -> None:
    for name in FIELDS:
        assert _same(getattr(fast, name), getattr(ref, name)), name


def _assert_normals_equal(fast: FingerNormals, ref: FingerNormals) -> None:
    for name in ("points", "normals", "valid"):
        assert _same(getattr(fast, name), getattr(ref, name)), name
    assert fast.stamp == ref.stamp


def _run_and_compare(runner: InProcessRunner, duration: float) -> dict[str, int]:
    """Run a disturbed rotation; after every step compare both contact paths and both
    normal paths (two extractors fed the same contacts). Returns what was exercised."""
    sim = runner.sim
    assert sim._kernel is not None
    fast_ext = runner.extractor
    ref_ext = NormalExtractor(fast_ext.config)
    assert fast_ext._kernel is not None
    seen = {"steps": 0, "contacts": 0, "flipped": 0, "nonzero_t": 0}
    orig_step = sim.step

    def step(tau: np.ndarray) -> None:
        orig_step(tau)
        fast, ref = sim.contacts(), sim.contacts_reference()
        _assert_contacts_equal(fast, ref)
        # the packed rows hand_sim publishes: the reference's cloud bytes
        assert sim.contact_rows().tobytes() == pack_contacts(ref)
        stamp = sim.time
        _assert_normals_equal(fast_ext.from_contacts(fast, stamp),
                              ref_ext.from_contacts_reference(ref, stamp))
        con = sim.data.contact
        seen["steps"] += 1
        seen["contacts"] += len(fast)
        seen["flipped"] += int(np.sum(con.geom[:, 1] == sim.object_geom))
        seen["nonzero_t"] += int(np.count_nonzero(fast.force_t1))

    sim.step = step  # type: ignore[method-assign]
    try:
        push = WrenchProfile(kind="impulse", wrench=(0.0, 0.0, -3.0, 0.0, 0.1, 0.0),
                             start=0.05, duration=0.05)
        scenario = Scenario("cmp", duration, (PoseStep(0.02, rotation=(0.0, 0.0, 0.5)),),
                            wrench=push)
        runner.run(scenario)
    finally:
        del sim.step
    return seen


@pytest.mark.parametrize("shape,size", [("sphere", None), ("box", (0.05, 0.05, 0.05)),
                                        ("cylinder", (0.05, 0.06))])
def test_contacts_equal_mj_contact_force(hand: HandDescription, shape: str,
                                         size: tuple[float, ...] | None) -> None:
    obj = ObjectSpec() if size is None else ObjectSpec(shape=shape, size=size)
    runner = InProcessRunner(hand, obj, config_overrides={"mode": "ipc_if"})
    seen = _run_and_compare(runner, 0.15)
    print(shape, seen)
    assert seen["contacts"] >= 3 * seen["steps"]  # a grasp in contact, not an empty list
    assert seen["nonzero_t"] > 0  # friction was transmitted and compared
    if shape == "sphere":
        assert seen["flipped"] == 0  # sphere before capsule: the object is geom1
    else:
        assert seen["flipped"] > 0  # the object is geom2: normals and tangents flipped


@pytest.mark.parametrize("condim", [1, 4, 6])
def test_contacts_equal_mj_contact_force_other_condim(hand: HandDescription,
                                                      condim: int) -> None:
    """Contacts of another dimension (efc_force slices of length 1, 4 or 6)."""
    runner = InProcessRunner(hand, ObjectSpec(), config_overrides={"mode": "ipc_if"})
    runner.sim.model.geom_condim[runner.sim.object_geom] = condim
    runner.sim.model.geom_priority[runner.sim.object_geom] = 1  # the object's condim wins
    seen = _run_and_compare(runner, 0.08)
    dims = set(runner.sim.data.contact.dim.tolist())
    assert dims == {condim}, dims
    assert seen["contacts"] >= 3 * seen["steps"]
    assert (seen["nonzero_t"] == 0) == (condim == 1)


def test_contact_without_constraint_rows_has_zero_force(sim: HandSimulation) -> None:
    """A contact inside the margin but beyond the gap has efc_address = -1: zero force,
    as mj_contactForce returns (here forced by a copy of the real state's arrays)."""
    from ipc_core.io.cloud_layout import contacts_from_rows
    from ipc_core.sim import contact_kernels

    sim.reset()
    con = sim.data.contact
    assert sim.data.ncon >= 4
    adr = con.efc_address.copy()
    adr[1] = -1
    c = contacts_from_rows(contact_kernels.contact_rows(
        con.geom, con.pos, con.frame, adr, con.dim, sim.data.efc_force, sim.object_geom,
        sim._hand_geoms, sim._geom_finger))
    pts, nrm, f_n, f_t1, f_t2, finger = (c.points, c.normals, c.force_normal, c.force_t1,
                                         c.force_t2, c.finger)
    ref = sim.contacts_reference()
    assert _same(pts, ref.points) and _same(nrm, ref.normals) and _same(finger, ref.finger)
    keep = np.arange(len(ref)) != 1
    assert _same(f_n[keep], ref.force_normal[keep])
    assert f_n[1] == 0.0 and f_t1[1] == 0.0 and f_t2[1] == 0.0
    assert ref.force_normal[1] > 0.0  # the row did carry force: the zero is the rule


def test_pyramidal_cone_takes_the_reference_path(hand: HandDescription) -> None:
    sim = HandSimulation(hand, ObjectSpec(), contact=ContactParams(cone="pyramidal"))
    sim.step(np.zeros(sim.nu))
    fast, ref = sim.contacts(), sim.contacts_reference()
    assert len(ref) >= 4
    _assert_contacts_equal(fast, ref)
    # the pyramid's efc_force is not the contact-frame force: a slice would be wrong
    con = sim.data.contact
    slice_fn = sim.data.efc_force[con.efc_address]
    assert not np.array_equal(slice_fn, ref.force_normal)


def _synthetic(rng: np.random.Generator, k: int, n: int) -> Contacts:
    normals = rng.normal(size=(k, 3))
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    force = rng.uniform(-1.0, 5.0, size=k)
    force[rng.random(k) < 0.2] = 0.0
    return Contacts(points=rng.normal(size=(k, 3)), normals=normals, force_normal=force,
                    force_t1=np.zeros(k), force_t2=np.zeros(k),
                    finger=rng.integers(-1, n + 1, size=k).astype(np.int64))


def test_finger_normals_equal_reference_synthetic(rng: np.random.Generator) -> None:
    cfg = NormalsConfig(n_fingers=4, hold_time=0.003)
    fast, ref = NormalExtractor(cfg), NormalExtractor(cfg)
    assert fast._kernel is not None
    stamp = 0.0
    for step in range(400):
        stamp += 0.001
        k = int(rng.integers(0, 9))
        c = _synthetic(rng, k, 4)
        if step % 50 == 7 and k:
            c.force_normal[0] = np.nan  # nan propagates through max() and the sums
        _assert_normals_equal(fast.from_contacts(c, stamp),
                              ref.from_contacts_reference(c, stamp))
    # the states agree too (held normals of fingers without contacts)
    assert _same(fast._seen, ref._seen) and _same(fast._normals, ref._normals)


def test_finger_normals_zero_normal_sum_raises_like_reference() -> None:
    ext = NormalExtractor(NormalsConfig(n_fingers=4))
    c = Contacts(points=np.zeros((2, 3)), normals=np.array([[1.0, 0, 0], [-1.0, 0, 0]]),
                 force_normal=np.ones(2), force_t1=np.zeros(2), force_t2=np.zeros(2),
                 finger=np.array([2, 2], dtype=np.int64))
    with pytest.raises(ZeroDivisionError):
        ext.from_contacts(c, 0.1)
    assert np.all(ext._seen == -np.inf)  # nothing was written before the error


def test_finger_normals_other_input_types_take_reference_path(
        rng: np.random.Generator) -> None:
    """Non-contiguous or other-dtype arrays (as unpacked from a cloud) give the same."""
    cfg = NormalsConfig(n_fingers=4)
    fast, ref = NormalExtractor(cfg), NormalExtractor(cfg)
    c = _synthetic(rng, 6, 4)
    wide = np.hstack([c.points, c.normals])
    odd = Contacts(points=wide[:, :3], normals=wide[:, 3:], force_normal=c.force_normal,
                   force_t1=c.force_t1, force_t2=c.force_t2, finger=c.finger.astype(np.int32))
    _assert_normals_equal(fast.from_contacts(odd, 0.5), ref.from_contacts_reference(c, 0.5))


def test_contact_rows_without_the_kernel_pack_the_reference(hand: HandDescription,
                                                            sim: HandSimulation,
                                                            monkeypatch: pytest.MonkeyPatch
                                                            ) -> None:
    """HandSimulation.contact_rows without numba: cloud_layout's packing of contacts()."""
    monkeypatch.setenv("IPC_CORE_NO_JIT", "1")
    plain = HandSimulation(hand, ObjectSpec())
    assert plain._kernel is None
    sim.reset()
    for s in (plain, sim):
        s.step(np.zeros(hand.n_joints))
    assert plain.data.ncon >= 4
    assert plain.contact_rows().tobytes() == pack_contacts(plain.contacts_reference())
    assert plain.contact_rows().tobytes() == sim.contact_rows().tobytes()
    sim.reset()  # the session's shared simulation, back to the initial grasp


def test_contact_rows_kernel_equals_reference_on_random_contact_arrays(
        sim: HandSimulation, rng: np.random.Generator) -> None:
    """contact_kernels.contact_rows == cloud_layout.contact_rows(contacts_reference()), bit
    for bit, on MuJoCo contact arrays overwritten with random values: positions, frames and
    forces, swapped geom pairs (the object as geom2), pairs that are not object-hand, and
    contacts without constraint rows. Both read the same MjData."""
    from ipc_core.io.cloud_layout import contact_rows

    hand_geom = int(np.flatnonzero(sim._hand_geoms)[0])
    checked = 0
    try:
        for _ in range(40):
            sim.reset()
            d = sim.data
            con = d.contact
            ncon = d.ncon
            assert ncon >= 4
            con.pos[:] = rng.normal(size=(ncon, 3))
            con.frame[:] = rng.normal(size=(ncon, 9))
            d.efc_force[:] = rng.normal(size=d.efc_force.shape) * 10.0
            geom = con.geom.copy()
            swap = rng.random(ncon) < 0.4
            geom[swap] = geom[swap][:, ::-1]
            other = rng.random(ncon) < 0.15  # a hand-hand pair: not an object contact
            geom[other] = hand_geom
            con.geom[:] = geom
            adr = con.efc_address.copy()
            adr[rng.random(ncon) < 0.15] = -1
            con.efc_address[:] = adr
            got = sim.contact_rows()
            want = contact_rows(sim.contacts_reference())
            assert got.shape == want.shape and got.tobytes() == want.tobytes()
            checked += got.shape[0]
    finally:
        sim.reset()
    assert checked > 40 * 2


def test_from_simulation_equals_contacts_then_from_contacts(hand: HandDescription) -> None:
    """NormalExtractor.from_simulation (one compiled call) == from_contacts_reference of
    contacts_reference() and normals.finger_sums of its rows, bit for bit, over a disturbed
    run (contacts come and go, normals held)."""
    from ipc_core.io.cloud_layout import contact_rows
    from ipc_core.sim.normals import SUM_ROWS, finger_sums

    runner = InProcessRunner(hand, ObjectSpec(), config_overrides={"mode": "ipc_if"})
    sim = runner.sim
    cfg = NormalsConfig(n_fingers=hand.n_fingers, hold_time=0.002)
    fast, ref = NormalExtractor(cfg), NormalExtractor(cfg)
    sums = np.empty((SUM_ROWS, hand.n_fingers))
    orig_step = sim.step
    seen = {"steps": 0}

    def step(tau: np.ndarray) -> None:
        orig_step(tau)
        got = fast.from_simulation(sim, sums)
        c = sim.contacts_reference()
        _assert_normals_equal(got, ref.from_contacts_reference(c, sim.time))
        assert sums.tobytes() == finger_sums(contact_rows(c), hand.n_fingers).tobytes()
        seen["steps"] += 1

    sim.step = step  # type: ignore[method-assign]
    try:
        push = WrenchProfile(kind="impulse", wrench=(0.0, 0.0, -3.0, 0.0, 0.1, 0.0),
                             start=0.02, duration=0.03)
        runner.run(Scenario("cmp", 0.08, (PoseStep(0.01, rotation=(0.0, 0.0, 0.5)),),
                            wrench=push))
    finally:
        del sim.step
    assert seen["steps"] > 50
    assert _same(fast._seen, ref._seen) and _same(fast._normals, ref._normals)
