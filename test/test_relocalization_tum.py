"""Relocalisation on real detections: two parts of the TUM office loop, in different frames."""
from __future__ import annotations

import math
from pathlib import Path
import sys

import numpy as np
import pytest

from semantic_vtr.core.geometry import wrap_angle
from semantic_vtr.core.relocalization import ObjectSet, relocalize_robust, Similarity4

sys.path.insert(0, str(Path(__file__).parent))
import tum_objects  # noqa: E402


@pytest.fixture(scope='module')
def maps(shared_dir):
    boxes, gt = tum_objects.load(shared_dir / 'data' / 'tum_fr3_long_office_household')
    t0, t1 = min(boxes), max(boxes)
    span = t1 - t0
    rng = np.random.default_rng(0)
    teach = tum_objects.object_map(boxes, gt, t0, t0 + 0.45 * span, rng)
    repeat = tum_objects.object_map(boxes, gt, t0 + 0.55 * span, t1, rng)
    return teach, repeat


@pytest.mark.parametrize('scale, yaw, offset', [(0.5, 2.5, (3.0, -1.0, 0.2)),
                                                (3.0, -3.0, (-2.0, 5.0, 0.0)),
                                                (1.0, 0.7, (0.0, 0.0, 0.0))])
def test_robust_relocalises_the_second_half_of_the_loop(maps, scale, yaw, offset):
    (tl, tp), (rl, rp) = maps
    assert len(tl) >= 10 and len(rl) >= 10  # real triangulations, spurious ones included
    frame = Similarity4(scale, yaw, offset)  # the repeat run's arbitrary SLAM frame
    rep_pos = frame.apply(rp)
    res = relocalize_robust(ObjectSet(np.arange(len(tl)), tuple(tl), tp),
                            ObjectSet(np.arange(len(rl)) + 100, tuple(rl), rep_pos))
    assert res.ok, res.reason
    truth = frame.inverse()
    assert res.inliers >= 5
    assert abs(math.degrees(wrap_angle(res.transform.yaw_rad - truth.yaw_rad))) < 5.0
    assert res.transform.scale == pytest.approx(truth.scale, rel=0.05)
    probe = rep_pos.mean(axis=0)[None]
    err = np.linalg.norm(res.transform.apply(probe)[0, :2] - truth.apply(probe)[0, :2])
    assert err < 0.1  # metres: the desks are about 2 m across
