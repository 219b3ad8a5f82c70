"""Ground-truth detections from the segmentation pass, with an optional error model."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from semantic_vtr.core.schemas import BoundingBox, Detection, DetectionArray
from semantic_vtr.sim.world import GroundTruthBox

__all__ = ['DetectionErrorModel', 'ground_truth_detections']


@dataclass(frozen=True)
class DetectionErrorModel:
    """How a detector errs: misses, false positives, box jitter and label swaps (all off = 0)."""

    miss_rate: float = 0.0
    false_positives_per_frame: float = 0.0
    box_jitter_px: float = 0.0
    label_swap_rate: float = 0.0
    swap_labels: tuple[tuple[str, int], ...] = (('chair', 56), ('couch', 57), ('tv', 62),
                                                ('potted plant', 58), ('bottle', 39))


def ground_truth_detections(boxes: list[GroundTruthBox], stamp_ns: int, width: int, height: int,
                            frame_id: str = 'camera_optical_frame',
                            errors: DetectionErrorModel | None = None,
                            rng: np.random.Generator | None = None,
                            min_area_fraction: float = 0.0005) -> DetectionArray:
    """Turn ground-truth boxes into a :class:`DetectionArray` (score 1, or perturbed)."""
    e = errors or DetectionErrorModel()
    r = rng or np.random.default_rng(0)
    dets = []
    for b in boxes:
        if b.area_px < min_area_fraction * width * height:
            continue
        if e.miss_rate and r.random() < e.miss_rate:
            continue
        x0, y0, x1, y1 = b.x_min, b.y_min, b.x_max, b.y_max
        if e.box_jitter_px:
            x0, y0, x1, y1 = np.array([x0, y0, x1, y1]) + r.normal(0, e.box_jitter_px, 4)
            x0, x1 = sorted((float(np.clip(x0, 0, width)), float(np.clip(x1, 0, width))))
            y0, y1 = sorted((float(np.clip(y0, 0, height)), float(np.clip(y1, 0, height))))
        label, cid = b.label, b.class_id
        if e.label_swap_rate and r.random() < e.label_swap_rate:
            label, cid = e.swap_labels[int(r.integers(len(e.swap_labels)))]
        dets.append(Detection(cid, label, 1.0, BoundingBox.from_corners(x0, y0, x1, y1),
                              b.truncated))
    n_fp = r.poisson(e.false_positives_per_frame) if e.false_positives_per_frame else 0
    for _ in range(int(n_fp)):
        w, h = r.uniform(20, width / 4), r.uniform(20, height / 3)
        x0, y0 = r.uniform(0, width - w), r.uniform(0, height - h)
        label, cid = e.swap_labels[int(r.integers(len(e.swap_labels)))]
        dets.append(Detection(cid, label, float(r.uniform(0.3, 0.9)),
                              BoundingBox.from_corners(x0, y0, x0 + w, y0 + h), False))
    return DetectionArray(stamp_ns, frame_id, width, height, tuple(dets), 'ground_truth')
