"""Shared fixtures of the core unit tests."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from ipc_core.loop.controller_loop import ControllerLoop, ControllerLoopConfig
from ipc_core.loop.runner import InProcessRunner, Recording
from ipc_core.model.hand_description import HandDescription, thesis_hand
from ipc_core.model.objects import ObjectSpec
from ipc_core.model.rotations import quat_to_mat, rotation_angle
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


# -- the loop objects (tests/unit/test_loops.py, test_sensor_pairing.py, test_normals_loop.py)
@pytest.fixture(scope="module")
def runner() -> InProcessRunner:
    """An IPC-IF runner (its simulation, controller and extractor), one per test module."""
    return InProcessRunner(config_overrides={"mode": "ipc_if"})


def make_loop(runner: InProcessRunner, **changes: object) -> ControllerLoop:
    """A controller loop on the runner's controller, the simulation at the initial grasp."""
    runner.sim.reset()
    cfg = ControllerLoopConfig.for_hand(runner.hand, **changes)
    return ControllerLoop(runner.hand, runner.config, cfg, runner.controller)


def valid_normals(runner: InProcessRunner) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The normals of the simulation's current contacts (all fingers valid)."""
    res = runner.extractor.from_contacts(runner.sim.contacts(), runner.sim.time)
    assert res.valid.all()
    return res.points, res.normals, res.valid


# -- the closed-loop runs (tests/unit/test_closed_loop.py, test_third_hand.py) ---------------
PoseErrors = Callable[[Recording], tuple[float, float]]


def _final_pose_errors(rec: Recording) -> tuple[float, float]:
    pos_err = float(np.linalg.norm(rec["frame_pos"][-1] - rec["desired_pos"][-1]))
    rot_err = rotation_angle(quat_to_mat(rec["frame_quat"][-1]),
                             quat_to_mat(rec["desired_quat"][-1]))
    return pos_err, rot_err


@pytest.fixture(scope="session")
def pose_errors() -> PoseErrors:
    """The virtual frame's distance and rotation angle [rad] from the desired pose at the
    last tick of a recording."""
    return _final_pose_errors
