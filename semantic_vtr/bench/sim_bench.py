"""``semantic-vtr bench sim``: render rates and the real detector's recall on rendered views."""
from __future__ import annotations

from collections import defaultdict
import math
import statistics
import time
from typing import Any, Callable

import numpy as np

from semantic_vtr.bench.matching import match_boxes
from semantic_vtr.core.detector import Detector
from semantic_vtr.sim.scenario import Scenario
from semantic_vtr.sim.world import GroundTruthBox, SimWorld

__all__ = ['sample_free_poses', 'render_rates', 'clean_views', 'detector_recall']


def sample_free_poses(scenario: Scenario, n: int, seed: int = 0, clearance_m: float = 0.6,
                      free: Callable[[float, float], float] | None = None
                      ) -> list[tuple[float, float, float]]:
    """Random robot poses inside the room, at any heading, at least ``clearance_m`` from the
    walls and from what ``free(x, y)`` measures the distance to (default: the objects' centres;
    ``Footprints.clearance`` for props, inner walls and the objects' footprints)."""
    rng = np.random.default_rng(seed)
    sx, sy = scenario.room_size
    objs = np.array([[o.x, o.y] for o in scenario.objects]).reshape(-1, 2)
    if free is None:
        def free(x: float, y: float) -> float:
            return float(np.min(np.hypot(objs[:, 0] - x, objs[:, 1] - y))) if len(objs) \
                else math.inf
    poses: list[tuple[float, float, float]] = []
    while len(poses) < n:
        x = rng.uniform(-sx / 2 + clearance_m, sx / 2 - clearance_m)
        y = rng.uniform(-sy / 2 + clearance_m, sy / 2 - clearance_m)
        if free(x, y) >= clearance_m:
            poses.append((x, y, rng.uniform(-math.pi, math.pi)))
    return poses


def render_rates(world: SimWorld, poses: list[tuple[float, float, float]]) -> dict[str, float]:
    """Median RGB render time and RGB + segmentation time [ms] (and fps)."""
    rgb, seg = [], []
    for x, y, yaw in poses:
        world.set_robot_pose(x, y, yaw)
        t0 = time.perf_counter()
        world.render_rgb()
        t1 = time.perf_counter()
        world.ground_truth_boxes()
        t2 = time.perf_counter()
        rgb.append((t1 - t0) * 1e3)
        seg.append((t2 - t1) * 1e3)
    m_rgb, m_seg = statistics.median(rgb), statistics.median(seg)
    return {'rgb_ms': round(m_rgb, 2), 'rgb_fps': round(1e3 / m_rgb, 1),
            'segmentation_ms': round(m_seg, 2),
            'rgb_plus_segmentation_fps': round(1e3 / (m_rgb + m_seg), 1)}


def clean_views(world: SimWorld, boxes: list[GroundTruthBox], min_area_fraction: float = 0.02,
                min_visible: float = 0.8) -> list[GroundTruthBox]:
    """The boxes a detector can be asked to find in this render: not truncated, at least
    ``min_area_fraction`` of the image, at most ``1 - min_visible`` occluded (visible pixels /
    pixels of the object rendered alone)."""
    image_px = world.camera.width * world.camera.height
    candidates = [b for b in boxes if not b.truncated and
                  b.area_px >= min_area_fraction * image_px]
    alone = world.silhouette_pixels([b.object_index for b in candidates])
    return [b for b in candidates if b.pixels >= min_visible * max(1, alone[b.object_index])]


def detector_recall(world: SimWorld, detector: Detector, poses: list[tuple[float, float, float]],
                    min_area_fraction: float = 0.02, min_visible: float = 0.8
                    ) -> dict[str, Any]:
    """Recall on clean ground-truth boxes (not truncated, >= 2 % of the image, at most 20 %
    occluded: visible pixels / pixels of the object rendered alone) and precision over all
    detections, per class and pooled (IoU >= 0.5, same class)."""
    per_class: dict[str, dict[str, int]] = defaultdict(lambda: {'clean': 0, 'hit': 0})
    tp = fp = 0
    for x, y, yaw in poses:
        world.set_robot_pose(x, y, yaw)
        img = world.render_rgb()
        boxes = world.ground_truth_boxes()
        dets = detector.detect(img).detections
        truth = np.array([[b.x_min, b.y_min, b.x_max, b.y_max] for b in boxes]).reshape(-1, 4)
        truth_cls = np.array([b.class_id for b in boxes], dtype=np.int64)
        pred = np.array([d.bbox.corners for d in dets]).reshape(-1, 4)
        pred_cls = np.array([d.class_id for d in dets], dtype=np.int64)
        pred_score = np.array([d.score for d in dets])
        matches = match_boxes(pred, pred_cls, pred_score, truth, truth_cls)
        matched = {boxes[j].object_index for _, j, _ in matches}
        tp += len(matches)
        fp += len(dets) - len(matches)
        for b in clean_views(world, boxes, min_area_fraction, min_visible):
            per_class[b.label]['clean'] += 1
            per_class[b.label]['hit'] += int(b.object_index in matched)
    clean = sum(c['clean'] for c in per_class.values())
    hits = sum(c['hit'] for c in per_class.values())
    return {
        'views': len(poses), 'clean_boxes': clean,
        'recall_clean': round(hits / clean, 4) if clean else None,
        'precision': round(tp / (tp + fp), 4) if tp + fp else None,
        'false_positives_per_frame': round(fp / max(1, len(poses)), 3),
        'per_class': {k: {'clean': v['clean'], 'recall': round(v['hit'] / v['clean'], 3)
                          if v['clean'] else None} for k, v in sorted(per_class.items())},
    }
