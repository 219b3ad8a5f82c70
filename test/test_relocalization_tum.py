"""Relocalisation on real detections: two parts of the TUM office loop, in different frames."""
from __future__ import annotations

import math

import numpy as np
import pytest

from semantic_vtr.bench.tum_maps import teach_and_repeat
from semantic_vtr.core.geometry import wrap_angle
from semantic_vtr.core.relocalization import ObjectSet, relocalize_robust, Similarity4


@pytest.fixture(scope='module')
def maps(shared_dir):
    return teach_and_repeat(shared_dir / 'data' / 'tum_fr3_long_office_household')


@pytest.mark.parametrize('scale, yaw, offset', [(0.5, 2.5, (3.0, -1.0, 0.2)),
                                                (3.0, -3.0, (-2.0, 5.0, 0.0)),
                                                (1.0, 0.7, (0.0, 0.0, 0.0))])
def test_robust_relocalises_the_second_half_of_the_loop(maps, scale, yaw, offset):
    (tl, tp), (rl, rp) = maps
    assert len(tl) >= 10 and len(rl) >= 10  # real triangulations, spurious ones included
    frame = Similarity4(scale, yaw, offset)  # the repeat run's arbitrary SLAM frame
    rep_pos = frame.apply(rp)
    res = relocalize_robust(ObjectSet(np.arange(len(tl)), tuple(tl), tp),
                            ObjectSet(np.arange(len(rl)) + 100, tuple(rl), rep_pos))
    assert res.ok, res.reason
    truth = frame.inverse()
    assert res.inliers >= 5
    assert abs(math.degrees(wrap_angle(res.transform.yaw_rad - truth.yaw_rad))) < 5.0
    assert res.transform.scale == pytest.approx(truth.scale, rel=0.05)
    probe = rep_pos.mean(axis=0)[None]
    err = np.linalg.norm(res.transform.apply(probe)[0, :2] - truth.apply(probe)[0, :2])
    assert err < 0.1  # metres: the desks are about 2 m across


def test_the_real_data_sweep_is_never_confidently_wrong(shared_dir):
    """bench reloc's real-data cells, fewer trials: the robust method refuses rather than
    answer wrong (the issue's target: no confident-wrong answer in any cell), gets the full
    map right whatever frames the two maps are in, and its confidence is high only when its
    best hypothesis is right."""
    from semantic_vtr.bench.reloc_bench import calibration, real_data
    pairs: list[tuple[float, bool]] = []
    out = real_data(8, 1, str(shared_dir / 'data' / 'tum_fr3_long_office_household'), pairs)
    cells = out['cells']
    wrong = {name: c['robust']['confident_wrong_rate'] for name, c in cells.items()
             if c['robust']['confident_wrong_rate'] > 0}
    assert not wrong, wrong
    assert cells['full map']['robust']['success_rate'] == 1.0
    assert cells['2 spurious']['robust']['success_rate'] >= 0.75
    # the confidence: a best hypothesis (accepted or not) at 0.5 or more was never wrong
    high = [row for row in calibration(pairs) if row['confidence'][0] >= 0.5 and row['cases']]
    assert high and all(row['right'] == 1.0 for row in high), calibration(pairs)
