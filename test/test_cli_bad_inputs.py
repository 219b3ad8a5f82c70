"""The command line on a corpus of bad inputs (generated here, none committed): every one ends
with one line naming the problem and exit 1 (or a usage error, 2), no traceback, and never the
command line's last-resort 'internal error' (a bug: the input got past every check)."""
from __future__ import annotations

import copy
import json
from pathlib import Path
import sys
from typing import Any, Iterator

import cv2
import numpy as np
import pytest

from semantic_vtr.cli.main import main as cli_main
from semantic_vtr.core.camera import PinholeCamera
from semantic_vtr.core.detector import default_model_path

sys.path.insert(0, str(Path(__file__).parent))
from test_engine import teach_map  # noqa: E402 (a valid map with a camera and a scale)

# the values that a hand edit, a bug or an attacker puts where a field belongs
ODD: tuple[Any, ...] = (None, True, -1, 10 ** 4000, 1e308, 'x', '\ud800', [], [5], [[1]], {},
                        {'a': 1}, [None] * 3)


def _mutations(doc: dict[str, Any]) -> Iterator[tuple[str, Any]]:
    """Each field (top level, the first object's, keyframe's and the camera's) set to each odd
    value; then whole-document damage."""
    places: list[tuple[str, Any, str]] = [('', doc, k) for k in doc]
    for key in ('objects', 'keyframes'):
        if doc.get(key):
            places += [(f'{key}[0].', doc[key][0], k) for k in doc[key][0]]
    if isinstance(doc.get('camera'), dict):
        places += [('camera.', doc['camera'], k) for k in doc['camera']]
    for prefix, container, key in places:
        for value in ODD:
            original = container[key]
            container[key] = value
            yield f'{prefix}{key}={_short(value)}', copy.deepcopy(doc)
            container[key] = original
        original = container.pop(key)
        yield f'{prefix}{key} missing', copy.deepcopy(doc)
        container[key] = original
    yield 'up_axis x', dict(doc, up_axis=[1.0, 0.0, 0.0])
    yield 'objects[0].position 1e308', _with(doc, 'objects', 0, 'position', [1e308] * 3)
    yield 'duplicate object ids', dict(doc, objects=[doc['objects'][0]] * 2)
    yield '20000 objects', dict(doc, objects=[dict(doc['objects'][0], id=i)
                                              for i in range(20_000)])


def _with(doc: dict[str, Any], key: str, i: int, field: str, value: Any) -> dict[str, Any]:
    out = copy.deepcopy(doc)
    out[key][i][field] = value
    return out


def _short(v: Any) -> str:
    return f'<{len(str(v))} digits>' if isinstance(v, int) and abs(v) > 10 ** 20 else repr(v)


def _raw_files() -> Iterator[tuple[str, bytes]]:
    yield 'empty file', b''
    yield 'not UTF-8', b'\xff\xfe{"format": 1}\xc3\x28'
    yield 'truncated', b'{"format": "semantic_vtr/teach_map", "objects": [{"id": 1'
    yield '5000-digit integer', b'{"version": ' + b'9' * 5000 + b'}'
    yield 'deep nesting', b'[' * 100_000 + b']' * 100_000
    yield 'a list', b'[1, 2, 3]'
    yield 'NaN literal', b'{"metric_scale": NaN}'


def _cases(tmp_path: Path) -> Iterator[tuple[str, Path]]:
    base = json.loads(teach_map().to_json())
    for i, (name, doc) in enumerate(_mutations(base)):
        p = tmp_path / f'm{i}.json'
        p.write_text(json.dumps(doc, allow_nan=True))
        yield name, p
    for i, (name, data) in enumerate(_raw_files()):
        p = tmp_path / f'raw{i}.json'
        p.write_bytes(data)
        yield name, p
    yield 'a directory', tmp_path
    yield 'missing file', tmp_path / 'nope.json'


def _run(argv: list[str], capsys: Any) -> tuple[int, str]:
    try:
        rc = cli_main(argv)
    except SystemExit as exc:  # argparse's usage errors
        rc = int(exc.code or 0)
    return rc, capsys.readouterr().err


def _check(name: str, argv: list[str], rc: int, err: str, problems: list[str]) -> None:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if 'Traceback' in err or 'internal error' in err:
        problems.append(f'{name}: {argv[:2]}: {lines[-1] if lines else err}')
    elif rc == 1 and not (lines and lines[-1].startswith('semantic-vtr ')):
        problems.append(f'{name}: {argv[:2]}: exit 1 without a one-line reason: {lines[-3:]}')


def test_bad_map_files_give_one_line_and_exit_1(tmp_path, capsys):
    good = tmp_path / 'good.json'
    teach_map().save(good)
    refused, problems, accepted = 0, [], []
    corpus = tmp_path / 'corpus'
    corpus.mkdir()
    for name, path in _cases(corpus):
        for argv in (['map', 'validate', str(path)], ['map', 'show', '--json', str(path)],
                     ['relocalize', str(good), str(path)], ['relocalize', str(path), str(good)]):
            rc, err = _run(argv, capsys)
            _check(name, argv, rc, err, problems)
            refused += rc == 1
            if rc == 0 and argv[1] == 'validate':
                accepted.append(name)
    assert not problems, f'{len(problems)} bad outcomes: {problems[:8]}'
    assert refused >= 300, refused
    # what a validating reader may take: the free-form or optional fields, and values the
    # format allows (no objects, no keyframes, any label, any finite position or spread, any
    # unit vertical: the relocaliser refuses what it cannot use)
    free = ('metadata', 'created', 'detector', 'frame_id', 'camera', 'metric_scale',
            'objects=[]', 'keyframes=[]', "objects[0].label='x'", 'objects[0].spread=1e+308',
            'up_axis x', 'objects[0].position 1e308')
    wrong = [a for a in accepted if not a.startswith(free) and 'missing' not in a]
    assert not wrong, f'accepted as valid: {wrong}'


def test_a_plot_of_absurd_positions_does_not_fail_badly(tmp_path, capsys):
    doc = json.loads(teach_map().to_json())
    path = tmp_path / 'far.json'
    path.write_text(json.dumps(_with(doc, 'objects', 0, 'position', [1e308, -1e308, 0.0])))
    rc, err = _run(['map', 'show', str(path), '--plot', str(tmp_path / 'p.png')], capsys)
    problems: list[str] = []
    _check('1e308 positions', ['map', 'show'], rc, err, problems)
    assert not problems and rc in (0, 1), (rc, err)


def _image_files(tmp_path: Path) -> Iterator[Path]:
    def write(name: str, data: bytes) -> Path:
        p = tmp_path / name
        p.write_bytes(data)
        return p
    ok, strip = cv2.imencode('.png', np.zeros((2, 10000, 3), np.uint8))
    ok, tall = cv2.imencode('.png', np.zeros((10000, 2, 3), np.uint8))
    ok, one = cv2.imencode('.png', np.zeros((1, 1, 3), np.uint8))
    ok, deep = cv2.imencode('.png', np.zeros((48, 64), np.uint16))
    png = b'\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR' + (60000).to_bytes(4, 'big') * 2 + \
        b'\x08\x02\x00\x00\x00' + bytes(64)
    yield write('strip.png', strip.tobytes())
    yield write('tall.png', tall.tobytes())
    yield write('one.png', one.tobytes())
    yield write('deep.png', deep.tobytes())
    yield write('claims_huge.png', png)
    yield write('empty.png', b'')
    yield write('garbage.jpg', bytes(range(256)) * 8)
    yield write('text.jpg', b'hello')
    yield tmp_path / 'missing.png'
    yield tmp_path


def test_detect_on_bad_images_never_fails_badly(tmp_path, capsys):
    model = default_model_path()
    if not model.is_file():
        pytest.skip(f'no detector model at {model}')
    problems: list[str] = []
    for path in _image_files(tmp_path):
        rc, err = _run(['detect', str(path), '--model', str(model)], capsys)
        _check(path.name, ['detect', str(path)], rc, err, problems)
        assert rc in (0, 1)
    assert not problems, problems


def test_bad_arguments_are_usage_errors(tmp_path, capsys):
    problems: list[str] = []
    for argv in (['repeat', '--map', 'x.json', '--sim', '--rtf', '-1'],
                 ['repeat', '--map', 'x.json', '--sim', '--rtf', 'nan'],
                 ['bench', 'repeat', '--graph', '--rtf', '-1'],
                 ['relocalize', 'a.json', 'b.json', '--inlier-threshold', 'nan'],
                 ['relocalize', 'a.json', 'b.json', '--min-inliers', '-3'],
                 ['bench', 'repeat', '--starts', 'nosuch'],
                 ['bench', 'repeat', '--graph', '--own-process', 'path_follower'],
                 ['bench', 'image-views', '--worlds', '0'],
                 ['bench', 'image-views', '--scenario', str(tmp_path / 'nosuch.yaml')],
                 ['repeat', '--map', 'x.json', '--sim', '--own-process', 'nosuch'],
                 ['sim', 'record', 'lab', '--out', str(tmp_path / 'r'), '--runs', 'nosuch']):
        rc, err = _run(argv, capsys)
        _check(' '.join(argv), argv, rc, err, problems)
        assert rc in (1, 2), (argv, rc, err)
    assert not problems, problems


def _bag(path: Path, images: list[Any], width: int = 64, height: int = 48) -> Path:
    """A bag of ``images`` (CompressedImage messages or arrays) and a camera_info of
    ``width`` x ``height``."""
    from semantic_vtr import conversions as cv
    from semantic_vtr.io.bag import BagWriter
    with BagWriter(path) as bag:
        for i, img in enumerate(images):
            t = 1_000_000_000 + i * 100_000_000
            msg = img if not isinstance(img, np.ndarray) else \
                cv.numpy_to_compressed(img, 'jpeg', t, 'camera')
            msg.header = cv.make_header(t, 'camera')
            bag.write('/camera/image_raw/compressed', t, msg)
            bag.write('/camera/camera_info', t, cv.camera_to_camera_info(
                PinholeCamera(width, height, 50.0, 50.0, width / 2, height / 2), t, 'camera'))
    return path


def test_bags_slam_and_teach_cannot_use_are_one_line_and_exit_1(tmp_path, capsys):
    """Every image undecodable, images of another size than the camera_info, one frame:
    one line saying why, exit 1 (not an error per frame and NaN figures)."""
    from sensor_msgs.msg import CompressedImage
    rng = np.random.default_rng(2)
    junk = [CompressedImage(format='jpeg', data=bytes(rng.integers(0, 255, 300, np.uint8)))
            for _ in range(30)]
    frames = [rng.integers(0, 255, (48, 64, 3), np.uint8) for _ in range(30)]
    bags = {'undecodable': (_bag(tmp_path / 'junk.mcap', junk), 'could be decoded'),
            'size mismatch': (_bag(tmp_path / 'size.mcap', frames, 128, 96),
                              'does not match camera_info'),
            'one frame': (_bag(tmp_path / 'one.mcap', frames[:1]), 'tracked none')}
    problems: list[str] = []
    model = default_model_path()
    for name, (bag, why) in bags.items():
        runs = [['slam', '--bag', str(bag), '--out', str(tmp_path / 'o.tum')]]
        if model.is_file():
            runs.append(['teach', '--bag', str(bag), '--out', str(tmp_path / 'o.json'),
                         '--model', str(model)])
        for argv in runs:
            rc, err = _run(argv, capsys)
            _check(name, argv, rc, err, problems)
            lines = [ln for ln in err.splitlines() if ln.strip()]
            assert rc == 1 and len(lines) <= 3, (name, argv[0], rc, lines[-5:])
            if argv[0] == 'slam' or name != 'one frame':
                assert why in lines[-1], (name, argv[0], lines[-1])
    assert not problems, problems


def _onnx_model(path: Path, in_type: int, shape: list[int]) -> Path:
    """A model whose output is a constant of a YOLOX-like shape, its input of this type."""
    from onnx import helper, save, TensorProto
    out = [1, 3549, 85]
    graph = helper.make_graph(
        [helper.make_node('ConstantOfShape', ['s'], ['y'],
                          value=helper.make_tensor('v', TensorProto.FLOAT, [1], [0.0]))],
        'g', [helper.make_tensor_value_info('x', in_type, shape)],
        [helper.make_tensor_value_info('y', TensorProto.FLOAT, out)],
        initializer=[helper.make_tensor('s', TensorProto.INT64, [3], out)])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid('', 13)])
    model.ir_version = 8
    save(model, str(path))
    return path


def test_detect_with_models_it_cannot_use(tmp_path, capsys):
    from onnx import TensorProto
    ok, png = cv2.imencode('.png', np.zeros((48, 64, 3), np.uint8))
    image = tmp_path / 'i.png'
    image.write_bytes(png.tobytes())
    models = {'uint8 input': _onnx_model(tmp_path / 'u8.onnx', TensorProto.UINT8, [1, 3, 64, 64]),
              'float16 input': _onnx_model(tmp_path / 'f16.onnx', TensorProto.FLOAT16,
                                           [1, 3, 64, 64]),
              'batch of 2': _onnx_model(tmp_path / 'b2.onnx', TensorProto.FLOAT, [2, 3, 64, 64]),
              'not a model': tmp_path / 'i.png', 'missing': tmp_path / 'none.onnx'}
    problems: list[str] = []
    for name, model in models.items():
        rc, err = _run(['detect', str(image), '--model', str(model)], capsys)
        _check(name, ['detect', '--model'], rc, err, problems)
        assert rc == 1, (name, rc, err)
    rc, err = _run(['detect', str(image), '--model', str(_onnx_model(
        tmp_path / 'fine.onnx', TensorProto.FLOAT, [1, 3, 64, 64]))], capsys)
    assert rc == 0, err  # the same model with a float input is used
    assert not problems, problems


def _scenario_mutations(doc: dict[str, Any]) -> Iterator[tuple[str, Any]]:
    """Each top-level key and each key one level down (the room, camera, robot, teach,
    the first object and the first repeat start) set to each odd value, or missing."""
    places: list[tuple[str, Any, Any]] = [('', doc, k) for k in doc]
    for key, value in doc.items():
        if isinstance(value, dict):
            places += [(f'{key}.', value, k) for k in value]
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            places += [(f'{key}[0].', value[0], k) for k in value[0]]
    for prefix, container, key in places:
        for value in ODD[:9] + (float('nan'), -1e9):
            original = container[key]
            container[key] = value
            yield f'{prefix}{key}={_short(value)}', copy.deepcopy(doc)
            container[key] = original


def test_bad_scenarios_give_one_line_and_exit_1(tmp_path, capsys):
    import yaml
    from semantic_vtr.share import config_path
    doc = yaml.safe_load(config_path('scenario_lab.yaml').read_text())
    problems: list[str] = []
    refused = 0
    for i, (name, bad) in enumerate(_scenario_mutations(doc)):
        path = tmp_path / f's{i}.yaml'
        try:
            path.write_text(yaml.safe_dump(bad))
        except UnicodeEncodeError:  # (a lone surrogate YAML cannot hold)
            continue
        rc, err = _run(['sim', 'check', str(path)], capsys)
        _check(name, ['sim', 'check'], rc, err, problems)
        refused += rc == 1
    for name, text in (('empty', ''), ('a list', '[1, 2]'), ('not YAML', 'a: [1, 2'),
                       ('tabs', 'a:\n\t- 1'), ('deep', '[' * 10000 + ']' * 10000)):
        path = tmp_path / 'raw.yaml'
        path.write_text(text)
        rc, err = _run(['sim', 'check', str(path)], capsys)
        _check(name, ['sim', 'check'], rc, err, problems)
        assert rc == 1, (name, err)
    assert not problems, f'{len(problems)} bad outcomes: {problems[:8]}'
    assert refused >= 200, refused


def _reloc_record_lines(tmp_path: Path) -> list[dict[str, Any]]:
    """A valid relocalisation record's lines (header, then two relocalisations)."""
    import gzip
    from test_engine import camera_at, live_map
    from semantic_vtr.bench.reloc_record import RelocRecord, write_record
    from semantic_vtr.bench.reloc_trace import trace_rows
    from semantic_vtr.core.engine import LocalizationStageConfig
    from semantic_vtr.core.mount import CameraMount
    from semantic_vtr.core.relocalization import (RelocalizationResult, RelocState,
                                                  Similarity4)
    from semantic_vtr.pipeline.repeat import RelocalisationEvent
    m = teach_map()
    events = tuple(RelocalisationEvent(float(k), RelocalizationResult(RelocState.NOT_RELOCALISED,
                                                                      'x'),
                                       camera_at(0.3 * k), (0.3 * k, 0.0, 0.0), 0,
                                       live_map(m, 1_000_000_000 * (k + 1)),
                                       np.array([camera_at(0.3 * k)]))
                   for k in range(2))
    world = Similarity4(1.0, 0.0, (0.0, 0.0, 0.0))
    rows = tuple(trace_rows(events, world, CameraMount()))
    path = write_record(tmp_path / 'good.reloc.jsonl.gz', RelocRecord(
        'lab', 'fwd01', 'semantic_vtr', False, m, LocalizationStageConfig(), world,
        CameraMount(), [{'id': 0, 'label': 'chair', 'true_object': 'chair_1',
                         'moved_in_moved_runs': False}], 0.5, events, rows))
    with gzip.open(path, 'rt') as f:
        return [json.loads(line) for line in f]


def test_bad_relocalisation_records_give_one_line_and_exit_1(tmp_path, capsys):
    """reloc-replay on damaged records (bench repeat --record-reloc): each field of the header
    and of a relocalisation set to each odd value or left out, damaged files."""
    import gzip
    lines = _reloc_record_lines(tmp_path)
    rc, err = _run(['reloc-replay', str(tmp_path / 'good.reloc.jsonl.gz')], capsys)
    assert rc == 0, err
    cases: list[tuple[str, bytes]] = [('empty', b''), ('not gzip', b'{"schema": 1}'),
                                      ('gzip of garbage', gzip.compress(b'\xff\x00[[['))]
    for i in (0, 1):
        for key in list(lines[i]):
            for value in ODD[:8] + ('missing',):
                doc = copy.deepcopy(lines[i])
                if value == 'missing':
                    del doc[key]
                else:
                    doc[key] = value
                out = copy.deepcopy(lines)
                out[i] = doc
                text = '\n'.join(json.dumps(d, allow_nan=True) for d in out) + '\n'
                cases.append((f'line {i}: {key}={_short(value)}', gzip.compress(text.encode())))
    problems, refused = [], 0
    for n, (name, data) in enumerate(cases):
        p = tmp_path / f'r{n}.gz'
        p.write_bytes(data)
        argv = ['reloc-replay', str(p)]
        rc, err = _run(argv, capsys)
        _check(name, argv, rc, err, problems)
        refused += rc == 1
    assert not problems, f'{len(problems)} bad outcomes: {problems[:8]}'
    assert refused >= 0.5 * len(cases), (refused, len(cases))
