"""Raw-CDR recorder of ROS topics into a rosbag2 bag (MCAP storage, metadata version 9).

The bag is written with the rosbags library from the serialized messages the recorder's
subscriptions receive (``raw=True``), so nothing is deserialized on the way.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any


def message_class(msgtype: str) -> Any:
    """The rclpy message class of a type name such as ``sensor_msgs/msg/JointState``."""
    pkg, _, cls = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), cls)


class Recorder:
    """Records every message of ``topics`` (name -> type) that ``node`` receives into ``path``.

    Args:
        node: the rclpy node that owns the subscriptions (its executor must spin).
        path: the bag directory to create (its parent is created if missing).
        topics: topic name -> message type name.
    """

    def __init__(self, node: Any, path: str, topics: Mapping[str, str]) -> None:
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        self.writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.path = path
        self.counts: dict[str, int] = {}
        self.conns: dict[str, Any] = {}
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                         reliability=ReliabilityPolicy.RELIABLE)
        for topic, msgtype in topics.items():
            self.conns[topic] = self.writer.add_connection(topic, msgtype,
                                                           typestore=self.typestore)
            self.counts[topic] = 0
            node.create_subscription(message_class(msgtype), topic, self._cb(topic), qos,
                                     raw=True)
        self.closed = False

    def _cb(self, topic: str) -> Callable[[bytes], None]:
        conn = self.conns[topic]
        write = self.writer.write

        def cb(data: bytes) -> None:
            if not self.closed:
                write(conn, time.time_ns(), data)
                self.counts[topic] += 1
        return cb

    def close(self) -> None:
        """Close the bag (writes its metadata); later messages are dropped."""
        if not self.closed:
            self.closed = True
            self.writer.close()
