"""Box matching for detector scoring: IoU and greedy same-class matching."""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ['iou_matrix', 'match_boxes']


def iou_matrix(a: NDArray[np.floating], b: NDArray[np.floating]) -> NDArray[np.float64]:
    """IoU of every box of ``a (N, 4)`` with every box of ``b (M, 4)`` (x1 y1 x2 y2).

    >>> iou_matrix(np.array([[0, 0, 2, 2.]]), np.array([[1, 0, 3, 2.], [0, 0, 2, 2]])).round(3)
    array([[0.333, 1.   ]])
    """
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    x1 = np.maximum(a[:, None, 0], b[None, :, 0])
    y1 = np.maximum(a[:, None, 1], b[None, :, 1])
    x2 = np.minimum(a[:, None, 2], b[None, :, 2])
    y2 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = (x2 - x1).clip(0) * (y2 - y1).clip(0)
    area_a = ((a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1]))[:, None]
    area_b = ((b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]))[None, :]
    return inter / np.maximum(area_a + area_b - inter, 1e-12)


def match_boxes(pred: NDArray[np.floating], pred_cls: NDArray[np.integer],
                pred_score: NDArray[np.floating], truth: NDArray[np.floating],
                truth_cls: NDArray[np.integer], iou_threshold: float = 0.5
                ) -> list[tuple[int, int, float]]:
    """Greedy one-to-one matching by descending score: ``[(pred_i, truth_j, iou)]``."""
    if len(pred) == 0 or len(truth) == 0:
        return []
    iou = iou_matrix(pred, truth)
    iou[np.asarray(pred_cls)[:, None] != np.asarray(truth_cls)[None, :]] = 0.0
    used: set[int] = set()
    out = []
    for i in np.argsort(-np.asarray(pred_score)):
        j = int(np.argmax(np.where([k in used for k in range(len(truth))], -1.0, iou[i])))
        if iou[i, j] >= iou_threshold and j not in used:
            used.add(j)
            out.append((int(i), j, float(iou[i, j])))
    return out
