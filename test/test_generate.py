"""Generated worlds (sim/generate.py): every world of a seed range is a valid scenario whose
room, objects, route and starts lie in the protocol's ranges, free where they must be."""
from __future__ import annotations

import math

import numpy as np
import pytest

from semantic_vtr.io.sim_recorder import plan_runs
from semantic_vtr.sim.generate import (_Box, _footprint, generate_world, model_sizes,
                                       WALL_ONLY, WorldLimits, write_world)

SEEDS = range(1, 13)


@pytest.fixture(scope='module')
def sizes():
    return model_sizes()


@pytest.fixture(scope='module')
def worlds(sizes):
    return {seed: generate_world(seed, sizes) for seed in SEEDS}


def _route_points(wp):
    pts = np.array(wp, dtype=float)
    return np.concatenate([a + (b - a) * np.linspace(0, 1, 50)[:, None]
                           for a, b in zip(pts, pts[1:])])


def _plain(value):
    """Only the YAML-safe types (no numpy scalars) anywhere in the document."""
    if isinstance(value, dict):
        return all(isinstance(k, str) and _plain(v) for k, v in value.items())
    if isinstance(value, list):
        return all(_plain(v) for v in value)
    return type(value) in (int, float, str, bool)


def test_a_seed_is_a_world(sizes, worlds):
    assert all(_plain(doc) for doc in worlds.values())
    assert generate_world(3, sizes) == worlds[3]
    assert worlds[3] != worlds[4]


def test_worlds_lie_in_the_protocol_ranges(worlds, sizes):
    lim = WorldLimits()
    shapes = set()
    for seed, doc in worlds.items():
        shapes.add(doc['generated']['shape'])
        w, h = doc['room']['size']
        assert 5.0 <= w <= 12.0 and 5.0 <= h <= 12.0, seed
        objects = doc['objects']
        assert 12 <= len(objects) <= 30, seed
        labels = [o['model'] for o in objects]
        assert len(set(labels)) < len(labels), seed  # repeated models (and labels)
        wp = np.array(doc['teach']['waypoints'])
        seg = np.diff(wp, axis=0)
        length = np.linalg.norm(seg, axis=1).sum()
        assert 8.0 <= length <= 25.0 and 2 <= len(wp) - 2 <= 6, seed
        headings = np.arctan2(seg[:, 1], seg[:, 0])
        turns = np.degrees(np.abs(np.angle(np.exp(1j * np.diff(headings)))))
        assert ((turns >= 30.0 - 1e-6) & (turns <= 120.0 + 1e-6)).all(), (seed, turns)
        route = _route_points(wp)
        for o in objects:
            if o['model'] in WALL_ONLY:
                continue
            box = _Box(o['x'], o['y'], math.radians(o['yaw_deg']), *_footprint(sizes[o['model']]))
            assert box.distance(route).min() >= lim.object_clearance_m - 1e-6, (seed, o)
        starts = doc['repeat']['forward'] + doc['repeat']['backward']
        assert len(doc['repeat']['forward']) == 4 and len(doc['repeat']['backward']) == 2
        for x, y, _ in starts:
            d = np.hypot(route[:, 0] - x, route[:, 1] - y).min()
            assert 0.5 - 0.02 <= d <= 4.0 + 0.02, (seed, x, y, d)
        n_moved = len(doc['moved_objects'])
        assert 1 <= n_moved <= round(0.25 * len(objects)), seed
    assert shapes == {'rectangle', 'L', 'two_rooms'}, shapes


def test_most_starts_face_more_than_90_deg_away_from_the_route(worlds):
    offs = []
    for doc in worlds.values():
        wp = np.array(doc['teach']['waypoints'])
        for kind, flip in (('forward', 0.0), ('backward', math.pi)):
            for x, y, yaw in doc['repeat'][kind]:
                segs = list(zip(wp, wp[1:]))
                dists = []
                for a, b in segs:
                    d = b - a
                    t = np.clip(np.dot((x, y) - a, d) / np.dot(d, d), 0, 1)
                    dists.append(np.linalg.norm((x, y) - (a + t * d)))
                a, b = segs[int(np.argmin(dists))]
                travel = math.atan2(b[1] - a[1], b[0] - a[0]) + flip
                offs.append(abs(math.degrees(math.remainder(math.radians(yaw) - travel,
                                                            2 * math.pi))))
    assert np.mean(np.array(offs) > 90.0) > 0.6, offs


def test_a_written_world_is_a_scenario_with_the_8_run_protocol(tmp_path):
    path, sc = write_world(5, tmp_path / 'w5.yaml')
    assert path.is_file() and not list(tmp_path.glob('*.part'))
    runs = [r for r in plan_runs(sc) if r.kind != 'teach']
    assert [r.name for r in runs] == ['fwd01', 'fwd02', 'fwd03', 'fwd04', 'bwd01', 'bwd02',
                                      'moved_fwd01', 'moved_fwd02']
    assert sc.with_moved_objects().objects != sc.objects


def test_changes_apply_to_the_repeat_runs_only(sizes, tmp_path):
    """--changes lighting,pictures,people: the same world, its repeat runs lit otherwise, other
    pictures and floor, 1-3 people walking across the route (not obstacles, not map objects)."""
    from semantic_vtr.sim.scenario import load_scenario
    plain = generate_world(2, sizes)
    changed = generate_world(2, sizes, changes=('lighting', 'pictures', 'people'))
    assert {k: v for k, v in changed.items() if k != 'changes'} == plain
    c = changed['changes']
    assert 0.3 <= c['lighting']['intensity'] <= 1.5
    assert 2700 <= c['lighting']['colour_temperature_k'] <= 6500
    assert 1 <= len(c['people']) <= 3 and c['textures']['seed'] != plain['room']['texture_seed']
    _, sc = write_world(2, tmp_path / 'w2.yaml', ('lighting', 'pictures', 'people'))
    rep = sc.for_repeat()
    assert sc.lighting is None and rep.lighting is not None
    assert rep.texture_seed == c['textures']['seed'] and sc.texture_seed != rep.texture_seed
    assert len(rep.objects) == len(sc.objects) + len(c['people'])
    assert [i for i, _ in rep.walkers] == list(range(len(sc.objects), len(rep.objects)))
    walk = rep.walkers[0][1]
    x0, y0, _ = walk.pose_at(0.0)
    x1, y1, _ = walk.pose_at(1.0)
    assert math.hypot(x1 - x0, y1 - y0) == pytest.approx(walk.speed_mps, rel=1e-6)
    assert load_scenario(tmp_path / 'w2.yaml').changes == sc.changes
    with pytest.raises(Exception, match='unknown change'):
        generate_world(2, sizes, changes=('weather',))


def test_a_changed_repeat_world_renders_dimmer_and_its_people_walk(tmp_path):
    import yaml
    from semantic_vtr.share import config_path
    from semantic_vtr.sim.scenario import load_scenario
    from semantic_vtr.sim.simulator import Simulator
    doc = yaml.safe_load(config_path('scenario_lab.yaml').read_text())
    doc['changes'] = {'lighting': {'intensity': 0.4, 'colour_temperature_k': 3000},
                      'people': [{'model': 'mannequin_male', 'path': [[-1.0, -2.0], [-1.0, 0.0]],
                                  'speed_mps': 0.5}]}
    (tmp_path / 'lab.yaml').write_text(yaml.safe_dump(doc))
    sc = load_scenario(tmp_path / 'lab.yaml')
    means = []
    for s in (sc, sc.for_repeat()):
        sim = Simulator(s, start=(-2.5, -1.5, 0.0), ground_truth=False)
        try:
            frame = sim.advance_to_next_frame()
            means.append(frame.image_bgr.reshape(-1, 3).mean(axis=0))
            if s.walkers:
                index = s.walkers[0][0]
                before = sim.world.data.mocap_pos[sim.world._object_mocap[index]].copy()
                for _ in range(10):
                    sim.advance_to_next_frame()
                after = sim.world.data.mocap_pos[sim.world._object_mocap[index]]
                assert np.hypot(*(after - before)[:2]) == pytest.approx(0.5, abs=0.06)
                assert sim.footprints is not None and 'person_0' not in sim.footprints.names
        finally:
            sim.close()
    teach, repeat = means
    assert repeat.sum() < 0.75 * teach.sum()  # dimmer
    assert repeat[2] / repeat[0] > teach[2] / teach[0]  # warmer (BGR: more red than blue)


def test_the_simulator_node_applies_the_changes_to_repeat_starts_only(ros_context, tmp_path):
    from rclpy.parameter import Parameter
    from semantic_vtr.nodes.turtlebot_sim import TurtlebotSim
    path, sc = write_world(2, tmp_path / 'w2.yaml', ('lighting', 'people'))
    for start, changed in (('teach', False), ('fwd01', True), ('moved_fwd01', True)):
        node = TurtlebotSim(context=ros_context, start_thread=False, parameter_overrides=[
            Parameter('scenario', value=str(path)), Parameter('start', value=start)])
        try:
            assert bool(node.scenario.walkers) == changed, start
            assert (node.scenario.lighting is not None) == changed, start
        finally:
            node.destroy_node()
