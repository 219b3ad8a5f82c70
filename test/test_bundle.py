"""Windowed bundle adjustment: reprojection refinement and the wheel-odometry baseline term."""
from __future__ import annotations

import numpy as np
import pytest

from semantic_vtr.core.slam.bundle import _sum_at, bundle_adjust

K = np.array([[300.0, 0.0, 320.0], [0.0, 300.0, 180.0], [0.0, 0.0, 1.0]])


def _scene(rng):
    """Four cameras 0.2 apart along x looking along z at 80 points 3-6 units ahead."""
    centres = np.array([[0.2 * k, 0.0, 0.0] for k in range(4)])
    poses = []
    for c in centres:
        T = np.eye(4)
        T[:3, 3] = -c  # world -> camera, no rotation
        poses.append(T)
    X = np.column_stack([rng.uniform(-2, 2, 80), rng.uniform(-1, 1, 80), rng.uniform(3, 6, 80)])
    kf, pt, uv = [], [], []
    for k, T in enumerate(poses):
        pc = X @ T[:3, :3].T + T[:3, 3]
        p = pc @ K.T
        kf += [k] * len(X)
        pt += list(range(len(X)))
        uv.append(p[:, :2] / p[:, 2:3] + rng.normal(0, 0.3, (len(X), 2)))
    return poses, X, np.array(kf), np.array(pt), np.vstack(uv)


def _centres(poses):
    return np.array([-T[:3, :3].T @ T[:3, 3] for T in poses])


@pytest.mark.parametrize('sigma', [0.03, 0.2])
def test_reprojection_refinement_recovers_the_cameras(sigma):
    """From about 1 px (as after tracking) and from tens of pixels of starting error."""
    rng = np.random.default_rng(0)
    poses, X, kf, pt, uv = _scene(rng)
    start = [T.copy() for T in poses]
    for T in start[2:]:
        T[:3, 3] += rng.normal(0, sigma, 3)
    X0 = X + rng.normal(0, sigma, X.shape)
    before = np.abs(_centres(start) - _centres(poses)).max()
    out, Xo, err = bundle_adjust(K, start, [True, True, False, False], X0, kf, pt, uv,
                                 max_iterations=15)
    # the noise-limited optimum: measured 0.007 from both starts
    assert np.abs(_centres(out) - _centres(poses)).max() < min(0.02, 0.4 * before)
    assert np.median(np.linalg.norm(Xo - X, axis=1)) < 0.05
    assert np.median(err) < 0.5  # the pixel noise is 0.3 px per axis


def test_fixed_poses_stay_and_no_free_pose_refines_points_only():
    rng = np.random.default_rng(3)
    poses, X, kf, pt, uv = _scene(rng)
    X0 = X + rng.normal(0, 0.1, X.shape)
    out, Xo, _ = bundle_adjust(K, [T.copy() for T in poses], [True] * 4, X0, kf, pt, uv)
    for a, b in zip(out, poses):
        assert np.array_equal(a, b)
    assert np.median(np.linalg.norm(Xo - X, axis=1)) < 0.3 * np.median(
        np.linalg.norm(X0 - X, axis=1))


def test_odometry_baselines_are_honoured_not_treated_as_outliers():
    """A baseline term far from what the images say must still pull (scipy's Huber loss on every
    residual would cap it like an outlier observation)."""
    rng = np.random.default_rng(1)
    poses, X, kf, pt, uv = _scene(rng)
    fixed = [True, True, False, False]
    true_d = np.linalg.norm(_centres(poses)[3] - _centres(poses)[2])
    # odometry says keyframes 2 and 3 are 1.5 x further apart than the images do
    bl = np.array([[2, 3, 1.5 * true_d]])
    out, _, _ = bundle_adjust(K, [T.copy() for T in poses], fixed, X.copy(), kf, pt, uv,
                              max_iterations=30, baselines=bl, baseline_weight_px=20.0)
    d = np.linalg.norm(_centres(out)[3] - _centres(out)[2])
    # measured 1.29 x (the images pull back; scipy's solver found the same optimum); with the
    # Huber loss on the baseline term too it was 1.02 x: the term was capped like one outlier
    assert d > 1.2 * true_d
    # weight 0: the term is off, the images win
    out, _, _ = bundle_adjust(K, [T.copy() for T in poses], fixed, X.copy(), kf, pt, uv,
                              max_iterations=30, baselines=bl, baseline_weight_px=0.0)
    d = np.linalg.norm(_centres(out)[3] - _centres(out)[2])
    assert d == pytest.approx(true_d, rel=0.05)


def test_the_normal_equations_sum_as_add_at_does():
    """The blocks summed per point and per pose: np.add.at's sums, bit for bit (the same
    additions in the same order), whatever the block's shape."""
    rng = np.random.default_rng(2)
    index = rng.integers(0, 40, 500)
    for shape in ((500,), (500, 3), (500, 6, 6)):
        values = rng.normal(size=shape)
        expected = np.zeros((40,) + shape[1:])
        np.add.at(expected, index, values)
        assert np.array_equal(_sum_at(index, values, 40), expected)
        # no values (a free keyframe that sees no point): float zeros, as np.add.at's
        none = _sum_at(index[:0], values[:0], 40)
        assert none.dtype == np.float64 and np.array_equal(none, np.zeros((40,) + shape[1:]))
        none += 0.5  # the step adds the baselines' terms to it


def test_a_free_keyframe_that_sees_no_point_is_held_by_its_baseline():
    """After a bridge on the wheel odometry the window's last keyframe may see none of its
    points: only its baseline holds it. The step's pose sums are then over no observation
    (bincount of nothing is integer: the baselines' += failed, a world 2 repeat stopped on it);
    the other keyframes' points are refined and the keyframe is pulled to its baseline."""
    rng = np.random.default_rng(4)
    poses, X, kf, pt, uv = _scene(rng)
    seen = kf < 3  # keyframe 3 sees nothing
    start = [T.copy() for T in poses]
    start[3][:3, 3] += np.array([-0.1, 0.0, 0.0])  # 0.3 from keyframe 2 instead of 0.2
    bl = np.array([[2, 3, 0.2]])
    out, Xo, _ = bundle_adjust(K, start, [True, True, True, False], X.copy(), kf[seen],
                               pt[seen], uv[seen], max_iterations=20, baselines=bl,
                               baseline_weight_px=20.0)
    d = np.linalg.norm(_centres(out)[3] - _centres(out)[2])
    assert d == pytest.approx(0.2, rel=0.05)
    assert np.median(np.linalg.norm(Xo - X, axis=1)) < 0.05
