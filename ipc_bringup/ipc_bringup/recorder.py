"""Raw-CDR recorder of ROS topics into a rosbag2 bag (MCAP storage, metadata version 9).

The bag is written with the rosbags library from the serialized messages the recorder's
subscriptions receive (``raw=True``), so nothing is deserialized on the way. As rosbag2
does, each topic's metadata carries the QoS profiles its publishers offer
(``offered_qos_profiles``, from the DDS discovery data), and the bag's ``custom_data``
says what was run.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import subprocess
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any


def message_class(msgtype: str) -> Any:
    """The rclpy message class of a type name such as ``sensor_msgs/msg/JointState``."""
    pkg, _, cls = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), cls)


def code_revision() -> str:
    """``git describe --always --dirty`` of the checkout this package runs from, else
    ``ipc_bringup <version>`` of the installed package (``unknown`` without either)."""
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty"],
                             cwd=Path(__file__).resolve().parent, capture_output=True,
                             text=True, timeout=10.0, check=False)
        if out.returncode == 0 and out.stdout.strip():
            return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass  # no git, or not a checkout: the package version says what ran
    try:
        return f"ipc_bringup {importlib.metadata.version('ipc_bringup')}"
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def bag_qos(profile: Any) -> Any:
    """An rclpy ``QoSProfile`` (as discovery reports it) as a rosbags ``Qos``.

    The policy enums of rclpy and rosbags share their values (both are rmw's); a value
    rosbags does not know becomes UNKNOWN.
    """
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    def policy(enum: Any, value: Any) -> Any:
        try:
            return enum(int(value))
        except ValueError:
            return enum.UNKNOWN

    def duration(d: Any) -> Any:
        sec, nsec = divmod(int(d.nanoseconds), 1_000_000_000)
        return QosTime(sec, nsec)

    return Qos(history=policy(QosHistory, profile.history), depth=int(profile.depth),
               reliability=policy(QosReliability, profile.reliability),
               durability=policy(QosDurability, profile.durability),
               deadline=duration(profile.deadline), lifespan=duration(profile.lifespan),
               liveliness=policy(QosLiveliness, profile.liveliness),
               liveliness_lease_duration=duration(profile.liveliness_lease_duration),
               avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


class Recorder:
    """Records every message of ``topics`` (name -> type) that ``node`` receives into ``path``.

    The subscriptions start at construction; the bag's connections are added by
    :meth:`open_connections` (at the latest by :meth:`close`) with the QoS profiles the
    publishers offer by then. Messages received before are kept and written then, in order.

    Args:
        node: the rclpy node that owns the subscriptions (its executor must spin).
        path: the bag directory to create (its parent is created if missing).
        topics: fully qualified topic name -> message type name.
        custom_data: the bag metadata's ``custom_data`` (string -> string).
    """

    def __init__(self, node: Any, path: str, topics: Mapping[str, str],
                 custom_data: Mapping[str, str] | None = None) -> None:
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        self.writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        for key, value in (custom_data or {}).items():
            self.writer.set_custom_data(key, value)
        self.writer.open()
        self.path = path
        self.node = node
        self.topics = dict(topics)
        self.counts: dict[str, int] = {}
        self.conns: dict[str, Any] = {}
        self.subscriptions: dict[str, Any] = {}
        self._early: list[tuple[str, int, bytes]] = []  # before open_connections
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                         reliability=ReliabilityPolicy.RELIABLE)
        for topic, msgtype in self.topics.items():
            self.counts[topic] = 0
            self.subscriptions[topic] = node.create_subscription(
                message_class(msgtype), topic, self._cb(topic), qos, raw=True)
        self.closed = False

    def offered_qos(self, topic: str) -> list[Any]:
        """The QoS profiles the publishers of ``topic`` known now offer (one per publisher)."""
        return [bag_qos(info.qos_profile)
                for info in self.node.get_publishers_info_by_topic(topic)]

    def unmatched(self) -> list[str]:
        """The topics with a publisher the graph knows that the recorder's subscription has
        not matched yet: its messages from now on would not reach the bag."""
        return [t for t, sub in self.subscriptions.items()
                if sub.get_publisher_count() < self.node.count_publishers(t)]

    def open_connections(self) -> None:
        """Add every topic's connection with its offered QoS profiles; write the messages
        received so far. Call it once the publishers are discovered (idempotent)."""
        if self.conns:
            return
        for topic, msgtype in self.topics.items():
            self.conns[topic] = self.writer.add_connection(
                topic, msgtype, typestore=self.typestore,
                offered_qos_profiles=self.offered_qos(topic))
        early, self._early = self._early, []
        for topic, t_ns, data in early:
            self.writer.write(self.conns[topic], t_ns, data)

    def _cb(self, topic: str) -> Callable[[bytes], None]:
        write = self.writer.write
        conns = self.conns

        def cb(data: bytes) -> None:
            if self.closed:
                return
            conn = conns.get(topic)
            if conn is None:
                self._early.append((topic, time.time_ns(), data))
            else:
                write(conn, time.time_ns(), data)
            self.counts[topic] += 1
        return cb

    def close(self) -> None:
        """Close the bag (writes its metadata); later messages are dropped."""
        if not self.closed:
            self.open_connections()
            self.closed = True
            self.writer.close()
