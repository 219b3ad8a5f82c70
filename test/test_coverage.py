"""Where along the route a teach map can relocalise a robot (core/coverage.py)."""
import numpy as np
import pytest

from semantic_vtr.core.coverage import coverage_warning, route_coverage
from semantic_vtr.core.relocalization import RobustConfig
from semantic_vtr.core.schemas import MapObject
from semantic_vtr.core.teach_map import Keyframe, TeachMap


def _map(objects, scale=0.5, length_m=10.0):
    """A straight 10 m route along x (teach units: metres / scale) and objects given in
    metres (label, x, y)."""
    kfs = tuple(Keyframe(k, (x / scale, 0.0, 0.0)) for k, x in
                enumerate(np.linspace(0.0, length_m, 41)))
    objs = tuple(MapObject(i, lbl, 0, (x / scale, y / scale, 0.2 / scale))
                 for i, (lbl, x, y) in enumerate(objects))
    return TeachMap(objs, kfs, metric_scale=scale)


def test_coverage_follows_the_objects_around_the_route():
    # four objects of two labels at distinct places around x = 1-2 m; nothing beyond
    near_start = [('chair', 1.0, 1.5), ('chair', 2.0, -1.5), ('tv', 1.5, 2.5),
                  ('potted plant', 0.5, -2.0)]
    cov = route_coverage(_map(near_start))
    cfg = RobustConfig()
    assert cov.min_places == cfg.min_inliers and cov.radius_m == cfg.view_depth_m[1]
    x = np.linspace(0.0, 10.0, 41)
    # every object within 3.5 m of x in [0, 3.3] or so, none from x > 5.6
    assert cov.covered[x <= 3.0].all() and not cov.covered[x >= 5.6].any()
    assert 0.25 < cov.fraction < 0.45
    assert coverage_warning(_map(near_start)) is not None  # under half the route
    # the same along the whole route: covered everywhere, no warning
    every_3m = [(lbl, x0 + dx, y) for x0 in (0.0, 3.0, 6.0, 9.0) for lbl, dx, y in near_start]
    full = route_coverage(_map(every_3m))
    assert full.fraction == pytest.approx(1.0) and coverage_warning(_map(every_3m)) is None


def test_one_place_or_one_label_is_not_coverage():
    # a plant also taken for a vase is one place, not two; chairs alone are one label
    one_place = [('potted plant', 1.0, 1.0), ('vase', 1.05, 1.0), ('chair', 2.0, -1.0),
                 ('tv', 0.0, 2.0)]
    cov = route_coverage(_map(one_place))
    assert cov.places.max() == 3 and not cov.covered.any()
    chairs = [('chair', float(x), 1.5) for x in range(0, 11)]
    cov = route_coverage(_map(chairs))
    assert cov.places.min() >= 4 and (cov.labels == 1).all() and cov.fraction == 0.0
    # the relocaliser's own thresholds: with min_labels 1 the chairs count
    assert route_coverage(_map(chairs), RobustConfig(min_labels=1)).fraction == 1.0


def test_no_coverage_without_a_metric_scale_or_keyframes():
    assert route_coverage(TeachMap((), (), metric_scale=None)) is None
    assert route_coverage(TeachMap((), (), metric_scale=0.5)) is None
    m = _map([])
    assert route_coverage(m).fraction == 0.0 and coverage_warning(m) is not None


def test_the_map_commands_report_the_coverage(tmp_path, capsys):
    """``map show`` says how much of the route is relocalisable; ``map validate`` warns on a
    map relocalisable along less than half of it (and still calls it valid)."""
    import json
    from semantic_vtr.cli.main import main as cli_main
    sparse = _map([('chair', 1.0, 1.5), ('chair', 2.0, -1.5), ('tv', 1.5, 2.5),
                   ('potted plant', 0.5, -2.0)]).save(tmp_path / 'sparse.json')
    assert cli_main(['map', 'validate', str(sparse)]) == 0
    out = capsys.readouterr()
    assert 'valid teach map' in out.out and 'WARNING' in out.err and 'relocalisable along' \
        in out.err
    png = tmp_path / 'sparse.png'
    assert cli_main(['map', 'show', '--json', str(sparse), '--plot', str(png)]) == 0
    assert png.stat().st_size > 0  # the covered stretch drawn over the route
    cov = json.loads(capsys.readouterr().out.split('\nplot:')[0])['route_coverage']
    assert 0.25 < cov['fraction'] < 0.45 and cov['min_places'] == RobustConfig().min_inliers
