"""The wheel odometry at an image's instant (core/odometry.py)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from semantic_vtr.core.odometry import OdometryHistory, odometry_at


def test_a_sample_at_the_stamp_is_given_as_it_is_and_between_two_it_is_interpolated():
    h = OdometryHistory()
    for k in range(5):
        assert h.add(k * 20_000_000, 0.1 * k, -0.05 * k, 0.3 * k)
    assert h.at(40_000_000) == (0.1 * 2, -0.05 * 2, 0.3 * 2)
    x, y, yaw = h.at(50_000_000)
    assert (x, y, yaw) == pytest.approx((0.25, -0.125, 0.75))


def test_the_heading_interpolates_the_short_way_across_pi():
    stamps = np.array([0, 100], dtype=np.int64)
    poses = np.array([[0.0, 0.0, math.pi - 0.1], [0.0, 0.0, -math.pi + 0.1]])
    yaw = odometry_at(stamps, poses, 50)[2]
    assert abs(abs(yaw) - math.pi) < 1e-9  # through pi, not through 0


def test_beyond_the_samples_the_nearest_within_the_gap_else_unknown():
    h = OdometryHistory(max_gap_ns=100_000_000)
    h.add(1_000_000_000, 1.0, 2.0, 0.5)
    h.add(1_020_000_000, 1.1, 2.0, 0.5)
    assert h.at(1_050_000_000) == (1.1, 2.0, 0.5)  # no extrapolation
    assert h.at(1_200_000_000) is None
    assert h.at(800_000_000) is None
    assert OdometryHistory().at(0) is None


def test_bad_samples_are_dropped_and_old_ones_age_out():
    h = OdometryHistory(span_ns=1_000_000_000)
    assert h.add(0, 0.0, 0.0, 0.0)
    assert not h.add(0, 1.0, 0.0, 0.0)  # duplicated stamp
    assert not h.add(10, float('nan'), 0.0, 0.0)
    assert h.dropped == 2
    for k in range(1, 40):
        h.add(k * 100_000_000, 0.01 * k, 0.0, 0.0)
    assert h.at(1_000_000_000) is None  # older than the span kept
    assert h.at(3_850_000_000) == pytest.approx((0.385, 0.0, 0.0))
