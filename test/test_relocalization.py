"""Relocalisation: exact recovery, robustness, the paper's behaviour, degenerate inputs."""
from __future__ import annotations

from dataclasses import replace
import json
import math

import numpy as np
import pytest

from semantic_vtr.bench.synthetic_maps import evaluate, make_case
from semantic_vtr.cli.main import main as cli_main
from semantic_vtr.core.relocalization import (ObjectSet, relocalize_paper, relocalize_robust,
                                              Relocalizer, RelocState, RobustConfig, Similarity4,
                                              with_scale_prior)
from semantic_vtr.core.schemas import MapObject, RelocalizationMessage
from semantic_vtr.core.teach_map import Keyframe, TeachMap
from semantic_vtr.core.geometry import wrap_angle

METHODS = [relocalize_paper, relocalize_robust]


# three agreeing objects at an inlier threshold of 8 % of the map: the estimator's behaviour on
# the small layouts below (the relocalizer node, and so the pipeline, need four at 10 %)
THREE = RobustConfig(min_inliers=3, inlier_threshold_rel=0.08)


def objects(labels, positions, id0=0):
    return ObjectSet(np.arange(len(labels)) + id0, tuple(labels),
                     np.asarray(positions, dtype=float))


@pytest.mark.parametrize('method', METHODS, ids=lambda m: m.__name__)
@pytest.mark.parametrize('seed', range(6))
def test_exact_recovery_noise_free(method, seed):
    rng = np.random.default_rng(seed)
    labels = ['chair', 'tv', 'plant', 'bottle', 'couch', 'clock', 'laptop', 'chair', 'plant']
    teach_pos = np.c_[rng.uniform(-4, 4, 9), rng.uniform(-3, 3, 9), rng.uniform(0, 1.5, 9)]
    yaw = rng.choice([-math.pi + 1e-3, math.pi - 1e-3, rng.uniform(-math.pi, math.pi)])
    scale = float(np.exp(rng.uniform(np.log(0.2), np.log(5.0))))
    truth = Similarity4(scale, float(yaw), tuple(rng.uniform(-5, 5, 3)))
    rep = truth.inverse().apply(teach_pos)
    perm = rng.permutation(9)
    res = method(objects(labels, teach_pos), objects([labels[i] for i in perm], rep[perm], 100))
    assert res.ok, res.reason
    t = res.transform
    assert t.scale == pytest.approx(scale, rel=1e-6)
    assert abs(wrap_angle(t.yaw_rad - yaw)) < 1e-6
    np.testing.assert_allclose(t.translation, truth.translation, atol=1e-6)
    np.testing.assert_allclose(t.apply(rep), teach_pos, atol=1e-6)


@pytest.mark.parametrize('moved', [0.0, 0.3])
def test_robust_with_moved_objects_and_any_heading(moved):
    rng = np.random.default_rng(11)
    for heading in (0, 90, 180):
        for _ in range(8):
            case = make_case(rng, n_objects=20, heading_deg=heading, moved_fraction=moved)
            ev = evaluate(case, relocalize_robust(case.teach, case.repeat))
            assert ev['success'], (heading, ev)


def test_robust_beats_paper_when_most_objects_moved():
    rng = np.random.default_rng(5)
    wins = {'paper': 0, 'robust': 0}
    for _ in range(25):
        case = make_case(rng, n_objects=20, moved_fraction=0.7)
        wins['paper'] += evaluate(case, relocalize_paper(case.teach, case.repeat))['success']
        wins['robust'] += evaluate(case, relocalize_robust(case.teach, case.repeat))['success']
    assert wins['robust'] >= 23  # the benchmark: 98 %
    assert wins['robust'] - wins['paper'] >= 4, wins  # the smallest-half sum breaks past 50 %


def test_paper_method_with_unique_labels_tolerates_less_than_half_moved():
    rng = np.random.default_rng(2)
    labels = [f'class{i}' for i in range(10)]
    teach_pos = np.c_[rng.uniform(-4, 4, 10), rng.uniform(-3, 3, 10), np.zeros(10)]
    truth = Similarity4(2.0, 1.0, (0.5, -0.5, 0.0))
    rep = truth.inverse().apply(teach_pos)
    rep[:4, :2] += rng.uniform(2, 4, (4, 2))  # 40 % moved far away
    res = relocalize_paper(objects(labels, teach_pos), objects(labels, rep, 50))
    assert res.ok
    assert res.transform.scale == pytest.approx(2.0, rel=1e-6)
    assert abs(res.transform.yaw_rad - 1.0) < 1e-6


def test_robust_refuses_too_little_evidence():
    teach = objects(['chair', 'tv', 'plant'], [[0, 0, 0], [2, 0, 0], [0, 2, 0]])
    for method in METHODS:
        res = method(teach, objects(['chair'], [[1, 1, 0]]))
        assert res.state == RelocState.NOT_RELOCALISED and 'fewer than two' in res.reason
        res = method(teach, objects(['sofa', 'bed'], [[1, 1, 0], [2, 2, 0]]))
        assert res.state == RelocState.NOT_RELOCALISED
    two = relocalize_robust(teach, objects(['chair', 'tv'], [[0, 0, 0], [1, 0, 0]]), THREE)
    assert two.state == RelocState.NOT_RELOCALISED and 'need 3' in two.reason
    two = relocalize_robust(teach, objects(['chair', 'tv'], [[0, 0, 0], [1, 0, 0]]))
    assert two.state == RelocState.NOT_RELOCALISED and 'need 4' in two.reason  # the node's


def test_objects_of_one_label_relocalise_only_when_no_permutation_rivals_them():
    """Chairs permute among themselves. Five chairs at irregular places (no four of them a
    parallelogram) fit under one transform that no other comes near: accepted. Five of a row
    of eight evenly spaced chairs fit as well shifted by one chair: refused, naming the rival;
    one more label, also matched, makes it."""
    chairs = [[0, 0, 0.4], [3, 0.5, 0.4], [1, 3, 0.4], [4.5, 2.5, 0.4], [2, 1.2, 0.4]]
    teach = objects(['chair'] * 5 + ['tv'], chairs + [[5, 1, 0.8]])
    truth = Similarity4(1.0, 0.7, (1.0, -2.0, 0.0))
    rep = truth.inverse().apply(np.array(chairs, dtype=float))
    res = relocalize_robust(teach, objects(['chair'] * 5, rep, id0=10))
    assert res.state == RelocState.RELOCALISED, res.reason
    assert abs(wrap_angle(res.transform.yaw_rad - 0.7)) < 1e-6
    assert res.second_best_inliers <= 3
    strict = relocalize_robust(teach, objects(['chair'] * 5, rep, id0=10),
                               RobustConfig(one_label_margin=4))
    assert strict.state == RelocState.NOT_RELOCALISED and 'distinct transform' in strict.reason

    row = [[0.6 * k, 0.0, 0.45] for k in range(8)]
    teach = objects(['chair'] * 8 + ['tv'], row + [[2.0, 2.5, 0.8]])
    seen = truth.inverse().apply(np.array(row[1:6], dtype=float))
    res = relocalize_robust(teach, objects(['chair'] * 5, seen, id0=10))
    assert res.state == RelocState.NOT_RELOCALISED and 'of 1 label(s) (chair)' in res.reason
    assert res.second_best_inliers >= 4  # the row shifted by one chair
    tv = truth.inverse().apply(np.array([[2.0, 2.5, 0.8]], dtype=float))
    both = relocalize_robust(teach, objects(['chair'] * 5 + ['tv'], np.vstack([seen, tv]),
                                            id0=10))
    assert both.state == RelocState.RELOCALISED
    assert abs(wrap_angle(both.transform.yaw_rad - 0.7)) < 1e-6


@pytest.mark.parametrize('layout', ['scattered', 'rows'])
def test_one_label_rooms_are_never_confidently_wrong(layout):
    """Rooms of chairs alone, the 8 nearest the robot seen: scattered, most relocalise; in
    rows (where a shifted row fits as well) the rival search refuses what it cannot tell
    apart. No accepted fix is grossly wrong either way (the published method's is, in about
    half the cases: bench reloc's one_label_layout sweep)."""
    rng = np.random.default_rng(5)
    cases = [make_case(rng, repeated_share=1.0, n_seen=8, layout=layout) for _ in range(20)]
    results = [(c, relocalize_robust(c.teach, c.repeat)) for c in cases]
    assert not any(evaluate(c, r)['gross_error'] for c, r in results)
    succeeded = sum(evaluate(c, r)['success'] for c, r in results)
    assert succeeded >= (14 if layout == 'scattered' else 2), succeeded


def test_one_thing_under_two_labels_is_one_place():
    # a potted plant also detected as a vase, in both runs: the pair is one piece of evidence
    pos = [[0, 0, 0.4], [3, 0.5, 0.8], [1, 3, 0.3], [1.2, 3.1, 0.3], [4, 3.5, 0.4]]
    labels = ['chair', 'tv', 'potted plant', 'vase', 'couch']
    teach = objects(labels, pos)
    truth = Similarity4(1.0, 0.7, (1.0, -2.0, 0.0))
    rep = truth.inverse().apply(np.array(pos, dtype=float))
    cfg = RobustConfig(min_inliers=4)
    four = relocalize_robust(teach, objects(labels[:4], rep[:4], id0=10), cfg)
    assert four.state == RelocState.NOT_RELOCALISED and '3 distinct places' in four.reason
    assert four.inliers == 4
    counted = relocalize_robust(teach, objects(labels[:4], rep[:4], id0=10),
                                RobustConfig(min_inliers=4, same_place_rel=0.0))
    assert counted.state == RelocState.RELOCALISED
    five = relocalize_robust(teach, objects(labels, rep, id0=10), cfg)
    assert five.state == RelocState.RELOCALISED
    assert abs(wrap_angle(five.transform.yaw_rad - 0.7)) < 1e-6


def test_one_thing_under_two_labels_counts_once_toward_the_chance_confidence(monkeypatch):
    # five objects at four places are as likely by chance as four objects at four places (a
    # plant and its vase double once lifted a chance fit across world 1 from 0.20 to 0.98)
    import semantic_vtr.core.relocalization as reloc
    pos = [[0, 0, 0.4], [3, 0.5, 0.8], [1, 3, 0.3], [1.2, 3.1, 0.3], [4, 3.5, 0.4]]
    labels = ['chair', 'tv', 'potted plant', 'vase', 'couch']
    rep = Similarity4(1.0, 0.7, (1.0, -2.0, 0.0)).inverse().apply(np.array(pos, dtype=float))
    counted = []
    real = reloc.chance_confidence
    monkeypatch.setattr(reloc, 'chance_confidence',
                        lambda null, n: counted.append(n) or real(null, n))
    five = relocalize_robust(objects(labels, pos), objects(labels, rep, id0=10),
                             RobustConfig(min_inliers=4))
    assert five.state == RelocState.RELOCALISED and five.inliers == 5
    assert counted == [4]


def test_empty_and_non_finite_maps():
    teach = objects(['chair', 'tv', 'plant', 'cup'], [[0, 0, 0], [2, 0, 0], [0, 2, 0], [3, 3, 0]])
    empty = objects([], np.zeros((0, 3)))
    for method in METHODS:
        assert method(teach, empty).state == RelocState.NOT_RELOCALISED
        assert method(empty, teach).state == RelocState.NOT_RELOCALISED
    bad = objects(['chair', 'tv', 'plant', 'cup'],
                  [[0, 0, 0], [np.nan, 0, 0], [0, np.inf, 0], [3, 3, 0]])
    res = relocalize_robust(teach, bad)
    assert res.state == RelocState.NOT_RELOCALISED and 'non-finite' in res.reason
    good = objects(['chair', 'tv', 'plant', 'cup', 'vase'],
                   [[0, 0, 0], [2, 0, 0], [0, 2, 0], [3, 3, 0], [np.nan, 1, 1]])
    teach5 = objects(['chair', 'tv', 'plant', 'cup', 'vase'],
                     [[0, 0, 0], [2, 0, 0], [0, 2, 0], [3, 3, 0], [1, 1, 1]])
    res = relocalize_robust(teach5, good)
    assert res.ok and '1 non-finite' in res.reason


def test_coincident_objects():
    teach = objects(['chair', 'tv', 'plant'], [[0, 0, 0], [2, 0, 0], [0, 2, 0]])
    same_spot = objects(['chair', 'tv', 'plant'], [[1, 1, 0], [1, 1, 0], [1, 1, 0]])
    for method in METHODS:
        res = method(teach, same_spot)
        assert res.state == RelocState.NOT_RELOCALISED, (method.__name__, res)


def test_mirror_symmetric_collinear_layout_is_ambiguous():
    """chair - tv - chair on a line: the flipped assignment explains the map just as well."""
    teach = objects(['chair', 'tv', 'chair', 'plant'],
                    [[0, 0, 0], [1, 0, 0], [2, 0, 0], [5, 4, 0]])
    rep = objects(['chair', 'tv', 'chair'], [[0, 0, 0], [0, 1, 0], [0, 2, 0]], 10)
    res = relocalize_robust(teach, rep, THREE)
    assert res.state == RelocState.AMBIGUOUS, res
    assert 'symmetric' in res.reason
    assert not res.ok


def test_continuous_relocalisation_prior_is_not_a_lock():
    rng = np.random.default_rng(3)
    case = make_case(rng, n_objects=16, repeated_share=0.4)
    reloc = Relocalizer(case.teach)
    first = reloc.update(case.repeat)
    assert first.ok and evaluate(case, first)['success']
    # the same evidence again: the same answer
    again = reloc.update(case.repeat)
    assert again.ok and abs(again.transform.yaw_rad - first.transform.yaw_rad) < 1e-9
    # the world changes: the repeat map now says something else, and it wins
    other = Similarity4(1.0, 2.0, (1.0, 1.0, 0.0))
    moved = ObjectSet(case.repeat.ids, case.repeat.labels, other.apply(case.repeat.positions))
    new = reloc.update(moved)
    assert new.ok
    expected = case.truth.matrix @ other.inverse().matrix
    assert abs(wrap_angle(new.transform.yaw_rad - math.atan2(expected[1, 0], expected[0, 0]))) \
        < math.radians(3)


def test_message_roundtrip():
    rng = np.random.default_rng(8)
    case = make_case(rng)
    res = relocalize_robust(case.teach, case.repeat, RobustConfig())
    msg = RelocalizationMessage.from_json(res.to_message(123).to_json())
    assert msg.state == 'RELOCALISED' and msg.scale == pytest.approx(res.transform.scale)
    assert msg.matches == res.matches
    bad = json.loads(res.to_message(1).to_json())
    bad['scale'] = None
    with pytest.raises(Exception, match='needs a transform'):
        RelocalizationMessage.from_json(json.dumps(bad))


def _save(path, objs):
    TeachMap(objects=tuple(MapObject(int(i), lbl, 0, tuple(p)) for i, lbl, p in
                           zip(objs.ids, objs.labels, objs.positions)),
             keyframes=(Keyframe(0, (0.0, 0.0, 0.0)),)).save(path)


def test_cli_exit_codes(tmp_path, capsys):
    rng = np.random.default_rng(4)
    case = make_case(rng, n_objects=12)
    _save(tmp_path / 'teach.json', case.teach)
    _save(tmp_path / 'repeat.json', case.repeat)
    assert cli_main(['relocalize', str(tmp_path / 'teach.json'), str(tmp_path / 'repeat.json'),
                     '--json']) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['state'] == 'RELOCALISED'
    assert doc['scale'] == pytest.approx(case.truth.scale, rel=0.05)
    few = ObjectSet(case.repeat.ids[:2], case.repeat.labels[:2], case.repeat.positions[:2])
    _save(tmp_path / 'few.json', few)
    assert cli_main(['relocalize', str(tmp_path / 'teach.json'), str(tmp_path / 'few.json')]) \
        == 3
    assert 'NOT_RELOCALISED' in capsys.readouterr().out
    assert cli_main(['relocalize', str(tmp_path / 'teach.json'), str(tmp_path / 'nope.json')]) \
        == 1


def test_time_per_call_is_small():
    import time
    rng = np.random.default_rng(0)
    case = make_case(rng, n_objects=30)
    relocalize_robust(case.teach, case.repeat)
    t0 = time.perf_counter()
    for _ in range(5):
        relocalize_robust(case.teach, case.repeat)
    # the benchmark measures ~2.4 ms; a generous bound that still catches a blow-up
    assert (time.perf_counter() - t0) / 5 < 0.1


def test_previous_estimate_is_kept_while_it_still_fits():
    rng = np.random.default_rng(12)
    case = make_case(rng, n_objects=14, repeated_share=0.3)
    reloc = Relocalizer(case.teach, config=RobustConfig(min_inliers=4))
    assert reloc.update(case.repeat).ok
    few = ObjectSet(case.repeat.ids[:3], case.repeat.labels[:3], case.repeat.positions[:3])
    kept = reloc.update(few)  # too little for a new estimate, but consistent with the last
    assert kept.ok and 'keeping the previous estimate' in kept.reason
    wrong = ObjectSet(few.ids, few.labels, few.positions + np.array([50.0, -40.0, 0.0]))
    gone = reloc.update(wrong)  # contradicts it: the estimate goes
    assert not gone.ok and 'no longer fits' in gone.reason


def test_known_scale_rules_out_wrong_matches():
    rng = np.random.default_rng(21)
    case = make_case(rng, n_objects=20, n_seen=4)
    free = relocalize_robust(case.teach, case.repeat)
    known = relocalize_robust(case.teach, case.repeat,
                              RobustConfig(expected_scale=case.truth.scale * 1.05))
    assert known.hypotheses < free.hypotheses  # implausible scales are not even scored
    if known.ok:
        assert known.transform.scale == pytest.approx(case.truth.scale, rel=0.2)
    off = relocalize_robust(case.teach, case.repeat,
                            RobustConfig(expected_scale=case.truth.scale * 3.0))
    assert not off.ok  # a contradicting scale finds nothing


def _line_layout(tv_height=1.0, far_chair_height=0.9):
    """chair - tv - chair on a line (plus a plant far away): symmetric in the plane."""
    teach = objects(['chair', 'tv', 'chair', 'potted plant'],
                    [[0, 0, 0.3], [1, 0, tv_height], [2, 0, far_chair_height], [5, 4, 0.4]])
    rep = objects(['chair', 'tv', 'chair'],
                  [[0, 0, 0.3], [0, 1, tv_height], [0, 2, far_chair_height]], 10)
    return teach, rep


def test_object_heights_break_a_symmetry_of_the_plane():
    teach, rep = _line_layout()
    flat = relocalize_robust(teach, rep, replace(THREE, height_threshold_tau=0.0))
    assert flat.state == RelocState.AMBIGUOUS  # in the plane the flip explains as much
    res = relocalize_robust(teach, rep, THREE)  # the flip puts the low chair on the high one
    assert res.state == RelocState.RELOCALISED, res
    assert abs(wrap_angle(res.transform.yaw_rad + math.pi / 2)) < 1e-6
    assert sorted(res.matches) == [(10, 0), (11, 1), (12, 2)]
    strict = relocalize_robust(teach, rep, replace(THREE, first_fix_margin=3))
    assert strict.state == RelocState.AMBIGUOUS  # margin 2: not enough for a first fix


def test_the_prior_breaks_a_tie_but_never_a_deficit():
    teach, rep = _line_layout(far_chair_height=0.3)  # symmetric in 3D too
    assert relocalize_robust(teach, rep, THREE).state == RelocState.AMBIGUOUS
    reloc = Relocalizer(teach, config=THREE)
    wider = objects(['chair', 'tv', 'chair', 'potted plant'],
                    [[0, 0, 0.3], [0, 1, 1.0], [0, 2, 0.3], [-4, 5, 0.4]], 10)
    first = reloc.update(wider)  # the plant settles it
    assert first.state == RelocState.RELOCALISED
    tie = reloc.update(rep)  # the plant is gone: equal evidence keeps the estimate
    assert tie.state == RelocState.RELOCALISED
    assert abs(wrap_angle(tie.transform.yaw_rad - first.transform.yaw_rad)) < 1e-6
    flipped = objects(['chair', 'tv', 'chair', 'potted plant'],
                      [[0, 0, 0.3], [0, 1, 1.0], [0, 2, 0.3], [4, -3, 0.4]], 10)
    other = reloc.update(flipped)  # more evidence for the flip wins
    assert other.ok and abs(wrap_angle(other.transform.yaw_rad - first.transform.yaw_rad)) > 1


def test_scale_prior_from_both_maps_metric_scales():
    cfg = RobustConfig()
    odo = with_scale_prior(cfg, 0.02, 'odometry', 0.01)
    assert odo.expected_scale == pytest.approx(2.0) and odo.scale_tolerance == 0.1
    floor = with_scale_prior(cfg, 0.02, 'floor', 0.01)
    assert floor.expected_scale == pytest.approx(2.0) and floor.scale_tolerance == 0.15
    for live, teach in ((None, 0.01), (0.02, None), (float('nan'), 0.01), (-1.0, 0.01)):
        assert with_scale_prior(odo, live, 'odometry', teach).expected_scale is None
    with pytest.raises(ValueError, match='scale source'):
        with_scale_prior(cfg, 0.02, 'guess', 0.01)


def test_reset_drops_the_prior():
    teach = ObjectSet.from_objects([MapObject(i, lbl, 0, p) for i, (lbl, p) in enumerate(
        [('chair', (0, 0, 0.3)), ('tv', (2, 0, 0.8)), ('plant', (0, 2, 0.4)),
         ('couch', (2, 2, 0.3)), ('bottle', (1, 3, 0.2))])])
    reloc = Relocalizer(teach)
    assert reloc.update(teach).ok and reloc.last is not None
    reloc.reset()
    assert reloc.last is None


def test_a_fix_that_leaves_teach_objects_in_view_unseen_is_refused():
    from semantic_vtr.core.camera import PinholeCamera
    cam = PinholeCamera(640, 360, 264.5, 264.5, 319.5, 179.5)
    # teach objects in a row ahead of a camera at the origin facing +x (1 unit = 1 m)
    teach_pts = [('chair', (2.0, -0.8, 0.3)), ('tv', (2.5, 0.0, 0.8)), ('plant', (2.2, 0.8, 0.4)),
                 ('couch', (3.0, -0.3, 0.3)), ('bottle', (2.8, 0.4, 0.2)),
                 ('clock', (-3.0, 0.0, 0.5)), ('vase', (-3.0, 1.0, 0.3)),
                 ('laptop', (-3.0, -1.0, 0.4)), ('teddy bear', (-2.5, 0.5, 0.3))]
    teach = ObjectSet.from_objects([MapObject(i, lbl, 0, p) for i, (lbl, p) in
                                    enumerate(teach_pts)])
    T = np.eye(4)
    T[:3, :3] = np.column_stack([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
    T[:3, 3] = (0.0, 0.0, 0.45)
    keyframes = np.array([T] * 4)  # the repeat camera looked at the first five all along
    seen = ObjectSet.from_objects([MapObject(i, lbl, 0, p) for i, (lbl, p) in
                                   enumerate(teach_pts[:5])])
    reloc = Relocalizer(teach, camera=cam, teach_m_per_unit=1.0)
    assert reloc.update(seen, keyframes).ok
    # the repeat map holds only the four objects behind the camera, which it never faced:
    # the transform fits them, but the five objects it puts in view are all missing
    behind = ObjectSet.from_objects([MapObject(i, lbl, 0, p) for i, (lbl, p) in
                                     enumerate(teach_pts[5:])])
    reloc = Relocalizer(teach, camera=cam, teach_m_per_unit=1.0)
    r = reloc.update(behind, keyframes)
    assert r.state == RelocState.NOT_RELOCALISED and r.reason.startswith('contradicted: 5 of')
    assert reloc.last is None
    # the result names them by teach id (what bench repeat --trace pairs with the truth)
    assert r.view_expected == r.view_missed == (0, 1, 2, 3, 4)
    assert r.transform is not None  # the refused estimate's transform is kept, for the trace
    # without keyframes (or camera, or metric scale) there is no view check
    assert Relocalizer(teach).update(behind).ok
    # each missing object counts as reliably as the teach run detected it: with two of the
    # five in view found and three not, the three missed are a contradiction (3 of 5) when
    # the teach run found each in most of its views, none when they were its detector's rare
    # finds (1 to 3 frames in 10 that had them in view): 0.6 of the 2.6 expected
    some = ObjectSet.from_objects([MapObject(i, lbl, 0, p) for i, (lbl, p) in
                                   enumerate(teach_pts) if i in (2, 4) or i >= 5])
    r = Relocalizer(teach, camera=cam, teach_m_per_unit=1.0,
                    teach_detection_rates=np.full(9, 1.5)).update(some, keyframes)
    assert r.reason.startswith('contradicted: 3 of the 5') and '60% of them' in r.reason
    assert r.view_missed == (0, 1, 3)
    rare = np.array([0.1, 0.2, 1.0, 0.3, 1.0, 1.0, 1.0, 1.0, 1.0])
    passed = Relocalizer(teach, camera=cam, teach_m_per_unit=1.0,
                         teach_detection_rates=rare).update(some, keyframes)
    assert passed.ok and passed.view_missed == (0, 1, 3)  # a fix keeps its check's ids too


def test_the_inlier_distance_is_metric_when_the_teach_map_is():
    """Object positions are as accurate in a large room as in a small one: with the teach
    map's metres per unit known the inlier distance is inlier_threshold_metric_m (0.3 m), not
    a tenth of the map's size (0.58 m in this 16 m room), so an object 0.5 m from its taught
    place no longer agrees; without a metric scale the relative rule stays."""
    from semantic_vtr.core.relocalization import inlier_threshold
    pos = [[-8, -3, 0.4], [-3, 4, 0.8], [2, -4, 0.3], [7, 3, 0.5], [0, 0, 1.0], [5, -1, 0.6]]
    labels = ['chair', 'tv', 'couch', 'potted plant', 'clock', 'bed']
    teach = objects(labels, pos)
    units_per_m = 2.0  # the teach map: 0.5 m per unit
    teach = ObjectSet(teach.ids, teach.labels, teach.positions * units_per_m)
    assert inlier_threshold(RobustConfig(), teach) > 1.1  # relative: 0.58 m
    assert inlier_threshold(RobustConfig(teach_m_per_unit=0.5), teach) == pytest.approx(0.6)
    truth = Similarity4(1.0, 0.4, (1.0, -2.0, 0.0))
    world = np.array(pos, dtype=float)
    world[2, 0] += 0.5  # the couch moved 0.5 m
    rep = truth.inverse().apply(world * units_per_m)
    metric = Relocalizer(teach, teach_m_per_unit=0.5).update(objects(labels, rep, id0=10))
    relative = Relocalizer(teach).update(objects(labels, rep, id0=10))
    assert metric.ok and relative.ok
    assert (metric.inliers, relative.inliers) == (5, 6)


def test_chance_fits_are_counted_in_places_as_the_best_fit_is():
    """The chance confidence compares the best fit's distinct places with what the other
    hypotheses explain: those are counted in places too -- a plant and its `vase` double, or
    two repeat objects on one teach object, once -- and agree with a direct count."""
    from semantic_vtr.core.relocalization import _places_explained, place_labels, _score
    T = np.array([[0.0, 0.0], [0.1, 0.0], [3.0, 0.0], [0.0, 3.0]])  # plant, vase, bottle, chair
    tl = np.array(['potted plant', 'vase', 'bottle', 'chair'], dtype=object)
    R = np.array([[0.0, 0.0], [0.1, 0.05], [3.0, 0.1], [2.9, -0.1], [5.0, 5.0]])
    rl = np.array(['potted plant', 'vase', 'bottle', 'bottle', 'chair'], dtype=object)
    same = rl[:, None] == tl[None, :]
    one = (np.array([1.0]), np.array([0.0]), np.zeros((1, 2)))
    places = place_labels(T, 0.45)
    assert places[0] == places[1] and len(set(places)) == 3
    _, objects = _score(*one, R, T, same, 0.3)
    assert objects[0] == 4  # plant, vase and both bottles
    assert _places_explained(*one, R, T, same, 0.3, places)[0] == 2  # two places
    rng = np.random.default_rng(1)
    for _ in range(50):  # against a direct count
        nr, nt, H = rng.integers(1, 10), rng.integers(1, 12), rng.integers(1, 20)
        R, T = rng.uniform(-3, 3, (nr, 2)), rng.uniform(-3, 3, (nt, 2))
        same = rng.integers(0, 3, nr)[:, None] == rng.integers(0, 3, nt)[None, :]
        sc, yaw = rng.uniform(0.8, 1.2, H), rng.uniform(-3, 3, H)
        tr = rng.uniform(-1, 1, (H, 2))
        pl = place_labels(T, 0.9)
        got = _places_explained(sc, yaw, tr, R, T, same, 0.6, pl)
        for h in range(H):
            c, s = np.cos(yaw[h]), np.sin(yaw[h])
            q = sc[h] * (R @ np.array([[c, s], [-s, c]])) + tr[h]
            hit = set()
            for r in range(nr):
                cand = np.flatnonzero(same[r])
                if len(cand):
                    d = ((q[r] - T[cand]) ** 2).sum(axis=1)
                    if d.min() < 0.36:
                        hit.add(pl[cand[int(np.argmin(d))]])
            assert got[h] == len(hit)


def test_three_agreeing_objects_are_a_search_hypothesis_not_a_fix():
    """An estimate short of a fix (3 objects at 3 places, the node needs 4) is marked a search
    hypothesis -- where the search may go -- unless the view check contradicts it, fewer
    objects agree or hypotheses are off; a fix is never one."""
    from semantic_vtr.core.camera import PinholeCamera
    cam = PinholeCamera(640, 360, 264.5, 264.5, 319.5, 179.5)
    teach_pts = [('chair', (2.0, -0.8, 0.3)), ('tv', (2.5, 0.0, 0.8)), ('plant', (2.2, 0.8, 0.4)),
                 ('couch', (3.0, -0.3, 0.3)), ('bottle', (2.8, 0.4, 0.2)),
                 ('clock', (-3.0, 0.0, 0.5)), ('vase', (-3.0, 1.0, 0.3)),
                 ('laptop', (-3.0, -1.0, 0.4))]
    teach = ObjectSet.from_objects([MapObject(i, lbl, 0, p) for i, (lbl, p) in
                                    enumerate(teach_pts)])
    T = np.eye(4)
    T[:3, :3] = np.column_stack([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
    T[:3, 3] = (0.0, 0.0, 0.45)
    keyframes = np.array([T] * 4)  # facing the first five
    yaw, shift = 0.7, np.array([1.0, -2.0, 0.0])
    Rz = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0],
                   [0, 0, 1]])

    def repeat_of(idx):  # the teach objects idx seen in a repeat map (teach = Rz @ r + shift)
        return ObjectSet.from_objects([MapObject(k, teach_pts[i][0], 0, Rz.T @ (
            np.array(teach_pts[i][1]) - shift)) for k, i in enumerate(idx)])
    cams = np.array([np.linalg.inv(np.block([[Rz, shift[:, None]], [np.zeros((1, 3)), 1]]))
                     @ K for K in keyframes])
    three_ahead = repeat_of([0, 1, 2])
    r = Relocalizer(teach).update(three_ahead)
    assert r.state == RelocState.NOT_RELOCALISED and r.hypothesis and r.places == 3
    assert abs(wrap_angle(r.transform.yaw_rad - yaw)) < 1e-6
    assert not Relocalizer(teach, config=RobustConfig(hypothesis_min_inliers=0)).update(
        three_ahead).hypothesis
    assert not Relocalizer(teach).update(repeat_of([0, 1])).hypothesis  # 2 objects
    assert not Relocalizer(teach).update(repeat_of([0, 1, 2, 3, 4])).hypothesis  # a fix
    # the view check: facing the five in both runs, three of them found -- a hypothesis when
    # the view check passes (2 of 5 missed), none when the three are the ones behind the
    # camera and the five ahead were all missed
    checked = Relocalizer(teach, camera=cam, teach_m_per_unit=1.0)
    assert checked.update(three_ahead, cams).hypothesis
    behind = Relocalizer(teach, camera=cam, teach_m_per_unit=1.0).update(repeat_of([5, 6, 7]),
                                                                         cams)
    assert behind.transform is not None and behind.inliers == 3 and not behind.hypothesis


def test_a_place_the_others_do_not_support_is_dropped_from_a_fix():
    """World 5's moved-object repeat (session 24): a row of three chairs and, 6 m away, a tv
    moved 0.875 m along its wall. Least squares bends the fix toward the tv, turning it so that
    all four agree within the inlier distance -- a fix 0.4 m off at the robot. From the chairs
    alone the tv is 0.875 m off, over twice the inlier distance: it is dropped, leaving three
    chairs (a search hypothesis, exact). Unmoved, with noise, the tv stays in the fix."""
    labels = ['tv', 'chair', 'chair', 'chair']
    teach = np.array([(3.10, 2.87, 0.65), (-2.19, -2.97, 0.45), (0.22, -2.95, 0.45),
                      (-3.09, -2.75, 0.45)])
    truth = Similarity4(1.0, math.radians(90.0), (1.0, -2.0, 0.0))  # teach <- repeat
    robot = np.array([[1.0, 0.0, 0.0]])  # in the teach map
    cfg = RobustConfig(inlier_threshold_m=0.3, expected_scale=1.0, scale_tolerance=0.1)

    def fix(world, config):
        res = relocalize_robust(objects(labels, teach), objects(
            labels, truth.inverse().apply(world), id0=10), config)
        err = float(np.linalg.norm((res.transform.apply(truth.inverse().apply(robot)) -
                                    robot)[0, :2]))
        return res, err
    moved = teach.copy()
    moved[0, 0] += 0.875
    bent, err = fix(moved, replace(cfg, support_rel=0.0))
    assert bent.state == RelocState.RELOCALISED and bent.inliers == 4 and err > 0.3
    res, err = fix(moved, cfg)
    assert res.state == RelocState.NOT_RELOCALISED and res.inliers == 3 and err < 1e-6
    assert res.hypothesis is False  # (the Relocalizer marks hypotheses)
    assert 'dropped (tv)' in res.reason
    rng = np.random.default_rng(3)
    for _ in range(20):
        noisy = teach + np.c_[rng.normal(0.0, 0.05, (4, 2)), np.zeros(4)]
        res, err = fix(noisy, cfg)
        assert res.state == RelocState.RELOCALISED and res.inliers == 4, res.reason
        assert err < 0.3


def test_the_fits_without_each_place_are_the_fits_of_the_others():
    """_misses_without_each (every group at once, from sums) against a fit per group."""
    from semantic_vtr.core.relocalization import _misses_without_each, _umeyama_2d
    rng = np.random.default_rng(0)
    for _ in range(20):
        n = int(rng.integers(5, 15))
        src = rng.uniform(-5, 5, (n, 2))
        dst = src @ np.array([[0.6, -0.8], [0.8, 0.6]]).T * 1.3 + rng.normal(0, 0.3, (n, 2))
        group = np.r_[np.arange(4), rng.integers(0, 4, n - 4)]
        miss = _misses_without_each(src, dst, group, (0.05, 20.0))
        for g in range(4):
            s, y, t = _umeyama_2d(src[group != g], dst[group != g])
            R = np.array([[math.cos(y), -math.sin(y)], [math.sin(y), math.cos(y)]])
            q = s * src[group == g] @ R.T + t
            assert miss[g] == pytest.approx(np.linalg.norm(q - dst[group == g], axis=1).max())
        assert (_misses_without_each(src, dst, group, (0.05, 1.0)) == -np.inf).all()
