"""node_runtime.shutdown_quietly: the SIGINT race of rclpy.try_shutdown is a clean exit."""

from __future__ import annotations

import pytest


def test_shutdown_already_done_by_the_signal_handler_is_clean(
        monkeypatch: pytest.MonkeyPatch) -> None:
    import rclpy
    from rclpy.impl.implementation_singleton import rclpy_implementation as impl

    from ipc_ros_common import node_runtime

    def raced(context: object = None) -> None:  # the handler won between check and call
        raise impl.RCLError("failed to shutdown: rcl_shutdown already called on the given "
                            "context, at /project/src/rcl/init.c:333")

    monkeypatch.setattr(rclpy, "try_shutdown", raced)
    node_runtime.shutdown_quietly()  # no exception

    def broken(context: object = None) -> None:
        raise impl.RCLError("failed to shutdown: something else")

    monkeypatch.setattr(rclpy, "try_shutdown", broken)
    with pytest.raises(impl.RCLError):
        node_runtime.shutdown_quietly()


_WATCHED = """
import sys, time
from ipc_ros_common.node_runtime import TeardownWatchdog
ok = [True]
w = TeardownWatchdog("probe", lambda: ok[0], bound_s=0.5)
mode = sys.argv[1]
if mode == "hang":          # done, then a teardown that never returns
    w.ending(0)
    time.sleep(60)
elif mode == "signal":      # the context went down (a signal) while the spin is stuck
    ok[0] = False
    time.sleep(60)
else:                       # a teardown that completes: the normal exit, code 3
    w.ending(3)
    w.ended()
    time.sleep(1.0)
    sys.exit(3)
"""


@pytest.mark.parametrize(("mode", "code", "said"), [("hang", 0, True), ("signal", 0, True),
                                                    ("clean", 3, False)])
def test_teardown_watchdog_ends_a_hung_teardown_only(mode: str, code: int, said: bool) -> None:
    import subprocess
    import sys

    # a teardown the watchdog does not end sleeps 60 s: the 30 s bound of the wait raises
    out = subprocess.run([sys.executable, "-c", _WATCHED, mode], capture_output=True,
                         text=True, timeout=30.0, check=False)
    assert out.returncode == code, out.stderr
    assert ("teardown did not end within" in out.stderr) == said, out.stderr


class _RaisingExecutor:
    """An executor whose spin raises as this build's EventsExecutor binding can while a
    signal shuts the context down."""

    def __init__(self) -> None:
        self.calls = 0

    def spin_until_future_complete(self, _future: object, timeout_sec: float) -> None:
        self.calls += 1
        raise RuntimeError("Unable to convert call argument '0' to Python object")


@pytest.mark.parametrize("context_down", [True, False])
def test_spin_ends_on_the_bindings_error_only_once_the_context_is_down(
        monkeypatch: pytest.MonkeyPatch, context_down: bool) -> None:
    from ipc_ros_common import node_runtime

    state = {"ok": True}
    ex = _RaisingExecutor()

    def ok() -> bool:  # up for the loop's check; down (or not) when the error is judged
        up = state["ok"]
        state["ok"] = not context_down
        return up
    monkeypatch.setattr(node_runtime.rclpy, "ok", ok)
    if context_down:
        node_runtime.spin(ex)  # the end of the spin, as ExternalShutdownException would be
        assert ex.calls == 1
    else:
        with pytest.raises(RuntimeError, match="convert call argument"):
            node_runtime.spin(ex)  # a real error while running is not swallowed


def test_stop_all_kills_only_a_node_that_ignores_sigint_and_names_it() -> None:
    import subprocess
    import sys

    from ipc_bringup.graph import _stop_all

    stubborn = subprocess.Popen([sys.executable, "-c", "import signal, time; "
                                 "signal.signal(signal.SIGINT, signal.SIG_IGN); "
                                 "print('up', flush=True); time.sleep(30)"],
                                stdout=subprocess.PIPE)
    polite = subprocess.Popen([sys.executable, "-c", "import time; print('up', flush=True); "
                               "time.sleep(30)"], stdout=subprocess.PIPE)
    for p in (stubborn, polite):  # both past start-up, their handlers installed
        assert p.stdout is not None and p.stdout.readline().strip() == b"up"
    killed = _stop_all({"stubborn": stubborn, "polite": polite}, grace=2.0)
    assert killed == ["stubborn"]
    assert stubborn.returncode == -9 and polite.returncode != -9
