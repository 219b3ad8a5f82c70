"""``semantic-vtr teach --bag BAG --out MAP``: SLAM + detector + mapper offline on a bag."""
from __future__ import annotations

import argparse
from collections import Counter
import json
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--bag', required=True, help='a teach bag (camera, camera_info, odom)')
    parser.add_argument('--out', required=True, help='teach-map file to write (JSON)')
    parser.add_argument('--model', default=None, help='ONNX detector (default YOLOX-Nano)')
    parser.add_argument('--lifting', choices=('robust', 'paper'), default='robust')
    parser.add_argument('--detections', choices=('detector', 'ground_truth'), default='detector',
                        help='ground_truth: the simulator bag\'s boxes (ablation)')
    parser.add_argument('--plot', metavar='PNG', help='top-down plot of the map')
    parser.add_argument('--json', action='store_true')
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from semantic_vtr.core.mapper import MapperConfig
    from semantic_vtr.io.offline_teach import teach_from_bag
    run_ = teach_from_bag(args.bag, args.model, MapperConfig(lifting=args.lifting,
                                                            fusion=args.lifting),
                          detections=args.detections)
    m = run_.teach_map
    path = m.save(args.out)
    summary = {'map': str(path), 'objects': len(m.objects),
               'labels': dict(Counter(o.label for o in m.objects)),
               'keyframes': len(m.keyframes), 'metric_scale_m_per_unit': m.metric_scale,
               'frames': run_.frames, 'tracked_frames': run_.tracked,
               'mapper': run_.mapper.stats}
    if args.plot:
        from semantic_vtr.plotting import plot_teach_map
        summary['plot'] = str(plot_teach_map(m, args.plot))
    if args.json:
        sys.stdout.write(json.dumps(summary, indent=1) + '\n')
    else:
        sys.stdout.write('\n'.join(f'{k}: {v}' for k, v in summary.items()) + '\n')
        for o in m.objects:
            sys.stdout.write(f'  {o.id:3d} {o.label:<14} ({o.position[0]: .3f}, '
                             f'{o.position[1]: .3f}, {o.position[2]: .3f})  obs '
                             f'{o.observations}\n')
    return 0 if m.objects else 1
