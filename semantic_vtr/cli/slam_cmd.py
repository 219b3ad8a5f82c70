"""``semantic-vtr slam --bag BAG --out trajectory.tum``: the SLAM front-end offline on a bag."""
from __future__ import annotations

import argparse
from collections import Counter
import json
import sys

from semantic_vtr.cli.argtypes import finite_float


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--bag', required=True)
    parser.add_argument('--out', required=True, help='TUM trajectory file (slam_map frame)')
    parser.add_argument('--keyframes', default=None, help='also write the keyframes (TUM)')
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
    gt = [res.true_camera_xy[i] for i in idx]
    if idx and all(g is not None for g in gt):
        est = res.positions()[:, :2]
        rmse, _, _ = ate_sim3(est, np.array(gt))
        summary['ate_rmse_m'] = round(rmse, 4)
        summary['ate_percent_of_path'] = round(100 * rmse / max(path_length(np.array(gt)), 1e-9),
                                               3)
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
