"""bench repeat --trace: each relocalisation against the truth (no simulator: a teach run's
SLAM -> world alignment and the estimates made up to known answers)."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from semantic_vtr.bench.reloc_trace import (repeat_map_truth, summarise_trace, teach_to_world,
                                            trace_log_line, trace_rows)
from semantic_vtr.core.mount import CameraMount
from semantic_vtr.core.relocalization import (RelocalizationResult, RelocState,
                                              Similarity4)
from semantic_vtr.core.schemas import MapObject
from semantic_vtr.pipeline.repeat import RelocalisationEvent

MOUNT = CameraMount()  # 0.10 m ahead of the base, 0.45 m up


def _optical(x: float, y: float, z: float, yaw: float) -> np.ndarray:
    """A forward-looking optical frame (z forward, x right, y down) at (x, y, z), yaw."""
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([[s, -c, 0.0], [0.0, 0.0, -1.0], [c, s, 0.0]])
    T[:3, 3] = (x, y, z)
    return T


def _teach_run(world: Similarity4) -> SimpleNamespace:
    """A teach run whose SLAM map is ``world``'s inverse of the world (its camera positions
    the true ones mapped back)."""
    true_xy = [(0.0, 0.0), (2.0, 0.0), (2.0, 1.5), (0.5, 2.5), (-1.0, 1.0)]
    truth = np.array([[x, y, MOUNT.height_m] for x, y in true_xy])
    slam = world.inverse().apply(truth)
    return SimpleNamespace(camera_positions=[tuple(p) for p in slam], true_camera_xy=true_xy)


def test_each_estimate_is_scored_where_its_transform_puts_the_base():
    world = Similarity4(2.0, 0.7, (1.0, -0.5, 0.0))  # slam_map -> world: 2 m per unit
    run = _teach_run(world)
    base = (1.2, 0.8, 0.3)  # the true base pose of the frame
    cam_xy = (base[0] + MOUNT.forward_m * math.cos(base[2]),
              base[1] + MOUNT.forward_m * math.sin(base[2]))
    T_world_cam = _optical(*cam_xy, MOUNT.height_m, base[2])
    to_teach = world.inverse()  # the repeat's SLAM map is the teach map itself here
    T_slam_cam = to_teach.apply_pose(T_world_cam)
    right = RelocalizationResult(RelocState.RELOCALISED, 'ok', Similarity4(1.0, 0.0, (0, 0, 0)),
                                 matches=((7, 3), (8, 4)), inliers=2, confidence=0.9,
                                 view_expected=(3, 4, 5), view_missed=(5,))
    # a transform turned 10 deg about the teach map's origin, refused
    off = RelocalizationResult(RelocState.NOT_RELOCALISED, 'contradicted: ...',
                               Similarity4(1.0, math.radians(10.0), (0.0, 0.0, 0.0)))
    events = [RelocalisationEvent(1.0, right, T_slam_cam, base),
              RelocalisationEvent(2.0, off, T_slam_cam, base),
              RelocalisationEvent(3.0, RelocalizationResult(RelocState.NOT_RELOCALISED, 'x'),
                                  T_slam_cam, base),
              RelocalisationEvent(4.0, right, None, base)]
    rows = trace_rows(events, teach_to_world(run, MOUNT), MOUNT)
    assert rows[0]['error_m'] == pytest.approx(0.0, abs=2e-3)
    assert rows[0]['heading_error_deg'] == pytest.approx(0.0, abs=0.1)
    assert rows[0]['matched'] == [3, 4] and rows[0]['view_missed'] == [5]
    assert rows[1]['heading_error_deg'] == pytest.approx(10.0, abs=0.1)
    assert rows[1]['error_m'] > 0.05  # turned about the teach map's origin, not the robot
    assert rows[2]['error_m'] is None and rows[3]['error_m'] is None  # no transform, no pose


def _row(state: str, error: float | None, confidence: float = 0.9, reason: str = 'ok',
         missed: tuple[int, ...] = (), inliers: int = 5) -> dict:
    return {'t_s': 0.0, 'state': state, 'error_m': error, 'confidence': confidence,
            'reason': reason, 'view_missed': list(missed), 'inliers': inliers}


OBJECTS = [{'id': 1, 'label': 'chair', 'true_object': 'chair_1', 'moved_in_moved_runs': True},
           {'id': 2, 'label': 'tv', 'true_object': None, 'moved_in_moved_runs': False},
           {'id': 3, 'label': 'couch', 'true_object': 'couch_1', 'moved_in_moved_runs': False}]


def test_a_summary_tells_right_fixes_refused_from_wrong_ones_and_what_was_missed():
    rows = [_row('NOT_RELOCALISED', None, reason='only 2 consistent objects'),
            _row('RELOCALISED', 0.9),  # a wrong fix
            _row('RELOCALISED', 0.05, confidence=0.2),  # right, below the follower's 0.5
            _row('NOT_RELOCALISED', 0.04, reason='contradicted: 3 of 5', missed=(1, 2, 3)),
            _row('NOT_RELOCALISED', 0.06, reason='contradicted: 2 of 4', missed=(1, 2)),
            _row('NOT_RELOCALISED', 1.2, reason='contradicted: 4 of 5', missed=(3,)),
            _row('RELOCALISED', 0.03),
            _row('NOT_RELOCALISED', 0.05, 0.95, 'only 3 consistent objects (need 4)', inliers=3),
            _row('NOT_RELOCALISED', 2.0, 0.4, 'only 3 consistent objects (need 4)', inliers=3),
            _row('NOT_RELOCALISED', 1.0, 0.6, 'only 3 consistent objects (need 4)', inliers=3)]
    rows = [dict(r, t_s=float(k)) for k, r in enumerate(rows)]
    s = summarise_trace(rows, OBJECTS, moved=True, min_confidence=0.5)
    assert (s['relocalisations'], s['fixes'], s['fixes_within_0_15_m'],
            s['fixes_beyond_0_5_m']) == (10, 3, 2, 1)
    assert (s['first_fix_s'], s['first_right_fix_s']) == (1.0, 2.0)
    assert s['right_fixes_below_min_confidence'] == 1
    assert (s['contradicted'], s['contradicted_within_0_15_m']) == (3, 2)
    # only the right refusals' missing objects are counted, by what became of them
    assert s['missed_in_those_by_kind'] == {'moved': 2, 'unpaired': 2, 'in place': 1}
    assert s['most_missed_in_those'][0]['checks'] == 2
    # in a run without moved objects the same teach object counts as in place
    still = summarise_trace(rows, OBJECTS, moved=False, min_confidence=0.5)
    assert still['missed_in_those_by_kind'] == {'in place': 3, 'unpaired': 2}
    assert 'contradicted 3 (2 right: missed' in trace_log_line(s)
    # the refusals by rule and agreeing objects (the one without a transform not among them)
    refused = {(g['why'], g['inliers']): g for g in s['refused']}
    assert set(refused) == {('contradicted', 5), ('only N consistent objects', 3)}
    three = refused['only N consistent objects', 3]
    assert (three['estimates'], three['within_0_15_m'], three['beyond_0_5_m'],
            three['wrong_confidence_max']) == (3, 1, 2, 0.6)
    assert refused['contradicted', 5]['estimates'] == 3


def test_the_repeat_map_is_held_against_the_truth_through_its_own_slam_alignment():
    world = Similarity4(0.8, -1.1, (0.5, 2.0, 0.0))  # the repeat's slam_map -> world
    to_slam = world.inverse()
    poses = [(0.0, 0.0, 0.0), (1.0, 0.2, 0.5), (1.5, 1.0, 1.2), (0.5, 1.8, 2.5)]

    def event(t: float, pose: tuple, map_id: int = 1) -> RelocalisationEvent:
        cam = (pose[0] + MOUNT.forward_m * math.cos(pose[2]),
               pose[1] + MOUNT.forward_m * math.sin(pose[2]))
        T = to_slam.apply_pose(_optical(*cam, MOUNT.height_m, pose[2]))
        return RelocalisationEvent(t, RelocalizationResult(RelocState.NOT_RELOCALISED, 'x'), T,
                                   pose, map_id)
    # an earlier map's poses (another frame) are left out of the alignment
    events = [event(0.5, (9.0, 9.0, 0.0), map_id=0)] + \
        [event(float(k), p) for k, p in enumerate(poses)]
    truth = [('chair_1', 'chair', np.array([3.0, 0.0, 0.4])),
             ('couch_1', 'couch', np.array([0.0, 3.0, 0.3])),
             ('plant_1', 'potted plant', np.array([-2.0, -1.0, 0.3]))]

    def mapped(label: str, xyz: tuple, k: int) -> MapObject:
        return MapObject(k, label, 0, tuple(to_slam.apply(np.array([xyz]))[0]))
    repeat_map = [mapped('chair', (3.1, 0.05, 0.4), 1),  # the moved chair, seen where it is
                  mapped('couch', (0.0, 2.9, 0.3), 2),  # in place, a teach object
                  mapped('potted plant', (-2.0, -1.1, 0.3), 3),  # true, not in the teach map
                  mapped('tv', (5.0, 5.0, 1.0), 4)]  # a false find
    objects = OBJECTS  # chair_1 (moved in moved runs), an unpaired tv, couch_1
    m = repeat_map_truth(events, repeat_map, 1, objects, truth, moved=True, mount=MOUNT)
    assert m is not None and m['alignment_rms_m'] < 1e-6 and m['aligned_on'] == 4
    assert (m['objects'], m['true'], m['teach_in_place']) == (4, 3, 1)
    assert m['teach_in_place_names'] == ['couch_1']
    still = repeat_map_truth(events, repeat_map, 1, objects, truth, moved=False, mount=MOUNT)
    assert still is not None and still['teach_in_place'] == 2
    assert still['teach_in_place_places'] == 2
    assert 'teach objects in place at 2 places' in trace_log_line(
        dict(summarise_trace([], objects, False, 0.5), repeat_map=still))
    # too few poses in the map to align it
    assert repeat_map_truth(events[:3], repeat_map, 1, objects, truth, False, MOUNT) is None
