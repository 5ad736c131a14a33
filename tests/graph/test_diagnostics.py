"""``/diagnostics`` as diagnostic_updater users read it (issue 13, item 6).

hand_sim alone, in lockstep, driven by this test's zero commands: while its command watchdog
holds the joints the status is ERROR (level 2), and OK again once commands come back; a
divergence (an overflowing external wrench) makes the next report ERROR, then OK again. The
status is named after the node and its ``hardware_id`` is the hand's name (the
description's, not the node's). Processes are bounded in time and ended by their PID
(conftest.py: own ROS_DOMAIN_ID, loopback discovery).
"""

from __future__ import annotations

import time
from typing import Any

import pytest
from helpers.graph_probe import LoneHandSim
from helpers.graph_probe import RecordingProbe as Probe

from ipc_core.io.health import ERROR_LEVEL, OK_LEVEL
from ipc_core.model.hand_description import hand_by_name

pytestmark = pytest.mark.graph
PERIOD = 0.2  # hand_sim's diagnostics_period [wall s]
TIMEOUT = 0.3  # hand_sim's command_timeout [wall s]


class Statuses:
    """Every hand_sim status received, with its wall time of arrival."""

    def __init__(self, pr: Probe) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        self.seen: list[tuple[float, Any]] = []
        pr.node.create_subscription(DiagnosticArray, "/diagnostics", self._on, 100)

    def _on(self, msg: Any) -> None:
        now = time.monotonic()
        self.seen += [(now, st) for st in msg.status if st.name == "hand_sim"]

    @staticmethod
    def level(st: Any) -> int:
        return st.level[0] if isinstance(st.level, bytes) else int(st.level)

    def first_after(self, t0: float, level: int, word: str = "") -> Any:
        for t, st in self.seen:
            if t >= t0 and self.level(st) == level and word in st.message:
                return st
        return None


def test_watchdog_hold_and_divergence_are_errors_then_ok(ros_env, tmp_path) -> None:  # noqa: ANN001
    pr = Probe()
    statuses = Statuses(pr)
    sim = LoneHandSim(pr, ros_env, tmp_path / "hand_sim.log",
                      f"diagnostics_period:={PERIOD}", f"command_timeout:={TIMEOUT}")
    try:
        sim.wait_ready()

        def commanded_until(cond: Any, timeout: float) -> bool:
            end = time.monotonic() + timeout
            while time.monotonic() < end:
                sim.step(5)
                if cond():
                    return True
            return False

        sim.step(50)
        # 1. no command: the watchdog trips after command_timeout and holds the joints
        t_quiet = time.monotonic()
        assert pr.spin_until(lambda: statuses.first_after(t_quiet, ERROR_LEVEL,
                                                          "watchdog_hold"), 20), \
            f"no ERROR status while the watchdog holds: {[s.message for _, s in statuses.seen]}"
        held = statuses.first_after(t_quiet, ERROR_LEVEL, "watchdog_hold")
        values = {kv.key: kv.value for kv in held.values}
        assert values["active_fallback_names"] == "watchdog_hold"
        assert int(values["watchdog_trips"]) == 1
        assert held.hardware_id == hand_by_name("thesis").name == "thesis_hand4"
        print(f"watchdog hold: level {statuses.level(held)}, {held.message!r}, "
              f"hardware_id {held.hardware_id!r}")
        # 2. commands back: the hold ends, the next reports are OK
        t_back = time.monotonic()
        assert commanded_until(lambda: statuses.first_after(t_back + PERIOD, OK_LEVEL), 20), \
            "the status did not return to OK with commands back"
        ok = statuses.first_after(t_back + PERIOD, OK_LEVEL)
        assert {kv.key: kv.value for kv in ok.values}["active_fallbacks"] == "0"
        # 3. a divergence: reported once as ERROR, then OK (the state was restored)
        sim.diverge()
        t_div = time.monotonic()
        assert commanded_until(lambda: statuses.first_after(t_div, ERROR_LEVEL, "divergence"),
                               20), "no ERROR status after the divergence"
        div = statuses.first_after(t_div, ERROR_LEVEL, "divergence")
        t_err = next(t for t, st in statuses.seen if st is div)
        assert {kv.key: kv.value for kv in div.values}["event:divergence"] == "1"
        assert commanded_until(lambda: statuses.first_after(t_err + 1e-6, OK_LEVEL), 20), \
            "the status did not return to OK after the divergence"
        print(f"divergence: level {statuses.level(div)}, {div.message!r}; then OK")
        assert sim.proc.poll() is None
    finally:
        sim.stop()
        pr.close()
