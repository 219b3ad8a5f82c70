"""Where the camera sits on the robot: its optical centre ahead of and above ``base_link`` and
its pitch. One definition for every node and pipeline that relates the camera to the base
(SLAM's wheel odometry and its gravity-aligned map, the floor-derived metric scale and the
obstacle height, the follower's base pose), and for the simulator's camera.

The camera looks forward along the base's x axis (a level or pitched, not rolled, camera), so
the base lies ``forward_m`` behind the optical centre along the view's heading.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.params import param

__all__ = ['CameraMount', 'base_pose_from_camera', 'units_of']


def units_of(metres: float, metres_per_unit: float | None, unknown: float = 0.0) -> float:
    """``metres`` in map units (``unknown`` when the map has no metric scale)."""
    return metres / metres_per_unit if metres_per_unit else unknown


def base_pose_from_camera(T_map_cam: NDArray[np.float64], forward: float
                          ) -> tuple[float, float, float]:
    """The base (x, y, yaw) under a forward-looking optical frame (z forward) that sits
    ``forward`` (map units) ahead of it."""
    fwd = T_map_cam[:3, 2]
    yaw = math.atan2(fwd[1], fwd[0])
    return (float(T_map_cam[0, 3] - forward * math.cos(yaw)),
            float(T_map_cam[1, 3] - forward * math.sin(yaw)), yaw)


@dataclass(frozen=True)
class CameraMount:
    """The camera on the base (a TurtleBot2's front camera by default)."""

    forward_m: float = field(default=0.10, metadata=param(
        'Optical centre ahead of base_link.', 'm', (-5.0, 5.0), name='camera_forward_m'))
    height_m: float = field(default=0.45, metadata=param(
        'Optical centre above the floor (0: unknown; then no floor-derived scale, and only '
        'what is within 0.15 m below the camera counts as an obstacle).', 'm', (0.0, 5.0),
        name='camera_height_m'))
    pitch_rad: float = field(default=0.0, metadata=param(
        'Camera pitch, positive looking down.', 'deg', (-89.0, 89.0), name='camera_pitch_deg',
        scale=math.pi / 180.0))

    @property
    def up_in_camera(self) -> NDArray[np.float64]:
        """The floor's normal (up) in the camera's optical frame (x right, y down, z ahead):
        fixed by the mount on a base that stands on the floor."""
        return np.array([0.0, -math.cos(self.pitch_rad), -math.sin(self.pitch_rad)])

    def base_pose(self, T_map_cam: NDArray[np.float64], metres_per_unit: float | None
                  ) -> tuple[float, float, float]:
        """The base (x, y, yaw) in the map of a camera pose, the offset in that map's units
        (none while the map's metric scale is unknown)."""
        return base_pose_from_camera(T_map_cam, units_of(self.forward_m, metres_per_unit))
