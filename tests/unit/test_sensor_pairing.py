"""Sensors out of lockstep and the safe stop, in the core loop (issue 12).

The pairing rules of :class:`ipc_core.loop.sensor_buffer.SensorBuffer` against a brute-force
search over every sample offered; the controller loop's ``latest`` pairing, its stale-normals
fallback and its re-captured initial frame; the state timeout and the safe command against
MuJoCo's own gravity torques of the hand.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from ipc_core.errors import IpcError
from ipc_core.io.health import ERROR_LEVEL, OK_LEVEL, WARN_LEVEL
from ipc_core.loop.controller_loop import ControllerLoopConfig
from ipc_core.loop.runner import InProcessRunner
from ipc_core.loop.sensor_buffer import SensorBuffer

from .conftest import make_loop, valid_normals

DT_NS = 656_250  # the thesis hand's step
STATE_NS = 5_000_000  # 200 Hz joint states
NORMALS_NS = 33_333_333  # a 30 Hz normals source




# -- the buffer ---------------------------------------------------------------------------------
def test_buffer_rules_equal_a_brute_force_search() -> None:
    rng = np.random.default_rng(12)
    buf: SensorBuffer[int] = SensorBuffer(capacity=5)
    offered: list[tuple[int, int]] = []  # every (stamp, value) ever offered, in order
    max_age = 40
    for i in range(400):
        ns = int(rng.integers(0, 1000))
        buf.offer(ns, i)
        offered.append((ns, i))
        # what the buffer holds: the 5 largest distinct stamps, the last value of each
        last = dict(offered)
        held = sorted(last)[-5:]
        assert len(buf) == len(held) and buf.newest == max(held)
        q = int(rng.integers(0, 1000))
        assert buf.get(q) == (last[q] if q in held else None)
        older = [k for k in held if k <= q]
        want = (max(older), last[max(older)]) if older else None
        assert buf.latest(q) == want
        want_paired = want if want is not None and q - want[0] <= max_age else None
        assert buf.paired(q, max_age) == want_paired
        assert (q in buf) == (q in held)
        # keep the brute force aligned with what the buffer evicted
        offered = [(k, v) for k, v in offered if k in held]


def test_buffer_forgets_by_stamp() -> None:
    buf: SensorBuffer[str] = SensorBuffer()
    for ns in (10, 20, 30, 40):
        buf.offer(ns, str(ns))
    buf.forget_before(25)
    assert buf.latest(100) == (40, "40") and buf.get(20) is None and len(buf) == 2
    buf.keep_not_newer(30)
    assert buf.newest == 30 and len(buf) == 1
    buf.clear()
    assert not buf and buf.latest(100) is None and buf.newest is None
    with pytest.raises(ValueError, match="capacity"):
        SensorBuffer(0)


# -- the controller loop ------------------------------------------------------------------------
def test_new_loop_settings_are_validated() -> None:
    for field, bad in (("sensor_pairing", "nearest"), ("sensor_max_age", 0.0),
                       ("sensor_max_age", float("nan")), ("state_timeout", -1.0),
                       ("safe_command", "limp")):
        with pytest.raises(IpcError, match=f"ControllerLoopConfig.{field}"):
            ControllerLoopConfig(**{field: bad})


def test_latest_pairing_uses_the_newest_cloud_not_newer_than_the_state(
        runner: InProcessRunner) -> None:
    """200 Hz states, 30 Hz normals arriving as they come (some before, some after the
    states they are not newer than): each tick uses the newest cloud stamped <= its state,
    never waits, and none is stale within sensor_max_age 0.1 s."""
    loop = make_loop(runner, sensor_pairing="latest", sensor_max_age=0.1)
    assert not loop.waits_for_normals
    base = valid_normals(runner)
    clouds = {k * NORMALS_NS: (base[0] + 1e-6 * k, base[1], base[2].copy())
              for k in range(8)}
    q, qd = runner.sim.q.copy(), runner.sim.qd.copy()
    offered: list[int] = []
    for k in range(40):
        ns = k * STATE_NS
        # a cloud is offered one state period after its stamp (the pipeline's latency)
        for c in sorted(clouds):
            if c not in offered and c + STATE_NS <= ns:
                loop.offer_normals(c, clouds[c])
                offered.append(c)
        res = loop.step(ns, q, qd)
        eligible = [c for c in offered if c <= ns]
        if not eligible:
            assert res.normals is None
            continue
        assert res.normals is clouds[max(eligible)], k
        assert ns - max(eligible) <= 0.1e9
    assert not loop.health.fallbacks.get("normals_held") or \
        loop.health.fallbacks["normals_held"].activations == 0


def test_stale_normals_are_held_then_the_springs(runner: InProcessRunner) -> None:
    """latest pairing: a cloud older than sensor_max_age is stale: the last normals are held
    (normals_held) until normals_max_age after their stamp, then the IPC springs; a fresh
    cloud ends both (the degradation of docs/failure_behaviour.md)."""
    max_age, hold = 0.02, 0.05  # [s]
    loop = make_loop(runner, sensor_pairing="latest", sensor_max_age=max_age,
                 normals_max_age=hold)
    cloud = valid_normals(runner)
    q, qd = runner.sim.q.copy(), runner.sim.qd.copy()
    loop.offer_normals(0, cloud)
    seen: list[tuple[int, bool, bool, bool]] = []
    for k in range(30):
        ns = k * STATE_NS
        if k == 25:
            loop.offer_normals(ns, cloud)  # the source is back
        res = loop.step(ns, q, qd)
        fbs = loop.health.fallbacks
        held = "normals_held" in fbs and fbs["normals_held"].active
        springs = "ipc_springs" in fbs and fbs["ipc_springs"].active
        seen.append((ns, held, springs, res.output is not None and res.output.fallback == "ipc"))
    for ns, held, springs, law_springs in seen:
        age = ns - (0 if ns < 25 * STATE_NS else 25 * STATE_NS)
        assert held == (max_age * 1e9 < age <= hold * 1e9), (ns, held)
        assert springs == (age > hold * 1e9), (ns, springs)
        assert law_springs == springs, ns  # the law really ran on the springs then
    assert loop.health.fallbacks["normals_held"].activations == 1
    assert loop.health.fallbacks["ipc_springs"].activations == 1


def test_latest_pairing_captures_the_frame_with_the_first_normals(
        runner: InProcessRunner) -> None:
    """A real-time run may answer its first states before any normals came (never a wait):
    the initial frame is then captured again at the first tick with paired normals, equal to
    the frame the exact pairing captures with those normals at its first tick."""
    cloud = valid_normals(runner)
    q, qd = runner.sim.q.copy(), runner.sim.qd.copy()
    exact = make_loop(runner)
    exact.offer_normals(0, cloud)
    exact.step(0, q, qd)
    want = exact.frame0
    late = make_loop(runner, sensor_pairing="latest")
    late.step(0, q, qd)  # no normals yet: the fingertip centres
    assert late.frame0 is not None and not np.allclose(late.frame0[0], want[0], atol=1e-9)
    late.offer_normals(STATE_NS, cloud)
    late.step(STATE_NS, q, qd)
    np.testing.assert_allclose(late.frame0[0], want[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(late.frame0[1], want[1], rtol=0, atol=1e-12)
    late.step(2 * STATE_NS, q, qd)  # captured once
    np.testing.assert_allclose(late.frame0[0], want[0], rtol=0, atol=1e-12)


# -- the safe stop -------------------------------------------------------------------------------
def _mujoco_gravity(runner: InProcessRunner, q: np.ndarray) -> np.ndarray:
    """The hand's gravity torques from the simulator's MuJoCo model (hand and object, built
    by the simulation, not the controller's model): the bias forces at rest."""
    m = runner.sim.model
    d = mujoco.MjData(m)
    d.qpos[:] = m.key_qpos[0]
    d.qpos[: q.size] = q
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    return d.qfrc_bias[: q.size].copy()


def test_state_timeout_gives_the_gravity_hold_and_an_error(runner: InProcessRunner) -> None:
    loop = make_loop(runner, state_timeout=0.1)
    assert not loop.state_timed_out(10.0) and loop.safe_command() is None  # no state yet
    q = runner.sim.q.copy() + 0.02
    loop.offer_normals(0, valid_normals(runner))
    loop.step(0, q, runner.sim.qd.copy())
    assert not loop.state_timed_out(0.1)  # not older than the timeout
    assert loop.health.status()[0] == OK_LEVEL
    assert loop.state_timed_out(0.1 + 1e-6)
    level, message, _ = loop.health.status()
    assert level == ERROR_LEVEL and "state_timeout" in message
    tau = loop.safe_command()
    want = np.clip(_mujoco_gravity(runner, q), -loop.config.torque_limit,
                   loop.config.torque_limit)
    np.testing.assert_allclose(tau, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
    # the next state ends it
    loop.step(DT_NS, q, runner.sim.qd.copy())
    assert not loop.health.fallbacks["state_timeout"].active
    assert loop.health.status()[0] in (OK_LEVEL, WARN_LEVEL)
    assert loop.health.fallbacks["state_timeout"].activations == 1


def test_safe_command_kinds(runner: InProcessRunner) -> None:
    q, qd = runner.sim.q.copy(), runner.sim.qd.copy()
    zero = make_loop(runner, safe_command="zero")
    zero.step(0, q, qd)
    assert np.array_equal(zero.safe_command(), np.zeros(runner.hand.n_joints))
    off = make_loop(runner, safe_command="none")
    off.step(0, q, qd)
    assert off.safe_command() is None and not off.state_timed_out(1e9)
    assert "state_timeout" not in off.health.fallbacks


def test_shutdown_reports_an_error_with_the_safe_command(runner: InProcessRunner) -> None:
    q, qd = runner.sim.q.copy(), runner.sim.qd.copy()
    loop = make_loop(runner, safe_command="zero")
    assert loop.shutdown("SIGTERM") is None  # nothing answered: nothing to make safe
    assert "shutdown" not in loop.health.fallbacks
    loop.step(0, q, qd)
    assert np.array_equal(loop.shutdown("SIGTERM"), np.zeros(runner.hand.n_joints))
    level, message, _ = loop.health.status()
    assert level == ERROR_LEVEL and "shutdown (SIGTERM" in message
    off = make_loop(runner, safe_command="none")
    off.step(0, q, qd)
    assert off.shutdown("SIGINT") is None and "shutdown" not in off.health.fallbacks
