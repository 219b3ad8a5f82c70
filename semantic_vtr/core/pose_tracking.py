"""The robot's pose in the teach map between relocalisations: a fix carried by wheel odometry.

A relocalisation gives the pose as ``T * slam_pose``; monocular SLAM's scale drifts while the
robot drives (it was seen to shrink the repeat map's motion by 40 % over a few metres after a
rotation-heavy start), so that product drifts with it once the relocaliser stops re-estimating
``T``. Wheel odometry is metric and locally accurate: :class:`PoseTracker` takes each fresh,
consistent relocalisation as a fix and dead-reckons from the latest one, for at most
``max_dead_reckoning_m`` of travel (then the pose is invalid: the follower stops and searches).
"""
from __future__ import annotations

from dataclasses import dataclass
import math

from semantic_vtr.core.geometry import wrap_angle

__all__ = ['PoseTracker']

Pose2 = tuple[float, float, float]


@dataclass
class PoseTracker:
    """Fix + odometry. ``units_per_m``: teach-map units per metre (1 / its metric scale)."""

    units_per_m: float
    gate_m: float = 0.5  # a fresh relocalisation this close to the tracked pose replaces it
    max_dead_reckoning_m: float = 4.0
    stronger_by: int = 2  # a farther one replaces it only with this many more inliers

    def __post_init__(self) -> None:
        if not (self.units_per_m > 0 and math.isfinite(self.units_per_m)):
            raise ValueError('units_per_m must be positive and finite')
        self._state: Pose2 | None = None  # the tracked pose (teach map)
        self._last_odom: Pose2 | None = None
        self._fix_inliers = 0
        self._travel_m = 0.0
        self.fixes = 0

    @property
    def valid(self) -> bool:
        return self._state is not None and self._travel_m <= self.max_dead_reckoning_m

    def pose(self, odom: Pose2, heading: float | None = None) -> Pose2 | None:
        """Advance by the odometry increment since the last call and return the tracked pose
        (None: no fix yet, or dead-reckoned too far). ``heading``: the robot's heading in the
        teach map from the relocalised SLAM pose when there is one -- SLAM's rotation does not
        drift like a gyro, only its scale does -- else the odometry's turn is used."""
        if self._state is not None and self._last_odom is not None:
            self._state = self._advance(self._state, self._last_odom, odom, heading)
            self._travel_m += math.hypot(odom[0] - self._last_odom[0],
                                         odom[1] - self._last_odom[1])
        self._last_odom = odom
        return self._state if self.valid else None

    def _advance(self, state: Pose2, o0: Pose2, o1: Pose2, heading: float | None) -> Pose2:
        dx, dy = o1[0] - o0[0], o1[1] - o0[1]
        c, s = math.cos(-o0[2]), math.sin(-o0[2])
        fwd, left = c * dx - s * dy, s * dx + c * dy  # in the robot frame before the step
        turn = float(wrap_angle(o1[2] - o0[2]))
        yaw1 = float(wrap_angle(state[2] + turn)) if heading is None or \
            not math.isfinite(heading) else float(heading)
        mid = state[2] + 0.5 * float(wrap_angle(yaw1 - state[2]))
        c, s = math.cos(mid), math.sin(mid)
        u = self.units_per_m
        return (state[0] + u * (c * fwd - s * left), state[1] + u * (s * fwd + c * left), yaw1)

    def relocalised(self, pose: Pose2, odom: Pose2, inliers: int, fresh: bool = True) -> bool:
        """Offer a relocalisation result (the pose it implies at ``odom``). Taken when it is the
        first, when it is fresh and agrees with the tracked pose within ``gate_m``, when the
        track has expired and it is fresh, or when it is far but clearly stronger than the fix
        the track started from. Returns whether it was taken."""
        if not all(math.isfinite(v) for v in pose):
            return False
        if self._state is None:
            take = True
        elif not self.valid:
            take = fresh
        else:
            cur = self.pose(odom)
            assert cur is not None
            d_m = math.hypot(pose[0] - cur[0], pose[1] - cur[1]) / self.units_per_m
            take = (fresh and d_m <= self.gate_m) or inliers >= self._fix_inliers + \
                self.stronger_by
        if take:
            self._state, self._last_odom = pose, odom
            self._fix_inliers = inliers
            self._travel_m = 0.0
            self.fixes += 1
        return take
