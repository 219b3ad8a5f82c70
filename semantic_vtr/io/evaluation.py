"""Ground-truth evaluation of offline runs in the simulator: SLAM frame -> world alignments and
the true repeat -> teach similarity."""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.geometry import umeyama_alignment, wrap_angle
from semantic_vtr.core.mount import CameraMount
from semantic_vtr.core.relocalization import RelocalizationResult, Similarity4

__all__ = ['camera_alignment', 'slam_alignment', 'slam_to_world', 'true_repeat_to_teach',
           'relocalisation_errors']


def camera_alignment(camera_positions: Any, true_camera_xy: Any,
                     camera_height_m: float = CameraMount().height_m
                     ) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
    """Scale, rotation and translation slam_map -> world (Sim(3)) that bring SLAM's camera
    positions ``(N, 3)`` onto the true ones (``(N, 2)`` on the floor, ``camera_height_m`` up)."""
    est = np.asarray(camera_positions, dtype=np.float64).reshape(-1, 3)
    truth = np.array([[x, y, camera_height_m] for x, y in true_camera_xy]).reshape(-1, 3)
    return umeyama_alignment(est, truth)


def slam_alignment(run: Any, camera_height_m: float = CameraMount().height_m
                   ) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
    """Scale, rotation and translation slam_map -> world of an offline run in the simulator
    (Sim(3): its camera positions aligned to the true ones)."""
    return camera_alignment(run.camera_positions, run.true_camera_xy, camera_height_m)


def slam_to_world(run: Any, camera_height_m: float = CameraMount().height_m) -> Similarity4:
    """The similarity slam_map -> world of an offline run (camera positions vs ground truth)."""
    s, R, t = slam_alignment(run, camera_height_m)
    return Similarity4(float(s), math.atan2(R[1, 0], R[0, 0]),
                       (float(t[0]), float(t[1]), float(t[2])))


def true_repeat_to_teach(teach_run: Any, repeat_run: Any) -> Similarity4:
    return slam_to_world(teach_run).inverse().compose(slam_to_world(repeat_run))


def relocalisation_errors(result: RelocalizationResult, teach_run: Any, repeat_run: Any
                          ) -> dict[str, float | None]:
    """Yaw error [deg] and robot position error [m, world] of a relocalisation."""
    if result.transform is None:
        return {'yaw_error_deg': None, 'position_error_m': None}
    truth = true_repeat_to_teach(teach_run, repeat_run)
    w_teach = slam_to_world(teach_run)
    robot = np.array(repeat_run.camera_positions[-1])[None]
    p_est = w_teach.apply(result.transform.apply(robot))[0]
    p_tru = w_teach.apply(truth.apply(robot))[0]
    return {'yaw_error_deg': round(abs(math.degrees(float(wrap_angle(
                result.transform.yaw_rad - truth.yaw_rad)))), 2),
            'position_error_m': round(float(np.linalg.norm(p_est[:2] - p_tru[:2])), 3),
            'scale_error': round(result.transform.scale / truth.scale - 1.0, 4)}
