"""``semantic-vtr bench slam``: the SLAM front-end on the simulator's bags (ATE, tracked ratio,
latency, metric scale) and on the real TUM frames (initialisation on the 30 Hz burst and the
two-view relative-pose error against the mocap ground truth)."""
from __future__ import annotations

from collections import Counter
import importlib.util
import math
from pathlib import Path
import statistics
from typing import Any

import cv2
import numpy as np

from semantic_vtr.bench.paths import read_tum_poses, tum_dir
from semantic_vtr.bench.trajectory import ate_sim3, path_length
from semantic_vtr.core.camera import PinholeCamera
from semantic_vtr.core.slam import MonoSlam, SlamState
from semantic_vtr.io.offline_slam import run_slam

__all__ = ['sim_bag', 'tum_burst', 'tum_two_view', 'run']


def sim_bag(bag: Path) -> dict[str, Any]:
    res = run_slam(bag)
    idx = res.tracked()
    first = next((i for i, f in enumerate(res.frames) if f.state != SlamState.INITIALISING),
                 len(res.frames))
    after = res.frames[first:]
    out: dict[str, Any] = {
        'bag': bag.name, 'frames': len(res.frames), 'initialised_at_frame': first,
        'tracked_ratio_after_init': round(sum(1 for f in after if f.T_map_cam is not None) /
                                          max(1, len(after)), 4),
        'states': dict(Counter(f.state.value for f in res.frames)),
        'keyframes': len(res.slam.keyframes) if res.slam else 0,
        'latency_ms': {'median': round(statistics.median(f.latency_ms for f in res.frames), 2),
                       'p90': round(float(np.percentile([f.latency_ms for f in res.frames], 90)),
                                    2),
                       'max': round(max(f.latency_ms for f in res.frames), 2)},
    }
    true_xy = res.true_camera_xy()
    gt = np.array([true_xy[i] for i in idx], dtype=float)
    if len(idx) > 3:
        rmse, scale, _ = ate_sim3(res.positions()[:, :2], gt)
        length = path_length(gt)
        out.update({'path_length_m': round(length, 3), 'ate_rmse_m': round(rmse, 4),
                    'ate_percent_of_path': round(100 * rmse / max(length, 1e-9), 3),
                    'alignment_scale_m_per_unit': round(scale, 4)})
        if res.slam is not None and res.slam.metric_scale:
            out['odometry_scale_m_per_unit'] = round(res.slam.metric_scale, 4)
            out['odometry_scale_error'] = round(res.slam.metric_scale / scale - 1.0, 4)
    return out


def _tum_camera() -> PinholeCamera:
    return PinholeCamera(640, 480, 535.4, 539.2, 320.1, 247.6)


def _tum_frames() -> tuple[list[tuple[float, Path]], dict[float, np.ndarray]]:
    d = tum_dir()
    assoc = [line.split() for line in (d / 'associations.txt').read_text().splitlines()
             if line.strip() and not line.startswith('#')]
    frames = [(float(a[0]), d / a[1]) for a in assoc]
    rgb = [line.split() for line in (d / 'rgb.txt').read_text().splitlines()
           if line.strip() and not line.startswith('#')]
    frames = sorted({(float(a[0]), d / a[1]) for a in rgb} | set(frames))
    return frames, read_tum_poses(d / 'groundtruth_at_rgb.txt')


def tum_burst() -> dict[str, Any]:
    """The 16 consecutive 30 Hz frames through the front-end."""
    frames, gt = _tum_frames()
    burst = frames[:16]
    slam = MonoSlam(_tum_camera())
    states = []
    for t, p in burst:
        out = slam.process(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE), int(t * 1e9))
        states.append(out.state.value)
        last_msg = out.message
    poses = [gt[t] for t, _ in burst if t in gt]
    baseline = path_length(np.array([T[:3, 3] for T in poses]))
    return {'frames': len(burst), 'states': dict(Counter(states)), 'last_message': last_msg,
            'ground_truth_baseline_m': round(baseline, 4),
            'note': 'a 2 cm baseline over 0.5 s gives < 2 px of parallax: too little for a '
                    'monocular initialisation, which correctly keeps waiting'}


def tum_two_view() -> list[dict[str, Any]]:
    """Relative pose from ORB matches + essential matrix between the first frame and the ~1 Hz
    frames, against the mocap ground truth (rotation error, translation direction error)."""
    frames, gt = _tum_frames()
    cam = _tum_camera()
    orb = cv2.ORB_create(2000)
    bf = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
    ref = [(t, p) for t, p in frames if t in gt]
    t0, p0 = ref[0]
    img0 = cv2.imread(str(p0), cv2.IMREAD_GRAYSCALE)
    k0, d0 = orb.detectAndCompute(img0, None)
    rows = []
    for t, p in ref[1:]:
        if t - t0 < 0.9:
            continue
        k1, d1 = orb.detectAndCompute(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE), None)
        m = bf.match(d0, d1)
        if len(m) < 100:
            rows.append({'dt_s': round(t - t0, 2), 'matches': len(m), 'ok': False})
            continue
        a = np.array([k0[x.queryIdx].pt for x in m])
        b = np.array([k1[x.trainIdx].pt for x in m])
        E, mask = cv2.findEssentialMat(a, b, cam.K, cv2.RANSAC, 0.999, 1.0)
        if E is None or E.shape != (3, 3):
            rows.append({'dt_s': round(t - t0, 2), 'ok': False})
            continue
        if int(mask.sum()) < 100:  # too little overlap left for a meaningful estimate
            rows.append({'dt_s': round(t - t0, 2), 'matches': len(m),
                         'inliers': int(mask.sum()), 'ok': False})
            continue
        _, R, tr, _ = cv2.recoverPose(E, a, b, cam.K, mask=mask)
        T_rel = np.linalg.inv(gt[t]) @ gt[t0]  # camera0 -> camera1
        dR = R @ T_rel[:3, :3].T
        rot_err = math.degrees(math.acos(np.clip((np.trace(dR) - 1) / 2, -1, 1)))
        t_true = T_rel[:3, 3] / max(np.linalg.norm(T_rel[:3, 3]), 1e-12)
        dir_err = math.degrees(math.acos(np.clip(float(tr.reshape(3) @ t_true), -1, 1)))
        rows.append({'dt_s': round(t - t0, 2), 'ok': True, 'matches': len(m),
                     'inliers': int(mask.sum()),
                     'true_rotation_deg': round(math.degrees(math.acos(np.clip(
                         (np.trace(T_rel[:3, :3]) - 1) / 2, -1, 1))), 2),
                     'true_baseline_m': round(float(np.linalg.norm(T_rel[:3, 3])), 3),
                     'rotation_error_deg': round(rot_err, 3),
                     'translation_direction_error_deg': round(dir_err, 2)})
    return rows


def run(bags: list[Path]) -> dict[str, Any]:
    out: dict[str, Any] = {'simulator': [sim_bag(b) for b in bags]}
    try:
        out['tum_burst_30hz'] = tum_burst()
        out['tum_two_view'] = tum_two_view()
    except Exception as err:  # the shared data folder may be absent on a user's machine
        out['tum'] = f'skipped: {err}'
    if importlib.util.find_spec('pyorbslam3'):
        out['orbslam3'] = [orbslam3_side_by_side(b, next(r for r in out['simulator']
                                                         if r['bag'] == b.name))
                           for b in bags if 'teach' in b.name]
    else:
        out['orbslam3'] = ('pyorbslam3 not installed (optional GPL comparison; pip install '
                           'pyorbslam3 to enable): no ORB-SLAM3 figures')
    return out


def orbslam3_side_by_side(bag: Path, ours: dict[str, Any]) -> dict[str, Any]:
    """ORB-SLAM3 (monocular, vocabulary trained on the bag) on the same frames."""
    import tempfile

    from semantic_vtr.bench.orbslam3_compare import run_orbslam3
    from semantic_vtr.core.geometry import camera_position_from_base
    from semantic_vtr.core.mount import CameraMount
    from semantic_vtr.io.bag_sources import BagStreams
    streams = BagStreams(bag)
    frames, gt = [], {}
    for f in streams.frames():
        frames.append((f.stamp_ns, cv2.cvtColor(f.image_bgr, cv2.COLOR_BGR2GRAY)))
        if f.true_pose is not None:
            gt[f.stamp_ns] = camera_position_from_base(f.true_pose, CameraMount().forward_m)
    assert streams.camera is not None
    with tempfile.TemporaryDirectory() as tmp:
        r = run_orbslam3(frames, streams.camera, Path(tmp))
    ts = sorted(r['poses'])
    row: dict[str, Any] = {'bag': bag.name, 'frames': len(frames),
                           'valid_pose_frames': r['valid_frames'],
                           'map_segments': r['segments'],
                           'longest_segment_frames': len(ts),
                           'median_tracking_ms': round(r['median_ms'], 2),
                           'vocabulary': 'trained on the bag (8^4 words): ORBvoc.txt cannot be '
                                         'downloaded here',
                           'vocabulary_training_s': r['vocabulary_training_s']}
    if len(ts) > 5:
        est = np.array([r['poses'][t][:3, 3] for t in ts])[:, [0, 2]]  # level camera: x, z
        truth = np.array([gt[t] for t in ts])
        rmse, _, _ = ate_sim3(est, truth)
        row['ate_rmse_m_longest_segment'] = round(rmse, 4)
        row['ate_percent_of_segment'] = round(100 * rmse / max(path_length(truth), 1e-9), 2)
    row['ratio_median_tracking_time_ours_over_orbslam3'] = round(
        ours['latency_ms']['median'] / max(r['median_ms'], 1e-9), 3)
    if 'ate_rmse_m_longest_segment' in row:
        row['ratio_ate_ours_over_orbslam3'] = round(
            ours['ate_rmse_m'] / max(row['ate_rmse_m_longest_segment'], 1e-9), 3)
    return row
