"""The REP-105 frames in metres (core/frames.py): camera on the base, map from the teach map,
map -> odom, and the covariance of a relocalised base pose."""
from __future__ import annotations

import math

import numpy as np
import pytest

from semantic_vtr.core.frames import (camera_in_base, map_to_odom, MetricMap, planar_matrix,
                                      pose_covariance)
from semantic_vtr.core.mount import CameraMount


def test_the_camera_looks_along_the_base_x_axis_from_its_mount():
    mount = CameraMount(forward_m=0.1, height_m=0.45, pitch_rad=0.0)
    T = camera_in_base(mount)
    np.testing.assert_allclose(T[:3, 3], [0.1, 0.0, 0.45])
    np.testing.assert_allclose(T[:3, 2], [1.0, 0.0, 0.0], atol=1e-12)  # optical z: forward
    np.testing.assert_allclose(T[:3, 0], [0.0, -1.0, 0.0], atol=1e-12)  # x: right
    np.testing.assert_allclose(T[:3, 1], [0.0, 0.0, -1.0], atol=1e-12)  # y: down
    pitched = camera_in_base(CameraMount(pitch_rad=math.radians(10.0)))
    assert pitched[2, 2] == pytest.approx(-math.sin(math.radians(10.0)))  # looks down
    np.testing.assert_allclose(pitched[:3, :3] @ pitched[:3, :3].T, np.eye(3), atol=1e-12)


def test_a_camera_pose_in_the_teach_map_puts_the_base_in_metres_on_the_floor():
    mount = CameraMount(forward_m=0.1, height_m=0.45)
    metric = MetricMap(metres_per_unit=2.0, mount=mount)
    yaw = math.radians(30.0)
    # a level camera at teach (1, 2, 0) looking along yaw: its optical frame in the teach map
    T_base_cam = camera_in_base(mount)
    T_teach_base_true = planar_matrix(1.0 - 0.05 * math.cos(yaw), 2.0 - 0.05 * math.sin(yaw),
                                      yaw)
    T_teach_cam = T_teach_base_true @ T_base_cam
    T_teach_cam[:3, 3] = (1.0, 2.0, 0.0)
    T_map_base = metric.base_pose(T_teach_cam)
    np.testing.assert_allclose(T_map_base[:3, 3], [2.0 - 0.1 * math.cos(yaw),
                                                   4.0 - 0.1 * math.sin(yaw), 0.0], atol=1e-9)
    assert math.atan2(T_map_base[1, 0], T_map_base[0, 0]) == pytest.approx(yaw)
    # the teach map's origin (the first camera centre) is camera_height_m above the floor
    np.testing.assert_allclose(metric.points([[0.0, 0.0, 0.0]]), [[0.0, 0.0, 0.45]])


def test_map_to_odom_composes_with_the_odometry_into_the_base_pose():
    T_map_base = planar_matrix(3.0, -1.0, 2.0)
    T_odom_base = planar_matrix(0.5, 0.2, -0.4)
    T_map_odom = map_to_odom(T_map_base, T_odom_base)
    np.testing.assert_allclose(T_map_odom @ T_odom_base, T_map_base, atol=1e-12)


def test_the_covariance_is_the_predicted_errors_squared_or_marked_unknown():
    cov = np.array(pose_covariance(0.05, 0.02)).reshape(6, 6)
    assert cov[0, 0] == cov[1, 1] == pytest.approx(0.0025)
    assert cov[5, 5] == pytest.approx(0.0004)
    assert np.allclose(cov, cov.T) and (np.linalg.eigvalsh(cov) > 0).all()
    assert pose_covariance(float('nan'), 0.02)[0] == -1.0
