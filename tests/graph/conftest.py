"""Shared helpers of the graph tests: unique ROS_DOMAIN_ID, loopback discovery."""

from __future__ import annotations

import itertools
import os

import pytest

from ipc_bringup.graph import graph_env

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
    return graph_env(dict(os.environ))
