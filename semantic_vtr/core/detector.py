"""YOLO-style ONNX object detector on the CPU (onnxruntime).

Supported output layouts (chosen by ``layout`` or detected from the output shape):

========== ============================== ==================================================
layout     output tensor                  preprocessing
========== ============================== ==================================================
yolox      ``[1, N, 5 + C]`` raw grid      letterbox top-left, pad 114, BGR 0..255; decoded
           offsets (YOLOX export)          with strides 8/16/32
yolov5     ``[1, N, 5 + C]`` decoded boxes letterbox centred, pad 114, RGB / 255
           cx cy w h (px), obj, classes
yolov8     ``[1, 4 + C, N]`` cx cy w h,    letterbox centred, pad 114, RGB / 255
           class scores (ultralytics v8 /
           YOLO11 export, no objectness)
fastestdet ``[1, 5 + C, H, W]`` obj, tanh  plain resize, BGR / 255
           offsets, sigmoid sizes, classes
========== ============================== ==================================================

The class-aware NMS, score threshold and class filter are common to all layouts. Each detection
is flagged ``truncated`` when its box touches the image border.

With ``tiles`` > 1 the detector also runs on that many square crops across the image's long
side (each as high as the image, overlapping), where small and far objects are 1.5-1.8x larger
at the model's input than in the whole image; a crop's boxes that touch a crop edge inside the
image are dropped (the neighbouring crop or the whole image holds that object entire), and all
boxes go through one class-aware NMS. Costs ``tiles + 1`` inferences, of which
``parallel_inferences`` run at once, each on a thread of its own (onnxruntime releases the GIL
while it computes; each inference is single-threaded and computed alike either way, so the
detections do not depend on it).
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
import logging
import os
from pathlib import Path
import threading
import time

import cv2
import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.schemas import BoundingBox, Detection, DetectionArray
from semantic_vtr.errors import ModelError

__all__ = ['LAYOUTS', 'DetectorConfig', 'Detector', 'nms', 'letterbox', 'load_class_names',
           'load_class_filter', 'default_model_path']

LOG = logging.getLogger(__name__)
LAYOUTS = ('auto', 'yolox', 'yolov5', 'yolov8', 'fastestdet')


def load_class_names(path: str | os.PathLike[str]) -> tuple[str, ...]:
    """One class name per line (COCO-80 order, 0-based ids)."""
    try:
        names = tuple(line.strip() for line in Path(path).read_text().splitlines()
                      if line.strip())
    except OSError as err:
        raise ModelError(f'cannot read class names {path}: {err}') from err
    if not names:
        raise ModelError(f'class-name file {path} is empty')
    return names


def load_class_filter(path: str | os.PathLike[str]) -> tuple[str, ...]:
    """Labels of a class-list YAML (``classes: [...]``)."""
    import yaml
    try:
        doc = yaml.safe_load(Path(path).read_text()) or {}
        return tuple(str(c) for c in doc.get('classes', []) or [])
    except (OSError, yaml.YAMLError, AttributeError) as err:
        raise ModelError(f'cannot read class filter {path}: {err}') from err


def default_model_path() -> Path:
    """``$SEMANTIC_VTR_MODEL``, else ``models/yolox_nano.onnx`` of the package's share directory
    (the source tree, or ``share/semantic_vtr`` of an install: put a model there), else the
    ``shared/models`` folder beside the source checkout (the project never ships weights)."""
    from semantic_vtr.errors import ConfigError
    from semantic_vtr.share import share_dir
    env = os.environ.get('SEMANTIC_VTR_MODEL')
    if env:
        return Path(env)
    checkout = Path(__file__).resolve().parents[2]
    try:
        share = share_dir()
    except ConfigError:
        share = checkout
    installed = share / 'models' / 'yolox_nano.onnx'
    for cand in (installed, checkout.parent / 'shared' / 'models' / 'yolox_nano' /
                 'yolox_nano.onnx'):
        if cand.is_file():
            return cand
    return installed


@dataclass(frozen=True)
class DetectorConfig:
    """Detector settings (node parameters ``detector.*`` in ``config/detector.yaml``)."""

    model_path: str
    layout: str = 'auto'
    score_threshold: float = 0.3
    nms_iou: float = 0.45
    num_threads: int = 1
    class_names: tuple[str, ...] = ()
    class_filter: tuple[str, ...] = ()  # labels to keep; empty keeps all
    border_margin_px: float = 2.0  # a box within this of the border is 'truncated'
    max_detections: int = 100
    tiles: int = 0  # > 1: also detect in this many overlapping square crops (small objects)
    parallel_inferences: int = 1  # of an image's tiles + 1 inferences, how many run at once

    def __post_init__(self) -> None:
        if self.layout not in LAYOUTS:
            raise ModelError(f'unknown layout {self.layout!r}; one of {", ".join(LAYOUTS)}')
        if not 0.0 <= self.score_threshold <= 1.0 or not 0.0 < self.nms_iou <= 1.0:
            raise ModelError('score_threshold must be in [0, 1] and nms_iou in (0, 1]')
        if self.num_threads < 1:
            raise ModelError('num_threads must be >= 1')
        if not 0 <= self.tiles <= 8:
            raise ModelError('tiles must be 0 (the whole image only) to 8')
        if not 1 <= self.parallel_inferences <= 9:
            raise ModelError('parallel_inferences must be 1 (one after the other) to 9')


def letterbox(image: NDArray[np.uint8], size: tuple[int, int], centre: bool,
              pad_value: int = 114) -> tuple[NDArray[np.uint8], float, tuple[float, float]]:
    """Resize keeping the aspect ratio into ``size = (h, w)`` and pad.

    Returns the padded image, the scale ``r`` and the padding offset ``(dx, dy)`` so that
    ``x_input = x_image * r + dx``.
    """
    h, w = image.shape[:2]
    th, tw = size
    r = min(th / h, tw / w)
    nh, nw = max(1, int(round(h * r))), max(1, int(round(w * r)))  # a 10000x2 strip too
    resized = cv2.resize(image, (nw, nh), interpolation=cv2.INTER_LINEAR) if (nh, nw) != (h, w) \
        else image
    out = np.full((th, tw, 3), pad_value, dtype=np.uint8)
    dx = (tw - nw) // 2 if centre else 0
    dy = (th - nh) // 2 if centre else 0
    out[dy:dy + nh, dx:dx + nw] = resized
    return out, r, (float(dx), float(dy))


def nms(boxes: NDArray[np.floating], scores: NDArray[np.floating], iou_threshold: float,
        class_ids: NDArray[np.integer] | None = None) -> NDArray[np.int64]:
    """Greedy (class-aware when ``class_ids`` is given) non-maximum suppression.

    Args:
        boxes: ``(N, 4)`` as ``x1 y1 x2 y2``.
        scores: ``(N,)``.

    Returns:
        Indices kept, best first.

    >>> b = np.array([[0, 0, 10, 10], [1, 1, 10, 10], [0, 0, 10, 10.]])
    >>> nms(b, np.array([0.9, 0.8, 0.7]), 0.5, np.array([0, 0, 1])).tolist()
    [0, 2]
    """
    b = np.asarray(boxes, dtype=np.float64)
    if len(b) == 0:
        return np.zeros(0, dtype=np.int64)
    if class_ids is not None:  # offset boxes per class so that classes never overlap
        off = (np.asarray(class_ids, dtype=np.float64) * (b[:, 2:].max() + 1.0))[:, None]
        b = b + off
    order = np.argsort(-np.asarray(scores), kind='stable')
    area = (b[:, 2] - b[:, 0]).clip(0) * (b[:, 3] - b[:, 1]).clip(0)
    keep = []
    while order.size:
        i = order[0]
        keep.append(i)
        rest = order[1:]
        xx1 = np.maximum(b[i, 0], b[rest, 0])
        yy1 = np.maximum(b[i, 1], b[rest, 1])
        xx2 = np.minimum(b[i, 2], b[rest, 2])
        yy2 = np.minimum(b[i, 3], b[rest, 3])
        inter = (xx2 - xx1).clip(0) * (yy2 - yy1).clip(0)
        iou = inter / np.maximum(area[i] + area[rest] - inter, 1e-12)
        order = rest[iou <= iou_threshold]
    return np.array(keep, dtype=np.int64)


@dataclass
class _Prepared:
    tensor: NDArray[np.float32]
    scale_x: float
    scale_y: float
    pad: tuple[float, float]


@dataclass
class Timing:
    """Milliseconds of the last call, per stage."""

    preprocess_ms: float = 0.0
    inference_ms: float = 0.0
    postprocess_ms: float = 0.0
    history: list[tuple[float, float, float]] = field(default_factory=list)


class Detector:
    """An onnxruntime CPU session plus the layout's pre- and post-processing.

    Raises:
        ModelError: missing or corrupt model, or an input/output layout it cannot use.
    """

    def __init__(self, config: DetectorConfig) -> None:
        import onnxruntime as ort
        self.config = config
        path = Path(config.model_path)
        if not path.is_file():
            raise ModelError(f'model file {path} not found (set the model_path parameter or '
                             f'--model)')
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = config.num_threads
        opts.inter_op_num_threads = 1
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        opts.log_severity_level = 3
        try:
            self.session = ort.InferenceSession(str(path), sess_options=opts,
                                                providers=['CPUExecutionProvider'])
        except Exception as err:  # onnxruntime raises its own InvalidProtobuf/Fail types
            raise ModelError(f'cannot load ONNX model {path}: {type(err).__name__}: '
                             f'{str(err).splitlines()[0] if str(err) else ""}') from err
        inputs, outputs = self.session.get_inputs(), self.session.get_outputs()
        if len(inputs) != 1:
            raise ModelError(f'{path}: expected one input, found {len(inputs)}')
        shape = inputs[0].shape
        one_image = len(shape) == 4 and (shape[0] == 1 or not isinstance(shape[0], int))
        if not one_image or shape[1] != 3 or not all(isinstance(s, int) and 0 < s <= 4096
                                                     for s in shape[2:]):
            raise ModelError(f'{path}: input {inputs[0].name!r} has shape {shape}; expected a '
                             f'fixed [1, 3, H, W] (export with a static image size)')
        if inputs[0].type != 'tensor(float)':
            raise ModelError(f'{path}: input {inputs[0].name!r} is a {inputs[0].type}; '
                             'expected tensor(float) (a float32 image)')
        if not outputs or outputs[0].type != 'tensor(float)':
            raise ModelError(f'{path}: output is a '
                             f'{outputs[0].type if outputs else "nothing"}; expected '
                             'tensor(float)')
        self.input_name = inputs[0].name
        self.input_hw = (int(shape[2]), int(shape[3]))
        self.output_name = outputs[0].name
        out_shape = [s if isinstance(s, int) else -1 for s in outputs[0].shape]
        self.layout = self._resolve_layout(config.layout, out_shape, path)
        self.num_classes = self._num_classes(out_shape)
        names = config.class_names or tuple(f'class_{i}' for i in range(self.num_classes))
        if len(names) < self.num_classes:
            raise ModelError(f'{path}: the model has {self.num_classes} classes but only '
                             f'{len(names)} class names were given')
        self.class_names = names
        unknown = [c for c in config.class_filter if c not in names]
        if unknown:
            raise ModelError(f'class filter names unknown classes: {unknown}')
        self._keep = np.ones(self.num_classes, dtype=bool)
        if config.class_filter:
            self._keep[:] = False
            for c in config.class_filter:
                self._keep[names.index(c)] = True
        self.model_name = path.name
        self.timing = Timing()
        self._grids: NDArray[np.float32] | None = None
        self._buffers = threading.local()  # each inference thread's canvas and tensor
        self._pool: ThreadPoolExecutor | None = None  # the tiles' threads, made when needed

    # ------------------------------------------------------------------ layout
    def _resolve_layout(self, layout: str, shape: list[int], path: Path) -> str:
        ih, iw = self.input_hw
        if len(shape) == 4:
            detected = 'fastestdet'
        elif len(shape) == 3:
            n_yolox = sum((ih // s) * (iw // s) for s in (8, 16, 32))
            if shape[1] > 0 and shape[2] > 0 and shape[1] < shape[2]:
                detected = 'yolov8'
            elif shape[1] == n_yolox:
                # YOLOX and YOLOv5 both give [1, N, 5 + C]; YOLOv5 has 3 anchors per cell
                detected = 'yolox'
            else:
                detected = 'yolov5'
        else:
            raise ModelError(f'{path}: output shape {shape} matches no supported layout')
        if layout == 'auto':
            return detected
        expect_dims = {'fastestdet': 4, 'yolox': 3, 'yolov5': 3, 'yolov8': 3}[layout]
        if len(shape) != expect_dims:
            raise ModelError(f'{path}: output shape {shape} does not fit layout {layout!r}')
        return layout

    def _num_classes(self, shape: list[int]) -> int:
        if self.layout == 'fastestdet':
            c = shape[1] - 5
        elif self.layout == 'yolov8':
            c = shape[1] - 4
        else:
            c = shape[2] - 5
        if c < 1:
            raise ModelError(f'output shape {shape} leaves no class scores for {self.layout}')
        return c

    # ------------------------------------------------------------------ stages
    def preprocess(self, image_bgr: NDArray[np.uint8]) -> _Prepared:
        """Resize / letterbox into a reused canvas, then one cast into the reused input tensor
        (HWC uint8 -> CHW float32, scaled and channel-ordered as the layout expects)."""
        img = np.asarray(image_bgr)
        if img.ndim == 2:
            img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
        elif img.ndim == 3 and img.shape[2] == 4:
            img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
        if img.ndim != 3 or img.shape[2] != 3 or img.shape[0] < 2 or img.shape[1] < 2:
            raise ModelError(f'cannot detect on an image of shape {np.shape(image_bgr)}')
        if img.dtype != np.uint8:
            raise ModelError(f'detector needs uint8 images, got {img.dtype}')
        ih, iw = self.input_hw
        h, w = img.shape[:2]
        buf = self._buffers  # this thread's
        if not hasattr(buf, 'tensor'):
            buf.tensor = np.empty((1, 3, ih, iw), dtype=np.float32)
            buf.canvas = np.full((ih, iw, 3), 114, dtype=np.uint8)
            buf.key = None
        tensor, canvas = buf.tensor, buf.canvas
        if self.layout == 'fastestdet':
            cv2.resize(img, (iw, ih), dst=canvas, interpolation=cv2.INTER_LINEAR)
            self._to_tensor(canvas, tensor, bgr=True, scale=1.0 / 255.0)
            return _Prepared(tensor, iw / w, ih / h, (0.0, 0.0))
        r = min(ih / h, iw / w)
        nh, nw = max(1, int(round(h * r))), max(1, int(round(w * r)))  # a 10000x2 strip too
        centre = self.layout != 'yolox'
        dx = (iw - nw) // 2 if centre else 0
        dy = (ih - nh) // 2 if centre else 0
        if buf.key != (h, w):  # new image size: repaint the padding
            canvas[:] = 114
            buf.key = (h, w)
        cv2.resize(img, (nw, nh), dst=canvas[dy:dy + nh, dx:dx + nw],
                   interpolation=cv2.INTER_LINEAR)
        if self.layout == 'yolox':  # BGR, 0..255
            self._to_tensor(canvas, tensor, bgr=True, scale=None)
        else:  # ultralytics: RGB, 0..1
            self._to_tensor(canvas, tensor, bgr=False, scale=1.0 / 255.0)
        return _Prepared(tensor, r, r, (float(dx), float(dy)))

    @staticmethod
    def _to_tensor(canvas: NDArray[np.uint8], tensor: NDArray[np.float32], bgr: bool,
                   scale: float | None) -> None:
        """HWC uint8 -> CHW float32 plane by plane (contiguous copies beat a strided
        transpose), then one in-place scaling."""
        planes = cv2.split(canvas)
        for c in range(3):
            tensor[0, c] = planes[c if bgr else 2 - c]
        if scale is not None:
            tensor *= np.float32(scale)

    def _yolox_grids(self, n: int) -> NDArray[np.float32]:
        if self._grids is None or len(self._grids) != n:
            ih, iw = self.input_hw
            rows = []
            for s in (8, 16, 32):
                gy, gx = np.mgrid[0:ih // s, 0:iw // s]
                rows.append(np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, s)], axis=1))
            self._grids = np.concatenate(rows).astype(np.float32)
        return self._grids

    def decode(self, out: NDArray[np.float32]) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                                       NDArray[np.int64]]:
        """Raw output -> boxes ``(N, 4)`` x1 y1 x2 y2 in input pixels, scores, class ids.

        Rows are first filtered on an upper bound of their score (objectness, or the best class
        score), so that the full per-class work runs on a handful of candidates only.
        """
        thr = self.config.score_threshold
        if self.layout in ('yolox', 'yolov5'):
            pred = out[0]
            rows = np.flatnonzero(pred[:, 4] >= thr)
            pred = pred[rows]
            cls_scores = pred[:, 5:] * pred[:, 4:5]
            if self.layout == 'yolox':
                g = self._yolox_grids(len(out[0]))[rows]
                cx = (pred[:, 0] + g[:, 0]) * g[:, 2]
                cy = (pred[:, 1] + g[:, 1]) * g[:, 2]
                bw = np.exp(np.minimum(pred[:, 2], 20.0)) * g[:, 2]
                bh = np.exp(np.minimum(pred[:, 3], 20.0)) * g[:, 2]
            else:
                cx, cy, bw, bh = pred[:, 0], pred[:, 1], pred[:, 2], pred[:, 3]
        elif self.layout == 'yolov8':
            scores_cn = out[0][4:]
            rows = np.flatnonzero(scores_cn.max(axis=0) >= thr)
            pred = out[0][:, rows].T
            cx, cy, bw, bh = pred[:, 0], pred[:, 1], pred[:, 2], pred[:, 3]
            cls_scores = pred[:, 4:]
        else:  # fastestdet [1, 5 + C, H, W]
            c, gh, gw = out[0].shape
            flat = out[0].reshape(c, -1)
            obj = np.clip(flat[0], 0.0, 1.0)
            rows = np.flatnonzero(obj ** 0.6 >= thr)  # class probabilities are <= 1
            f = flat[:, rows].T
            gy, gx = np.divmod(rows, gw)
            ih, iw = self.input_hw
            cx = (gx + np.tanh(f[:, 1])) / gw * iw
            cy = (gy + np.tanh(f[:, 2])) / gh * ih
            bw = 1.0 / (1.0 + np.exp(-f[:, 3])) * iw
            bh = 1.0 / (1.0 + np.exp(-f[:, 4])) * ih
            cls_scores = (obj[rows, None] ** 0.6) * (np.clip(f[:, 5:], 0.0, 1.0) ** 0.4)
        cls_scores = np.where(self._keep[None, :], cls_scores, 0.0)
        class_ids = np.argmax(cls_scores, axis=1) if len(cls_scores) else \
            np.zeros(0, dtype=np.int64)
        scores = cls_scores[np.arange(len(class_ids)), class_ids]
        sel = scores >= thr
        boxes = np.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], axis=1)[sel]
        return boxes.astype(np.float64), scores[sel].astype(np.float64), class_ids[sel]

    def infer(self, tensor: NDArray[np.float32]) -> NDArray[np.float32]:
        """Run the session on a prepared tensor."""
        return self.session.run([self.output_name], {self.input_name: tensor})[0]

    def _boxes(self, img: NDArray[np.uint8]) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                                       NDArray[np.int64], list[float]]:
        """Boxes in ``img``'s pixels (before NMS), scores, class ids; stage times [s]."""
        t0 = time.perf_counter()
        prep = self.preprocess(img)
        t1 = time.perf_counter()
        out = self.infer(prep.tensor)
        t2 = time.perf_counter()
        boxes, scores, cids = self.decode(out)
        boxes = np.array(boxes, dtype=np.float64).reshape(-1, 4)
        boxes[:, [0, 2]] = (boxes[:, [0, 2]] - prep.pad[0]) / prep.scale_x
        boxes[:, [1, 3]] = (boxes[:, [1, 3]] - prep.pad[1]) / prep.scale_y
        return boxes, scores, cids, [t1 - t0, t2 - t1, time.perf_counter() - t2]

    def _boxes_of(self, images: list[NDArray[np.uint8]]) -> list[tuple[
            NDArray[np.float64], NDArray[np.float64], NDArray[np.int64], list[float]]]:
        """:meth:`_boxes` of each image, in order; ``parallel_inferences`` at once."""
        n = min(self.config.parallel_inferences, len(images))
        if n < 2:
            return [self._boxes(im) for im in images]
        if self._pool is None:  # its threads start in the calling thread, with its niceness
            self._pool = ThreadPoolExecutor(self.config.parallel_inferences,
                                            thread_name_prefix='detector')
        return list(self._pool.map(self._boxes, images))

    @staticmethod
    def tile_spans(h: int, w: int, tiles: int) -> list[tuple[int, int]]:
        """``tiles`` square crops' ``(start, end)`` along the image's long side, evenly spaced
        from one end to the other (none when the image is about square)."""
        side, long = min(h, w), max(h, w)
        if tiles < 2 or long < side * 1.2:
            return []
        starts = np.linspace(0, long - side, tiles).round().astype(int)
        return [(int(a), int(a) + side) for a in starts]

    def detect(self, image_bgr: NDArray[np.uint8], stamp_ns: int = 0,
               frame_id: str = 'camera_optical_frame') -> DetectionArray:
        """Detect objects in a BGR (or gray / BGRA) uint8 image of any size."""
        img = np.asarray(image_bgr)
        h, w = np.shape(img)[:2]
        m = self.config.border_margin_px
        along_x = w >= h
        spans = self.tile_spans(h, w, self.config.tiles)
        found = self._boxes_of([img] + [np.ascontiguousarray(img[:, a:b] if along_x else
                                                             img[a:b]) for a, b in spans])
        boxes, scores, cids, t = found[0]
        parts, stages = [(boxes, scores, cids)], np.array(t)
        for (a, b), (tb, ts, tc, t) in zip(spans, found[1:]):
            stages += t
            lo, hi = (0, 2) if along_x else (1, 3)
            tb[:, [lo, hi]] += a
            inner = ((tb[:, lo] <= a + m) & (a > 0)) | \
                ((tb[:, hi] >= b - m) & (b < (w if along_x else h)))
            parts.append((tb[~inner], ts[~inner], tc[~inner]))
        t2 = time.perf_counter()
        boxes = np.concatenate([p[0] for p in parts])
        scores = np.concatenate([p[1] for p in parts])
        cids = np.concatenate([p[2] for p in parts])
        dets: list[Detection] = []
        if len(boxes):
            keep = nms(boxes, scores, self.config.nms_iou, cids)[: self.config.max_detections]
            b = boxes[keep]
            b[:, [0, 2]] = b[:, [0, 2]].clip(0, w)
            b[:, [1, 3]] = b[:, [1, 3]].clip(0, h)
            for (x1, y1, x2, y2), s, c in zip(b, scores[keep], cids[keep]):
                if x2 - x1 < 1.0 or y2 - y1 < 1.0:
                    continue
                truncated = bool(x1 <= m or y1 <= m or x2 >= w - m or y2 >= h - m)
                dets.append(Detection(int(c), self.class_names[int(c)], float(s),
                                      BoundingBox.from_corners(float(x1), float(y1), float(x2),
                                                               float(y2)), truncated))
        self.timing.preprocess_ms = stages[0] * 1e3
        self.timing.inference_ms = stages[1] * 1e3
        self.timing.postprocess_ms = (stages[2] + time.perf_counter() - t2) * 1e3
        return DetectionArray(stamp_ns, frame_id, int(w), int(h), tuple(dets), self.model_name)


def draw_detections(image_bgr: NDArray[np.uint8], detections: DetectionArray
                    ) -> NDArray[np.uint8]:
    """A copy of the image with boxes and labels (orange: truncated)."""
    out = image_bgr.copy() if image_bgr.ndim == 3 else cv2.cvtColor(image_bgr, cv2.COLOR_GRAY2BGR)
    for d in detections.detections:
        x1, y1, x2, y2 = (int(round(v)) for v in d.bbox.corners)
        col = (0, 165, 255) if d.truncated else (0, 220, 0)
        cv2.rectangle(out, (x1, y1), (x2, y2), col, 2)
        cv2.putText(out, f'{d.label} {d.score:.2f}', (x1 + 2, max(12, y1 - 4)),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.45, col, 1, cv2.LINE_AA)
    return out
