"""SubscriberWatch: the matched count that gates the diagnostics-only publications, and the
middleware's matched count it asks while the event has not arrived."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

SCRIPT = r'''
import time
import rclpy
from rclpy.experimental import EventsExecutor
from std_msgs.msg import Float64MultiArray
from ipc_ros_common.node_runtime import watched_publisher

rclpy.init()
a, b = rclpy.create_node("watched"), rclpy.create_node("watcher")
ex = EventsExecutor()
ex.add_node(a)
ex.add_node(b)
pub, watch = watched_publisher(a, Float64MultiArray, "/watched_topic", 10)

def settle(want, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end and watch.count != want:
        ex.spin_once(timeout_sec=0.05)
    return watch.count

print("initial", watch.count, watch.any)
got = []
sub = b.create_subscription(Float64MultiArray, "/watched_topic", lambda m: got.append(m), 10)
# matched in the middleware before the executor has delivered the event: any already says so
end = time.monotonic() + 10.0
while time.monotonic() < end and pub.get_subscription_count() == 0:
    time.sleep(0.01)
# within POLL_EVERY evaluations (one a tick) the gate opens without the event
print("matched before its event", watch.count,
      any(watch.any for _ in range(watch.POLL_EVERY)), watch.count)
print("subscribed", settle(1), watch.any)
pub.publish(Float64MultiArray(data=[1.0]))
end = time.monotonic() + 5.0
while time.monotonic() < end and not got:
    ex.spin_once(timeout_sec=0.05)
print("received", len(got))
b.destroy_subscription(sub)
print("unsubscribed", settle(0), watch.any)
'''


def test_watch_follows_the_matched_subscriptions(ros_env: dict[str, str]) -> None:
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=ros_env, capture_output=True,
                         text=True, timeout=60, cwd=REPO)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.split("\n")
    assert "initial 0 False" in lines, out.stdout
    # the event count lags the middleware's match; the gate does not
    assert "matched before its event 0 True 0" in lines, out.stdout
    assert "subscribed 1 True" in lines, out.stdout
    assert "received 1" in lines, out.stdout
    assert "unsubscribed 0 False" in lines, out.stdout
