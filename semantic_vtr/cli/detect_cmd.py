"""``semantic-vtr detect IMAGE... [--model PATH] [--json] [--draw DIR]``."""
from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
from typing import Any

from semantic_vtr.cli.argtypes import fraction, positive_int


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('images', nargs='+', help='image files (png, jpg, ...)')
    # each option over the detector node's parameter (config/detector.yaml), which is the default
    parser.add_argument('--model', default=None, help='ONNX model (default: YOLOX-Nano)')
    parser.add_argument('--layout', default=None, help="the model's output layout (default: "
                                                       'auto)')
    parser.add_argument('--score', type=fraction, default=None,
                        help='score threshold (default: 0.3)')
    parser.add_argument('--threads', type=positive_int, default=None)
    parser.add_argument('--tiles', type=int, default=None, metavar='N',
                        help='also detect in N square crops of each image (default: 3; 0: the '
                             'whole image only)')
    parser.add_argument('--all-classes', action='store_true',
                        help='keep every class (default: the indoor class filter)')
    parser.add_argument('--params-file', default=None, metavar='YAML',
                        help="the detector node's parameters (default: config/detector.yaml)")
    parser.add_argument('--json', action='store_true', help='print JSON (one document a line)')
    parser.add_argument('--draw', metavar='DIR', help='write images with boxes into DIR')
    parser.set_defaults(func=run)


def read_image(path: str) -> tuple[Any, str]:
    """An image file as 8-bit BGR, gray or BGRA, or (None, why not): unreadable, not an
    image, claiming more pixels than are decoded, or of a pixel type not handled."""
    import cv2
    import numpy as np

    from semantic_vtr.core.image_header import claimed_size, HEADER_BYTES, MAX_IMAGE_PIXELS
    try:
        with open(path, 'rb') as f:
            head = f.read(HEADER_BYTES)
    except OSError as err:
        return None, f'cannot read: {err.strerror or err}'
    size = claimed_size(head)
    if size is not None and size[0] * size[1] > MAX_IMAGE_PIXELS:
        return None, f'the file claims {size[0]}x{size[1]} px, more than {MAX_IMAGE_PIXELS}'
    img = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        return None, 'cannot decode it as an image'
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    if img.dtype != np.uint8 or (img.ndim == 3 and img.shape[2] not in (3, 4)):
        return None, f'unsupported pixels ({img.dtype}, shape {img.shape})'
    return img, ''


def run(args: argparse.Namespace) -> int:
    import cv2

    from semantic_vtr.core.detector import draw_detections
    from semantic_vtr.core.engine.detection_stage import make_detector
    from semantic_vtr.errors import ModelError
    # the detector as the detector node makes it, the options over its parameters
    overrides = {k: v for k, v in (('model_path', args.model), ('layout', args.layout),
                                   ('score_threshold', args.score),
                                   ('num_threads', args.threads), ('tiles', args.tiles),
                                   ('class_filter_file', 'none' if args.all_classes else None))
                 if v is not None}
    det = make_detector(args.params_file, **overrides)
    status = 0
    for path in args.images:
        img, why = read_image(path)
        if img is None:
            sys.stderr.write(f'semantic-vtr detect: error: {path}: {why}\n')
            status = 1
            continue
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
            bgr = img if img.ndim == 3 and img.shape[2] == 3 else cv2.cvtColor(
                img, cv2.COLOR_GRAY2BGR if img.ndim == 2 else cv2.COLOR_BGRA2BGR)
            cv2.imwrite(str(out / Path(path).name), draw_detections(bgr, res))
    return status
