"""Bag replay without ROS: the player's settings, and when each message is due on the wall
clock."""
from __future__ import annotations

from dataclasses import dataclass, field

from semantic_vtr.core.params import param

__all__ = ['PlaybackConfig', 'PlaybackSchedule']


@dataclass(frozen=True)
class PlaybackConfig:
    """``bag_player``'s parameters."""

    bag: str = field(default='', metadata=param(
        'Path of the .mcap file or rosbag2 directory (required).'))
    topics: tuple[str, ...] = field(default=('',), metadata=param(
        'Topics to play (empty: every topic).'))
    rate: float = field(default=1.0, metadata=param('Playback speed factor.', '',
                                                    (0.01, 100.0)))
    start_offset_s: float = field(default=0.0, metadata=param(
        'Skip this much bag time from the start.', 's', (0.0, 1e6)))
    loop: bool = field(default=False, metadata=param('Start again at the end.'))
    publish_clock: bool = field(default=True, metadata=param(
        'Publish rosgraph_msgs/Clock on /clock with the bag time (run the graph with '
        'use_sim_time).'))
    clock_hz: float = field(default=100.0, metadata=param(
        'Rate of /clock between messages.', 'Hz', (1.0, 1000.0)))
    reliability: str = field(default='reliable', metadata=param(
        'QoS reliability of the publishers: reliable matches every subscriber, sensor-data '
        'ones included.', choices=('reliable', 'best_effort')))
    queue_depth: int = field(default=10, metadata=param(
        'Publisher history depth.', 'messages', (1, 1000)))
    wait_for_subscribers_s: float = field(default=0.0, metadata=param(
        'Before playing, wait up to this long until every played topic has a subscriber.',
        's', (0.0, 600.0)))
    shutdown_when_done: bool = field(default=False, metadata=param(
        'Shut the process down when playback ends.'))


@dataclass(frozen=True)
class PlaybackSchedule:
    """Maps bag log times to wall-clock delays from the start of playback.

    Args:
        bag_start_ns: log time of the first message of the bag.
        rate: playback speed factor (> 0; 2.0 plays twice as fast).
        start_offset_s: skip this much bag time from the start.

    >>> s = PlaybackSchedule(bag_start_ns=1_000_000_000, rate=2.0, start_offset_s=1.0)
    >>> s.first_ns
    2000000000
    >>> s.delay_s(4_000_000_000)
    1.0
    """

    bag_start_ns: int
    rate: float = 1.0
    start_offset_s: float = 0.0

    def __post_init__(self) -> None:
        if not self.rate > 0.0:
            raise ValueError(f'playback rate must be > 0, got {self.rate}')
        if self.start_offset_s < 0.0:
            raise ValueError(f'start offset must be >= 0, got {self.start_offset_s}')

    @property
    def first_ns(self) -> int:
        """Log time of the first message that is played."""
        return self.bag_start_ns + int(round(self.start_offset_s * 1e9))

    def delay_s(self, log_time_ns: int) -> float:
        """Seconds after playback start at which a message of this log time is due."""
        return max(0.0, (log_time_ns - self.first_ns) / 1e9 / self.rate)

    def bag_time_ns(self, elapsed_wall_s: float) -> int:
        """Bag time reached after ``elapsed_wall_s`` of playback (for ``/clock``)."""
        return self.first_ns + int(elapsed_wall_s * self.rate * 1e9)
