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

    def command(self, x: float, y: float, yaw: float) -> tuple[float, float]:
        wp = self.waypoints
        p = np.array([x, y])
        if np.linalg.norm(wp[-1] - p) < self.goal_tolerance_m or self.done:
            self.done = True
            return 0.0, 0.0
        # advance the segment when the projection passes its end
        while self._segment < len(wp) - 2:
            a, b = wp[self._segment], wp[self._segment + 1]
            t = np.dot(p - a, b - a) / max(np.dot(b - a, b - a), 1e-12)
            if t < 1.0:
                break
            self._segment += 1
        a, b = wp[self._segment], wp[self._segment + 1]
        d = b - a
        t = float(np.clip(np.dot(p - a, d) / max(np.dot(d, d), 1e-12), 0.0, 1.0))
        # look-ahead point along the polyline
        remaining = self.lookahead_m
        seg, s = self._segment, t * np.linalg.norm(d)
        target = wp[-1]
        while seg < len(wp) - 1:
            length = float(np.linalg.norm(wp[seg + 1] - wp[seg]))
            if s + remaining <= length:
                target = wp[seg] + (wp[seg + 1] - wp[seg]) * (s + remaining) / max(length, 1e-12)
                break
            remaining -= length - s
            seg, s = seg + 1, 0.0
        heading = math.atan2(target[1] - y, target[0] - x)
        err = float(wrap_angle(heading - yaw))
        w = max(-self.max_turn_rps, min(self.max_turn_rps, 2.0 * err))
        v = self.speed_mps * max(0.0, math.cos(err)) ** 4
        dist_goal = float(np.linalg.norm(wp[-1] - p))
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
