"""The teach-map file: schema validation, atomic save, CLI validate/show/plot."""
from __future__ import annotations

import json
import os

import pytest

from semantic_vtr.cli.main import main as cli_main
from semantic_vtr.core.camera import PinholeCamera
from semantic_vtr.core.schemas import MapObject
from semantic_vtr.core.teach_map import Keyframe, MAP_VERSION, TeachMap
from semantic_vtr.errors import MapFormatError


def sample_map(n_kf: int = 5) -> TeachMap:
    objects = (MapObject(0, 'chair', 56, (1.0, 0.5, 0.4), 6, 0.03),
               MapObject(1, 'chair', 56, (2.0, -0.5, 0.4), 3, 0.05),
               MapObject(2, 'tv', 62, (3.0, 1.0, 0.9), 9, 0.02))
    kfs = tuple(Keyframe(i * 100_000_000, (0.5 * i, 0.0, 0.0)) for i in range(n_kf))
    return TeachMap(objects=objects, keyframes=kfs,
                    camera=PinholeCamera(640, 360, 264.5, 264.5, 320.0, 180.0),
                    detector_model='yolox_nano.onnx', detector_classes=('chair', 'tv'),
                    metric_scale=2.0, metadata={'scenario': 'lab'})


def test_roundtrip(tmp_path):
    m = sample_map()
    path = m.save(tmp_path / 'route.json')
    back = TeachMap.load(path)
    assert back == m
    assert back.path_length == pytest.approx(2.0)
    assert back.keyframe_spacing == pytest.approx(0.5)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith('.')]  # no temp file left


@pytest.mark.parametrize('mutate, field', [
    (lambda d: d.pop('objects'), 'objects: missing'),
    (lambda d: d.__setitem__('format', 'something.else'), 'format'),
    (lambda d: d.__setitem__('version', MAP_VERSION + 1), 'newer'),
    (lambda d: d['objects'][1].__setitem__('position', [1, 2]), r'objects\[1\]\.position'),
    (lambda d: d['objects'][2].__setitem__('label', 5), r'objects\[2\]\.label'),
    (lambda d: d['objects'][0].__setitem__('observations', 0), r'objects\[0\]\.observations'),
    (lambda d: d['objects'][1].__setitem__('id', 0), 'unique'),
    (lambda d: d['keyframes'][3].__setitem__('orientation_xyzw', [0, 0, 0, 2]),
     r'keyframes\[3\]\.orientation_xyzw'),
    (lambda d: d['keyframes'][0].pop('stamp_ns'), r'keyframes\[0\]\.stamp_ns'),
    (lambda d: d.__setitem__('up_axis', [0, 0, 2]), 'up_axis'),
    (lambda d: d.__setitem__('metric_scale', -1.0), 'metric_scale'),
    (lambda d: d['camera'].__setitem__('fx', 0.0), 'camera'),
])
def test_malformed_fields_are_named(tmp_path, mutate, field):
    doc = sample_map().to_dict()
    mutate(doc)
    path = tmp_path / 'bad.json'
    path.write_text(json.dumps(doc))
    with pytest.raises(MapFormatError, match=field):
        TeachMap.load(path)
    assert cli_main(['map', 'validate', str(path)]) == 1


def test_not_json_and_missing(tmp_path):
    bad = tmp_path / 'x.json'
    bad.write_text('{"format": "semantic_vtr.teach_map", ')
    with pytest.raises(MapFormatError, match='not valid JSON'):
        TeachMap.load(bad)
    with pytest.raises(MapFormatError, match='no such map file'):
        TeachMap.load(tmp_path / 'nope.json')


def test_nan_is_refused_on_save(tmp_path):
    m = sample_map()
    broken = m.with_objects((MapObject(0, 'tv', 62, (float('nan'), 0.0, 0.0)),))
    with pytest.raises(MapFormatError, match='non-finite'):
        broken.save(tmp_path / 'm.json')
    assert not list(tmp_path.iterdir())


@pytest.mark.skipif(os.geteuid() == 0, reason='root ignores directory permissions')
def test_failed_save_keeps_previous_file_unprivileged(tmp_path):
    _check_failed_save(tmp_path)


def test_failed_save_keeps_previous_file(tmp_path):
    """A save that cannot complete (here: the target is a directory) keeps the old file."""
    m = sample_map()
    target = m.save(tmp_path / 'route.json')
    before = target.read_bytes()
    with pytest.raises(MapFormatError, match='cannot write'):
        sample_map(9).save(tmp_path / 'missing_dir' / 'route.json')
    blocker = tmp_path / 'dir.json'
    blocker.mkdir()
    with pytest.raises(MapFormatError, match='cannot write'):
        m.save(blocker)
    assert target.read_bytes() == before
    assert not [p for p in tmp_path.iterdir() if p.name.endswith('.tmp')]


def _check_failed_save(tmp_path):
    m = sample_map()
    target = m.save(tmp_path / 'route.json')
    before = target.read_bytes()
    tmp_path.chmod(0o500)
    try:
        with pytest.raises(MapFormatError, match='cannot write'):
            sample_map(9).save(target)
    finally:
        tmp_path.chmod(0o700)
    assert target.read_bytes() == before


def test_cli_show_and_plot(tmp_path, capsys):
    path = sample_map().save(tmp_path / 'route.json')
    assert cli_main(['map', 'validate', str(path)]) == 0
    assert 'valid teach map' in capsys.readouterr().out
    png = tmp_path / 'map.png'
    assert cli_main(['map', 'show', str(path), '--json', '--plot', str(png)]) == 0
    out = capsys.readouterr().out
    doc = json.loads(out[: out.rindex('}') + 1])
    assert doc['objects'] == 3 and doc['labels'] == {'chair': 2, 'tv': 1}
    assert doc['path_length_m'] == pytest.approx(4.0)
    assert png.stat().st_size > 10_000
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
