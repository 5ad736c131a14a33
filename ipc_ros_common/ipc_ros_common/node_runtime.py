"""The process entry point, the spin loop and parameter descriptors of the IPC nodes."""

from __future__ import annotations

import contextlib
import gc
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.task import Future

from ipc_core.errors import IpcError
from ipc_core.io.input_checks import OK, CheckResult


def descriptor(text: str, *, read_only: bool = False, lo: float | None = None,
               hi: float | None = None) -> ParameterDescriptor:
    """A parameter descriptor, with a floating-point range when ``lo`` is given."""
    d = ParameterDescriptor(description=text, read_only=read_only)
    if lo is not None:
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    return d


def spin(executor: Any, future: Any = None) -> None:
    """Spin until ``future`` is done or the context shuts down (SIGINT/SIGTERM).

    This build's EventsExecutor busy-waits and misses the shutdown when spun without a
    timeout, so it is spun in 0.5 s slices.
    """
    future = future if future is not None else Future()
    while rclpy.ok() and not future.done():
        try:
            executor.spin_until_future_complete(future, timeout_sec=0.5)
        except RuntimeError:
            # the EventsExecutor's binding can raise ("Unable to convert call argument")
            # while a signal shuts the context down: that is the end of the spin
            if rclpy.ok() and not future.done():
                raise
            return


def default_executor() -> Any:
    from rclpy.experimental import EventsExecutor
    return EventsExecutor()


@contextlib.contextmanager
def _profiled(name: str) -> Iterator[None]:
    """With IPC_PROFILE_DIR set, cProfile the spin and write ``<dir>/<name>.prof``.

    For finding where a node's time goes inside the running graph (``python -m pstats``).
    """
    out = os.environ.get("IPC_PROFILE_DIR")
    if not out:
        yield
        return
    import cProfile
    # thread CPU time, not wall time: waiting for a message or the CPU is not cost
    prof = cProfile.Profile(time.thread_time) if os.environ.get("IPC_PROFILE_CPU") \
        else cProfile.Profile()
    prof.enable()
    try:
        yield
    finally:
        prof.disable()
        os.makedirs(out, exist_ok=True)
        prof.dump_stats(os.path.join(out, f"{name}.prof"))


RT_PRIORITY_MAX = 99


class SubscriberWatch:
    """Whether a publisher has matched subscriptions, kept by its ``matched`` event.

    A message published on a volatile topic nobody subscribes reaches nobody, so the
    per-tick diagnostics are built and published only while :attr:`any` is true: at
    1.5 kHz in lockstep, building and writing them costs the processes CPU that the
    2-core machine needs for the cycle itself. The count changes in the DDS match callback;
    while it is 0, :attr:`any` also asks the middleware for the publisher's matched count,
    at its first evaluation and then every :attr:`POLL_EVERY` th: the event reaches the node
    through its executor, after the match, and a message published in between (a
    recorder's state 0) would otherwise not be sent. Asking on every tick would cost each
    ungated topic a few microseconds per cycle for a lag that only matters at the match.

    Args:
        publisher: the watched publisher (None: the event count alone).
    """

    POLL_EVERY = 50

    def __init__(self, publisher: Any = None) -> None:
        self.count = 0
        self.publisher = publisher
        self._until_poll = 0

    @property
    def any(self) -> bool:
        if self.count > 0:
            return True
        pub = self.publisher
        if pub is None:
            return False
        self._until_poll -= 1
        if self._until_poll > 0:
            return False
        self._until_poll = self.POLL_EVERY
        return bool(pub.get_subscription_count() > 0)

    def matched(self, status: Any) -> None:
        self.count = int(status.current_count)


def watched_publisher(node: Any, msg_type: Any, topic: str,
                      qos: Any) -> tuple[Any, SubscriberWatch]:
    """``node.create_publisher`` with a :class:`SubscriberWatch` of its subscriptions."""
    from rclpy.event_handler import PublisherEventCallbacks

    watch = SubscriberWatch()
    pub = node.create_publisher(msg_type, topic, qos,
                                event_callbacks=PublisherEventCallbacks(matched=watch.matched))
    watch.publisher = pub
    return pub, watch


def diagnostic_name(node: Any) -> str:
    """The DiagnosticStatus name of ``node``: its name, under its namespace when it has one
    (``left/hand_sim``), so that two graphs in one domain report apart."""
    return node.get_fully_qualified_name().lstrip("/")


def publish_health(node: Any, publisher: Any, health: Any, hardware_id: str,
                   extra: dict[str, object]) -> None:
    """One DiagnosticStatus of ``node`` on /diagnostics.

    Level, message and values are ``ipc_core.io.health.Health.status`` (where the level of
    each fallback and event is decided, for every node alike); ``hardware_id`` names the
    hand (its description's name), as diagnostic_updater's ``setHardwareID`` does."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    level, message, kv = health.status(extra)
    arr = DiagnosticArray()
    arr.header.stamp = node.get_clock().now().to_msg()
    arr.status = [DiagnosticStatus(level=bytes([level]), name=diagnostic_name(node),
                                   message=message, hardware_id=hardware_id,
                                   values=[KeyValue(key=k, value=v) for k, v in kv])]
    publisher.publish(arr)


def deserialize_or_reason(raw: bytes, msg_type: Any) -> tuple[Any, CheckResult]:
    """(message, OK) from serialized bytes, or (None, the rejection) when they do not
    deserialize: the general path of a raw subscription whose fast decoder declined."""
    from rclpy.serialization import deserialize_message

    try:
        return deserialize_message(raw, msg_type), OK
    except Exception as exc:  # noqa: BLE001 - whatever the middleware's reason
        return None, CheckResult.bad("message", f"{len(raw)} bytes",
                                     f"does not deserialize ({exc})")


def rt_priority_descriptor() -> ParameterDescriptor:
    """The ``rt_priority`` parameter of the nodes on the lockstep critical path."""
    return ParameterDescriptor(
        description="SCHED_FIFO priority of every thread of this process once it is set up "
                    "(0 = normal scheduling; needs root, CAP_SYS_NICE or an rtprio limit). "
                    "Like ros2_control's update loop: the woken control process preempts "
                    "whatever else runs, instead of waiting for a time slice",
        read_only=True,
        integer_range=[IntegerRange(from_value=0, to_value=RT_PRIORITY_MAX, step=1)])


def set_realtime_priority(priority: int) -> str:
    """SCHED_FIFO ``priority`` for every thread of this process (DDS threads included,
    they carry the messages); returns what happened, for the log.

    Called after start-up, so imports, model building and kernel loading run at normal
    priority. Refused (EPERM) without the privilege: the process then keeps normal
    scheduling and the text says so.
    """
    if priority <= 0:
        return "normal scheduling"
    if not hasattr(os, "sched_setscheduler"):
        return "normal scheduling (SCHED_FIFO is not available on this system)"
    param = os.sched_param(min(int(priority), RT_PRIORITY_MAX))
    done, failed = 0, ""
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        tids = [0]
    for tid in tids:
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
            done += 1
        except ProcessLookupError:  # a thread that just ended
            continue
        except OSError as exc:
            failed = f"{exc.strerror or exc}"
            break
    if failed:
        return (f"normal scheduling: SCHED_FIFO {priority} refused ({failed}); grant it with "
                "root, CAP_SYS_NICE or an rtprio limit, or set rt_priority 0")
    return f"SCHED_FIFO priority {priority} on {done} threads"


TEARDOWN_BOUND_S = 8.0  # [wall s] the longest a node may take to end once it is asked to


class TeardownWatchdog:
    """Ends the process with its exit code when its teardown outlasts :data:`TEARDOWN_BOUND_S`.

    Once a node is done (its spin ended, a signal came, or its context was shut down), what
    is left is middleware teardown: destroying the DDS entities and the participant. That
    has hung in this rclpy/rmw build a few times in hundreds of runs (an executor or a DDS
    listener thread holding a lock at exit), until the launcher's SIGKILL turned a finished
    run into a failed one. The watchdog is a daemon thread: it waits for the node to be done,
    then gives the teardown the bound, and only then says so on stderr and calls ``os._exit``.
    """

    def __init__(self, name: str, context_ok: Callable[[], bool],
                 bound_s: float = TEARDOWN_BOUND_S) -> None:
        self.name = name
        self.bound_s = bound_s
        self.code = 0
        self._ok = context_ok
        self._ending = threading.Event()
        self._ended = threading.Event()
        threading.Thread(target=self._watch, name="teardown_watchdog", daemon=True).start()

    def ending(self, code: int = 0) -> None:
        """The node is done: from now on its teardown is timed."""
        self.code = code
        self._ending.set()

    def ended(self) -> None:
        """The teardown is complete: the process ends the normal way."""
        self._ended.set()

    def _watch(self) -> None:
        while not self._ending.wait(0.2):
            if not self._ok():  # a signal shut the context down; the spin may be stuck
                break
        if self._ended.wait(self.bound_s):
            return
        sys.stderr.write(f"[{self.name}] teardown did not end within {self.bound_s:.0f} s "
                         f"(middleware); exiting with code {self.code}\n")
        with contextlib.suppress(Exception):
            sys.stdout.flush()
            sys.stderr.flush()
        os._exit(self.code)


def run_node(name: str, make_node: Callable[[], Any], args: list[str] | None = None, *,
             make_executor: Callable[[], Any] = default_executor,
             run: Callable[[Any, Any], None] | None = None,
             on_interrupt: Callable[[Any], None] | None = None,
             on_exit: Callable[[Any], None] | None = None,
             on_signal: Callable[[Any, str], None] | None = None) -> int:
    """Init rclpy, build the node, spin it, and shut down cleanly.

    Args:
        name: the node's name, for the configuration-error message.
        make_node: builds the node (may raise IpcError: bad configuration, exit code 2).
        args: command line (default sys.argv).
        make_executor: builds the executor.
        run: spins (node, executor) itself; default: spin until shutdown.
        on_interrupt: called with the node on Ctrl-C / external shutdown.
        on_exit: called with the node before it is destroyed.
        on_signal: called with the node and the signal's name at SIGINT or SIGTERM, while
            the node can still publish (before ``on_exit``). With it, rclpy's own signal
            handlers (which shut the context down at once, so nothing could be published
            any more) are replaced: the first signal ends the spin, ``on_signal`` runs, and
            the node shuts down as usual; a second signal ends the process the default way.
            Only with the default ``run``.

    Returns:
        The process exit code: 0, or 2 on a configuration error.
    """
    argv = args if args is not None else sys.argv
    stop = Future()
    caught: list[str] = []
    if on_signal is not None and run is None:
        from rclpy.signals import SignalHandlerOptions

        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    else:
        on_signal = None
        rclpy.init(args=argv)
    node = None
    executor = None
    code = 0
    watchdog = TeardownWatchdog(name, rclpy.ok)

    def _on_signal(signum: int, _frame: Any) -> None:
        # a flag and a wake-up only: the handler may run in the middle of a callback
        caught.append(signal.Signals(signum).name)
        watchdog.ending()
        signal.signal(signum, signal.default_int_handler if signum == signal.SIGINT
                      else signal.SIG_DFL)
        if not stop.done():
            stop.set_result(True)
        if executor is not None:
            with contextlib.suppress(Exception):
                executor.wake()

    if on_signal is not None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, _on_signal)
    try:
        node = make_node()
        executor = make_executor()
        executor.add_node(node)
        # the objects of the set-up (modules, the model, the node) live as long as the
        # process: out of the collector's generations, a full collection no longer walks
        # them every few seconds, in the middle of a 1.5 kHz lockstep cycle
        gc.collect()
        gc.freeze()
        rt = int(getattr(node, "rt_priority", 0))
        if rt > 0:
            text = set_realtime_priority(rt)
            log = node.get_logger()
            (log.info if text.startswith("SCHED_FIFO") else log.warning)(text)
        with _profiled(name):
            if run is None:
                spin(executor, stop)
            else:
                run(node, executor)
        if caught and on_signal is not None:
            on_signal(node, caught[0])
    except (KeyboardInterrupt, ExternalShutdownException):
        if node is not None and on_interrupt is not None:
            on_interrupt(node)
    except IpcError as exc:
        print(f"[{name}] configuration error: {exc}", file=sys.stderr, flush=True)
        code = 2
    finally:
        watchdog.ending(code)
        if node is not None:
            if on_exit is not None:
                on_exit(node)
            if executor is not None:
                # detach it first, as rclpy.spin does: a controller destroyed while still in
                # its EventsExecutor (DDS unmatch events arriving at teardown) hung until the
                # launcher's SIGKILL once
                with contextlib.suppress(Exception):  # whatever state shutdown left it in
                    executor.remove_node(node)
            node.destroy_node()
        shutdown_quietly()
        watchdog.ended()
    return code


def shutdown_quietly(context: Any = None) -> None:
    """``rclpy.try_shutdown``, which races with rclpy's own SIGINT/SIGTERM handler: the
    handler may shut the context down between try_shutdown's check and its call, and the
    RCLError "rcl_shutdown already called" then made a node stopped by the launcher exit
    with an error (seen once in a benchmark run). That case is a clean shutdown."""
    from rclpy.impl.implementation_singleton import rclpy_implementation as _impl

    try:
        rclpy.try_shutdown(context=context)
    except _impl.RCLError as exc:
        if "already called" not in str(exc):
            raise
