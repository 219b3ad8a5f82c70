"""``semantic-vtr map validate|show``."""
from __future__ import annotations

import argparse
from collections import Counter
import json
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest='map_command', metavar='ACTION')
    val = sub.add_parser('validate', help='check a teach-map file field by field')
    val.add_argument('map')
    val.set_defaults(func=_validate)
    show = sub.add_parser('show', help='print objects, keyframes, path length and scale')
    show.add_argument('map')
    show.add_argument('--json', action='store_true')
    show.add_argument('--plot', metavar='PNG', help='write a top-down plot')
    show.set_defaults(func=_show)


def _validate(args: argparse.Namespace) -> int:
    from semantic_vtr.core.coverage import coverage_warning
    from semantic_vtr.core.teach_map import TeachMap
    m = TeachMap.load(args.map)
    sys.stdout.write(f'{args.map}: valid teach map (version {m.version}, {len(m.objects)} '
                     f'objects, {len(m.keyframes)} keyframes)\n')
    warning = coverage_warning(m)  # valid, but a repeat may not relocalise on it
    if warning:
        sys.stderr.write(f'WARNING: {warning}\n')
    return 0


def _show(args: argparse.Namespace) -> int:
    from semantic_vtr.core.coverage import route_coverage
    from semantic_vtr.core.teach_map import TeachMap
    m = TeachMap.load(args.map)
    cov = route_coverage(m)
    summary = {
        'map': args.map, 'version': m.version, 'created': m.created, 'frame_id': m.frame_id,
        'objects': len(m.objects), 'labels': dict(Counter(o.label for o in m.objects)),
        'keyframes': len(m.keyframes), 'path_length': round(m.path_length, 4),
        'keyframe_spacing': round(m.keyframe_spacing, 4), 'metric_scale': m.metric_scale,
        'path_length_m': round(m.path_length * m.metric_scale, 3) if m.metric_scale else None,
        'detector': m.detector_model,
        'route_coverage': None if cov is None else cov.summary(),
    }
    if args.json:
        summary['route_coverage'] = None if cov is None else cov.to_dict()
        summary['object_list'] = [o.to_dict() for o in m.objects]
        json.dump(summary, sys.stdout, indent=1)
        sys.stdout.write('\n')
    else:
        out = [f'{k}: {v}' for k, v in summary.items()]
        out.append('objects:')
        out += [f'  {o.id:3d} {o.label:<14} ({o.position[0]: .3f}, {o.position[1]: .3f}, '
                f'{o.position[2]: .3f})  obs {o.observations:3d}  spread {o.spread:.3f}'
                for o in m.objects]
        sys.stdout.write('\n'.join(out) + '\n')
    if args.plot:
        from semantic_vtr.plotting import plot_teach_map
        sys.stdout.write(f'plot: {plot_teach_map(m, args.plot)}\n')
    return 0
