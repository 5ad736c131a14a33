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
