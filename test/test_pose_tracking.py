"""PoseTracker: relocalisation fixes carried by odometry."""
from __future__ import annotations

import math

import pytest

from semantic_vtr.core.pose_tracking import PoseTracker


def test_a_fix_is_carried_by_odometry_in_teach_units():
    t = PoseTracker(units_per_m=2.0)
    assert t.pose((0.0, 0.0, 0.0)) is None and not t.valid
    assert t.relocalised((10.0, 5.0, math.pi / 2), (0.0, 0.0, 0.0), inliers=6)
    # the robot drives 1 m straight ahead (odometry frame: +x), i.e. +y in the teach map
    p = None
    for k in range(1, 11):
        p = t.pose((0.1 * k, 0.0, 0.0))
    assert p == pytest.approx((10.0, 7.0, math.pi / 2), abs=1e-9)
    # a turn in place is a turn of the tracked heading
    p = t.pose((1.0, 0.0, 0.5))
    assert p[2] == pytest.approx(math.pi / 2 + 0.5)


def test_fresh_nearby_fixes_replace_far_weak_ones_do_not():
    t = PoseTracker(units_per_m=1.0, gate_m=0.5, stronger_by=2)
    t.relocalised((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), inliers=5)
    assert t.relocalised((0.3, 0.0, 0.1), (0.0, 0.0, 0.0), inliers=4)  # fresh, within the gate
    assert not t.relocalised((3.0, 0.0, 0.0), (0.0, 0.0, 0.0), inliers=5)  # far, not stronger
    assert t.pose((0.0, 0.0, 0.0))[0] == pytest.approx(0.3)
    assert t.relocalised((3.0, 0.0, 0.0), (0.0, 0.0, 0.0), inliers=7)  # far but stronger
    assert t.pose((0.0, 0.0, 0.0))[0] == pytest.approx(3.0)
    assert not t.relocalised((float('nan'), 0.0, 0.0), (0.0, 0.0, 0.0), inliers=50)


def test_dead_reckoning_expires_and_needs_a_fresh_fix():
    t = PoseTracker(units_per_m=1.0, max_dead_reckoning_m=1.0)
    t.relocalised((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), inliers=5)
    poses = [t.pose((0.1 * k, 0.0, 0.0)) for k in range(1, 16)]
    assert poses[9] is not None and poses[-1] is None and not t.valid
    assert not t.relocalised((5.0, 0.0, 0.0), (1.5, 0.0, 0.0), inliers=9, fresh=False)
    assert t.relocalised((5.0, 0.0, 0.0), (1.5, 0.0, 0.0), inliers=4, fresh=True)
    assert t.pose((1.5, 0.0, 0.0)) == pytest.approx((5.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        PoseTracker(units_per_m=0.0)
