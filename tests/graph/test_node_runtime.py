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
