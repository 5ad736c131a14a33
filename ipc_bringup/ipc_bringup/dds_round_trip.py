"""The floor of a lockstep cycle: two Python ROS 2 processes bouncing one message.

    ros2 run ipc_bringup ipc_dds_round_trip [--count N] [--json]
    python -m ipc_bringup.dds_round_trip [--count N] [--json]

A ping process publishes a 16-double Float64MultiArray (pre-serialized, as the command
is), an echo process publishes it straight back from a raw subscription, and the ping
times the round trip; both use the EventsExecutor and the QoS of the graph. That is the
two hops of a lockstep cycle (state -> controller, command -> hand_sim) with no work at
all, so ``lockstep cycle - round trip`` is what the nodes themselves cost. The last line
of stdout is JSON with the median, mean and p90 in microseconds.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections.abc import Mapping

PING, PONG = "/ipc_round_trip/ping", "/ipc_round_trip/pong"


def _node(name: str):  # noqa: ANN202 - rclpy types stay local to the child processes
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    rclpy.init()
    node = Node(name)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                     reliability=ReliabilityPolicy.RELIABLE)
    ex = EventsExecutor()
    ex.add_node(node)
    return node, ex, qos


def echo(seconds: float) -> None:
    """Publish every ping back as a pong for ``seconds`` (or until SIGTERM)."""
    from rclpy.executors import ExternalShutdownException
    from std_msgs.msg import Float64MultiArray

    node, ex, qos = _node("ipc_round_trip_echo")
    pub = node.create_publisher(Float64MultiArray, PONG, qos)
    node.create_subscription(Float64MultiArray, PING, pub.publish, qos, raw=True)
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:
        return  # round_trip ends the echo with SIGTERM; rclpy's handler shuts it down


def ping(count: int, timeout: float) -> dict[str, float]:
    import array

    import numpy as np
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray

    node, ex, qos = _node("ipc_round_trip_ping")
    payload = serialize_message(Float64MultiArray(data=array.array("d", [0.1] * 16)))
    pub = node.create_publisher(Float64MultiArray, PING, qos)
    rtt: list[int] = []
    sent = [0]

    def on_pong(_raw: bytes) -> None:
        rtt.append(time.perf_counter_ns() - sent[0])
        if len(rtt) < count:
            sent[0] = time.perf_counter_ns()
            pub.publish(payload)

    node.create_subscription(Float64MultiArray, PONG, on_pong, qos, raw=True)
    end = time.monotonic() + timeout
    while (pub.get_subscription_count() < 1 or node.count_publishers(PONG) < 1) \
            and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
    time.sleep(0.5)  # endpoint matching lags the graph counts
    sent[0] = time.perf_counter_ns()
    pub.publish(payload)
    while len(rtt) < count and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.1)
    if len(rtt) < count // 2:
        raise RuntimeError(f"only {len(rtt)} of {count} round trips within {timeout} s")
    r = np.asarray(rtt[len(rtt) // 10:], dtype=float) / 1e3  # skip the warm-up tenth
    return {"median": round(float(np.median(r)), 1), "mean": round(float(r.mean()), 1),
            "p90": round(float(np.percentile(r, 90)), 1), "n": int(r.size)}


def round_trip(count: int = 5000, env: Mapping[str, str] | None = None) -> dict[str, float]:
    """Run echo and ping as two processes; the ping's statistics [us]."""
    env = dict(os.environ if env is None else env)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    timeout = 20.0 + count * 0.005
    me = [sys.executable, "-m", "ipc_bringup.dds_round_trip"]
    echo_p = subprocess.Popen([*me, "--role", "echo", "--seconds", str(timeout + 5.0)],
                              env=env)
    try:
        out = subprocess.run([*me, "--role", "ping", "--count", str(count),
                              "--json"], env=env, capture_output=True, text=True,
                             timeout=timeout + 10.0, check=True)
        return json.loads(out.stdout.strip().splitlines()[-1])
    finally:
        echo_p.terminate()
        try:
            echo_p.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            echo_p.kill()
            echo_p.wait()


def main(argv: list[str] | None = None) -> int:
    """Command line: measure the round trip and print it (the last line is JSON)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--count", type=int, default=5000, help="round trips (default 5000)")
    ap.add_argument("--json", action="store_true", help="print the JSON line only")
    ap.add_argument("--role", choices=("both", "echo", "ping"), default="both",
                    help="both (default): start echo and ping; echo, ping: one side only")
    ap.add_argument("--seconds", type=float, default=60.0,
                    help="how long the echo side runs [s] (default 60)")
    a = ap.parse_args(argv)
    if a.role == "echo":
        echo(a.seconds)
        return 0
    res = ping(a.count, 20.0 + a.count * 0.005) if a.role == "ping" else round_trip(a.count)
    if not a.json:
        print(f"DDS round trip of two Python nodes: median {res['median']} us, mean "
              f"{res['mean']} us, p90 {res['p90']} us ({res['n']} trips)")
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
