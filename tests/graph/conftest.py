"""Shared helpers of the graph tests: unique ROS_DOMAIN_ID, loopback discovery, launcher."""

from __future__ import annotations

import itertools
import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "scripts"))
for d in ("src/ipc_core", "hand_sim_pkg", "surface_normals_pkg", "disturbance_pkg",
          "ipc_controller_pkg"):
    if str(REPO / d) not in sys.path:
        sys.path.insert(0, str(REPO / d))

_counter = itertools.count()


def unique_domain() -> str:
    """A ROS_DOMAIN_ID in [1, 100] unique per test of this process (derived from the pid)."""
    return str(1 + (os.getpid() * 7 + next(_counter)) % 100)


@pytest.fixture()
def ros_env(monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    """Environment of one test: own domain, loopback only; also applied to this process."""
    dom = unique_domain()
    monkeypatch.setenv("ROS_DOMAIN_ID", dom)
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)
    import launch  # scripts/launch.py

    return launch.graph_env(dict(os.environ))
