"""``semantic-vtr detect IMAGE... [--model PATH] [--json] [--draw DIR]``."""
from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('images', nargs='+', help='image files (png, jpg, ...)')
    parser.add_argument('--model', default=None, help='ONNX model (default: YOLOX-Nano)')
    parser.add_argument('--layout', default='auto')
    parser.add_argument('--score', type=float, default=0.3, help='score threshold')
    parser.add_argument('--threads', type=int, default=1)
    parser.add_argument('--all-classes', action='store_true',
                        help='keep every class (default: the indoor class filter)')
    parser.add_argument('--json', action='store_true', help='print JSON (one document a line)')
    parser.add_argument('--draw', metavar='DIR', help='write images with boxes into DIR')
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import cv2

    from semantic_vtr.core.detector import (default_model_path, Detector, DetectorConfig,
                                            draw_detections, load_class_names)
    from semantic_vtr.errors import ModelError
    from semantic_vtr.core.detector import load_class_filter
    from semantic_vtr.share import config_path
    names = load_class_names(config_path('coco80.txt'))
    filt = () if args.all_classes else load_class_filter(config_path('indoor_classes.yaml'))
    det = Detector(DetectorConfig(args.model or str(default_model_path()), args.layout,
                                  args.score, num_threads=args.threads, class_names=names,
                                  class_filter=filt))
    status = 0
    for path in args.images:
        img = cv2.imread(path, cv2.IMREAD_UNCHANGED)
        if img is None:
            sys.stderr.write(f'semantic-vtr detect: error: cannot read image {path}\n')
            status = 1
            continue
        if img.dtype != 'uint8':
            img = (img / 256).astype('uint8')
        try:
            res = det.detect(img, frame_id=Path(path).name)
        except ModelError as err:
            sys.stderr.write(f'semantic-vtr detect: error: {path}: {err}\n')
            status = 1
            continue
        if args.json:
            doc = res.to_dict()
            doc['image_path'] = path
            doc['timing_ms'] = {'preprocess': round(det.timing.preprocess_ms, 3),
                                'inference': round(det.timing.inference_ms, 3),
                                'postprocess': round(det.timing.postprocess_ms, 3)}
            sys.stdout.write(json.dumps(doc) + '\n')
        else:
            sys.stdout.write(f'{path}: {len(res.detections)} detections '
                             f'({det.timing.inference_ms:.1f} ms)\n')
            for d in res.detections:
                x1, y1, x2, y2 = d.bbox.corners
                sys.stdout.write(f'  {d.label:<14} {d.score:.2f}  [{x1:.0f} {y1:.0f} {x2:.0f} '
                                 f'{y2:.0f}]{"  truncated" if d.truncated else ""}\n')
        if args.draw:
            out = Path(args.draw)
            out.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(out / Path(path).name), draw_detections(img if img.ndim == 3 else
                                                                    cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), res))
    return status
