"""``semantic-vtr relocalize TEACH_MAP REPEAT_MAP [--method paper|robust] [--json]``: the
relocalizer node's stage (:class:`~semantic_vtr.core.engine.LocalizationStage`) on two map
files, with its parameters from ``config/relocalizer.yaml`` (or ``--params-file``) and the
options given: the same estimator, scale prior and view check as on the robot.

The repeat map is a teach-map file (a repeat run's map: its metric scale from odometry sets the
scale prior, its keyframes the view check) or a ``semantic_map`` JSON document as the mapper
publishes it (its ``extras.scale_source`` says where its scale came from).
Exit code 0 when relocalised, 3 when not (the reason is printed), 1 on bad input.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys
from typing import Any

from semantic_vtr.cli.argtypes import fraction, positive_int

EXIT_NOT_RELOCALISED = 3


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('teach_map', help='teach-map file')
    parser.add_argument('repeat_map', help='repeat map: a teach-map file or a semantic_map JSON')
    parser.add_argument('--method', choices=('robust', 'paper'),
                        help="the relocalizer's method (default: its parameter file's)")
    parser.add_argument('--inlier-threshold', type=fraction, metavar='FRACTION',
                        help="inlier distance as a fraction of the teach map's size, even for "
                             "a teach map with a metric scale (robust; default: the parameter "
                             "file's, inlier_threshold_metric_m for a metric teach map)")
    parser.add_argument('--min-inliers', type=positive_int,
                        help="objects that must agree (default: the parameter file's)")
    parser.add_argument('--params-file', help='relocalizer parameters (default: '
                                              'config/relocalizer.yaml)')
    parser.add_argument('--json', action='store_true')
    parser.set_defaults(func=run)


def load_repeat(path: str) -> tuple[Any, Any]:
    """The repeat map as the relocalizer receives it (a ``SemanticMapMessage``) and the
    repeat run's keyframe camera poses ``(K, 4, 4)`` (None when the file has none)."""
    from semantic_vtr.core.engine.repeat_engine import keyframe_matrices
    from semantic_vtr.core.schemas import SemanticMapMessage
    from semantic_vtr.core.teach_map import TeachMap
    from semantic_vtr.errors import MapFormatError, SchemaError
    p = Path(path)
    if not p.is_file():
        raise MapFormatError(f'{path}: no such map file')
    data = p.read_bytes()
    try:
        return SemanticMapMessage.from_json(data), None
    except SchemaError as err:
        if b'semantic_vtr/semantic_map' in data[:4096]:
            raise MapFormatError(f'{path}: {err}') from err  # it is one, but a bad one
    m = TeachMap.load(path)
    live = SemanticMapMessage(0, 'slam_map', m.objects, m.metric_scale, extras={
        'scale_source': 'odometry' if m.metric_scale else None})
    return live, keyframe_matrices(m.keyframes) if m.keyframes else None


def run(args: argparse.Namespace) -> int:
    from semantic_vtr.core.engine import LocalizationStage, LocalizationStageConfig
    from semantic_vtr.core.params import node_config
    from semantic_vtr.core.teach_map import TeachMap
    overrides = {k: v for k, v in (('method', args.method),
                                   ('inlier_threshold_rel', args.inlier_threshold),
                                   ('inlier_threshold_metric_m',
                                    None if args.inlier_threshold is None else 0.0),
                                   ('min_inliers', args.min_inliers)) if v is not None}
    config = node_config(LocalizationStageConfig, 'relocalizer', overrides, args.params_file)
    stage = LocalizationStage(TeachMap.load(args.teach_map), config)
    live, keyframes = load_repeat(args.repeat_map)
    stage.set_keyframes(keyframes)
    result = stage.on_map(live)
    if stage.warning:
        sys.stderr.write(f'warning: {stage.warning}\n')
    if args.json:
        sys.stdout.write(json.dumps(result.to_dict(), indent=1) + '\n')
    else:
        sys.stdout.write(f'{result.state.value}: {result.reason}\n')
        t = result.transform
        if t is not None:
            sys.stdout.write(f'  scale {t.scale:.5g}  yaw {math.degrees(t.yaw_rad):.2f} deg  '
                             f'translation ({t.translation[0]:.4g}, {t.translation[1]:.4g}, '
                             f'{t.translation[2]:.4g})\n  inliers {result.inliers}  residual '
                             f'{result.residual_rms:.4g}  confidence {result.confidence:.3f}\n')
            for r, m in result.matches:
                sys.stdout.write(f'  repeat {r} -> teach {m}\n')
    return 0 if result.ok else EXIT_NOT_RELOCALISED
