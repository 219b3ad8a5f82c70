"""Scripted drivers on ground truth: the teach operator and the short initial motion of a repeat."""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.geometry import wrap_angle

__all__ = ['WaypointOperator', 'InitialMotion']


@dataclass
class WaypointOperator:
    """Drives a polyline like a careful operator: turn toward the next waypoint, then follow it
    with a pure-pursuit look-ahead, slowing down in turns. ``done`` at the last waypoint.

    After a corner of more than 90 degrees a point on the next segment projects back inside
    the previous one: the robot moves on to the next segment once it is nearer that one, and
    the look-ahead point lies at least half the look-ahead from the robot (taken from the
    projection on the previous segment, it fell on the robot, which then turned in place for
    ever).
    """

    waypoints: NDArray[np.float64]
    speed_mps: float = 0.3
    lookahead_m: float = 0.45
    max_turn_rps: float = 0.8
    goal_tolerance_m: float = 0.08
    done: bool = False
    _segment: int = 0

    def __post_init__(self) -> None:
        self.waypoints = np.asarray(self.waypoints, dtype=np.float64)
        self._lengths = [float(np.linalg.norm(self.waypoints[i + 1] - self.waypoints[i]))
                         for i in range(len(self.waypoints) - 1)]

    @property
    def route_length_m(self) -> float:
        return float(sum(self._lengths))

    def _along(self, p: NDArray[np.float64], seg: int) -> tuple[float, float]:
        """Where ``p`` projects on segment ``seg`` (0..1, not clipped) and how far it is from
        the segment."""
        a, d = self.waypoints[seg], self.waypoints[seg + 1] - self.waypoints[seg]
        t = float(np.dot(p - a, d) / max(float(np.dot(d, d)), 1e-12))
        return t, float(np.linalg.norm(p - (a + min(max(t, 0.0), 1.0) * d)))

    def _progress(self, p: NDArray[np.float64]) -> tuple[int, float]:
        """The segment the robot is on and how far along it: the next one once its projection
        passes the current one's end or, after a corner of more than 90 degrees (where the
        next segment projects back inside this one), once it is nearer the next one."""
        wp = self.waypoints
        while self._segment < len(wp) - 2:
            seg = self._segment
            t, dist = self._along(p, seg)
            sharp = float(np.dot(wp[seg + 1] - wp[seg], wp[seg + 2] - wp[seg + 1])) < 0.0
            if t < 1.0 and not (sharp and self._along(p, seg + 1)[1] < dist):
                break
            self._segment += 1
        t = self._along(p, self._segment)[0]
        return self._segment, min(max(t, 0.0), 1.0) * self._lengths[self._segment]

    def _ahead(self, seg: int, s: float, distance: float) -> NDArray[np.float64]:
        """The route point ``distance`` along the route from ``s`` on segment ``seg``."""
        wp = self.waypoints
        while seg < len(wp) - 1:
            length = self._lengths[seg]
            if s + distance <= length:
                return wp[seg] + (wp[seg + 1] - wp[seg]) * (s + distance) / max(length, 1e-12)
            distance -= length - s
            seg, s = seg + 1, 0.0
        return wp[-1]

    def command(self, x: float, y: float, yaw: float) -> tuple[float, float]:
        wp = self.waypoints
        p = np.array([x, y])
        dist_goal = float(np.linalg.norm(wp[-1] - p))
        if dist_goal < self.goal_tolerance_m or self.done:
            self.done = True
            return 0.0, 0.0
        seg, s = self._progress(p)
        ahead = self.lookahead_m
        target = self._ahead(seg, s, ahead)
        while np.linalg.norm(target - p) < 0.5 * self.lookahead_m and \
                not np.array_equal(target, wp[-1]):
            ahead += 0.05  # (a point on the robot gives no direction)
            target = self._ahead(seg, s, ahead)
        heading = math.atan2(target[1] - y, target[0] - x)
        err = float(wrap_angle(heading - yaw))
        w = max(-self.max_turn_rps, min(self.max_turn_rps, 2.0 * err))
        v = self.speed_mps * max(0.0, math.cos(err)) ** 4
        v = min(v, max(0.05, dist_goal))
        if abs(err) > 0.9:
            v = 0.0
        return v, w


@dataclass
class InitialMotion:
    """The paper's short motion at the start of a repeat run to initialise SLAM and see objects:
    a gentle forward arc (translation for monocular initialisation), then a slow turn in place.
    """

    arc_time_s: float = 2.5
    arc_speed_mps: float = 0.15
    arc_turn_rps: float = 0.25
    turn_time_s: float = 3.0
    turn_rps: float = 0.45

    @property
    def duration_s(self) -> float:
        return self.arc_time_s + self.turn_time_s

    def command(self, t_s: float) -> tuple[float, float]:
        if t_s < self.arc_time_s:
            return self.arc_speed_mps, self.arc_turn_rps
        if t_s < self.duration_s:
            return 0.05, self.turn_rps
        return 0.0, 0.0
