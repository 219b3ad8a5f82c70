"""The ONNX detector: real inference on real photos, exact decoding of synthetic graphs, errors."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import onnx
from onnx import helper, TensorProto
import pytest

from semantic_vtr.bench.matching import match_boxes
from semantic_vtr.core.detector import Detector, DetectorConfig, letterbox, load_class_names, nms
from semantic_vtr.errors import ModelError

REPO = Path(__file__).resolve().parents[1]
NAMES = load_class_names(REPO / 'config' / 'coco80.txt')


def constant_model(path: Path, output: np.ndarray, input_hw=(64, 64), dynamic=False) -> Path:
    """An ONNX graph whose output is a fixed tensor (plus 0 x the input, so it depends on it)."""
    shape = [1, 3, 'h' if dynamic else input_hw[0], 'w' if dynamic else input_hw[1]]
    inp = helper.make_tensor_value_info('images', TensorProto.FLOAT, shape)
    out = helper.make_tensor_value_info('output', TensorProto.FLOAT, list(output.shape))
    const = helper.make_node('Constant', [], ['c'], value=helper.make_tensor(
        'cv', TensorProto.FLOAT, output.shape, output.astype(np.float32).ravel().tolist()))
    zero = helper.make_node('Constant', [], ['z'], value=helper.make_tensor(
        'zv', TensorProto.FLOAT, [], [0.0]))
    nodes = [const, zero, helper.make_node('ReduceSum', ['images'], ['s'], keepdims=0),
             helper.make_node('Mul', ['s', 'z'], ['s0']),
             helper.make_node('Add', ['c', 's0'], ['output'])]
    graph = helper.make_graph(nodes, 'const', [inp], [out])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid('', 13)])
    model.ir_version = 8
    onnx.save(model, path)
    return path


def test_yolov5_layout_decodes_exactly(tmp_path):
    n, c = 10, 3
    out = np.zeros((1, n, 5 + c), np.float32)
    out[0, 0] = [32, 32, 20, 10, 0.9, 0.1, 0.8, 0.0]  # class 1, score 0.72
    out[0, 1] = [32.5, 32, 20, 10, 0.9, 0.1, 0.7, 0.0]  # duplicate of box 0: suppressed
    out[0, 2] = [10, 20, 8, 8, 0.5, 0.0, 0.0, 0.9]  # class 2, score 0.45
    out[0, 3] = [50, 40, 6, 6, 0.2, 0.9, 0.0, 0.0]  # score 0.18: below threshold
    det = Detector(DetectorConfig(str(constant_model(tmp_path / 'v5.onnx', out)),
                                  score_threshold=0.3, class_names=('a', 'b', 'c')))
    assert det.layout == 'yolov5' and det.num_classes == 3
    res = det.detect(np.zeros((64, 128, 3), np.uint8))  # letterbox: r = 0.5, pad dy = 16
    assert [(d.label, round(d.score, 4)) for d in res.detections] == [('b', 0.72), ('c', 0.45)]
    b = res.detections[0].bbox
    assert (b.center_x, b.center_y, b.size_x, b.size_y) == pytest.approx((64, 32, 40, 20))
    b = res.detections[1].bbox
    assert (b.center_x, b.center_y, b.size_x, b.size_y) == pytest.approx((20, 8, 16, 16))
    assert res.detections[1].truncated  # touches the top border (y from 0 to 16)


def test_yolov8_layout_decodes_exactly(tmp_path):
    n, c = 20, 3
    out = np.zeros((1, 4 + c, n), np.float32)
    out[0, :, 5] = [32, 32, 16, 16, 0.0, 0.0, 0.66]
    out[0, :, 9] = [20, 40, 10, 20, 0.55, 0.0, 0.0]
    det = Detector(DetectorConfig(str(constant_model(tmp_path / 'v8.onnx', out)),
                                  score_threshold=0.3, class_names=('a', 'b', 'c')))
    assert det.layout == 'yolov8'
    res = det.detect(np.zeros((64, 64, 3), np.uint8))
    got = sorted((d.label, round(d.score, 4), d.bbox.corners) for d in res.detections)
    assert got == [('a', 0.55, (15.0, 30.0, 25.0, 50.0)), ('c', 0.66, (24.0, 24.0, 40.0, 40.0))]


def test_class_filter_and_layout_override(tmp_path):
    out = np.zeros((1, 10, 8), np.float32)
    out[0, 0] = [32, 32, 20, 10, 0.9, 0.1, 0.8, 0.0]
    path = constant_model(tmp_path / 'v5.onnx', out)
    det = Detector(DetectorConfig(str(path), class_names=('a', 'b', 'c'), class_filter=('a',)))
    res = det.detect(np.zeros((64, 64, 3), np.uint8))
    assert [d.label for d in res.detections] == []  # 'b' filtered out; 'a' scores 0.09
    with pytest.raises(ModelError, match='does not fit layout'):
        Detector(DetectorConfig(str(path), layout='fastestdet', class_names=('a', 'b', 'c')))
    with pytest.raises(ModelError, match='unknown classes'):
        Detector(DetectorConfig(str(path), class_names=('a', 'b', 'c'), class_filter=('zebra',)))


def test_bad_models(tmp_path):
    with pytest.raises(ModelError, match='not found'):
        Detector(DetectorConfig(str(tmp_path / 'missing.onnx')))
    corrupt = tmp_path / 'corrupt.onnx'
    corrupt.write_bytes(b'\x08\x07garbage' * 100)
    with pytest.raises(ModelError, match='cannot load ONNX model'):
        Detector(DetectorConfig(str(corrupt)))
    dyn = constant_model(tmp_path / 'dyn.onnx', np.zeros((1, 10, 8), np.float32), dynamic=True)
    with pytest.raises(ModelError, match='fixed'):
        Detector(DetectorConfig(str(dyn)))
    with pytest.raises(ModelError, match='layout'):
        DetectorConfig('x.onnx', layout='yolo99')


@pytest.fixture(scope='module')
def yolox(shared_dir):
    path = shared_dir / 'models' / 'yolox_nano' / 'yolox_nano.onnx'
    return Detector(DetectorConfig(str(path), class_names=NAMES))


def test_yolox_finds_the_chairs_in_real_photos(yolox, shared_dir):
    tum = shared_dir / 'data' / 'tum_fr3_long_office_household'
    frames = sorted((tum / 'rgb').glob('*.png'))
    assert len(frames) >= 30
    ok = 0
    for f in frames:
        ref = np.loadtxt(tum / 'detections_yolo_eao_slam' / f'{f.stem}.txt', ndmin=2)
        ref = ref[(ref[:, 0] == 56) & (ref[:, 5] >= 0.5)]  # the clear chairs
        boxes = np.stack([ref[:, 1], ref[:, 2], ref[:, 1] + ref[:, 3], ref[:, 2] + ref[:, 4]], 1)
        dets = yolox.detect(cv2.imread(str(f))).detections
        pred = np.array([d.bbox.corners for d in dets]).reshape(-1, 4)
        m = match_boxes(pred, np.array([d.class_id for d in dets]),
                        np.array([d.score for d in dets]), boxes, ref[:, 0].astype(int))
        ok += int(len(m) == len(ref))
    assert ok >= 0.8 * len(frames), f'all clear chairs found in only {ok}/{len(frames)} frames'


def test_tiles_find_the_far_objects_too(shared_dir):
    """Square crops across a wide image: the whole image's objects are found again, and small
    ones are found that the whole image misses."""
    assert Detector.tile_spans(360, 640, 3) == [(0, 360), (140, 500), (280, 640)]
    assert Detector.tile_spans(480, 520, 3) == []  # about square: nothing to gain
    assert [a for a, _ in Detector.tile_spans(640, 360, 2)] == [0, 280]  # along the long side
    path = shared_dir / 'models' / 'yolox_nano' / 'yolox_nano.onnx'
    whole = Detector(DetectorConfig(str(path), class_names=NAMES))
    tiled = Detector(DetectorConfig(str(path), class_names=NAMES, tiles=3))
    tum = shared_dir / 'data' / 'tum_fr3_long_office_household'
    more = 0
    for f in sorted((tum / 'rgb').glob('*.png'))[:6]:
        img = cv2.imread(str(f))
        small = cv2.resize(img, (960, 360))  # wide: objects small at the model's input
        a, b = whole.detect(small).detections, tiled.detect(small).detections
        pa = np.array([d.bbox.corners for d in a]).reshape(-1, 4)
        pb = np.array([d.bbox.corners for d in b]).reshape(-1, 4)
        m = match_boxes(pb, np.array([d.class_id for d in b]), np.array([d.score for d in b]),
                        pa, np.array([d.class_id for d in a]), iou_threshold=0.5)
        assert len(m) >= 0.8 * len(a)
        more += len(b) > len(a)
        for d in b:
            x1, _, x2, _ = d.bbox.corners
            assert 0 <= x1 < x2 <= 960
    assert more >= 3
    with pytest.raises(ModelError, match='tiles'):
        DetectorConfig(str(path), tiles=9)


def test_the_tiles_inferences_at_once_detect_as_one_after_the_other(shared_dir):
    """Two (or four) of an image's inferences on threads of their own give the detections
    of one at a time, exactly, image after image (each thread its own input buffers)."""
    path = str(shared_dir / 'models' / 'yolox_nano' / 'yolox_nano.onnx')
    dets = {n: Detector(DetectorConfig(path, class_names=NAMES, tiles=3,
                                       parallel_inferences=n)) for n in (1, 2, 4)}
    tum = shared_dir / 'data' / 'tum_fr3_long_office_household'
    for f in sorted((tum / 'rgb').glob('*.png'))[:4]:
        wide = cv2.resize(cv2.imread(str(f)), (960, 360))
        out = {n: d.detect(wide).detections for n, d in dets.items()}
        assert out[1] and out[2] == out[1] and out[4] == out[1]
    with pytest.raises(ModelError, match='parallel_inferences'):
        DetectorConfig(path, parallel_inferences=0)


def test_grey_odd_sized_and_bad_images(yolox, shared_dir):
    img = cv2.imread(str(sorted((shared_dir / 'data' / 'tum_fr3_long_office_household' /
                                 'rgb').glob('*.png'))[0]))
    gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    res = yolox.detect(gray)
    assert any(d.label == 'chair' for d in res.detections)
    odd = cv2.resize(img, (333, 517))
    res = yolox.detect(odd)
    assert res.image_width == 333 and res.image_height == 517
    for d in res.detections:
        x1, y1, x2, y2 = d.bbox.corners
        assert 0 <= x1 < x2 <= 333 and 0 <= y1 < y2 <= 517
    with pytest.raises(ModelError, match='shape'):
        yolox.detect(np.zeros((1, 5, 3), np.uint8))
    with pytest.raises(ModelError, match='uint8'):
        yolox.detect(np.zeros((20, 20, 3), np.float32))
    bgra = cv2.cvtColor(img, cv2.COLOR_BGR2BGRA)
    assert len(yolox.detect(bgra).detections) == len(yolox.detect(img).detections)


def test_letterbox_and_nms_helpers():
    img = np.full((100, 200, 3), 7, np.uint8)
    out, r, (dx, dy) = letterbox(img, (64, 64), centre=True)
    assert r == pytest.approx(0.32) and (dx, dy) == (0.0, 16.0)
    assert out[0, 0, 0] == 114 and out[32, 32, 0] == 7
    assert nms(np.zeros((0, 4)), np.zeros(0), 0.5).size == 0
