"""``semantic-vtr bench detector``: latency of both shipped models, node overhead, and precision
/ recall of the detector against the reference YOLO boxes of the real TUM frames."""
from __future__ import annotations

import statistics
import time
from typing import Any

import cv2
import numpy as np

from semantic_vtr.bench.matching import match_boxes
from semantic_vtr.bench.paths import model_file, tum_dir
from semantic_vtr.core.detector import Detector, DetectorConfig, load_class_names
from semantic_vtr.share import config_path

__all__ = ['load_reference_boxes', 'latency', 'reference_agreement', 'run']

THRESHOLDS = {'yolox_nano': 0.3, 'fastestdet': 0.5}


def load_reference_boxes(stamp: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reference boxes of one TUM frame: ``(boxes x1 y1 x2 y2, class ids, scores)``."""
    path = tum_dir() / 'detections_yolo_eao_slam' / f'{stamp}.txt'
    rows = np.loadtxt(path, ndmin=2) if path.stat().st_size else np.zeros((0, 6))
    boxes = np.stack([rows[:, 1], rows[:, 2], rows[:, 1] + rows[:, 3], rows[:, 2] + rows[:, 4]],
                     axis=1) if len(rows) else np.zeros((0, 4))
    return boxes, rows[:, 0].astype(np.int64), rows[:, 5]


def tum_frames() -> list[tuple[str, np.ndarray]]:
    return [(p.stem, cv2.imread(str(p))) for p in sorted((tum_dir() / 'rgb').glob('*.png'))]


def latency(detector: Detector, image: np.ndarray, repeats: int = 30) -> dict[str, float]:
    """Median milliseconds, measured interleaved in one loop:

    * ``inference_ms``: the raw ``session.run`` on a prepared tensor;
    * ``detect_ms``: the core's whole ``detect()`` (preprocess + inference + decode + NMS);
    * ``node_path_ms``: what the node does per message: bgr8 Image -> array, ``detect()``,
      result -> JSON ``String``.

    ``node_overhead_ratio = node_path / detect`` is what the node adds on top of the core;
    ``pre_post_ratio = detect / inference`` is the cost of the model's own pre/post-processing.
    """
    from semantic_vtr import conversions as cv
    msg = cv.numpy_to_image(image, 'bgr8')
    tensor = detector.preprocess(image).tensor.copy()
    raw, core, node = [], [], []
    for _ in range(3):
        detector.infer(tensor)
    for _ in range(repeats):
        t0 = time.perf_counter()
        detector.infer(tensor)
        t1 = time.perf_counter()
        detector.detect(image)
        t2 = time.perf_counter()
        cv.detections_to_msg(detector.detect(cv.image_to_bgr(msg)))
        t3 = time.perf_counter()
        raw.append((t1 - t0) * 1e3)
        core.append((t2 - t1) * 1e3)
        node.append((t3 - t2) * 1e3)
    r, c, n = statistics.median(raw), statistics.median(core), statistics.median(node)
    return {'inference_ms': round(r, 2), 'detect_ms': round(c, 2), 'node_path_ms': round(n, 2),
            'node_overhead_ratio': round(n / c, 3), 'pre_post_ratio': round(c / r, 3)}


def reference_agreement(detector: Detector, frames: list[tuple[str, np.ndarray]],
                        min_ref_score: float = 0.5) -> dict[str, Any]:
    """Precision and recall against the reference boxes (IoU >= 0.5, same class), all classes
    and the clear ones (chairs, the monitor: 'tv')."""
    tp = n_pred = n_ref = 0
    clear = {56: [0, 0], 62: [0, 0]}  # class -> [matched, total]
    frames_with_clear_hits = 0
    for stamp, img in frames:
        ref, ref_cls, ref_score = load_reference_boxes(stamp)
        keep = ref_score >= min_ref_score
        ref, ref_cls = ref[keep], ref_cls[keep]
        dets = detector.detect(img).detections
        pred = np.array([d.bbox.corners for d in dets]).reshape(-1, 4)
        pred_cls = np.array([d.class_id for d in dets], dtype=np.int64)
        m = match_boxes(pred, pred_cls, np.array([d.score for d in dets]), ref, ref_cls)
        tp += len(m)
        n_pred += len(dets)
        n_ref += len(ref)
        matched = {j for _, j, _ in m}
        frame_ok = True
        for j, c in enumerate(ref_cls):
            if int(c) in clear:
                clear[int(c)][1] += 1
                clear[int(c)][0] += int(j in matched)
                frame_ok &= j in matched
        frames_with_clear_hits += int(frame_ok)
    return {'frames': len(frames), 'reference_boxes': n_ref, 'detections': n_pred,
            'precision': round(tp / n_pred, 4) if n_pred else None,
            'recall': round(tp / n_ref, 4) if n_ref else None,
            'recall_chair': round(clear[56][0] / clear[56][1], 4) if clear[56][1] else None,
            'recall_tv_monitor': round(clear[62][0] / clear[62][1], 4) if clear[62][1] else None,
            'frames_all_clear_objects_found': frames_with_clear_hits}


def run(repeats: int = 30) -> dict[str, Any]:
    names = load_class_names(config_path('coco80.txt'))
    frames = tum_frames()
    img480 = frames[0][1]
    img360 = cv2.resize(img480, (640, 360))
    out: dict[str, Any] = {'models': {}}
    for name in ('yolox_nano', 'fastestdet'):
        entry: dict[str, Any] = {}
        for threads in (1, 2):
            det = Detector(DetectorConfig(str(model_file(name)), score_threshold=THRESHOLDS[name],
                                          num_threads=threads, class_names=names))
            entry[f'threads_{threads}'] = {'640x480': latency(det, img480, repeats),
                                           '640x360': latency(det, img360, repeats)}
        det = Detector(DetectorConfig(str(model_file(name)), score_threshold=THRESHOLDS[name],
                                      class_names=names))
        entry['reference_agreement'] = reference_agreement(det, frames)
        out['models'][name] = entry
    return out
