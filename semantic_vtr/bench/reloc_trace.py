"""``semantic-vtr bench repeat --trace``: every relocalisation of a closed-loop repeat against
the simulator's truth -- where each estimate (a fix, or one refused) puts the robot, which teach
objects it matched, and which teach objects the view check found missing, each teach object
paired with the true object it maps: moved in this run, in place, or unpaired (no true object
of its label near: a false find, an object taken for another label, or one placed too far off).

It answers why a run did not arrive where its figures alone cannot: a right transform refused
(by the view check, or below the follower's confidence), a wrong one accepted, or none found --
and, for none found, whether one could have been: the repeat's live map at the end against the
truth (:func:`repeat_map_truth`: how many of its objects are teach objects in place, the most
that a right transform can match).
"""
from __future__ import annotations

from collections import Counter
import math
import re
from typing import Any, Iterable

import numpy as np

from semantic_vtr.bench.mapping_bench import (ground_truth_objects, map_objects_in_world,
                                              pair_with_truth)
from semantic_vtr.core.geometry import camera_position_from_base, wrap_angle
from semantic_vtr.core.relocalization import distinct_places, Similarity4
from semantic_vtr.core.schemas import MapObject
from semantic_vtr.core.mount import base_pose_from_camera, CameraMount
from semantic_vtr.io.evaluation import camera_alignment, slam_to_world
from semantic_vtr.pipeline.repeat import RelocalisationEvent
from semantic_vtr.sim.scenario import Scenario

__all__ = ['RIGHT_M', 'WRONG_M', 'teach_objects_truth', 'teach_to_world', 'trace_rows',
           'summarise_trace', 'repeat_map_truth', 'trace_log_line']

RIGHT_M = 0.15  # an estimate within this of the truth is right (the protocol's target)
WRONG_M = 0.5  # ... beyond this, wrong (the "arrival at a wrong place")
REASON_CHARS = 200


def teach_objects_truth(sc: Scenario, teach_run: Any) -> list[dict[str, Any]]:
    """Each teach object: its id, label, place in the world (the teach run's SLAM -> truth
    alignment), the true object it maps (one to one, same label, within 0.6 m; None where
    unpaired) and whether the moved-objects runs move that object."""
    objs = teach_run.teach_map.objects
    pos = map_objects_in_world(teach_run, sc.camera.mount.height_m)
    gt = ground_truth_objects(sc)
    pairs = {i: (j, d) for i, j, d in pair_with_truth(pos, [o.label for o in objs], gt)}
    rows = []
    for i, o in enumerate(objs):
        j, d = pairs.get(i, (None, None))
        name = None if j is None else gt[j][0]
        rows.append({'id': int(o.id), 'label': o.label,
                     'world_xy': [round(float(pos[i, 0]), 3), round(float(pos[i, 1]), 3)],
                     'observations': int(o.observations), 'true_object': name,
                     'distance_m': None if d is None else round(d, 3),
                     'moved_in_moved_runs': name is not None and name in sc.moved_objects})
    return rows


def trace_rows(events: Iterable[RelocalisationEvent], world: Similarity4, mount: CameraMount
               ) -> list[dict[str, Any]]:
    """One row per relocalisation: its time, state, evidence, the error of the base pose its
    transform gives the frame (in the world, through ``world``: the teach map -> world
    similarity, :func:`teach_to_world`; metres and degrees; None without a transform or a SLAM
    pose), its matches' and its view check's teach object ids."""
    rows = []
    for e in events:
        r = e.result
        err = heading = None
        if r.transform is not None and e.T_slam_cam is not None:
            T = world.apply_pose(r.transform.apply_pose(e.T_slam_cam))
            x, y, yaw = base_pose_from_camera(T, mount.forward_m)
            err = round(math.hypot(x - e.true_pose[0], y - e.true_pose[1]), 3)
            heading = round(abs(math.degrees(float(wrap_angle(yaw - e.true_pose[2])))), 2)
        rows.append({'t_s': round(e.t_s, 2), 'state': r.state.value, 'inliers': r.inliers,
                     'second_best_inliers': r.second_best_inliers,
                     'confidence': round(float(r.confidence), 3), 'error_m': err,
                     'heading_error_deg': heading, 'matched': [int(b) for _, b in r.matches],
                     'view_expected': list(r.view_expected),
                     'view_missed': list(r.view_missed), 'hypothesis': r.hypothesis,
                     'reason': r.reason[:REASON_CHARS]})
    return rows


def teach_to_world(teach_run: Any, mount: CameraMount) -> Similarity4:
    """The teach map -> world similarity of a teach run (its SLAM poses against the truth)."""
    return slam_to_world(teach_run, mount.height_m)


def repeat_map_truth(events: Iterable[RelocalisationEvent], repeat_map: Iterable[MapObject],
                     map_id: int, objects: list[dict[str, Any]],
                     truth: list[tuple[str, str, Any]], moved: bool, mount: CameraMount,
                     places_m: float = 0.6) -> dict[str, Any] | None:
    """The repeat's live map (SLAM map ``map_id``) against the truth: its objects in the
    world through the repeat's own SLAM -> truth alignment (the camera positions of the
    relocalisations made in that map against the true ones; None with fewer than 3), each
    paired one to one with a true object of ``truth`` (the run's scenario: moved objects where
    they are now); of those, the ones a teach object of ``objects`` (:func:`teach_objects_truth`)
    maps and that did not move since (``moved`` runs): at how many distinct places (their
    true centres ``places_m`` apart) -- with fewer than the relocaliser's ``min_inliers`` no
    right fix was possible on that map."""
    ev = [e for e in events if e.map_id == map_id and e.T_slam_cam is not None]
    if len(ev) < 3:
        return None
    est = np.array([e.T_slam_cam[:3, 3] for e in ev])
    xy = [camera_position_from_base(e.true_pose, mount.forward_m) for e in ev]
    s, R, t = camera_alignment(est, xy, mount.height_m)
    cam = np.c_[np.array(xy), np.full(len(xy), mount.height_m)]
    rms = float(np.sqrt(np.mean(np.sum((s * est @ R.T + t - cam) ** 2, axis=1))))
    objs = list(repeat_map)
    pos = s * np.array([o.position for o in objs]).reshape(-1, 3) @ R.T + t
    pairs = pair_with_truth(pos, [o.label for o in objs], truth)
    in_teach = {o['true_object'] for o in objects if o['true_object'] is not None and
                not (moved and o['moved_in_moved_runs'])}
    usable = [truth[j] for _, j, _ in pairs if truth[j][0] in in_teach]
    at = np.array([c for _, _, c in usable]).reshape(-1, 3)
    return {'objects': len(objs), 'true': len(pairs), 'teach_in_place': len(usable),
            'teach_in_place_places': distinct_places(at, places_m) if len(at) else 0,
            'teach_in_place_names': sorted(name for name, _, _ in usable),
            'alignment_rms_m': round(rms, 3), 'aligned_on': len(ev)}


def _kinds(objects: list[dict[str, Any]], moved: bool) -> dict[int, str]:
    return {o['id']: 'moved' if moved and o['moved_in_moved_runs'] else
            'in place' if o['true_object'] is not None else 'unpaired' for o in objects}


def summarise_trace(rows: list[dict[str, Any]], objects: list[dict[str, Any]], moved: bool,
                    min_confidence: float) -> dict[str, Any]:
    """A run's relocalisations in figures: fixes and how many were right (within
    :data:`RIGHT_M`) or wrong (beyond :data:`WRONG_M`), right fixes the follower does not act
    on (below ``min_confidence``), the estimates refused by each rule (:func:`_refused`), those
    the view check refused although right, and the teach objects it counted missing in those
    (by what became of their true objects)."""
    kind = _kinds(objects, moved)
    label = {o['id']: o['label'] for o in objects}
    fixes = [r for r in rows if r['state'] == 'RELOCALISED']

    def right(r: dict[str, Any]) -> bool:
        return r['error_m'] is not None and r['error_m'] <= RIGHT_M

    right_fixes = [r for r in fixes if right(r)]
    refused = [r for r in rows if r['reason'].startswith('contradicted')]
    right_refused = [r for r in refused if right(r)]
    missed = Counter(i for r in right_refused for i in r['view_missed'])
    hypotheses = [r for r in rows if r.get('hypothesis') and r['error_m'] is not None]
    return {
        'relocalisations': len(rows), 'fixes': len(fixes),
        'refused': _refused(rows),
        'fixes_within_0_15_m': len(right_fixes),
        'fixes_beyond_0_5_m': sum(1 for r in fixes
                                  if r['error_m'] is not None and r['error_m'] > WRONG_M),
        'first_fix_s': fixes[0]['t_s'] if fixes else None,
        'first_right_fix_s': right_fixes[0]['t_s'] if right_fixes else None,
        'right_fixes_below_min_confidence': sum(1 for r in right_fixes
                                                if r['confidence'] < min_confidence),
        'contradicted': len(refused), 'contradicted_within_0_15_m': len(right_refused),
        'search_hypotheses': len(hypotheses),
        'search_hypotheses_within_0_15_m': sum(1 for r in hypotheses if right(r)),
        'search_hypotheses_beyond_0_5_m': sum(1 for r in hypotheses if r['error_m'] > WRONG_M),
        'missed_in_those_by_kind': dict(Counter(kind.get(i, '?') for i in missed.elements())),
        'most_missed_in_those': [{'id': i, 'label': label.get(i), 'kind': kind.get(i),
                                  'checks': n} for i, n in missed.most_common(6)]}


def _why(reason: str) -> str:
    """A refusal's rule: its reason up to the first bracket, colon or semicolon, numbers as N
    ('only N consistent objects', 'contradicted', 'N objects agree but at only N distinct
    places')."""
    return re.sub(r'\d+', 'N', re.split(r'[(:;]', reason, maxsplit=1)[0]).strip()


def _refused(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The estimates not acted on as fixes, by rule and by how many objects agreed: how many,
    how many right (within :data:`RIGHT_M`) and wrong (beyond :data:`WRONG_M`), and the
    highest chance confidence of a wrong one (what a looser rule would have to stay above)."""
    groups: dict[tuple[str, int], list[dict[str, Any]]] = {}
    for r in rows:
        if r['state'] != 'RELOCALISED' and r['error_m'] is not None:
            groups.setdefault((_why(r['reason']), r['inliers']), []).append(r)
    out = []
    for (why, n), g in sorted(groups.items(), key=lambda kv: -len(kv[1])):
        wrong = [r for r in g if r['error_m'] > WRONG_M]
        out.append({'why': why, 'inliers': n, 'estimates': len(g),
                    'within_0_15_m': sum(1 for r in g if r['error_m'] <= RIGHT_M),
                    'beyond_0_5_m': len(wrong),
                    'wrong_confidence_max': max((r['confidence'] for r in wrong), default=None)})
    return out


def trace_log_line(summary: dict[str, Any]) -> str:
    """The summary in one line for the benchmark's log."""
    s = summary
    by = ', '.join(f'{k} {v}' for k, v in sorted(s['missed_in_those_by_kind'].items()))
    m = s.get('repeat_map')
    held = '' if not m else (f"; the repeat map's {m['objects']} objects: {m['true']} true, "
                             f"{m['teach_in_place']} teach objects in place at "
                             f"{m['teach_in_place_places']} places")
    return (f"  fixes {s['fixes']} ({s['fixes_within_0_15_m']} within 0.15 m, "
            f"{s['fixes_beyond_0_5_m']} beyond 0.5 m, {s['right_fixes_below_min_confidence']} "
            f"right below the follower's confidence), contradicted {s['contradicted']} "
            f"({s['contradicted_within_0_15_m']} right{': missed ' + by if by else ''}), "
            f"search hypotheses {s['search_hypotheses']} ({s['search_hypotheses_within_0_15_m']} "
            f"within 0.15 m, {s['search_hypotheses_beyond_0_5_m']} beyond 0.5 m){held}")
