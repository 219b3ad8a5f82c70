"""What ``bag_recorder`` records and how it matches each topic's publishers (rosbag2's rules:
a latched topic is read latched, a best-effort one best-effort), without ROS imports."""
from __future__ import annotations

from dataclasses import dataclass, field

from semantic_vtr.core.params import param

__all__ = ['RecordConfig', 'DEFAULT_TOPICS', 'subscription_qos']

# the graph's outputs and what they were computed from, without the images (large): enough
# for RViz/Foxglove, `semantic-vtr bag tf` and evo
DEFAULT_TOPICS = (
    '/tf', '/tf_static', '/clock', '/odom', '/cmd_vel', '/ground_truth/pose',
    '/camera/camera_info', '/detections', '/detections/vision', '/slam/pose', '/slam/keyframes',
    '/slam/status', '/semantic_map', '/semantic_map/objects', '/semantic_map/markers',
    '/vtr/relocalization', '/vtr/pose', '/vtr/base_pose', '/vtr/route', '/vtr/objects',
    '/vtr/map_markers', '/vtr/goal', '/vtr/status')


@dataclass(frozen=True)
class RecordConfig:
    """``bag_recorder``'s parameters."""

    bag: str = field(default='', metadata=param(
        'Output .mcap file (required; written as <bag>.part, renamed when closed).'))
    topics: tuple[str, ...] = field(default=DEFAULT_TOPICS, metadata=param(
        'Topics to record (each once it has a publisher; images only when listed).'))
    discovery_period_s: float = field(default=0.2, metadata=param(
        'How often to look for publishers of the topics not yet subscribed.', 's',
        (0.01, 10.0)))
    queue_depth: int = field(default=100, metadata=param(
        'Subscription history depth.', 'messages', (1, 10000)))


def subscription_qos(offered: list[tuple[bool, bool]]) -> tuple[bool, bool]:
    """(reliable, transient_local) for a reader of writers offering ``(reliable,
    transient_local)`` each: reliable only if every writer is (a reliable reader does not match
    a best-effort writer), transient-local only if every writer is (likewise)."""
    if not offered:
        return True, False
    return all(r for r, _ in offered), all(t for _, t in offered)
