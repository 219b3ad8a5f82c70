"""``semantic-vtr slam --bag BAG --out trajectory.tum``: the SLAM front-end offline on a bag."""
from __future__ import annotations

import argparse
from collections import Counter
import json
import sys
from typing import Any

from semantic_vtr.cli.argtypes import finite_float


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--bag', required=True)
    parser.add_argument('--out', required=True, help='TUM trajectory file (slam_map frame)')
    parser.add_argument('--keyframes', default=None, help='also write the keyframes (TUM)')
    parser.add_argument('--base-out', default=None, metavar='TUM',
                        help='also write the estimated base_link trajectory (slam_map frame: '
                             'the camera pose less the camera mount), for evo against '
                             '--ground-truth')
    parser.add_argument('--ground-truth', default=None, metavar='TUM',
                        help="also write the bag's ground-truth base_link poses at the tracked "
                             "frames (a simulated bag's ground_truth/pose)")
    parser.add_argument('--pitch-deg', type=finite_float, default=0.0,
                        help='camera pitch (down +)')
    parser.add_argument('--json', action='store_true')
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import math

    import numpy as np

    from semantic_vtr.bench.trajectory import ate_sim3, path_length, write_tum
    from semantic_vtr.core.mount import CameraMount
    from semantic_vtr.core.slam import SlamConfig
    from semantic_vtr.io.offline_slam import run_slam
    from semantic_vtr.errors import BagError
    res = run_slam(args.bag, SlamConfig(mount=CameraMount(pitch_rad=math.radians(
        args.pitch_deg))))
    if not res.frames:
        raise BagError(f'{args.bag}: no frame to run SLAM on: {res.why_nothing()}')
    idx = res.tracked()
    write_tum(args.out, [res.frames[i].stamp_ns for i in idx],
              [res.frames[i].T_map_cam for i in idx])  # type: ignore[misc]
    if args.keyframes and res.slam is not None:
        kfs = res.slam.keyframe_poses_map
        write_tum(args.keyframes, [t for t, _ in kfs], [T for _, T in kfs])
    summary = {'bag': args.bag, 'images': res.images, 'undecodable_images': res.undecodable,
               'refused_images': sum(res.refused.values()),
               'frames': len(res.frames), 'tracked_frames': len(idx),
               'states': dict(Counter(f.state.value for f in res.frames)),
               'keyframes': len(res.slam.keyframes) if res.slam else 0,
               'median_latency_ms': round(float(np.median([f.latency_ms for f in res.frames])),
                                          2),
               'metric_scale_m_per_unit': res.slam.metric_scale if res.slam else None,
               'trajectory': args.out}
    true_xy = res.true_camera_xy()
    gt = [true_xy[i] for i in idx]
    if idx and all(g is not None for g in gt):
        est = res.positions()[:, :2]
        rmse, _, _ = ate_sim3(est, np.array(gt))
        summary['ate_rmse_m'] = round(rmse, 4)
        summary['ate_percent_of_path'] = round(100 * rmse / max(path_length(np.array(gt)), 1e-9),
                                               3)
    summary.update(_base_link(args, res, idx))
    if args.json:
        sys.stdout.write(json.dumps(summary, indent=1) + '\n')
    else:
        sys.stdout.write('\n'.join(f'{k}: {v}' for k, v in summary.items()) + '\n')
    if not idx:
        sys.stderr.write(f'semantic-vtr slam: error: {args.bag}: SLAM tracked none of its '
                         f'{len(res.frames)} frames (it needs motion with parallax to '
                         'initialise)\n')
        return 1
    return 0


def _base_link(args: argparse.Namespace, res: Any, idx: list[int]) -> dict[str, Any]:
    """``--base-out`` / ``--ground-truth``: the base_link trajectories (estimated: the camera
    pose less the mount, its offset in map units once SLAM has a metric scale; true: the bag's
    ground truth) as TUM files, and the base_link ATE as ``evo_ape tum GT EST -as`` computes
    it (Sim(3) alignment of the 3D positions, RMSE)."""
    import numpy as np

    from semantic_vtr.bench.trajectory import ate_sim3, write_tum
    from semantic_vtr.core.geometry import matrix_from_quat, quat_from_yaw
    from semantic_vtr.core.mount import CameraMount, units_of

    def planar(x: float, y: float, z: float, yaw: float) -> Any:
        T = np.eye(4)
        T[:3, :3] = matrix_from_quat(quat_from_yaw(yaw))
        T[:3, 3] = (x, y, z)
        return T
    out: dict[str, Any] = {}
    mount = res.slam.cfg.mount if res.slam is not None else CameraMount()  # SLAM's own
    upm = res.slam.metric_scale if res.slam is not None else None
    stamps, est, gt = [], [], []
    for i in idx:
        T = res.frames[i].T_map_cam
        x, y, yaw = mount.base_pose(T, upm)
        truth = res.true_base[i]
        stamps.append(res.frames[i].stamp_ns)
        est.append(planar(x, y, T[2, 3] - units_of(mount.height_m, upm), yaw))
        gt.append(None if truth is None else planar(truth[0], truth[1], 0.0, truth[2]))
    if args.base_out:
        out['base_link_trajectory'] = str(write_tum(args.base_out, stamps, est))
    have = [k for k, G in enumerate(gt) if G is not None]
    if args.ground_truth and have:
        out['ground_truth'] = str(write_tum(args.ground_truth, [stamps[k] for k in have],
                                            [gt[k] for k in have]))
    if have:
        rmse, _, _ = ate_sim3(np.array([est[k][:3, 3] for k in have]),
                              np.array([gt[k][:3, 3] for k in have]))
        out['ate_base_link_m'] = round(rmse, 4)
    return out
