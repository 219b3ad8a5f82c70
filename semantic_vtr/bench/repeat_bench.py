"""``semantic-vtr bench repeat [--full]``: closed-loop repeats in the simulator from the protocol's
starts (10 forward, 7 backward, 7 forward with 5 objects moved) against a teach map built from
the simulated teach drive; per run and aggregated end-point and heading errors, and the paper's
Table I beside them. Without ``--full``: one forward and one backward start."""
from __future__ import annotations

import math
from pathlib import Path
import statistics
import tempfile
from typing import Any

import numpy as np

from semantic_vtr.core.detector import default_model_path
from semantic_vtr.io.bag import BagReader
from semantic_vtr.io.offline_teach import make_detector, teach_from_bag
from semantic_vtr.io.sim_recorder import plan_runs, record_run
from semantic_vtr.pipeline.repeat import route_goals, run_repeat
from semantic_vtr.sim.scenario import Scenario
from semantic_vtr.sim.world import SimWorld

__all__ = ['PAPER_TABLE_I', 'run']

PAPER_TABLE_I = {'forward': {'end_error_m': (0.41, 0.26), 'heading_error_deg': (10.5, 9.4)},
                 'backward': {'end_error_m': (0.60, 0.20), 'heading_error_deg': (63.1, 19.2)}}


def _stats(values: list[float]) -> dict[str, float] | None:
    if not values:
        return None
    return {'mean': round(statistics.fmean(values), 3),
            'std': round(statistics.pstdev(values), 3), 'median': round(statistics.median(values),
                                                                        3)}


def run(sc: Scenario, full: bool = False, max_time_s: float = 120.0) -> dict[str, Any]:
    runs = plan_runs(sc)
    starts = [r for r in runs if r.kind != 'teach'] if full else \
        [r for r in runs if r.name in ('fwd04', 'bwd01')]
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / 'teach.mcap'
        world = SimWorld(sc)
        try:
            record_run(sc, runs[0], bag, world=world)
        finally:
            world.close()
        teach = teach_from_bag(bag).teach_map
        goal = route_goals([m for _, _, m in BagReader(bag).read_all(['/ground_truth/pose'])])
    detector = make_detector(default_model_path())
    rows = []
    for spec in starts:
        res = run_repeat(sc.with_moved_objects() if spec.moved else sc, teach, detector,
                         spec.start, goal[spec.kind], spec.kind, max_time_s=max_time_s)
        rows.append({'run': spec.name, 'moved_objects': spec.moved,
                     'start_distance_to_goal_m': round(math.hypot(
                         spec.start[0] - goal[spec.kind][0], spec.start[1] - goal[spec.kind][1]),
                         3), **res.to_dict()})
    summary: dict[str, Any] = {}
    for group, sel in (('forward', lambda r: r['direction'] == 'forward' and not
                        r['moved_objects']),
                       ('backward', lambda r: r['direction'] == 'backward'),
                       ('forward_moved_objects', lambda r: r['moved_objects'])):
        g = [r for r in rows if sel(r)]
        if not g:
            continue
        done = [r for r in g if r['final_state'] == 'ARRIVED']
        summary[group] = {'runs': len(g), 'arrived': len(done),
                          'end_error_m': _stats([r['end_error_m'] for r in g]),
                          'heading_error_deg': _stats([r['heading_error_deg'] for r in g]),
                          'frame_ms_median': round(float(np.median(
                              [r['median_frame_ms'] for r in g if r['median_frame_ms']])), 1)}
    return {'scenario': sc.name, 'full_protocol': full, 'teach_objects': len(teach.objects),
            'runs': rows, 'summary': summary, 'paper_table_i': PAPER_TABLE_I,
            'note': 'this project only (the paper baseline, odometry-only and ORB image '
                    'relocalisation baselines are not implemented yet)'}
