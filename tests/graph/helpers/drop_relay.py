"""A lossy link for the graph tests: relays joint states and drops a seeded fraction.

An rclpy node in its own process, with one subscription and one publisher and nothing else
(the test's probe records five 1 kHz topics in one Python executor: relaying there put
that executor's backlog, up to 0.5 s, on the controller's critical path, which a lossy
network does not). Both ends are KEEP_LAST with a small depth, as the project's joint
states are (``ipc_ros_common.qos``): a relay that falls behind drops old states rather
than delivering them late. ``--rt-priority`` runs it at SCHED_FIFO like the nodes it sits
between at speed 1.0 (a best effort: refused without the privilege).

It runs until SIGINT/SIGTERM and then writes ``{"in": n, "out": m}`` to ``--out`` (JSON).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

import numpy as np


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--in-topic", required=True)
    ap.add_argument("--out-topic", required=True)
    ap.add_argument("--drop", type=float, default=0.2, help="fraction dropped, seeded")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rt-priority", type=int, default=0)
    ap.add_argument("--out", required=True, help="JSON counts written at exit")
    args = ap.parse_args(argv)

    import rclpy
    from sensor_msgs.msg import JointState

    from ipc_ros_common.node_runtime import default_executor, set_realtime_priority, spin
    from ipc_ros_common.qos import control_publisher, sensor_input

    rclpy.init(args=None)  # SIGINT/SIGTERM shut the context down: spin() returns
    node = rclpy.create_node("drop_relay")
    if args.rt_priority > 0:
        print(set_realtime_priority(args.rt_priority), flush=True)
    rng = np.random.default_rng(args.seed)
    counts = {"in": 0, "out": 0}
    pub = node.create_publisher(JointState, args.out_topic, control_publisher())

    def on_state(raw: Any) -> None:
        counts["in"] += 1
        if rng.random() >= args.drop:
            counts["out"] += 1
            pub.publish(raw)

    node.create_subscription(JointState, args.in_topic, on_state, sensor_input(True),
                             raw=True)
    executor = default_executor()
    executor.add_node(node)
    try:
        spin(executor)
    except KeyboardInterrupt:  # rclpy's handler chains to Python's after the shutdown
        pass
    finally:
        with open(args.out, "w", encoding="utf-8") as fh:
            json.dump(counts, fh)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
