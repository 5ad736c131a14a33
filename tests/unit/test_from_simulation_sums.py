"""NormalExtractor.from_simulation with a caller's sums array (checked once, then by the
kernel's shape check every call): the same values as the extractor's own array, and an
array of another shape is never written by the kernel."""

from __future__ import annotations

import numpy as np
import pytest

from ipc_core.io.cloud_layout import (
    CONTACT_FINGER,
    CONTACT_FORCE_NORMAL,
    CONTACT_NORMAL,
    CONTACT_WIDTH,
)
from ipc_core.loop.runner import InProcessRunner
from ipc_core.loop.scenario import PoseStep, Scenario
from ipc_core.model.hand_description import HandDescription
from ipc_core.sim.normals import SUM_ROWS, NormalExtractor, NormalsConfig

kern = pytest.importorskip("ipc_core.sim.contact_kernels")


def test_normals_and_sums_refuse_a_sums_array_of_another_shape() -> None:
    """Not (SUM_ROWS, n) (e.g. reshaped in place after it was checked): not ok, nothing
    changed."""
    rows = np.zeros((2, CONTACT_WIDTH))
    rows[:, CONTACT_NORMAL + 2] = 1.0
    rows[:, CONTACT_FORCE_NORMAL] = 1.0
    rows[1, CONTACT_FINGER] = 1.0
    nrm, pts, seen = np.zeros((4, 3)), np.zeros((4, 3)), np.full(4, -np.inf)
    for shape in ((SUM_ROWS - 2, 8), (SUM_ROWS, 3), (SUM_ROWS + 1, 4)):
        sums = np.full(shape, 7.0)
        ok = kern.normals_and_sums(rows, 0.5, 0.05, nrm, pts, seen, sums)[0]
        assert not ok and (sums == 7.0).all() and np.isinf(seen).all()
    sums = np.full((SUM_ROWS, 4), 7.0)
    assert kern.normals_and_sums(rows, 0.5, 0.05, nrm, pts, seen, sums)[0]
    assert sums[1].tolist() == [1.0, 1.0, 0.0, 0.0]  # the contact counts


def test_a_callers_sums_equal_the_extractors_own(hand: HandDescription) -> None:
    runner = InProcessRunner(hand, config_overrides={"mode": "ipc_if"})
    sim = runner.sim
    cfg = NormalsConfig(n_fingers=hand.n_fingers)
    mine, own = NormalExtractor(cfg), NormalExtractor(cfg)
    sums = np.empty((SUM_ROWS, hand.n_fingers))
    orig_step = sim.step
    seen = {"steps": 0}

    def step(tau: np.ndarray) -> None:
        orig_step(tau)
        a, b = mine.from_simulation(sim, sums), own.from_simulation(sim)
        for x, y in ((a.points, b.points), (a.normals, b.normals), (a.valid, b.valid),
                     (sums, own._sums)):
            assert x.tobytes() == y.tobytes()
        seen["steps"] += 1

    sim.step = step  # type: ignore[method-assign]
    try:
        runner.run(Scenario("s", 0.03, (PoseStep(0.01, rotation=(0.0, 0.0, 0.3)),)))
    finally:
        del sim.step
    assert seen["steps"] > 20
    assert (mine._sums_checked is sums) == (mine._kernel is not None)  # checked once
    sums.shape = (2, 2 * hand.n_fingers)  # in place: the kernel refuses it, no write
    with pytest.raises(ValueError):  # the reference path's broadcast, as for any bad shape
        mine.from_simulation(sim, sums)
