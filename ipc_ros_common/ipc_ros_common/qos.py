"""The QoS profiles of the graph's control and sensor topics (see docs/interfaces.md).

The joint state and the command are RELIABLE KEEP_LAST. A subscriber that only ever uses
the newest message (the controller's state input, the simulator's command input) keeps
one: a state or a torque that waited behind a newer one is stale, and answering or
applying it would only delay the newer one. The publishers keep a history of
:data:`PUBLISHER_DEPTH` for the reliable readers that must see every message and may fall
behind for a moment (a bag recorder: with ros2_control's depth 10 a loaded machine's
recorder lost messages). Sensor-style inputs take a
best-effort publisher (REP 2003's SensorDataQoS) as a best-effort subscription matches
both kinds of publisher; they are RELIABLE only where every sample counts (lockstep, whose
exact pairing must see each cloud). Every profile can be overridden by the node's
``qos_overrides.<topic>.<publisher|subscription>.<history|depth|reliability>`` parameters
(:data:`OVERRIDES`, rclpy's ``QoSOverridingOptions``).
"""

from __future__ import annotations

from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions

__all__ = ["PUBLISHER_DEPTH", "SENSOR_DEPTH", "control_publisher", "newest_input", "sensor_input",
           "OVERRIDES"]

#: publishers of the joint state and the command, and of the sensor clouds: a reliable
#: reader that falls this many messages behind loses the oldest (never the newest)
PUBLISHER_DEPTH = 100
#: sensor-style subscriptions (normals, contacts, object pose): a few frames of slack
SENSOR_DEPTH = 10


def _profile(depth: int, reliable: bool) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable
                      else ReliabilityPolicy.BEST_EFFORT)


def control_publisher() -> QoSProfile:
    """The joint state and command publishers (and the sensor clouds'): RELIABLE,
    KEEP_LAST :data:`PUBLISHER_DEPTH`; matches reliable and best-effort subscriptions."""
    return _profile(PUBLISHER_DEPTH, True)


def newest_input(reliable: bool) -> QoSProfile:
    """A subscription that uses only the newest message: KEEP_LAST 1.

    Args:
        reliable: RELIABLE (every message counts, lockstep) or BEST_EFFORT (also matches a
            best-effort publisher).
    """
    return _profile(1, reliable)


def sensor_input(reliable: bool) -> QoSProfile:
    """A sensor-style subscription: KEEP_LAST :data:`SENSOR_DEPTH`, RELIABLE or BEST_EFFORT
    (see :func:`newest_input`)."""
    return _profile(SENSOR_DEPTH, reliable)


#: the QoS override parameters a user expects on every such endpoint
OVERRIDES = QoSOverridingOptions.with_default_policies()
