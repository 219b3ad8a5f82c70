"""Synthetic teach / repeat object maps drawn from realistic rooms, with known ground truth.

A room (default 8 x 6 m) holds objects of indoor labels with a share of repeated labels. The
teach map is the room in a teach SLAM frame (random scale, yaw, offset); the repeat map is what
a repeat run saw (a subset, some objects moved, noise, false positives) in another random frame.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.geometry import wrap_angle
from semantic_vtr.core.relocalization import ObjectSet, RelocalizationResult, Similarity4

__all__ = ['LABELS', 'Case', 'make_room', 'make_case', 'evaluate', 'random_similarity']

LABELS = ('chair', 'tv', 'potted plant', 'bottle', 'couch', 'clock', 'laptop', 'teddy bear',
          'vase', 'cup', 'suitcase', 'umbrella', 'microwave', 'refrigerator', 'book', 'bed')


@dataclass(frozen=True)
class Case:
    """One relocalisation problem with its answer."""

    teach: ObjectSet
    repeat: ObjectSet
    truth: Similarity4  # repeat map -> teach map
    teach_units_per_m: float
    room_size_m: float  # the room's larger side
    probe_repeat: NDArray[np.float64]  # a point of the repeat map (the robot) to score with


def make_room(rng: np.random.Generator, n_objects: int, repeated_share: float,
              room: tuple[float, float] = (8.0, 6.0), layout: str = 'scattered'
              ) -> tuple[list[str], NDArray[np.float64]]:
    """Labels and metric positions; about ``repeated_share`` of the objects share their label.

    ``layout``: 'scattered' (every object anywhere) or 'rows' (the objects of repeated labels
    in straight rows 0.6 m apart, as chairs along a table: the layout in which objects of one
    label permute, a row shifted by one)."""
    n_rep = int(round(repeated_share * n_objects))
    n_unique = n_objects - n_rep
    labels = [str(v) for v in rng.choice(
        LABELS, size=min(len(LABELS), max(1, n_unique + (1 if n_rep else 0))), replace=False)]
    unique = labels[:n_unique] if n_rep == 0 else labels[: max(0, n_unique)]
    pool = labels[: max(1, min(len(labels), max(1, n_rep // 2)))]
    out = list(unique) + [str(rng.choice(pool)) for _ in range(n_rep)]
    out = out[:n_objects]
    while len(out) < n_objects:
        out.append(str(rng.choice(LABELS)))
    pos = np.c_[rng.uniform(-room[0] / 2, room[0] / 2, n_objects),
                rng.uniform(-room[1] / 2, room[1] / 2, n_objects),
                rng.uniform(0.0, 1.5, n_objects)]
    if layout == 'rows':
        _place_in_rows(rng, pos, [i for i, lbl in enumerate(out) if out.count(lbl) > 1], room)
    elif layout != 'scattered':
        raise ValueError(f"layout must be 'scattered' or 'rows', not {layout!r}")
    return out, pos


def _place_in_rows(rng: np.random.Generator, pos: NDArray[np.float64], idx: list[int],
                   room: tuple[float, float], spacing_m: float = 0.6) -> None:
    """Put the objects ``idx`` in rows of 3-6, ``spacing_m`` apart, along x or y (in place)."""
    k = 0
    while k < len(idx):
        n = int(rng.integers(3, 7))
        run = idx[k:k + n]
        length = spacing_m * (len(run) - 1)
        along = rng.integers(2)  # the row's direction: x or y
        lo = np.array([-room[0] / 2, -room[1] / 2])
        hi = np.array([room[0] / 2, room[1] / 2])
        hi[along] -= length
        start = rng.uniform(lo, hi)
        for j, i in enumerate(run):
            pos[i, :2] = start
            pos[i, along] += spacing_m * j
            pos[i, 2] = 0.45
        k += n


def random_similarity(rng: np.random.Generator, yaw: float, log_scale: float) -> Similarity4:
    """A SLAM frame's arbitrary scale ``exp(log_scale)``, heading ``yaw`` and origin."""
    s = float(math.exp(log_scale))
    t = rng.uniform(-3.0, 3.0, 3) * np.array([1.0, 1.0, 0.2])
    return Similarity4(s, float(wrap_angle(yaw)), (float(t[0]), float(t[1]), float(t[2])))


def make_case(rng: np.random.Generator, n_objects: int = 20, heading_deg: float | None = None,
              moved_fraction: float = 0.0, noise_m: float = 0.05,
              repeated_share: float = 0.4, n_seen: int | None = None,
              false_positives: int = 0, room: tuple[float, float] = (8.0, 6.0),
              layout: str = 'scattered') -> Case:
    labels, world = make_room(rng, n_objects, repeated_share, room, layout)
    # teach frame: metres -> teach units (monocular SLAM: arbitrary scale, yaw, origin)
    w2t = random_similarity(rng, rng.uniform(-math.pi, math.pi), rng.uniform(-1.0, 1.0))
    teach_pos = w2t.apply(world)
    # the repeat run: moved objects, noise, partial view, false positives
    rep_world = world.copy()
    n_moved = int(round(moved_fraction * n_objects))
    moved = rng.choice(n_objects, size=n_moved, replace=False)
    rep_world[moved, 0] = rng.uniform(-room[0] / 2, room[0] / 2, n_moved)
    rep_world[moved, 1] = rng.uniform(-room[1] / 2, room[1] / 2, n_moved)
    rep_world += rng.normal(0.0, noise_m, rep_world.shape) * np.array([1.0, 1.0, 0.5])
    idx = np.arange(n_objects)
    robot = np.array([rng.uniform(-room[0] / 3, room[0] / 3), rng.uniform(-room[1] / 3,
                                                                            room[1] / 3), 0.4])
    if n_seen is not None and n_seen < n_objects:
        # the objects nearest to the repeat start are the ones its short initial motion sees
        near = np.argsort(np.linalg.norm(world[:, :2] - robot[:2], axis=1))
        idx = np.sort(near[:n_seen])
    rep_labels = [labels[i] for i in idx]
    rep_world = rep_world[idx]
    if false_positives:
        fp = np.c_[rng.uniform(-room[0] / 2, room[0] / 2, false_positives),
                   rng.uniform(-room[1] / 2, room[1] / 2, false_positives),
                   rng.uniform(0.0, 1.5, false_positives)]
        rep_world = np.vstack([rep_world, fp])
        rep_labels += [str(rng.choice(LABELS[:6])) for _ in range(false_positives)]
    # repeat frame: its own scale and a heading offset to the teach frame
    yaw_r = rng.uniform(-math.pi, math.pi) if heading_deg is None else \
        w2t.yaw_rad + math.radians(heading_deg) * rng.choice([-1.0, 1.0])
    w2r = random_similarity(rng, yaw_r, rng.uniform(-1.6, 1.6))
    rep_pos = w2r.apply(rep_world)
    truth = w2t.compose(w2r.inverse())
    perm = rng.permutation(len(rep_pos))  # object order carries no information
    teach = ObjectSet(np.arange(n_objects), tuple(labels), teach_pos)
    repeat = ObjectSet(np.arange(len(rep_pos))[perm] + 1000, tuple(rep_labels[i] for i in perm),
                       rep_pos[perm])
    return Case(teach, repeat, truth, w2t.scale, max(room), w2r.apply(robot[None])[0])


def evaluate(case: Case, result: RelocalizationResult, yaw_tol_deg: float = 3.0,
             pos_tol_rel: float = 0.1, scale_tol: float = 0.05) -> dict[str, float | bool]:
    """Errors of a result against the truth; ``success`` per the benchmark's criteria."""
    if result.transform is None or not result.ok:
        return {'success': False, 'relocalised': False, 'gross_error': False}
    est, tru = result.transform, case.truth
    yaw_err = abs(float(wrap_angle(est.yaw_rad - tru.yaw_rad)))
    p_est = est.apply(case.probe_repeat[None])[0]
    p_tru = tru.apply(case.probe_repeat[None])[0]
    pos_err_m = float(np.linalg.norm(p_est[:2] - p_tru[:2])) / case.teach_units_per_m
    scale_err = abs(est.scale / tru.scale - 1.0)
    ok = (math.degrees(yaw_err) < yaw_tol_deg and pos_err_m < pos_tol_rel * case.room_size_m
          and scale_err < scale_tol)
    # a gross error: the answer is not just inaccurate but wrong (wrong correspondences)
    gross = (math.degrees(yaw_err) > 10.0 or pos_err_m > pos_tol_rel * case.room_size_m
             or scale_err > 0.2)
    return {'success': bool(ok), 'relocalised': True, 'gross_error': bool(gross),
            'yaw_err_deg': math.degrees(yaw_err), 'pos_err_m': pos_err_m,
            'scale_err': scale_err}
