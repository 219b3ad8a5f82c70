"""``semantic-vtr relocalize TEACH_MAP REPEAT_MAP [--method paper|robust] [--json]``.

Exit code 0 when relocalised, 3 when not (the reason is printed), 1 on bad input.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys

from semantic_vtr.core.relocalization import ObjectSet

EXIT_NOT_RELOCALISED = 3


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('teach_map', help='teach-map file')
    parser.add_argument('repeat_map', help='repeat map: a teach-map file or a semantic_map JSON')
    parser.add_argument('--method', choices=('robust', 'paper'), default='robust')
    parser.add_argument('--inlier-threshold', type=float, default=0.08,
                        help='inlier distance as a fraction of the teach map size (robust)')
    parser.add_argument('--min-inliers', type=int, default=3)
    parser.add_argument('--json', action='store_true')
    parser.set_defaults(func=run)


def load_objects(path: str) -> ObjectSet:
    """Objects of a teach-map file or of a ``semantic_map`` JSON document."""
    from semantic_vtr.core.schemas import SemanticMapMessage
    from semantic_vtr.core.teach_map import TeachMap
    from semantic_vtr.errors import MapFormatError, SchemaError
    text = Path(path).read_text() if Path(path).is_file() else None
    if text is None:
        raise MapFormatError(f'{path}: no such map file')
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as err:
        raise MapFormatError(f'{path}: not valid JSON ({err})') from err
    if isinstance(doc, dict) and doc.get('schema') == 'semantic_vtr/semantic_map':
        try:
            return ObjectSet.from_objects(SemanticMapMessage.from_dict(doc).objects)
        except SchemaError as err:
            raise MapFormatError(f'{path}: {err}') from err
    return ObjectSet.from_objects(TeachMap.load(path).objects)


def run(args: argparse.Namespace) -> int:
    from semantic_vtr.core.relocalization import (relocalize_paper, relocalize_robust,
                                                  RobustConfig)
    teach, repeat = load_objects(args.teach_map), load_objects(args.repeat_map)
    if args.method == 'paper':
        result = relocalize_paper(teach, repeat)
    else:
        result = relocalize_robust(teach, repeat, RobustConfig(
            inlier_threshold_rel=args.inlier_threshold, min_inliers=args.min_inliers))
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
