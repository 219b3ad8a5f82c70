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
    # weighted by how reliably each was found: a plant the teach run's detector found in a
    # fifth of its views is a fifth of the evidence of a chair or a tv
    vc = check_views(teach, labels, repeat, ['chair', 'tv'], cams, CAM, 0.5, 4.0, radius=0.3,
                     weights=np.array([1.0, 0.8, 0.2, 1.0]))
    assert vc.missed == (2,) and abs(vc.missed_fraction - 0.2 / 2.0) < 1e-9


def test_the_teach_runs_detection_rate_of_each_object():
    """Observations per teach frame that had the object in view: 10 keyframes, 4 frames each,
    looked at a chair found in 36 frames (0.9) and a 'tv' found in 4 (0.1, a false find); a
    vase behind them all is inf (never in view: nothing known against it). A map without its
    frame count, camera or metric scale tells nothing (None)."""
    from dataclasses import replace

    from semantic_vtr.core.geometry import quat_from_matrix
    from semantic_vtr.core.schemas import MapObject
    from semantic_vtr.core.teach_map import Keyframe, TeachMap
    from semantic_vtr.core.visibility import teach_detection_rates
    kfs = []
    for k in range(10):
        T = camera_facing(0.02 * k, 0.0, 0.0)
        kfs.append(Keyframe(k, tuple(T[:3, 3]), tuple(quat_from_matrix(T[:3, :3]))))
    objs = [MapObject(0, 'chair', 56, (2.0, 0.3, 0.4), observations=36),
            MapObject(1, 'tv', 62, (2.5, -0.4, 0.8), observations=4),
            MapObject(2, 'vase', 75, (-2.0, 0.0, 0.4), observations=9)]
    tm = TeachMap(objects=objs, keyframes=kfs, camera=CAM, metric_scale=1.0,
                  metadata={'stats': {'frames': 40}})
    np.testing.assert_allclose(teach_detection_rates(tm, (0.5, 3.5)), [0.9, 0.1, np.inf])
    for bad in (replace(tm, metadata={}), replace(tm, camera=None),
                replace(tm, metric_scale=None), replace(tm, keyframes=())):
        assert teach_detection_rates(bad, (0.5, 3.5)) is None
