"""``bag_recorder``: record topics of the running graph into an MCAP bag (the project's
rosbag2 replacement; ``ros2 bag record`` does the same on a real install).

Parameters: :class:`~semantic_vtr.io.recording.RecordConfig` (``config/bag_recorder.yaml``).
Each topic is subscribed once a publisher of it appears, with its type and a QoS that matches
every publisher (latched topics latched); the messages are written as the CDR bytes that
arrived (ROS 2 schemas, :class:`~semantic_vtr.io.bag.BagWriter`), stamped with the node's clock
(sim time with ``use_sim_time``). The bag is complete when the node is destroyed.
"""
from __future__ import annotations

import threading
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from semantic_vtr.errors import BagError, ConfigError
from semantic_vtr.io.bag import BagWriter, msg_class
from semantic_vtr.io.recording import RecordConfig, subscription_qos
from semantic_vtr.nodes.common import declare_config, GuardedCallbacks, run_node

__all__ = ['BagRecorder', 'main']


class BagRecorder(GuardedCallbacks, Node):
    """Subscribes the configured topics as they appear and writes what arrives."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('bag_recorder', **kwargs)
        self.config: RecordConfig = declare_config(self, RecordConfig)
        if not self.config.bag:
            raise ConfigError('parameter bag is empty: give the .mcap file to write')
        self.bag = BagWriter(self.config.bag)
        self._lock = threading.Lock()
        self._subs: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self._wanted = [self.resolve_topic_name(t) for t in self.config.topics if t]
        self.create_timer(self.config.discovery_period_s, self._discover)
        self._discover()

    def _discover(self) -> None:
        types = dict(self.get_topic_names_and_types())
        for topic in self._wanted:
            if topic in self._subs or topic not in types:
                continue
            typename = types[topic][0]
            try:
                cls = msg_class(typename)
            except BagError as err:
                self.get_logger().warning(f'not recording {topic}: {err}', once=True)
                self._subs[topic] = None
                continue
            infos = self.get_publishers_info_by_topic(topic)
            reliable, latched = subscription_qos([
                (i.qos_profile.reliability == ReliabilityPolicy.RELIABLE,
                 i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL) for i in infos])
            qos = QoSProfile(depth=self.config.queue_depth)
            qos.reliability = ReliabilityPolicy.RELIABLE if reliable else \
                ReliabilityPolicy.BEST_EFFORT
            qos.durability = DurabilityPolicy.TRANSIENT_LOCAL if latched else \
                DurabilityPolicy.VOLATILE
            self._subs[topic] = self.create_subscription(
                cls, topic, lambda data, t=topic, n=typename: self._write(t, n, data), qos,
                raw=True)
            self.get_logger().info(f'recording {topic} ({typename})')

    def _write(self, topic: str, typename: str, data: bytes) -> None:
        with self._lock:
            if self.bag is None:
                return
            self.bag.write(topic, self.get_clock().now().nanoseconds, data, typename)
            self.counts[topic] = self.counts.get(topic, 0) + 1

    def close(self) -> str:
        """Finish the bag (idempotent); its path."""
        with self._lock:
            if self.bag is None:
                return ''
            path = str(self.bag.close())
            self.bag = None
        self.get_logger().info(f'wrote {path}: {sum(self.counts.values())} messages on '
                               f'{len(self.counts)} topics')
        return path

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    run_node(BagRecorder, args)


if __name__ == '__main__':
    main()
