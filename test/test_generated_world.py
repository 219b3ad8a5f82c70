"""A generated world in the regression tests (sim generate --seed 9: an 11 x 7 m room, 23
objects, an 8.9 m route with four turns), so that tuning to the lab shows up: the teach run
is recorded, mapped offline, and one forward repeat is driven closed-loop in process."""
from __future__ import annotations

import json

import pytest

from semantic_vtr.core.detector import default_model_path
from semantic_vtr.core.engine.detection_stage import make_detector
from semantic_vtr.io.offline_teach import teach_from_bag
from semantic_vtr.io.sim_recorder import plan_runs, record_run
from semantic_vtr.pipeline.repeat import run_repeat
from semantic_vtr.sim.generate import write_world
from semantic_vtr.sim.scenario import taught_route_goals

SEED = 9


@pytest.fixture(scope='module')
def world(tmp_path_factory):
    if not default_model_path().is_file():
        pytest.skip(f'detector model {default_model_path()} not present (../shared/models)')
    tmp = tmp_path_factory.mktemp('world')
    _, sc = write_world(SEED, tmp / f'world{SEED}.yaml')
    runs = {r.name: r for r in plan_runs(sc)}
    record_run(sc, runs['teach'], tmp / 'teach.mcap')
    return sc, runs, teach_from_bag(tmp / 'teach.mcap'), tmp / 'teach.mcap'


def test_generated_world_teach_map_and_a_forward_repeat(world, tmp_path, capsys):
    """bench mapping on this world (docs/benchmarks.md, session 11): 6 objects mapped, 5
    matched, median error 0.06 m -- the detector sees few of the 23 objects from the route (6
    have clean views; with ground-truth boxes the mapper maps 18); bench repeat: fwd01 ARRIVED
    0.147 m, 0.5 deg; its relocalisations recorded and replayed give the same estimates."""
    from semantic_vtr.bench.mapping_bench import evaluate_map, ground_truth_objects, \
        seen_objects
    sc, runs, teach, bag = world
    gt = ground_truth_objects(sc)
    row = evaluate_map(teach, gt, seen_objects(sc, bag, gt))
    assert row['matched'] >= 4 and row['median_position_error_m'] <= 0.15, row
    goal = taught_route_goals(teach.teach_map.metadata)
    res = run_repeat(sc.for_repeat(), teach.teach_map, make_detector(),
                     runs['fwd01'].start, goal['forward'], 'forward', trace=True)
    assert res.final_state == 'ARRIVED', res.to_dict()
    assert res.end_error_m < 0.3 and res.heading_error_deg < 10.0, res.to_dict()
    assert not res.contacts, res.to_dict()
    _replay_reproduces_the_run(sc, teach, res, tmp_path, capsys)


def _replay_reproduces_the_run(sc, teach_run, res, tmp_path, capsys):
    """The run's relocaliser inputs recorded (bench repeat --record-reloc) and replayed
    through the localisation stage: the same estimates, call for call; a changed parameter
    changes them (reloc-replay --set)."""
    from semantic_vtr.bench.reloc_record import read_record, record_path, RelocRecord, \
        replay, write_record
    from semantic_vtr.bench.reloc_trace import teach_objects_truth, teach_to_world, trace_rows
    world = teach_to_world(teach_run, sc.camera.mount)
    rows = trace_rows(res.relocalisations, world, sc.camera.mount)
    assert sum(r['state'] == 'RELOCALISED' for r in rows) >= 5
    path = write_record(record_path(tmp_path, sc.name, 'semantic_vtr', 'fwd01'), RelocRecord(
        sc.name, 'fwd01', 'semantic_vtr', False, teach_run.teach_map, res.localization, world,
        sc.camera.mount, teach_objects_truth(sc, teach_run), 0.5,
        tuple(res.relocalisations), tuple(rows)))
    rec = read_record(path)
    assert len(rec.events) == len(rows) and list(rec.rows) == rows
    assert trace_rows(replay(rec), rec.world, rec.mount) == rows
    strict = trace_rows(replay(rec, {'min_inliers': 12}), rec.world, rec.mount)
    assert not any(r['state'] == 'RELOCALISED' for r in strict)
    from semantic_vtr.cli.main import main
    capsys.readouterr()
    assert main(['reloc-replay', str(path), '--set', 'min_inliers=12', '--json']) == 0
    out = json.loads(capsys.readouterr().out)['records'][0]
    assert out['recorded']['fixes'] == sum(r['state'] == 'RELOCALISED' for r in rows)
    assert out['replayed']['fixes'] == 0 and out['changed'] >= out['recorded']['fixes']
    assert main(['reloc-replay', str(path), '--set', 'min_inliers']) == 1  # no value: refused
