"""Negative evidence for a relocalisation: teach objects that should have been seen."""
from __future__ import annotations

import numpy as np

from semantic_vtr.core.camera import PinholeCamera
from semantic_vtr.core.visibility import check_views, sightings

CAM = PinholeCamera(640, 360, 264.5, 264.5, 319.5, 179.5)


def camera_facing(x: float, y: float, yaw: float) -> np.ndarray:
    """Optical frame (z forward) of a level camera at (x, y, 0.45) facing ``yaw``."""
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([[s, -c, 0.0], [0.0, 0.0, -1.0], [c, s, 0.0]])
    T[:3, 3] = (x, y, 0.45)
    return T


def test_sightings_count_views_in_the_image_and_in_range():
    cams = np.array([camera_facing(0.0, 0.0, 0.0), camera_facing(0.0, 0.0, 0.1),
                     camera_facing(0.0, 0.0, np.pi)])
    pts = np.array([[2.0, 0.0, 0.4],   # ahead: seen by the first two
                    [-2.0, 0.0, 0.4],  # behind: the third
                    [9.0, 0.0, 0.4],   # too far
                    [0.2, 0.0, 0.4],   # too near
                    [1.0, 3.0, 0.4]])  # far to the left: outside the image
    np.testing.assert_array_equal(sightings(pts, cams, CAM, 0.5, 4.0), [2, 1, 0, 0, 0])


def test_missing_teach_objects_speak_against_a_transform():
    teach = np.array([[2.0, -0.5, 0.4], [2.5, 0.6, 0.8], [3.0, 0.0, 0.3], [-2.0, 0.0, 0.4]])
    labels = ['chair', 'tv', 'plant', 'couch']
    cams = np.array([camera_facing(0.0, 0.0, a) for a in np.linspace(-0.2, 0.2, 5)])
    # the repeat map holds the chair and the tv where the transform puts them; no plant; the
    # couch is behind the cameras, so it was never expected
    repeat = np.array([[2.05, -0.45, 0.4], [2.45, 0.65, 0.8]])
    vc = check_views(teach, labels, repeat, ['chair', 'tv'], cams, CAM, 0.5, 4.0, radius=0.3)
    assert vc.expected == (0, 1, 2) and vc.missed == (2,)
    assert abs(vc.missed_fraction - 1 / 3) < 1e-9
    # a wrong label or a position beyond the radius does not explain an object
    vc = check_views(teach, labels, repeat + [1.0, 0, 0], ['chair', 'plant'], cams, CAM, 0.5,
                     4.0, radius=0.3)
    assert vc.missed == (0, 1, 2)
    assert check_views(teach, labels, repeat, ['chair', 'tv'], cams[:0], CAM, 0.5, 4.0,
                       0.3).expected == ()
