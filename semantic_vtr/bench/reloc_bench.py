"""``semantic-vtr bench reloc``: success rates of both relocalisation methods on synthetic maps
and on object maps from real detections (the TUM office loop: :mod:`semantic_vtr.bench.tum_maps`),
side by side on the same cases, and the time per call versus object count.

Each cell reports the success rate (yaw within 3 deg, position within 0.1 of the room's size,
scale within 5 %), the refusals (NOT_RELOCALISED / AMBIGUOUS) and the confident-wrong rate (an
accepted answer more than 10 deg or 0.1 of the room off, or 20 % in scale: the failure that
drives a robot to the wrong place), with the confidences of the right and of the wrong answers;
over all cases, the share of the robust method's best hypotheses (accepted or not) that were
right per bin of its confidence.
"""
from __future__ import annotations

from collections import Counter
from pathlib import Path
import statistics
import time
from typing import Any, Callable

import numpy as np

from semantic_vtr.bench.synthetic_maps import Case, evaluate, make_case
from semantic_vtr.core.relocalization import (ObjectSet, relocalize_paper, relocalize_robust,
                                              RelocalizationResult, RelocState)

__all__ = ['SWEEPS', 'REAL_CELLS', 'calibration', 'real_data', 'run']

METHODS: dict[str, Callable[[ObjectSet, ObjectSet], RelocalizationResult]] = {
    'paper': relocalize_paper, 'robust': relocalize_robust}

# sweep name -> (make_case keyword, values[, other keywords]); the rest at their defaults: 20
# objects, 40 % repeated labels, 5 cm noise, nothing moved, every object seen, any heading
SWEEPS: dict[str, tuple[str, list[Any]] | tuple[str, list[Any], dict[str, Any]]] = {
    'heading_offset_deg': ('heading_deg', [0, 30, 60, 90, 120, 150, 180]),
    'moved_fraction': ('moved_fraction', [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]),
    'noise_m': ('noise_m', [0.0, 0.05, 0.1, 0.2, 0.3]),
    'repeated_share': ('repeated_share', [0.0, 0.3, 0.5, 0.7, 1.0]),
    # objects of one label only (chairs), the 8 nearest the robot seen: scattered, or in rows
    # where they permute (the relocaliser's exhaustive rival search must refuse those)
    'one_label_layout': ('layout', ['scattered', 'rows'],
                         {'repeated_share': 1.0, 'n_seen': 8}),
    'objects_seen': ('n_seen', [2, 3, 4, 5, 6, 8, 10]),
    'false_positives': ('false_positives', [0, 1, 2, 4, 6]),
}


CONFIDENCE_BINS = (0.0, 0.01, 0.1, 0.5, 0.9, 0.99, 1.0)


def _best_right(case: Case, res: RelocalizationResult) -> bool | None:
    """Whether the best hypothesis (accepted or not) is right: not grossly wrong (within 10
    deg, 0.1 of the room, 20 % in scale); None without one."""
    if res.transform is None:
        return None
    ok = RelocalizationResult(RelocState.RELOCALISED, '', transform=res.transform)
    return not evaluate(case, ok)['gross_error']


def calibration(pairs: list[tuple[float, bool]]) -> list[dict[str, Any]]:
    """Per bin of the robust method's confidence: cases, and the share whose best hypothesis
    was right (what the confidence should say)."""
    conf = np.array([p[0] for p in pairs])
    right = np.array([p[1] for p in pairs], dtype=bool)
    rows = []
    for lo, hi in zip(CONFIDENCE_BINS[:-1], CONFIDENCE_BINS[1:]):
        m = (conf >= lo) & ((conf < hi) if hi < 1.0 else (conf <= hi))
        rows.append({'confidence': [lo, hi], 'cases': int(m.sum()),
                     'right': round(float(right[m].mean()), 3) if m.any() else None})
    return rows


def _cell(cases: list[Case], pairs: list[tuple[float, bool]]) -> dict[str, Any]:
    """Both methods on the same cases: rates, states, and the confidences of the accepted
    answers that were right and that were grossly wrong; ``pairs`` gets the robust method's
    (confidence, best hypothesis right) of each case."""
    out = {}
    for name, fn in METHODS.items():
        stats: Counter[str] = Counter()
        right, wrong = [], []
        for case in cases:
            res = fn(case.teach, case.repeat)
            ev = evaluate(case, res)
            best = _best_right(case, res)
            if name == 'robust' and best is not None:
                pairs.append((float(res.confidence), best))
            stats['success'] += int(ev['success'])
            stats[res.state.value] += 1
            # a confident answer that is grossly wrong is the dangerous failure
            stats['confident_wrong'] += int(bool(ev['gross_error']))
            stats['inaccurate'] += int(res.ok and not ev['success'] and not ev['gross_error'])
            if res.ok:
                (wrong if ev['gross_error'] else right).append(float(res.confidence))
        n = max(1, len(cases))
        out[name] = {'success_rate': round(stats['success'] / n, 3),
                     'confident_wrong_rate': round(stats['confident_wrong'] / n, 3),
                     'relocalised_but_inaccurate_rate': round(stats['inaccurate'] / n, 3),
                     'refused_rate': round((n - stats['RELOCALISED']) / n, 3),
                     'states': {k: c for k, c in stats.items() if k.isupper()},
                     'confidence_right': _spread(right), 'confidence_wrong': _spread(wrong)}
    return out


def _spread(values: list[float]) -> dict[str, float] | None:
    return None if not values else {'min': round(min(values), 3),
                                    'median': round(statistics.median(values), 3),
                                    'max': round(max(values), 3)}


def _sweep(key: str, values: list[Any], trials: int, seed: int,
           pairs: list[tuple[float, bool]], fixed: dict[str, Any] | None = None
           ) -> dict[str, Any]:
    rows = []
    for v in values:
        rng = np.random.default_rng(seed)
        kw = {**(fixed or {}), key: v}
        rows.append({'value': v, **_cell([make_case(rng, **kw) for _ in range(trials)],
                                         pairs)})
    out: dict[str, Any] = {'parameter': key, 'trials': trials, 'rows': rows}
    if fixed:
        out['fixed'] = fixed
    return out


# the real-data cells: name -> make_real_case keywords (the objects seen: the nearest to a
# random one of the repeat map, a partial view; moved 0.5-1.5 m; spurious objects anywhere)
REAL_CELLS: dict[str, dict[str, Any]] = {
    'full map': {},
    '12 objects seen': {'n_seen': 12}, '8 objects seen': {'n_seen': 8},
    '6 objects seen': {'n_seen': 6}, '4 objects seen': {'n_seen': 4},
    '2 spurious': {'spurious': 2}, '4 spurious': {'spurious': 4},
    '30 % moved': {'moved_fraction': 0.3}, '60 % moved': {'moved_fraction': 0.6},
    '8 seen, 30 % moved, 2 spurious': {'n_seen': 8, 'moved_fraction': 0.3, 'spurious': 2},
    '6 seen, 30 % moved, 2 spurious': {'n_seen': 6, 'moved_fraction': 0.3, 'spurious': 2},
    '8 seen, 60 % moved': {'n_seen': 8, 'moved_fraction': 0.6},
}


def real_data(trials: int, seed: int, tum_dir: str | None = None,
              pairs: list[tuple[float, bool]] | None = None) -> dict[str, Any]:
    """The cells of :data:`REAL_CELLS` on the TUM office maps (``skipped`` with the reason
    when the shared data are not there)."""
    from semantic_vtr.bench.tum_maps import default_tum_dir, make_real_case, teach_and_repeat
    path = default_tum_dir() if tum_dir is None else Path(tum_dir)
    if not path.is_dir():
        return {'skipped': f'no TUM data at {path} (set SEMANTIC_VTR_TUM)'}
    teach, repeat = teach_and_repeat(path)
    cells = {}
    for name, kw in REAL_CELLS.items():
        rng = np.random.default_rng(seed)
        cells[name] = {'trials': trials, **_cell(
            [make_real_case(rng, teach, repeat, **kw) for _ in range(trials)],
            [] if pairs is None else pairs)}
    return {'data': str(path), 'teach_objects': len(teach[0]),
            'repeat_objects': len(repeat[0]), 'labels': sorted(set(teach[0])), 'cells': cells}


def _timing(counts: list[int], repeats: int, seed: int) -> list[dict[str, Any]]:
    out = []
    for n in counts:
        rng = np.random.default_rng(seed)
        case = make_case(rng, n_objects=n)
        row: dict[str, Any] = {'objects': n}
        for name, fn in METHODS.items():
            fn(case.teach, case.repeat)
            ts = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                fn(case.teach, case.repeat)
                ts.append((time.perf_counter() - t0) * 1e3)
            row[f'{name}_ms'] = round(statistics.median(ts), 3)
        out.append(row)
    return out


def _timing_one_label(counts: list[int], cases: int, seed: int) -> list[dict[str, Any]]:
    """The robust method on rooms of one label (the half of the objects nearest the robot
    seen), where its exhaustive rival search runs: median and slowest call over ``cases``
    different rooms per count (the search's cost depends on how far a fit gets)."""
    out = []
    for n in counts:
        rng = np.random.default_rng(seed)
        ts = []
        for _ in range(cases):
            case = make_case(rng, n_objects=n, repeated_share=1.0, n_seen=n // 2)
            t0 = time.perf_counter()
            relocalize_robust(case.teach, case.repeat)
            ts.append((time.perf_counter() - t0) * 1e3)
        out.append({'objects': n, 'seen': n // 2, 'cases': cases,
                    'robust_ms_median': round(statistics.median(ts), 1),
                    'robust_ms_max': round(max(ts), 1)})
    return out


def run(trials: int = 50, seed: int = 0, tum_dir: str | None = None) -> dict[str, Any]:
    pairs: list[tuple[float, bool]] = []
    out = {
        'criteria': 'success: yaw error < 3 deg, robot position error < 0.1 x room size (8 m), '
                    'scale error < 5 %',
        'defaults': {'objects': 20, 'repeated_share': 0.4, 'noise_m': 0.05, 'moved_fraction': 0.0,
                     'room_m': [8, 6]},
        'sweeps': {name: _sweep(spec[0], spec[1], trials, seed, pairs,
                                fixed=spec[2] if len(spec) > 2 else None)  # type: ignore[misc]
                   for name, spec in SWEEPS.items()},
        'real_data': real_data(trials, seed, tum_dir, pairs),
        'time_per_call': _timing([10, 20, 30, 40], 20, seed),
        'time_per_call_one_label': _timing_one_label([16, 30], 10, seed),
    }
    out['confidence_calibration'] = calibration(pairs)  # all the cases above, robust
    return out
