"""Shared fixtures of the core unit tests."""

from __future__ import annotations

import numpy as np
import pytest

from ipc_core.model.hand_description import HandDescription, thesis_hand
from ipc_core.model.objects import ObjectSpec
from ipc_core.sim.simulation import HandSimulation


@pytest.fixture(scope="session")
def hand() -> HandDescription:
    return thesis_hand()


@pytest.fixture(scope="session")
def sim(hand: HandDescription) -> HandSimulation:
    return HandSimulation(hand, ObjectSpec())


@pytest.fixture()
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)


def random_configurations(hand: HandDescription, rng: np.random.Generator, count: int
                          ) -> np.ndarray:
    """Joint angles drawn uniformly inside the joint ranges, shape (count, 4N)."""
    lo = np.array([lim[0] for f in hand.fingers for lim in f.joint_limits])
    hi = np.array([lim[1] for f in hand.fingers for lim in f.joint_limits])
    return rng.uniform(lo, hi, size=(count, lo.size))
