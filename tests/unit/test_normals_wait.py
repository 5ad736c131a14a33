"""The controller loop's wait decisions (what the ``ipc_controller`` node's timers run):
holding a state back for its normals, the first state's discovery wait, and the state
watchdog that drives the safe stop."""

from __future__ import annotations

import pytest

from ipc_core.errors import ConfigError
from ipc_core.loop.controller_loop import NORMALS_DISCOVERY_WAIT, ControllerLoopConfig
from ipc_core.loop.runner import InProcessRunner

from .conftest import make_loop, valid_normals

DT_NS = 656_250


class Publishers:
    """A stand-in for ``count_publishers``: how often it was asked, what it answers."""

    def __init__(self, count: int) -> None:
        self.count = count
        self.calls = 0

    def __call__(self) -> int:
        self.calls += 1
        return self.count


def test_first_state_waits_for_discovery_then_for_a_discovered_normals_node(
        runner: InProcessRunner) -> None:
    loop = make_loop(runner, sensor_pairing="exact", first_normals_timeout=5.0)
    none, one = Publishers(0), Publishers(1)
    loop.expect(0, 10.0)
    assert loop.wait_for_normals(10.0, none)  # the first state waits, publisher or not
    assert none.calls == 0
    # no normals node discovered: waited for NORMALS_DISCOVERY_WAIT only
    assert not loop.wait_expired(10.0 + 0.5 * NORMALS_DISCOVERY_WAIT, none)
    assert loop.wait_expired(10.0 + NORMALS_DISCOVERY_WAIT, none)
    # one discovered: up to first_normals_timeout from the first wait
    assert not loop.wait_expired(10.0 + 4.9, one)
    assert loop.wait_expired(10.0 + 5.0, one)
    # a newer first state (the simulator re-published state 0 later) keeps the first wait
    loop.expect(DT_NS, 12.0)
    loop.wait_for_normals(12.0, one)
    assert loop.wait_expired(15.0, one)


def test_later_states_wait_only_while_a_normals_publisher_exists(
        runner: InProcessRunner) -> None:
    loop = make_loop(runner, sensor_pairing="exact")
    nrm = valid_normals(runner)
    q, qd = runner.sim.q.copy(), runner.sim.qd.copy()
    loop.offer_normals(0, nrm)
    loop.expect(0, 0.0)
    assert not loop.wait_for_normals(0.0, Publishers(1))  # its normals are here
    loop.step(0, q, qd)
    pubs = Publishers(1)
    need, _ = loop.expect(DT_NS, 0.01)
    assert need == 0 and not loop.wait_for_normals(0.01, pubs)  # the previous state's: here
    loop.step(DT_NS, q, qd)
    need, _ = loop.expect(2 * DT_NS, 0.02)
    assert need == DT_NS
    assert loop.wait_for_normals(0.02, pubs) and pubs.calls == 1
    assert loop.wait_expired(0.07, pubs)  # not the first state: one normals_timeout
    loop.step(2 * DT_NS, q, qd)
    # the publishers are counted at most every second of wall time
    gone = Publishers(0)
    loop.expect(3 * DT_NS, 0.5)
    assert loop.wait_for_normals(0.5, gone) and gone.calls == 0
    loop.step(3 * DT_NS, q, qd)
    loop.expect(4 * DT_NS, 1.1)
    assert not loop.wait_for_normals(1.1, gone) and gone.calls == 1


def test_no_wait_with_latest_pairing_or_a_zero_timeout(runner: InProcessRunner) -> None:
    for changes in ({"sensor_pairing": "latest"},
                    {"sensor_pairing": "exact", "normals_timeout": 0.0}):
        loop = make_loop(runner, **changes)
        loop.expect(0, 0.0)
        assert not loop.wait_for_normals(0.0, Publishers(1))


def test_a_simulator_reset_restarts_the_first_state_wait(runner: InProcessRunner) -> None:
    loop = make_loop(runner, sensor_pairing="exact")
    q, qd = runner.sim.q.copy(), runner.sim.qd.copy()
    loop.offer_normals(0, valid_normals(runner))
    loop.step(0, q, qd)
    loop.step(DT_NS, q, qd)
    _, was_reset = loop.expect(0, 50.0)  # back to state 0: a new run
    assert was_reset and loop.last_answered < 0
    # the first state's rules again: it waits without a publisher, counted from the reset
    assert loop.wait_for_normals(50.0, Publishers(0))
    assert not loop.wait_expired(50.0 + 0.5 * NORMALS_DISCOVERY_WAIT, Publishers(0))
    assert loop.wait_expired(50.0 + NORMALS_DISCOVERY_WAIT, Publishers(0))


def test_safe_stop_due_from_the_last_new_state_not_while_one_is_answered(
        runner: InProcessRunner) -> None:
    loop = make_loop(runner, sensor_pairing="exact", state_timeout=0.5)
    q, qd = runner.sim.q.copy(), runner.sim.qd.copy()
    assert not loop.safe_stop_due(100.0)  # no state yet
    loop.offer_normals(0, valid_normals(runner))
    loop.expect(0, 1.0)
    assert not loop.safe_stop_due(2.0)  # being answered (waiting for its normals)
    loop.step(0, q, qd)
    assert not loop.safe_stop_due(1.5)
    assert loop.safe_stop_due(1.6)
    assert loop.health.fallbacks["state_timeout"].active
    loop.expect(DT_NS, 3.0)
    loop.step(DT_NS, q, qd)  # the next state ends the fallback
    assert not loop.health.fallbacks["state_timeout"].active
    assert not loop.safe_stop_due(3.4)


def test_wait_settings_are_validated() -> None:
    with pytest.raises(ConfigError, match="normals_timeout"):
        ControllerLoopConfig(normals_timeout=-0.1)
    with pytest.raises(ConfigError, match="first_normals_timeout"):
        ControllerLoopConfig(first_normals_timeout=float("nan"))
