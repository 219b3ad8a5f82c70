"""The wheel odometry at an instant: the base's ``(x, y, yaw)`` at a camera image's stamp,
interpolated between the odometry samples around it (the heading the short way round).

:func:`carry` moves a pose by the odometry between two instants (the follower's pose from
its image's instant to the control step's; the baselines' dead reckoning from a fix).

One rule for the SLAM node, which keeps a rolling :class:`OdometryHistory` of the ``odom``
messages (an image is processed after its instant, when newer odometry has come in: at 0.3 s
of latency and 0.6 rad/s the newest sample was 10 degrees off the image's), for the in-process
engine (fed the same way) and for the offline bag reader (the whole stream).
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.geometry import wrap_angle

__all__ = ['MAX_GAP_NS', 'OdometryHistory', 'carry', 'odometry_at']

MAX_GAP_NS = 100_000_000  # a stamp this far beyond the samples: the odometry is unknown there


def odometry_at(stamps_ns: NDArray[np.int64], poses: NDArray[np.float64], stamp_ns: int,
                max_gap_ns: int = MAX_GAP_NS) -> tuple[float, float, float] | None:
    """The base pose at ``stamp_ns`` from samples in time order (``stamps_ns (N,)``, ``poses
    (N, 3)`` of x, y, yaw): a sample's own values at its stamp, linear between two (the yaw
    by the wrapped difference), the nearest sample within ``max_gap_ns`` outside them (no
    extrapolation), else None."""
    n = len(stamps_ns)
    if n == 0 or stamp_ns < stamps_ns[0] - max_gap_ns or stamp_ns > stamps_ns[-1] + max_gap_ns:
        return None
    i = int(np.searchsorted(stamps_ns, stamp_ns, side='left'))
    if i < n and stamps_ns[i] == stamp_ns:
        return float(poses[i, 0]), float(poses[i, 1]), float(poses[i, 2])
    if i == 0 or i == n:
        p = poses[0 if i == 0 else n - 1]
        return float(p[0]), float(p[1]), float(p[2])
    t0, t1 = float(stamps_ns[i - 1]), float(stamps_ns[i])
    a, b = poses[i - 1], poses[i]
    f = (stamp_ns - t0) / (t1 - t0)
    return (float(a[0] + f * (b[0] - a[0])), float(a[1] + f * (b[1] - a[1])),
            float(wrap_angle(a[2] + f * float(wrap_angle(b[2] - a[2])))))


def carry(pose: tuple[float, float, float], odom_from: tuple[float, float, float],
          odom_to: tuple[float, float, float], units_per_m: float
          ) -> tuple[float, float, float]:
    """``pose`` (a base's x, y, yaw in some map) moved as the odometry moved the base from
    ``odom_from`` to ``odom_to`` (the motion in the base's frame at ``odom_from``, metres
    scaled by ``units_per_m`` into the map's units)."""
    (x0, y0, a0), (ox0, oy0, oa0) = pose, odom_from
    dx, dy = odom_to[0] - ox0, odom_to[1] - oy0
    c, s = math.cos(-oa0), math.sin(-oa0)
    lx, ly = c * dx - s * dy, s * dx + c * dy
    c, s = math.cos(a0), math.sin(a0)
    return (x0 + units_per_m * (c * lx - s * ly), y0 + units_per_m * (s * lx + c * ly),
            float(wrap_angle(a0 + odom_to[2] - oa0)))


class OdometryHistory:
    """The odometry samples of the last ``span_ns``, newest last, and the pose at a stamp."""

    def __init__(self, span_ns: int = 3_000_000_000, max_gap_ns: int = MAX_GAP_NS) -> None:
        self.span_ns, self.max_gap_ns = span_ns, max_gap_ns
        self._stamps: deque[int] = deque()
        self._poses: deque[tuple[float, float, float]] = deque()
        self.dropped = 0  # non-finite or out of order

    def add(self, stamp_ns: int, x: float, y: float, yaw: float) -> bool:
        """One sample; False (dropped, counted) if non-finite or not newer than the last."""
        if not all(math.isfinite(v) for v in (x, y, yaw)) or (
                self._stamps and stamp_ns <= self._stamps[-1]):
            self.dropped += 1
            return False
        self._stamps.append(int(stamp_ns))
        self._poses.append((float(x), float(y), float(yaw)))
        while self._stamps[0] < stamp_ns - self.span_ns:
            self._stamps.popleft()
            self._poses.popleft()
        return True

    @property
    def newest_ns(self) -> int | None:
        """The newest sample's stamp (None: no sample)."""
        return self._stamps[-1] if self._stamps else None

    def at(self, stamp_ns: int) -> tuple[float, float, float] | None:
        """The base pose at ``stamp_ns`` (:func:`odometry_at`), None where unknown."""
        if not self._stamps:
            return None
        return odometry_at(np.fromiter(self._stamps, dtype=np.int64, count=len(self._stamps)),
                           np.array(self._poses, dtype=np.float64), stamp_ns, self.max_gap_ns)
