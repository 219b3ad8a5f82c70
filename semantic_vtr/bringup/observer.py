"""What the bringup and the benchmarks know of a running graph: only what its topics say.

:class:`GraphObserver` subscribes to the graph's status and output topics (``vtr/status``,
``vtr/relocalization``, ``semantic_map``, ``slam/status``, ``cmd_vel``, ``vtr/pose``) and
keeps the newest of each, with when it arrived, thread-safe. The bringup decides from it when a
repeat is over; the graph benchmark measures latencies with it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import threading
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist
from rclpy.node import Node
from std_msgs.msg import Bool, String

from semantic_vtr import conversions as cv
from semantic_vtr.core.schemas import RelocalizationMessage
from semantic_vtr.errors import SchemaError
from semantic_vtr.nodes.common import latched_qos, reliable_qos

__all__ = ['GraphObserver', 'Observed']


@dataclass
class Observed:
    """The graph as its topics tell it."""

    follower_state: str = ''
    follower_reason: str = ''
    relocalisation: str = ''  # 'STATE: reason'
    relocalised_stamp_ns: int | None = None  # the first RELOCALISED result's map stamp
    objects: int = 0  # in the newest live map
    slam: dict[str, str] = field(default_factory=dict)  # the newest slam/status values
    # (sent, v, w): when the follower published it (DDS source time, the system clock [ns])
    cmd_vel: list[tuple[int, float, float]] = field(default_factory=list)
    # (sent, stamp): when the relocaliser published a vtr/pose (DDS source time) of a stamp
    poses: list[tuple[int, int]] = field(default_factory=list)
    slam_poses: list[tuple[int, int]] = field(default_factory=list)  # (sent, stamp) slam/pose
    states: list[tuple[int, str]] = field(default_factory=list)  # (arrival, state) on change
    counts: dict[str, int] = field(default_factory=dict)  # messages per topic
    mapper_frames: int = 0  # frames the mapper has processed (its live map's stats)


class GraphObserver(Node):
    """Subscribes to the graph's topics and keeps what they say (see :class:`Observed`)."""

    def __init__(self, keep_series: bool = False, **kwargs: Any) -> None:
        """``keep_series``: also count what the front-end processed and keep when ``cmd_vel``
        and ``vtr/pose`` were published (the real-time benchmark's figures: the DDS source
        timestamps, so that how busy this process is does not enter them)."""
        super().__init__('graph_observer', **kwargs)
        self._lock = threading.Lock()
        self._seen = Observed()
        self.keep_series = keep_series
        self.create_subscription(DiagnosticArray, 'vtr/status', self._on_status,
                                 reliable_qos(50))
        self.create_subscription(String, 'vtr/relocalization', self._on_reloc, latched_qos())
        self.create_subscription(String, 'semantic_map', self._on_map, latched_qos())
        self.create_subscription(DiagnosticArray, 'slam/status', self._on_slam, reliable_qos(50))
        if keep_series:
            self.create_subscription(Twist, 'cmd_vel', self._on_cmd, reliable_qos(50))
            self.create_subscription(PoseStamped, 'vtr/pose', self._on_pose, reliable_qos(50))
            self.create_subscription(PoseStamped, 'slam/pose', self._on_slam_pose,
                                     reliable_qos(50))
            for topic, kind in (('slam/tracking', Bool),
                                ('detections', String)):  # what the front-end processed
                self.create_subscription(kind, topic, lambda _m, t=topic: self._count(t),
                                         reliable_qos(50))

    @property
    def seen(self) -> Observed:
        """A snapshot."""
        with self._lock:
            s = self._seen
            return Observed(s.follower_state, s.follower_reason, s.relocalisation,
                            s.relocalised_stamp_ns, s.objects, dict(s.slam), list(s.cmd_vel),
                            list(s.poses), list(s.slam_poses), list(s.states),
                            dict(s.counts), s.mapper_frames)

    def _count(self, topic: str) -> None:
        with self._lock:
            self._seen.counts[topic] = self._seen.counts.get(topic, 0) + 1

    def _on_status(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            values = {kv.key: kv.value for kv in st.values}
            with self._lock:
                state = values.get('state', '')
                if state != self._seen.follower_state:
                    self._seen.states.append((time.monotonic_ns(), state))
                self._seen.follower_state = state
                self._seen.follower_reason = values.get('reason', '')

    def _on_reloc(self, msg: String) -> None:
        try:
            r = RelocalizationMessage.from_json(msg.data)
        except SchemaError:
            return
        self._count('vtr/relocalization')
        with self._lock:
            self._seen.relocalisation = f'{r.state}: {r.reason}'
            if r.state == 'RELOCALISED' and self._seen.relocalised_stamp_ns is None:
                self._seen.relocalised_stamp_ns = r.stamp_ns

    def _on_map(self, msg: String) -> None:
        try:
            live = cv.msg_to_semantic_map(msg)
        except SchemaError:
            return
        self._count('semantic_map')
        frames = live.extras.get('stats', {}).get('frames', 0) \
            if isinstance(live.extras.get('stats'), dict) else 0
        with self._lock:
            self._seen.objects = len(live.objects)
            self._seen.mapper_frames = int(frames) if isinstance(frames, int) else 0

    def _on_slam(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            with self._lock:
                self._seen.slam = {kv.key: kv.value for kv in st.values}

    def _on_cmd(self, msg: Twist, info: dict[str, Any]) -> None:
        self._count('cmd_vel')
        with self._lock:
            self._seen.cmd_vel.append((int(info['source_timestamp']), msg.linear.x,
                                       msg.angular.z))

    def _on_pose(self, msg: PoseStamped, info: dict[str, Any]) -> None:
        self._count('vtr/pose')
        with self._lock:
            self._seen.poses.append((int(info['source_timestamp']),
                                     cv.stamp_to_ns(msg.header.stamp)))

    def _on_slam_pose(self, msg: PoseStamped, info: dict[str, Any]) -> None:
        self._count('slam/pose')
        with self._lock:
            self._seen.slam_poses.append((int(info['source_timestamp']),
                                          cv.stamp_to_ns(msg.header.stamp)))
