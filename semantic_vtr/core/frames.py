"""The REP-105 frames of a repeat run, in metres: ``map`` (the teach map), ``odom``,
``base_link``, ``camera_optical_frame``, and ``slam_map`` (the repeat run's SLAM map) linked
for debugging. One definition for the relocaliser's ``/tf`` and poses, the bag recorder's
checks and the tests.

``map`` is the teach map made metric: x and y are the teach map's (SLAM's gravity-aligned
frame of the teach run: x along the first camera's view, origin under its optical centre)
times its metric scale, z is up from the floor (the teach map's origin is the first camera
centre, ``camera_height_m`` above the floor). ``base_link`` sits on the floor under the
camera, ``camera_forward_m`` behind the optical centre (:class:`~semantic_vtr.core.mount.
CameraMount`). TF carries rigid transforms only: ``map -> slam_map`` is the rotation and the
origin of the repeat SLAM map in ``map`` (metres); a point of ``slam_map`` in SLAM units lies
there after scaling by the relocalisation's ``scale`` times the teach map's metres per unit.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.geometry import matrix_from_quat, quat_from_yaw
from semantic_vtr.core.mount import CameraMount
from semantic_vtr.core.params import param

__all__ = ['FrameIds', 'MetricMap', 'camera_in_base', 'planar_matrix', 'map_to_odom',
           'pose_covariance']


@dataclass(frozen=True)
class FrameIds:
    """The frame names (REP-105 defaults)."""

    map_frame: str = field(default='map', metadata=param(
        'The fixed frame: the teach map in metres (REP-105 map).', name='map_frame_id'))
    odom_frame: str = field(default='odom', metadata=param(
        'The odometry frame (REP-105 odom).', name='odom_frame_id'))
    base_frame: str = field(default='base_link', metadata=param(
        'The robot base (REP-105 base_link).', name='base_frame_id'))
    camera_frame: str = field(default='camera_optical_frame', metadata=param(
        'The camera optical frame (z forward, x right, y down).', name='camera_frame_id'))
    slam_frame: str = field(default='slam_map', metadata=param(
        'The repeat run\'s SLAM map (linked to map for debugging).', name='slam_frame_id'))


def planar_matrix(x: float, y: float, yaw: float, z: float = 0.0) -> NDArray[np.float64]:
    """The 4x4 pose of a planar (x, y, yaw) at height ``z``."""
    T = np.eye(4)
    T[:3, :3] = matrix_from_quat(quat_from_yaw(yaw))
    T[:3, 3] = (x, y, z)
    return T


def camera_in_base(mount: CameraMount) -> NDArray[np.float64]:
    """``base_link -> camera_optical_frame``: the optical centre ``forward_m`` ahead and
    ``height_m`` above the base's origin (on the floor), looking along x, pitched down by
    ``pitch_rad`` (optical axes: z forward, x right, y down)."""
    level = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # columns: x y z
    c, s = math.cos(mount.pitch_rad), math.sin(mount.pitch_rad)
    pitch = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # about y: x turns down
    T = np.eye(4)
    T[:3, :3] = pitch @ level
    T[:3, 3] = (mount.forward_m, 0.0, mount.height_m)
    return T


@dataclass(frozen=True)
class MetricMap:
    """``map`` from the teach map: metres per teach unit and the camera mount (the floor)."""

    metres_per_unit: float
    mount: CameraMount = field(default_factory=CameraMount)

    def points(self, p_teach: NDArray[np.floating]) -> NDArray[np.float64]:
        """Teach-map points (N, 3) in ``map``."""
        p = np.asarray(p_teach, dtype=np.float64).reshape(-1, 3) * self.metres_per_unit
        p[:, 2] += self.mount.height_m
        return p

    def base_pose(self, T_teach_cam: NDArray[np.floating]) -> NDArray[np.float64]:
        """``map -> base_link`` of a camera pose in the teach map (planar: on the floor)."""
        x, y, yaw = self.mount.base_pose(np.asarray(T_teach_cam, dtype=np.float64),
                                         self.metres_per_unit)
        return planar_matrix(x * self.metres_per_unit, y * self.metres_per_unit, yaw)

    def slam_origin(self, scale: float, yaw_rad: float, translation: NDArray[np.floating]
                    ) -> NDArray[np.float64]:
        """``map -> slam_map``: the rigid part of the repeat -> teach similarity
        (``p_teach = scale R(yaw) p_slam + t``), in metres. SLAM-unit points of ``slam_map``
        need a scale of ``scale * metres_per_unit`` on top of it."""
        t = np.asarray(translation, dtype=np.float64).reshape(3)
        origin = self.points(t)[0]
        return planar_matrix(float(origin[0]), float(origin[1]), yaw_rad, float(origin[2]))

    def route(self, T_teach_cams: NDArray[np.floating]) -> NDArray[np.float64]:
        """``base_link`` poses (K, 4, 4) in ``map`` under taught camera poses (K, 4, 4)."""
        return np.array([self.base_pose(T) for T in np.asarray(T_teach_cams).reshape(-1, 4, 4)]
                        ).reshape(-1, 4, 4)


def map_to_odom(T_map_base: NDArray[np.floating], T_odom_base: NDArray[np.floating]
                ) -> NDArray[np.float64]:
    """``map -> odom`` such that ``map -> odom -> base_link`` is ``T_map_base``."""
    return np.asarray(T_map_base, dtype=np.float64) @ np.linalg.inv(T_odom_base)


def pose_covariance(position_std_m: float, yaw_std_rad: float) -> list[float]:
    """The row-major 6x6 covariance (x y z roll pitch yaw) of a planar base pose: the
    relocalisation's predicted 1-sigma position and yaw errors; z, roll and pitch are fixed by
    the floor (1e-6). Unknown (NaN) errors give -1 on the diagonal's first entry, as REP-145 /
    sensor_msgs mark an unknown covariance."""
    cov = np.zeros((6, 6))
    if not (math.isfinite(position_std_m) and math.isfinite(yaw_std_rad)):
        cov[0, 0] = -1.0
        return cov.ravel().tolist()
    cov[0, 0] = cov[1, 1] = position_std_m ** 2
    cov[2, 2] = cov[3, 3] = cov[4, 4] = 1e-6
    cov[5, 5] = yaw_std_rad ** 2
    return cov.ravel().tolist()
