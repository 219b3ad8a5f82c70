"""``semantic-vtr bench reloc``: success rates of both relocalisation methods on synthetic maps
(side by side, same cases), and the time per call versus object count."""
from __future__ import annotations

from collections import Counter
import statistics
import time
from typing import Any, Callable

import numpy as np

from semantic_vtr.bench.synthetic_maps import evaluate, make_case
from semantic_vtr.core.relocalization import (ObjectSet, relocalize_paper, relocalize_robust,
                                              RelocalizationResult)

__all__ = ['SWEEPS', 'run']

METHODS: dict[str, Callable[[ObjectSet, ObjectSet], RelocalizationResult]] = {
    'paper': relocalize_paper, 'robust': relocalize_robust}

# sweep name -> (make_case keyword, values); other parameters at their defaults: 20 objects,
# 40 % repeated labels, 5 cm noise, nothing moved, every object seen, any heading
SWEEPS: dict[str, tuple[str, list[Any]]] = {
    'heading_offset_deg': ('heading_deg', [0, 30, 60, 90, 120, 150, 180]),
    'moved_fraction': ('moved_fraction', [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]),
    'noise_m': ('noise_m', [0.0, 0.05, 0.1, 0.2, 0.3]),
    'repeated_share': ('repeated_share', [0.0, 0.3, 0.5, 0.7]),
    'objects_seen': ('n_seen', [2, 3, 4, 5, 6, 8, 10]),
    'false_positives': ('false_positives', [0, 1, 2, 4, 6]),
}


def _sweep(key: str, values: list[Any], trials: int, seed: int) -> dict[str, Any]:
    rows = []
    for v in values:
        rng = np.random.default_rng(seed)
        stats = {m: Counter() for m in METHODS}
        for _ in range(trials):
            case = make_case(rng, **{key: v})
            for name, fn in METHODS.items():
                res = fn(case.teach, case.repeat)
                ev = evaluate(case, res)
                stats[name]['success'] += int(ev['success'])
                stats[name][res.state.value] += 1
                # a confident answer that is grossly wrong is the dangerous failure
                stats[name]['confident_wrong'] += int(bool(ev['gross_error']))
                stats[name]['inaccurate'] += int(res.ok and not ev['success'] and
                                                 not ev['gross_error'])
        rows.append({'value': v, **{m: {'success_rate': round(stats[m]['success'] / trials, 3),
                                        'confident_wrong_rate': round(
                                            stats[m]['confident_wrong'] / trials, 3),
                                        'relocalised_but_inaccurate_rate': round(
                                            stats[m]['inaccurate'] / trials, 3),
                                        'states': {k: c for k, c in stats[m].items()
                                                   if k.isupper()}}
                                    for m in METHODS}})
    return {'parameter': key, 'trials': trials, 'rows': rows}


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


def run(trials: int = 50, seed: int = 0) -> dict[str, Any]:
    return {
        'criteria': 'success: yaw error < 3 deg, robot position error < 0.1 x room size (8 m), '
                    'scale error < 5 %',
        'defaults': {'objects': 20, 'repeated_share': 0.4, 'noise_m': 0.05, 'moved_fraction': 0.0,
                     'room_m': [8, 6]},
        'sweeps': {name: _sweep(key, values, trials, seed)
                   for name, (key, values) in SWEEPS.items()},
        'time_per_call': _timing([10, 20, 30, 40], 20, seed),
    }
