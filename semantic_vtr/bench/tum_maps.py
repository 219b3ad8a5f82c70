"""Object maps from the real TUM fr3/long_office_household sequence, for relocalisation tests.

Reference YOLO boxes of all 2,585 frames + the mocap ground-truth poses: each confident, fully
visible box gives a viewing ray through its centre; rays of one class from different frames are
intersected pairwise, the intersections are clustered, and each dense cluster becomes an object.
Two parts of the loop (beginning and end) give two maps of the same desks seen from different
viewpoints, in the ground-truth world frame (z up): :func:`teach_and_repeat`. The data are the
shared TUM frames (``../shared/data``, never part of the package): :func:`default_tum_dir`.
"""
from __future__ import annotations

import os
from pathlib import Path
import tarfile
from typing import Any

import numpy as np

from semantic_vtr.core.geometry import matrix_from_quat

__all__ = ['NAMES', 'default_tum_dir', 'load', 'object_map', 'teach_and_repeat', 'make_real_case']

K = np.array([[535.4, 0.0, 320.1], [0.0, 539.2, 247.6], [0.0, 0.0, 1.0]])
NAMES = {39: 'bottle', 56: 'chair', 73: 'book', 62: 'tv', 66: 'keyboard', 41: 'cup',
         64: 'mouse', 77: 'teddy bear'}


def default_tum_dir() -> Path:
    """``$SEMANTIC_VTR_TUM``, else the shared data beside the source checkout."""
    env = os.environ.get('SEMANTIC_VTR_TUM')
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[3] / 'shared' / 'data' / \
        'tum_fr3_long_office_household'


def teach_and_repeat(tum: Path, seed: int = 0
                     ) -> tuple[tuple[list[str], np.ndarray], tuple[list[str], np.ndarray]]:
    """The object maps of the loop's first 45 % (teach) and last 45 % (repeat), in the
    ground-truth frame: (labels, positions (N, 3)) each."""
    boxes, gt = load(tum)
    t0, t1 = min(boxes), max(boxes)
    span = t1 - t0
    rng = np.random.default_rng(seed)
    return (object_map(boxes, gt, t0, t0 + 0.45 * span, rng),
            object_map(boxes, gt, t0 + 0.55 * span, t1, rng))


def load(tum: Path) -> tuple[dict[float, list[list[float]]], np.ndarray]:
    """The reference YOLO boxes per frame stamp and the ground-truth trajectory (TUM rows)."""
    boxes: dict[float, list[list[float]]] = {}
    path = tum / 'detections_yolo_eao_slam' / 'yolo_txts_all_2585_frames.tar.gz'
    with tarfile.open(path, 'r|gz') as tf:  # streaming: one pass over the archive
        for m in tf:
            if m.isfile() and m.name.endswith('.txt'):
                text = tf.extractfile(m).read().decode()  # type: ignore[union-attr]
                boxes[float(Path(m.name).stem)] = [[float(v) for v in line.split()]
                                                   for line in text.splitlines() if line.strip()]
    return boxes, np.loadtxt(tum / 'groundtruth.txt')


def _pose(gt: np.ndarray, t: float) -> np.ndarray | None:
    i = int(np.searchsorted(gt[:, 0], t))
    if i <= 0 or i >= len(gt):
        return None
    j = i if abs(gt[i, 0] - t) < abs(gt[i - 1, 0] - t) else i - 1
    if abs(gt[j, 0] - t) > 0.02:
        return None
    T = np.eye(4)
    T[:3, :3] = matrix_from_quat(gt[j, 4:8])
    T[:3, 3] = gt[j, 1:4]
    return T


def object_map(boxes: dict[float, list[list[float]]], gt: np.ndarray, t0: float, t1: float,
               rng: np.random.Generator, min_score: float = 0.5, every: int = 3
               ) -> tuple[list[str], np.ndarray]:
    """Objects (labels, positions) triangulated from the frames with stamps in [t0, t1)."""
    Kinv = np.linalg.inv(K)
    rays: dict[int, list[tuple[np.ndarray, np.ndarray, float]]] = {}
    for k, t in enumerate(sorted(s for s in boxes if t0 <= s < t1)):
        if k % every:
            continue
        T = _pose(gt, t)
        if T is None:
            continue
        for cid, x, y, w, h, score in boxes[t]:
            if score < min_score or int(cid) not in NAMES or x <= 2 or y <= 2 or \
                    x + w >= 638 or y + h >= 478:
                continue
            d = T[:3, :3] @ (Kinv @ np.array([x + w / 2, y + h / 2, 1.0]))
            rays.setdefault(int(cid), []).append((T[:3, 3], d / np.linalg.norm(d), t))
    labels, positions = [], []
    for cid, rs in rays.items():
        if len(rs) < 10:
            continue
        C = np.array([r[0] for r in rs])
        D = np.array([r[1] for r in rs])
        ts = np.array([r[2] for r in rs])
        n = len(rs)
        i = rng.integers(0, n, 20000)
        j = rng.integers(0, n, 20000)
        keep = (np.abs(ts[i] - ts[j]) > 1.0) & (np.linalg.norm(C[i] - C[j], axis=1) > 0.3)
        i, j = i[keep], j[keep]
        # closest points of two rays
        w0 = C[i] - C[j]
        a = (D[i] * D[i]).sum(1)
        b = (D[i] * D[j]).sum(1)
        c = (D[j] * D[j]).sum(1)
        d_ = (D[i] * w0).sum(1)
        e = (D[j] * w0).sum(1)
        den = a * c - b * b
        ok = den > 1e-3
        s = (b * e - c * d_)[ok] / den[ok]
        u = (a * e - b * d_)[ok] / den[ok]
        P = C[i][ok] + s[:, None] * D[i][ok]
        Q = C[j][ok] + u[:, None] * D[j][ok]
        close = (np.linalg.norm(P - Q, axis=1) < 0.05) & (s > 0.3) & (u > 0.3) & (s < 6) & (u < 6)
        pts = (P[close] + Q[close]) / 2
        # greedy density clustering (one distance matrix per class, points masked as used)
        if len(pts) > 2500:
            pts = pts[rng.choice(len(pts), 2500, replace=False)]
        dx = pts[:, None, 0] - pts[None, :, 0]
        dy = pts[:, None, 1] - pts[None, :, 1]
        d2 = dx * dx + dy * dy
        alive = np.ones(len(pts), dtype=bool)
        while alive.sum() >= 40:
            support = ((d2 < 0.04) & alive[None, :]).sum(axis=1) * alive
            best = int(np.argmax(support))
            if support[best] < 40:
                break
            member = (d2[best] < 0.04) & alive
            labels.append(NAMES[cid])
            positions.append(np.median(pts[member], axis=0))
            alive &= ~(d2[best] < 0.16)
    return labels, np.array(positions).reshape(-1, 3)


def make_real_case(rng: np.random.Generator, teach: tuple[list[str], np.ndarray],
                   repeat: tuple[list[str], np.ndarray], n_seen: int | None = None,
                   moved_fraction: float = 0.0, spurious: int = 0) -> Any:
    """A relocalisation problem from the real maps (:func:`teach_and_repeat`): the teach map in
    a random SLAM frame; of the repeat map the ``n_seen`` objects nearest a random one of them
    (a partial view), ``moved_fraction`` of those moved 0.5-1.5 m, ``spurious`` objects of the
    teach map's labels added anywhere in its extent, all in another random frame. A
    :class:`~semantic_vtr.bench.synthetic_maps.Case` (scored by its ``evaluate``)."""
    from semantic_vtr.bench.synthetic_maps import Case, random_similarity
    from semantic_vtr.core.relocalization import ObjectSet
    (t_labels, t_world), (r_labels, r_world) = teach, repeat
    w2t = random_similarity(rng, rng.uniform(-np.pi, np.pi), rng.uniform(-1.0, 1.0))
    idx = np.arange(len(r_labels))
    if n_seen is not None and n_seen < len(idx):
        anchor = r_world[rng.integers(len(idx)), :2]
        idx = np.sort(np.argsort(np.linalg.norm(r_world[:, :2] - anchor, axis=1))[:n_seen])
    world = r_world[idx].copy()
    labels = [r_labels[i] for i in idx]
    moved = rng.choice(len(idx), size=int(round(moved_fraction * len(idx))), replace=False)
    angle = rng.uniform(-np.pi, np.pi, len(moved))
    world[moved, :2] += rng.uniform(0.5, 1.5, len(moved))[:, None] * np.c_[np.cos(angle),
                                                                             np.sin(angle)]
    lo, hi = t_world.min(axis=0), t_world.max(axis=0)
    if spurious:
        world = np.vstack([world, rng.uniform(lo, hi, (spurious, 3))])
        labels += [str(rng.choice(t_labels)) for _ in range(spurious)]
    w2r = random_similarity(rng, rng.uniform(-np.pi, np.pi), rng.uniform(-1.6, 1.6))
    perm = rng.permutation(len(world))  # object order carries no information
    rep_pos = w2r.apply(world)[perm]
    return Case(ObjectSet(np.arange(len(t_labels)), tuple(t_labels), w2t.apply(t_world)),
                ObjectSet(np.arange(len(world)) + 1000, tuple(labels[i] for i in perm), rep_pos),
                w2t.compose(w2r.inverse()), w2t.scale, float(max(hi[:2] - lo[:2])),
                rep_pos.mean(axis=0))
