"""``bag_player``: replay an MCAP bag (or rosbag2 directory) onto DDS, with ``/clock``.

Parameters: :class:`~semantic_vtr.io.playback.PlaybackConfig` (``config/bag_player.yaml``).

Messages are published as the recorded CDR bytes (``publish`` of raw bytes), so what arrives is
bit-identical to what was recorded.
"""
from __future__ import annotations

import threading
import time
from typing import Any

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from semantic_vtr.conversions import ns_to_stamp
from semantic_vtr.errors import BagError
from semantic_vtr.io.bag import BagReader, msg_class
from semantic_vtr.io.playback import PlaybackConfig, PlaybackSchedule
from semantic_vtr.nodes.common import declare_config, GuardedCallbacks, reliable_qos, run_node

__all__ = ['BagPlayer', 'main']


class BagPlayer(GuardedCallbacks, Node):
    """Publishes a bag's messages with their original timing (scaled by ``rate``)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('bag_player', **kwargs)
        c: PlaybackConfig = declare_config(self, PlaybackConfig)
        self.config = c
        self.bag_path, self.rate, self.start_offset_s, self.loop = \
            c.bag, c.rate, c.start_offset_s, c.loop
        self.publish_clock, self.clock_hz = c.publish_clock, c.clock_hz
        self.wait_for_subscribers_s = c.wait_for_subscribers_s
        self.shutdown_when_done = c.shutdown_when_done
        if not self.bag_path:
            raise BagError('parameter bag is empty: give the path of a bag to play')
        self.reader = BagReader(self.bag_path)
        selected = [t for t in c.topics if t]
        self.topics = selected or sorted(self.reader.topics)
        self.reader.check_topics(self.topics)
        self.reader.check_types(self.topics)
        qos: QoSProfile = reliable_qos(c.queue_depth)
        if c.reliability == 'best_effort':
            qos.reliability = ReliabilityPolicy.BEST_EFFORT
        self._pubs = {t: self.create_publisher(msg_class(self.reader.topics[t].typename), t, qos)
                      for t in self.topics}
        self._clock_pub = self.create_publisher(Clock, '/clock', 10) if self.publish_clock \
            else None
        self.finished = threading.Event()
        self.published = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._play, name='bag_player', daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ playback thread
    def _wait_for_subscribers(self) -> None:
        deadline = time.monotonic() + self.wait_for_subscribers_s
        while time.monotonic() < deadline and not self._stop.is_set():
            if all(p.get_subscription_count() > 0 for p in self._pubs.values()):
                return
            self._stop.wait(0.02)
        if not self._stop.is_set() and self.wait_for_subscribers_s > 0:
            self.get_logger().warning('not every topic has a subscriber; playing anyway')

    def _publish_clock(self, bag_ns: int) -> None:
        if self._clock_pub is not None:
            self._clock_pub.publish(Clock(clock=ns_to_stamp(bag_ns)))

    def _play(self) -> None:
        try:
            self._wait_for_subscribers()
            start_ns = self.reader.info.start_ns
            if start_ns is None:
                self.get_logger().warning('bag is empty')
                return
            while not self._stop.is_set():
                self._play_once(PlaybackSchedule(start_ns, self.rate, self.start_offset_s))
                if not self.loop:
                    break
            self.get_logger().info(f'playback finished: {self.published} messages')
        except BagError as err:
            self.get_logger().error(f'playback stopped: {err}')
        except Exception as err:  # the context was shut down under us
            if rclpy.ok(context=self.context):
                self.get_logger().error(f'playback failed: {type(err).__name__}: {err}')
        finally:
            self.finished.set()
            if self.shutdown_when_done and rclpy.ok(context=self.context):
                rclpy.try_shutdown(context=self.context)

    def _play_once(self, schedule: PlaybackSchedule) -> None:
        t0 = time.monotonic()
        clock_period = 1.0 / self.clock_hz
        for message in self.reader.messages(self.topics, start_ns=schedule.first_ns):
            due = t0 + schedule.delay_s(message.log_time_ns)
            while not self._stop.is_set():
                now = time.monotonic()
                if now >= due:
                    break
                self._publish_clock(schedule.bag_time_ns(now - t0))
                self._stop.wait(min(clock_period, due - now))
            if self._stop.is_set():
                return
            self._publish_clock(message.log_time_ns)
            self._pubs[message.topic].publish(message.data)
            self.published += 1

    def destroy_node(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=2.0)
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    run_node(BagPlayer, args)


if __name__ == '__main__':
    main()
